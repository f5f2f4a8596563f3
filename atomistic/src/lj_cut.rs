//! LAMMPS `pair_style lj/cut` over a half neighbour list: `E = 4ε[(σ/r)¹² − (σ/r)⁶] − E_shift`
//! for `r < r_c` (`E_shift = E(r_c)` with `pair_modify shift yes`, else 0). Per-type-pair
//! constants are precomputed as LAMMPS `init_one` does (`lj1 = 48εσ¹²`, `lj2 = 24εσ⁶`,
//! `lj3 = 4εσ¹²`, `lj4 = 4εσ⁶`) and the loop works in r².

use crate::error::positive;
use crate::neighbor::{SlabList, SlabOut};
use crate::Result;

/// Per-type-pair constants, `ntypes²` entries each, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct LjCut {
    /// Number of atom types.
    pub ntypes: usize,
    /// Cutoff (length), the largest over type pairs.
    pub cutoff: f64,
    cutsq: Vec<f64>,
    lj1: Vec<f64>,
    lj2: Vec<f64>,
    lj3: Vec<f64>,
    lj4: Vec<f64>,
    offset: Vec<f64>,
}

impl LjCut {
    /// The same ε (energy), σ (length), cutoff (length) for every type pair; `shift` as
    /// `pair_modify shift yes`.
    pub fn new(ntypes: usize, epsilon: f64, sigma: f64, cutoff: f64, shift: bool) -> Result<Self> {
        positive("pair.epsilon", epsilon)?;
        positive("pair.sigma", sigma)?;
        positive("pair.cutoff", cutoff)?;
        let nt2 = ntypes.max(1) * ntypes.max(1);
        let ratio = sigma / cutoff;
        let offset = if shift {
            4.0 * epsilon * (ratio.powf(12.0) - ratio.powf(6.0))
        } else {
            0.0
        };
        Ok(LjCut {
            ntypes: ntypes.max(1),
            cutoff,
            cutsq: vec![cutoff * cutoff; nt2],
            lj1: vec![48.0 * epsilon * sigma.powf(12.0); nt2],
            lj2: vec![24.0 * epsilon * sigma.powf(6.0); nt2],
            lj3: vec![4.0 * epsilon * sigma.powf(12.0); nt2],
            lj4: vec![4.0 * epsilon * sigma.powf(6.0); nt2],
            offset: vec![offset; nt2],
        })
    }

    /// `(E(r), −E'(r)/r)` at `r² = rsq` for the type pair index `t` (energy, energy/length²).
    #[inline(always)]
    pub fn eval(&self, t: usize, rsq: f64) -> (f64, f64) {
        let r2inv = 1.0 / rsq;
        let r6inv = r2inv * r2inv * r2inv;
        let forcelj = r6inv * (self.lj1[t] * r6inv - self.lj2[t]);
        (
            r6inv * (self.lj3[t] * r6inv - self.lj4[t]) - self.offset[t],
            forcelj * r2inv,
        )
    }

    /// Energy of one pair of types `(ti, tj)` at squared distance `rsq` (energy; the same value the force
    /// pass adds to the total, shift included), or None beyond the cutoff. For per-atom energies
    /// ([`crate::Md::energy_per_atom`]), not the hot loop.
    pub fn pair_energy(&self, ti: usize, tj: usize, rsq: f64) -> Option<f64> {
        let t = ti * self.ntypes + tj;
        (rsq < self.cutsq[t]).then(|| self.eval(t, rsq).0)
    }

    /// Forces of one slab into `out`; returns `(energy, virial Σ r·f)` when `eflag` (else 0s).
    #[allow(clippy::too_many_arguments)]
    pub fn slab<const D: usize>(
        &self,
        x: &[f64],
        types: &[u32],
        list: &SlabList,
        shifts: &[[f64; 3]; 32],
        mut out: SlabOut<'_>,
        eflag: bool,
    ) -> (f64, f64) {
        if self.ntypes == 1 {
            if eflag {
                self.slab_1::<D, true>(x, list, shifts, out)
            } else {
                self.slab_1::<D, false>(x, list, shifts, out)
            }
        } else {
            let nt = self.ntypes;
            let (xs, _) = x.as_chunks::<D>();
            let mut e = 0.0;
            let mut w = 0.0;
            for i in list.lo..list.hi {
                let a = i - list.lo;
                let xi = xs[i];
                let ti = types[i] as usize * nt;
                let mut fi = [0.0; D];
                let nb = &list.neigh[list.offsets[a] as usize..list.offsets[a + 1] as usize];
                for &p in nb {
                    let j = (p >> 5) as usize;
                    let sh = &shifts[(p & 31) as usize];
                    let xj = &xs[j];
                    let mut del = [0.0; D];
                    let mut rsq = 0.0;
                    for k in 0..D {
                        del[k] = xi[k] - (xj[k] + sh[k]);
                        rsq += del[k] * del[k];
                    }
                    let t = ti + types[j] as usize;
                    if rsq < self.cutsq[t] {
                        let (ep, fpair) = self.eval(t, rsq);
                        let fj = out.at::<D>(j);
                        for k in 0..D {
                            fi[k] += del[k] * fpair;
                            fj[k] -= del[k] * fpair;
                        }
                        if eflag {
                            e += ep;
                            w += rsq * fpair;
                        }
                    }
                }
                let f = out.at::<D>(i);
                for k in 0..D {
                    f[k] += fi[k];
                }
            }
            (e, w)
        }
    }

    /// One atom type: constants hoisted, energy code compiled in only when `E`.
    ///
    /// Each atom's neighbours go in blocks of [`BLOCK`]: the separations are gathered into
    /// small per-component arrays, `fpair` is computed for the whole block with no branch
    /// (out-of-cutoff pairs get exactly 0; the compiler vectorises this loop), then the forces
    /// are scattered in list order. Every sum is formed in the same order as a plain
    /// pair-by-pair loop, so the results are the same bytes.
    #[inline(always)]
    fn slab_1<const D: usize, const E: bool>(
        &self,
        x: &[f64],
        list: &SlabList,
        shifts: &[[f64; 3]; 32],
        mut out: SlabOut<'_>,
    ) -> (f64, f64) {
        let (cutsq, lj1, lj2, lj3, lj4, off) = (
            self.cutsq[0],
            self.lj1[0],
            self.lj2[0],
            self.lj3[0],
            self.lj4[0],
            self.offset[0],
        );
        let (xs, _) = x.as_chunks::<D>();
        let mut e = 0.0;
        let mut w = 0.0;
        let offs = &list.offsets[..=list.hi - list.lo];
        let mut del = [[0.0f64; BLOCK]; D];
        let mut fp = [0.0f64; BLOCK];
        let mut js = [0usize; BLOCK];
        for (a, xi) in xs[list.lo..list.hi].iter().enumerate() {
            let i = list.lo + a;
            let xi = *xi;
            let mut fi = [0.0; D];
            let nb = &list.neigh[offs[a] as usize..offs[a + 1] as usize];
            for blk in nb.chunks(BLOCK) {
                let m = blk.len();
                for (q, &p) in blk.iter().enumerate() {
                    let j = (p >> 5) as usize;
                    let sh = &shifts[(p & 31) as usize];
                    let xj = &xs[j];
                    for k in 0..D {
                        del[k][q] = xi[k] - (xj[k] + sh[k]);
                    }
                    js[q] = j;
                }
                for q in 0..m {
                    let mut rsq = 0.0;
                    for k in 0..D {
                        rsq += del[k][q] * del[k][q];
                    }
                    let r2inv = 1.0 / rsq;
                    let r6inv = r2inv * r2inv * r2inv;
                    let f = r6inv * (lj1 * r6inv - lj2) * r2inv;
                    fp[q] = if rsq < cutsq { f } else { 0.0 };
                }
                if E {
                    for q in 0..m {
                        let mut rsq = 0.0;
                        for k in 0..D {
                            rsq += del[k][q] * del[k][q];
                        }
                        if rsq < cutsq {
                            let r2inv = 1.0 / rsq;
                            let r6inv = r2inv * r2inv * r2inv;
                            e += r6inv * (lj3 * r6inv - lj4) - off;
                            w += rsq * fp[q];
                        }
                    }
                }
                for q in 0..m {
                    let f = fp[q];
                    let fj = out.at::<D>(js[q]);
                    for k in 0..D {
                        let t = del[k][q] * f;
                        fi[k] += t;
                        fj[k] -= t;
                    }
                }
            }
            let f = out.at::<D>(i);
            for k in 0..D {
                f[k] += fi[k];
            }
        }
        (e, w)
    }
}

/// Neighbours per block of the branch-free force loops.
pub const BLOCK: usize = 64;
