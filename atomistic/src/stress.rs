//! Per-atom virial stress on demand, in LAMMPS's `compute stress/atom NULL virial` convention
//! (issue 3).
//!
//! For every pair `(i, j)` within the cutoff, with `del = x_i − x_j` (the periodic image of
//! `j` the list stores) and the pair force on `i` `F = del · fpair`, LAMMPS `ev_tally` adds half
//! of the pair virial `del_a F_b` to each of the two atoms; `compute stress/atom` reports
//! `−nktv2p · Σ ½ del_a F_b`, units pressure × volume, components `xx yy zz xy xz yz`. For EAM
//! `fpair` is the full pair force `−(F'_i ρ'_j(r) + F'_j ρ'_i(r) + φ'(r)) / r`: the embedding
//! contribution enters through `F'(ρ)` exactly as in `PairEAM::compute`; the embedding energy
//! itself carries no virial. (Kinetic terms are not included: `NULL virial`.)
//!
//! This runs over the engine's current neighbour list, separately from the force loops (it
//! does not change them): for LJ the pair force comes from [`LjCut::eval`]; for EAM the
//! densities come from [`Eam::rho_slab`] and `F'` from [`Eam::embed`], and each pair's force
//! from [`Eam::force_slab`] evaluated on a one-pair list, so it is the engine's force to the
//! bit. `Σ_i (s_xx + s_yy + s_zz) = −nktv2p · W` with the engine's virial `W = Σ r·f`
//! ([`Md::virial`]) up to round-off.

use crate::eam::Eam;
use crate::lj_cut::LjCut;
use crate::md::{ManyBody, Md};
use crate::neighbor::{SlabList, SlabOut};

/// Per-atom virial stress of the current state, `[xx, yy, zz, xy, xz, yz]` per atom in the
/// engine's atom order (use `md.sys.id` to identify atoms), pressure × volume units
/// (`−nktv2p · Σ ½ del_a F_b`, as LAMMPS `compute stress/atom NULL virial`).
///
/// Needs a 3D system and an up-to-date list (as after [`Md::new`] or [`Md::step`]).
pub fn per_atom_virial(md: &Md) -> Vec<[f64; 6]> {
    assert_eq!(md.sys.dim, 3, "per_atom_virial: 3D only");
    let n = md.sys.n_atoms();
    let mut w = vec![[0.0f64; 6]; n];
    match &md.pot {
        ManyBody::LjCut(lj) => lj_pairs(md, lj, &mut w),
        ManyBody::Eam(eam) => eam_pairs(md, eam, &mut w),
    }
    let s = -md.units.nktv2p();
    for a in w.iter_mut() {
        for c in a.iter_mut() {
            *c *= s;
        }
    }
    w
}

/// Sum over atoms of [`per_atom_virial`] (pressure × volume): the global virial tensor
/// `−nktv2p · Σ del_a F_b`.
pub fn total_virial(per_atom: &[[f64; 6]]) -> [f64; 6] {
    let mut t = [0.0; 6];
    for a in per_atom {
        for k in 0..6 {
            t[k] += a[k];
        }
    }
    t
}

/// Visit every stored pair within `cutsq(i, j)`: `f(i, j, del, rsq)`.
fn for_pairs(md: &Md, mut f: impl FnMut(usize, usize, u32, [f64; 3], f64)) {
    let x = &md.sys.x;
    let shifts = &md.list.shifts;
    for sl in &md.list.slabs {
        for i in sl.lo..sl.hi {
            let a = i - sl.lo;
            for &pk in &sl.neigh[sl.offsets[a] as usize..sl.offsets[a + 1] as usize] {
                let j = (pk >> 5) as usize;
                let sh = &shifts[(pk & 31) as usize];
                let mut del = [0.0; 3];
                let mut rsq = 0.0;
                for k in 0..3 {
                    del[k] = x[i * 3 + k] - (x[j * 3 + k] + sh[k]);
                    rsq += del[k] * del[k];
                }
                f(i, j, pk, del, rsq);
            }
        }
    }
}

/// Add `½ del_a F_b` (F = force on i) to atoms i and j.
#[inline]
fn tally(w: &mut [[f64; 6]], i: usize, j: usize, del: [f64; 3], fi: [f64; 3]) {
    let v = [
        0.5 * del[0] * fi[0],
        0.5 * del[1] * fi[1],
        0.5 * del[2] * fi[2],
        0.5 * del[0] * fi[1],
        0.5 * del[0] * fi[2],
        0.5 * del[1] * fi[2],
    ];
    for k in 0..6 {
        w[i][k] += v[k];
        w[j][k] += v[k];
    }
}

fn lj_pairs(md: &Md, lj: &LjCut, w: &mut [[f64; 6]]) {
    let nt = lj.ntypes;
    let types = &md.sys.types;
    let cutsq = lj.cutoff * lj.cutoff;
    for_pairs(md, |i, j, _, del, rsq| {
        if rsq < cutsq {
            let fpair = lj.eval(types[i] as usize * nt + types[j] as usize, rsq).1;
            tally(
                w,
                i,
                j,
                del,
                [del[0] * fpair, del[1] * fpair, del[2] * fpair],
            );
        }
    });
}

fn full_out(buf: &mut [f64], n: usize) -> SlabOut<'_> {
    SlabOut {
        own: buf,
        own_lo: 0,
        own_hi: n,
        next: &mut [],
        next_lo: 0,
    }
}

fn eam_pairs(md: &Md, eam: &Eam, w: &mut [[f64; 6]]) {
    let n = md.sys.n_atoms();
    let x = &md.sys.x;
    let types = &md.sys.types;
    let shifts = &md.list.shifts;
    let mut rho = vec![0.0; n];
    for sl in &md.list.slabs {
        eam.rho_slab::<3>(x, types, sl, shifts, full_out(&mut rho, n));
    }
    let fp: Vec<f64> = (0..n)
        .map(|i| eam.embed(types[i] as usize, rho[i]).0)
        .collect();
    let cutsq = eam.cutoff * eam.cutoff;
    let mut scratch = vec![0.0; 3 * n];
    let mut one = SlabList {
        lo: 0,
        hi: 1,
        offsets: vec![0, 1],
        neigh: vec![0],
    };
    for_pairs(md, |i, j, pk, del, rsq| {
        if rsq < cutsq {
            one.lo = i;
            one.hi = i + 1;
            one.neigh[0] = pk;
            scratch[3 * i..3 * i + 3].fill(0.0);
            scratch[3 * j..3 * j + 3].fill(0.0);
            eam.force_slab::<3>(
                x,
                types,
                &fp,
                &one,
                shifts,
                full_out(&mut scratch, n),
                false,
            );
            let fi = [scratch[3 * i], scratch[3 * i + 1], scratch[3 * i + 2]];
            tally(w, i, j, del, fi);
        }
    });
}
