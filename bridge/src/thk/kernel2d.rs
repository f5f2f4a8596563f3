//! THK kernels of the 2D hexagonal lattice per in-plane neighbour offset, and their circulant convolution.
//!
//! The eliminated half-lattice ([`HexLattice::half_lattice`]) is invariant under translation along the
//! interface, so the response of ghost atom g to boundary atom b depends only on j = g − b (mod M): one 2×2
//! block θ_j(t) per offset. Conventions are those of [`crate::thk`] with u_b, u_g the boundary and ghost rows
//! (`[atom][x, y]`, 2M numbers each):
//!
//! - velocity form:     u_g^m[g] = Σ_{j∈𝒥} G_j u_b^m[g−j] − Σ_{k=0}^{K} Σ_{j∈𝒥} B_{k,j} (u_b^{m−k}[g−j] − u_b^{m−k−1}[g−j])
//! - displacement form: u_g^m[g] = Σ_{k=0}^{K} Σ_{j∈𝒥} Θ_{k,j} u_b^{m−k}[g−j]
//!
//! G_j is the static map of the velocity form ([`ThkKernel2d::static_map`]): the ghost response to a boundary
//! displacement held for ever. Two choices:
//!
//! - plain ([`ThkKernel2d::numeric`]): G_j = δ_{j0}I (ghost atom g follows boundary atom g) and
//!   B_{k,j} = δ_{j0}I − S_{k,j}, S the step response. For j ≠ 0, B_{k,j} → −S_{∞,j} ≠ 0: the coefficients
//!   settle at minus the static response instead of decaying, so truncation in t_c throws the static
//!   coupling of neighbouring atoms away (measured, M = 32: spurious energy 0.16 at t_c = 40, and every
//!   truncation tried grows without bound over a few thousand steps, [`super::stability_probe`]).
//! - static-split ([`ThkKernel2d::numeric_split`]): G_j = S_{∞,j}, the exact static response of the
//!   half-lattice ([`super::static_response`]), and B_{k,j} = D_{k,j} = S_{∞,j} − S_{k,j}, the dynamic part
//!   alone, which decays in time; truncation in t_c then drops only the decaying tail, and the static gain
//!   of every offset stays exact. An abrupt cut can still pump energy in at short t_c with many offsets;
//!   a Bartlett or Parzen taper of the dynamic part ([`ThkKernel2d::tapered`]) keeps it passive.
//!
//! 𝒥 is the set of offsets kept: J neighbours means |dx_j| ≤ (J + ½)a with dx_j = (j + s/2)a the position of the ghost atom
//! along the row relative to the boundary atom (s = +1 top, −1 bottom), i.e. 2J + 2 offsets; J = 0 keeps the
//! two atoms a ghost is bonded to. Without truncation 𝒥 holds all M residues and the kernel is the exact
//! elimination of the M-periodic half-lattice for K MD steps (to round-off).
//!
//! Symmetries (tested): mirror x → −x maps offset j to −1−j (top) with θ → P θ P, P = diag(−1, 1);
//! inversion (x, y) → (−x, −y) maps the top kernel at j to the bottom kernel at −j, unchanged.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::half_lattice::response_column;
use super::hex::{HexLattice, Side};
use super::kernel::{truncation, KernelForm, ThkKernel, GAIN_TOLERANCE};
use super::statics::static_response;
use crate::BridgeError;

/// How the dynamic part of a static-split kernel is brought to zero at the truncation time
/// ([`ThkKernel2d::tapered`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Taper {
    /// Abrupt cut after lag K (the box window): most accurate where it is stable, but its transform has
    /// negative lobes, so it can make the boundary non-passive — measured: t_c = 10 with J ≥ 4 and t_c = 5
    /// with J = 2 pump energy in (M = 32).
    Abrupt,
    /// D_k ← (1 − k/(K+1)) D_k. The triangle's transform (the Fejér kernel) is non-negative, so a passive
    /// dynamic part stays passive (its damping stays positive); stable in every case measured, at the price of
    /// about twice the t_c for the same spurious energy.
    Bartlett,
    /// D_k ← Parzen(k/(K+1)) D_k (1 − 6x² + 6x³ for x ≤ ½, 2(1 − x)³ beyond; transform ∝ sinc⁴ ≥ 0): flatter
    /// near 0 than Bartlett, same guarantee.
    Parzen,
}

impl Taper {
    /// Window weight at x = k/(K+1) ∈ [0, 1).
    pub fn weight(self, x: f64) -> f64 {
        match self {
            Taper::Abrupt => 1.0,
            Taper::Bartlett => 1.0 - x,
            Taper::Parzen if x <= 0.5 => 1.0 - 6.0 * x * x + 6.0 * x * x * x,
            Taper::Parzen => 2.0 * (1.0 - x).powi(3),
        }
    }
}

/// A discrete THK kernel of the hexagonal lattice, per in-plane neighbour offset (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThkKernel2d {
    /// Static map G_j of the velocity form per kept offset (same order as `offsets`, 2×2 row-major blocks)
    /// [dimensionless]; `None` = the plain velocity form G_j = δ_{j0}I; always `None` for the displacement
    /// form.
    #[serde(default)]
    pub static_map: Option<Vec<f64>>,
    /// Which convolution the coefficients feed.
    pub form: KernelForm,
    /// MD time step δt [time].
    pub dt: f64,
    /// Side of the boundary row the eliminated lattice lies on.
    pub side: Side,
    /// Atoms per row M (the period along the interface).
    pub atoms_per_row: usize,
    /// Kept offsets j (ghost atom = boundary atom + j), ascending in dx_j; distinct mod M; always holds 0.
    pub offsets: Vec<i64>,
    /// Coefficients [lag k = 0..=K][offset index][ghost component][boundary component] [dimensionless]:
    /// B_{k,j} (velocity form) or Θ_{k,j} (displacement form).
    pub coeffs: Vec<f64>,
}

impl ThkKernel2d {
    /// Exact discrete kernel of velocity Verlet with step `dt` for the M-periodic half-lattice of `lattice` on
    /// `side`, all M offsets, truncated at K = round(t_c/δt): the response of the ghost row to boundary atom 0
    /// (components x and y; the other columns follow by translation), computed by
    /// [`ThkKernel::numeric`]'s integrator (impulse response for Θ, step response S and B = δ_{j0}I − S for
    /// the velocity form). The two columns run in parallel and are independent: bit-identical for any thread
    /// count. Cost O(K² M) (banded blocks).
    pub fn numeric(
        lattice: &HexLattice,
        side: Side,
        dt: f64,
        t_c: f64,
        form: KernelForm,
    ) -> Result<Self, BridgeError> {
        let half = lattice.half_lattice(side)?;
        let k_max = truncation(dt, t_c)?;
        let ne = half.eliminated_layers(k_max);
        let m = lattice.atoms_per_row;
        let nb = 2 * m;
        let step = form == KernelForm::Velocity;
        let columns: Vec<Vec<f64>> = (0..2)
            .into_par_iter()
            .map(|b| response_column(&half, dt, k_max, ne, b, step))
            .collect();
        let mut offsets: Vec<i64> = (0..m).map(|r| lattice.canonical_offset(side, r)).collect();
        offsets.sort_by(|a, b| {
            HexLattice::ghost_dx(side, *a).total_cmp(&HexLattice::ghost_dx(side, *b))
        });
        let n_off = offsets.len();
        let mut coeffs = vec![0.0; (k_max + 1) * n_off * 4];
        for k in 0..=k_max {
            for (oi, &j) in offsets.iter().enumerate() {
                let g = j.rem_euclid(m as i64) as usize;
                for c in 0..2 {
                    for (d, col) in columns.iter().enumerate() {
                        let s = col[k * nb + 2 * g + c];
                        coeffs[(k * n_off + oi) * 4 + 2 * c + d] = match form {
                            KernelForm::Displacement => s,
                            KernelForm::Velocity => (if j == 0 && c == d { 1.0 } else { 0.0 }) - s,
                        };
                    }
                }
            }
        }
        Ok(Self {
            static_map: None,
            form,
            dt,
            side,
            atoms_per_row: m,
            offsets,
            coeffs,
        })
    }

    /// The static-split velocity kernel (module docs): G_j = S_{∞,j} from [`super::static_response`] and
    /// B_{k,j} = S_{∞,j} − S_{k,j} with the step response S of [`ThkKernel2d::numeric`], all M offsets,
    /// K = round(t_c/δt). Untruncated it is the same convolution as the plain kernel up to lag K; beyond K
    /// it holds the static response instead of the identity map. Errors as [`ThkKernel2d::numeric`] and
    /// [`super::static_response`].
    pub fn numeric_split(
        lattice: &HexLattice,
        side: Side,
        dt: f64,
        t_c: f64,
    ) -> Result<Self, BridgeError> {
        let plain = Self::numeric(lattice, side, dt, t_c, KernelForm::Velocity)?;
        let s_inf = static_response(&lattice.half_lattice(side)?)?;
        let m = lattice.atoms_per_row as i64;
        let no = plain.n_offsets();
        let stat: Vec<f64> = plain
            .offsets
            .iter()
            .flat_map(|j| {
                let g = j.rem_euclid(m) as usize;
                s_inf[4 * g..4 * g + 4].to_vec()
            })
            .collect();
        let mut coeffs = plain.coeffs;
        for k in 0..coeffs.len() / (4 * no) {
            for (oi, &j) in plain.offsets.iter().enumerate() {
                for q in 0..4 {
                    let id = if j == 0 && (q == 0 || q == 3) {
                        1.0
                    } else {
                        0.0
                    };
                    // B_plain = δI − S_k  →  D = S_∞ − S_k = B_plain − δI + S_∞.
                    coeffs[(k * no + oi) * 4 + q] += stat[oi * 4 + q] - id;
                }
            }
        }
        Ok(Self {
            static_map: Some(stat),
            form: KernelForm::Velocity,
            dt,
            side,
            atoms_per_row: lattice.atoms_per_row,
            offsets: plain.offsets,
            coeffs,
        })
    }

    /// The offsets [`ThkKernel2d::numeric`] followed by [`ThkKernel2d::truncated`] to `neighbours` keeps, in
    /// their order (ascending dx_j).
    pub fn kept_offsets(lattice: &HexLattice, side: Side, neighbours: Option<usize>) -> Vec<i64> {
        let mut offsets: Vec<i64> = (0..lattice.atoms_per_row)
            .map(|r| lattice.canonical_offset(side, r))
            .collect();
        offsets.sort_by(|a, b| {
            HexLattice::ghost_dx(side, *a).total_cmp(&HexLattice::ghost_dx(side, *b))
        });
        offsets.retain(|&j| match neighbours {
            None => true,
            Some(jn) => HexLattice::ghost_dx(side, j).abs() <= jn as f64 + 0.5,
        });
        offsets
    }

    /// The kernel with its dynamic part B_{k,j} = D_{k,j} multiplied by the window `taper` over its lags
    /// (k = 0..=K, x = k/(K+1)); the static map is unchanged, so the static gain stays exact. Apply after
    /// [`ThkKernel2d::truncated`] (the window spans the truncated length). Only for static-split kernels:
    /// tapering the plain form's coefficients would taper its static part, tapering a displacement kernel
    /// its static gain ([`BridgeError::Invalid`]).
    pub fn tapered(&self, taper: Taper) -> Result<Self, BridgeError> {
        if self.static_map.is_none() {
            return Err(BridgeError::Invalid {
                what: "THK taper",
                reason: "only a static-split kernel (ThkKernel2d::numeric_split) can be tapered"
                    .into(),
            });
        }
        let mut k = self.clone();
        let (lags, no) = (self.lags(), self.n_offsets());
        for lag in 0..lags {
            let w = taper.weight(lag as f64 / lags as f64);
            for c in &mut k.coeffs[lag * no * 4..(lag + 1) * no * 4] {
                *c *= w;
            }
        }
        Ok(k)
    }

    /// Number of offsets kept |𝒥|.
    pub fn n_offsets(&self) -> usize {
        self.offsets.len()
    }

    /// Number of lags K + 1.
    pub fn lags(&self) -> usize {
        self.coeffs.len() / (4 * self.n_offsets().max(1))
    }

    /// Truncation time K δt [time].
    pub fn t_c(&self) -> f64 {
        self.lags().saturating_sub(1) as f64 * self.dt
    }

    /// The 2×2 block (row-major, [ghost comp][boundary comp]) of lag k and offset index `oi`.
    pub fn block(&self, k: usize, oi: usize) -> &[f64] {
        let at = (k * self.n_offsets() + oi) * 4;
        &self.coeffs[at..at + 4]
    }

    /// Block of lag k for offset j, if kept.
    pub fn theta(&self, k: usize, j: i64) -> Option<&[f64]> {
        let oi = self.offsets.iter().position(|&o| o == j)?;
        (k < self.lags()).then(|| self.block(k, oi))
    }

    /// The largest J kept: offsets with |dx_j| ≤ (J + ½)a (module docs).
    pub fn neighbours(&self) -> usize {
        self.offsets
            .iter()
            .map(|&j| (HexLattice::ghost_dx(self.side, j).abs() - 0.5).round() as usize)
            .max()
            .unwrap_or(0)
    }

    /// The same kernel truncated in time (`t_c`: K' = round(t_c/δt) ≤ K, `None` = keep all lags) and in the
    /// number of in-plane neighbours (`neighbours` = J, `None` = keep all offsets). Truncation in time drops
    /// the lags after K'. In J, the plain and displacement forms drop the far offsets (the plain velocity
    /// form keeps its exact uniform gain I for any truncation); a static-split kernel lumps them into the
    /// nearest pair ([`ThkKernel2d::truncated_with`] with `lump`), which keeps its uniform gain Σ_j G_j = I
    /// (dropping would lose static gain: 0.46 at J = 0 for the test lattice, refused by
    /// [`ThkKernel2d::validate`]).
    pub fn truncated(
        &self,
        t_c: Option<f64>,
        neighbours: Option<usize>,
    ) -> Result<Self, BridgeError> {
        self.truncated_with(t_c, neighbours, self.static_map.is_some())
    }

    /// [`ThkKernel2d::truncated`], and with `lump` the blocks of the dropped offsets (every lag, and the
    /// static map) are added, half each, to the two offsets nearest the ghost atom (|dx_j| = a/2), so that
    /// Σ_j over the kept offsets equals Σ_j over all of them: the response to a uniform boundary motion (the
    /// q = 0 mode, long waves) stays exact, and the mirror symmetry is kept.
    pub fn truncated_with(
        &self,
        t_c: Option<f64>,
        neighbours: Option<usize>,
        lump: bool,
    ) -> Result<Self, BridgeError> {
        let lags = match t_c {
            None => self.lags(),
            Some(t) => {
                let k = truncation(self.dt, t)?;
                if k + 1 > self.lags() {
                    return Err(BridgeError::InvalidParameter {
                        name: "t_c",
                        value: t,
                        reason: "longer than the kernel computed",
                    });
                }
                k + 1
            }
        };
        let keep: Vec<usize> = (0..self.n_offsets())
            .filter(|&oi| match neighbours {
                None => true,
                Some(jn) => {
                    HexLattice::ghost_dx(self.side, self.offsets[oi]).abs() <= jn as f64 + 0.5
                }
            })
            .collect();
        let mut coeffs = Vec::with_capacity(lags * keep.len() * 4);
        for k in 0..lags {
            for &oi in &keep {
                coeffs.extend_from_slice(self.block(k, oi));
            }
        }
        let mut static_map = self.static_map.as_ref().map(|g| {
            keep.iter()
                .flat_map(|&oi| g[4 * oi..4 * oi + 4].to_vec())
                .collect::<Vec<f64>>()
        });
        if lump && keep.len() < self.n_offsets() {
            // The two offsets nearest the ghost atom (|dx_j| = a/2) take half the dropped blocks each.
            let near: Vec<usize> = (0..keep.len())
                .filter(|&ki| HexLattice::ghost_dx(self.side, self.offsets[keep[ki]]).abs() <= 0.5)
                .collect();
            let dropped: Vec<usize> = (0..self.n_offsets())
                .filter(|oi| !keep.contains(oi))
                .collect();
            let w = 1.0 / near.len().max(1) as f64;
            let nk = keep.len();
            for k in 0..lags {
                let mut r = [0.0; 4];
                for &oi in &dropped {
                    for (x, c) in r.iter_mut().zip(self.block(k, oi)) {
                        *x += c;
                    }
                }
                for &ki in &near {
                    for q in 0..4 {
                        coeffs[(k * nk + ki) * 4 + q] += w * r[q];
                    }
                }
            }
            if let (Some(g), Some(full)) = (static_map.as_mut(), self.static_map.as_ref()) {
                let mut r = [0.0; 4];
                for &oi in &dropped {
                    for q in 0..4 {
                        r[q] += full[4 * oi + q];
                    }
                }
                for &ki in &near {
                    for q in 0..4 {
                        g[4 * ki + q] += w * r[q];
                    }
                }
            }
        }
        Ok(Self {
            static_map,
            form: self.form,
            dt: self.dt,
            side: self.side,
            atoms_per_row: self.atoms_per_row,
            offsets: keep.iter().map(|&oi| self.offsets[oi]).collect(),
            coeffs,
        })
    }

    /// Static gain for a uniform boundary translation (2×2): Σ_k Σ_j Θ_{k,j} (displacement form), Σ_j G_j
    /// (velocity form: every difference vanishes; I exactly for the plain form, I to round-off for the
    /// static split, truncated with lumping or untruncated in J).
    pub fn uniform_gain(&self) -> [f64; 4] {
        match (self.form, &self.static_map) {
            (KernelForm::Velocity, None) => [1.0, 0.0, 0.0, 1.0],
            (KernelForm::Velocity, Some(gm)) => {
                let mut g = [0.0; 4];
                for b in gm.chunks_exact(4) {
                    for (gi, c) in g.iter_mut().zip(b) {
                        *gi += c;
                    }
                }
                g
            }
            (KernelForm::Displacement, _) => {
                let mut g = [0.0; 4];
                for k in 0..self.lags() {
                    for oi in 0..self.n_offsets() {
                        for (gi, c) in g.iter_mut().zip(self.block(k, oi)) {
                            *gi += c;
                        }
                    }
                }
                g
            }
        }
    }

    /// Shapes, finiteness, offset 0 present and distinct residues, a static map only with the velocity form
    /// and with one block per offset; a kernel whose uniform gain ([`ThkKernel2d::uniform_gain`]) differs
    /// from I by more than [`GAIN_TOLERANCE`] is refused ([`BridgeError::UnstableKernel`]): the boundary
    /// would drift under a uniform translation.
    pub fn validate(&self) -> Result<(), BridgeError> {
        let bad = |reason: String| {
            Err(BridgeError::Invalid {
                what: "2D THK kernel",
                reason,
            })
        };
        let m = self.atoms_per_row as i64;
        if m == 0 || self.offsets.is_empty() || self.coeffs.is_empty() {
            return bad("empty kernel".into());
        }
        if self.coeffs.len() % (4 * self.n_offsets()) != 0 {
            return bad(format!(
                "{} coefficients do not form 2×2 blocks for {} offsets",
                self.coeffs.len(),
                self.n_offsets()
            ));
        }
        if !self.offsets.contains(&0) {
            return bad("offset 0 (the identity map of the velocity form) is missing".into());
        }
        let mut res: Vec<i64> = self.offsets.iter().map(|j| j.rem_euclid(m)).collect();
        res.sort_unstable();
        if res.windows(2).any(|w| w[0] == w[1]) {
            return bad("two offsets are the same residue mod M".into());
        }
        if let Some(i) = self.coeffs.iter().position(|c| !c.is_finite()) {
            return bad(format!("coefficient {i} is not finite"));
        }
        if let Some(g) = &self.static_map {
            if self.form != KernelForm::Velocity {
                return bad("a static map belongs to the velocity form only".into());
            }
            if g.len() != 4 * self.n_offsets() {
                return bad(format!(
                    "static map has {} entries, want {} (one 2×2 block per offset)",
                    g.len(),
                    4 * self.n_offsets()
                ));
            }
            if let Some(i) = g.iter().position(|c| !c.is_finite()) {
                return bad(format!("static map entry {i} is not finite"));
            }
        }
        if self.form == KernelForm::Displacement || self.static_map.is_some() {
            let g = self.uniform_gain();
            let dev = [g[0] - 1.0, g[1], g[2], g[3] - 1.0];
            let worst = dev
                .iter()
                .fold(0.0_f64, |w, d| if d.abs() > w.abs() { *d } else { w });
            if worst.abs() > GAIN_TOLERANCE {
                return Err(BridgeError::UnstableKernel {
                    t_c: self.t_c(),
                    gain: 1.0 + worst,
                });
            }
        }
        Ok(())
    }

    /// The same convolution as a dense [`ThkKernel`] over the 2M dofs of the row (`[atom][x, y]`), for
    /// [`super::ThkHistory`] and [`super::NearField`]: block (2g+c, 2b+c') = θ_j\[c\]\[c'\] with j ≡ g − b.
    /// A static-split kernel has no dense velocity form (its static map is not the identity): it is given
    /// as the displacement form of its effective kernel E ([`ThkKernel2d::effective_displacement`]).
    pub fn to_dense(&self) -> ThkKernel {
        let m = self.atoms_per_row;
        let n = 2 * m;
        let (form, src) = match self.static_map {
            Some(_) => (KernelForm::Displacement, self.effective_displacement()),
            None => (self.form, self.coeffs.clone()),
        };
        let no = self.n_offsets();
        let lags = src.len() / (4 * no);
        let mut coeffs = vec![0.0; lags * n * n];
        for k in 0..lags {
            let blk = &mut coeffs[k * n * n..(k + 1) * n * n];
            for (oi, &j) in self.offsets.iter().enumerate() {
                let theta = &src[(k * no + oi) * 4..(k * no + oi) * 4 + 4];
                for g in 0..m {
                    let b = (g as i64 - j).rem_euclid(m as i64) as usize;
                    for c in 0..2 {
                        for d in 0..2 {
                            blk[(2 * g + c) * n + 2 * b + d] += theta[2 * c + d];
                        }
                    }
                }
            }
        }
        ThkKernel {
            form,
            dt: self.dt,
            coeffs,
            n_ghost: n,
            n_boundary: n,
            components: 2,
        }
    }

    /// Effective displacement kernel E_{k,j}, k = 0..L−1, same layout as `coeffs`:
    /// u_g^m[g] = Σ_k Σ_j E_{k,j} u_b^{m−k}[g−j]. Displacement form: E = Θ (L = K + 1). Velocity form
    /// (summation by parts, L = K + 2): E_{0,j} = G_j − B_{0,j}, E_{k,j} = B_{k−1,j} − B_{k,j},
    /// E_{K+1,j} = B_{K,j}; Σ_k E_{k,j} = G_j, the static map (δ_{j0}I for the plain form).
    pub fn effective_displacement(&self) -> Vec<f64> {
        if self.form == KernelForm::Displacement {
            return self.coeffs.clone();
        }
        let (lags, no) = (self.lags(), self.n_offsets());
        let zero = self.offsets.iter().position(|&j| j == 0);
        let mut e = vec![0.0; (lags + 1) * no * 4];
        for k in 0..=lags {
            for oi in 0..no {
                let at = (k * no + oi) * 4;
                for q in 0..4 {
                    let mut x = 0.0;
                    if k < lags {
                        x -= self.block(k, oi)[q];
                    }
                    if k == 0 {
                        match &self.static_map {
                            Some(g) => x += g[4 * oi + q],
                            None if Some(oi) == zero && (q == 0 || q == 3) => x += 1.0,
                            None => {}
                        }
                    } else {
                        x += self.block(k - 1, oi)[q];
                    }
                    e[at + q] = x;
                }
            }
        }
        e
    }
}

/// Ring buffer of the boundary row history and the circulant convolution with E_{k,j}
/// ([`ThkKernel2d::effective_displacement`]): the efficient evaluation of a 2D THK boundary, per MD step
/// O(L·|𝒥|·M), allocation-free.
#[derive(Debug, Clone)]
pub struct ThkHistory2d {
    m: usize,
    residues: Vec<usize>,
    lags: usize,
    eff: Vec<f64>,
    /// Last `lags` boundary rows [length], slot (pushed − 1) mod lags is the newest.
    ring: Vec<f64>,
    pushed: usize,
}

impl ThkHistory2d {
    /// The dynamic state ([`crate::thk::HistoryState`]: ring, [pushed]).
    pub fn history_state(&self) -> crate::thk::HistoryState {
        crate::thk::HistoryState::of_ring(&self.ring, self.pushed)
    }

    /// Continues from `s`, taken from a history of the same kernel.
    pub fn restore_history(&mut self, s: &crate::thk::HistoryState) -> Result<(), BridgeError> {
        s.restore_ring(&mut self.ring, &mut self.pushed)
    }
    /// An empty history (u_b^m = 0 for m < 0); validates the kernel.
    pub fn new(kernel: &ThkKernel2d) -> Result<Self, BridgeError> {
        kernel.validate()?;
        let m = kernel.atoms_per_row;
        let eff = kernel.effective_displacement();
        let lags = eff.len() / (4 * kernel.n_offsets());
        Ok(Self {
            m,
            residues: kernel
                .offsets
                .iter()
                .map(|j| j.rem_euclid(m as i64) as usize)
                .collect(),
            lags,
            eff,
            ring: vec![0.0; lags * 2 * m],
            pushed: 0,
        })
    }

    /// Appends the boundary row u_b^m (2M values [length]) of the next MD step m = number pushed so far.
    pub fn push(&mut self, u_b: &[f64]) -> Result<(), BridgeError> {
        let n = 2 * self.m;
        if u_b.len() != n {
            return Err(BridgeError::LengthMismatch {
                what: "2D THK boundary row",
                expected: n,
                got: u_b.len(),
            });
        }
        let slot = self.pushed % self.lags;
        self.ring[slot * n..(slot + 1) * n].copy_from_slice(u_b);
        self.pushed += 1;
        Ok(())
    }

    /// Ghost row u_g^m (2M values [length]) for the newest step pushed: Σ_{k} Σ_j E_{k,j} u_b^{m−k}[g−j],
    /// summed in ascending k, then ascending offset index, for each ghost dof (fixed order).
    pub fn ghost_into(&self, out: &mut [f64]) -> Result<(), BridgeError> {
        let n = 2 * self.m;
        if out.len() != n {
            return Err(BridgeError::LengthMismatch {
                what: "2D THK ghost row",
                expected: n,
                got: out.len(),
            });
        }
        out.iter_mut().for_each(|x| *x = 0.0);
        for k in 0..self.lags.min(self.pushed) {
            self.add_lag(k, k, out);
        }
        Ok(())
    }

    /// out[g] += Σ_j E_{k,j} u_b[g − j] for the row `back` rows before the newest one (circulant along
    /// the row, offsets in ascending index).
    fn add_lag(&self, k: usize, back: usize, out: &mut [f64]) {
        let (m, n) = (self.m, 2 * self.m);
        let no = self.residues.len();
        let slot = (self.pushed - 1 - back) % self.lags;
        let row = &self.ring[slot * n..(slot + 1) * n];
        for (oi, &res) in self.residues.iter().enumerate() {
            let e = &self.eff[(k * no + oi) * 4..(k * no + oi) * 4 + 4];
            for g in 0..m {
                let b = if g >= res { g - res } else { g + m - res };
                let (ux, uy) = (row[2 * b], row[2 * b + 1]);
                out[2 * g] += e[0] * ux + e[1] * uy;
                out[2 * g + 1] += e[2] * ux + e[3] * uy;
            }
        }
    }

    /// History terms of the lock-step split ([`crate::thk::history`]) after the newest row pushed (MD step
    /// m0 = rows pushed − 1): h_s = Σ_{k=s}^{L−1} Σ_j E_{k,j} u_b^{m0+s−k}[g−j] for s = 1..=n_sub, written
    /// to `out` flat [s−1][atom][x, y] (n_sub·2M values [length]); rows before step 0 are zero. The MD adds
    /// the near field Σ_{k<s} of the current step ([`ThkKernel2d::to_dense`] → [`super::NearField`]). Summed
    /// in ascending k, then offset index (fixed order); cost n_sub·8·L·|𝒥|·M flops, allocation-free.
    pub fn history_terms_into(&self, n_sub: usize, out: &mut [f64]) -> Result<(), BridgeError> {
        let n = 2 * self.m;
        if out.len() != n_sub * n {
            return Err(BridgeError::LengthMismatch {
                what: "2D THK history terms",
                expected: n_sub * n,
                got: out.len(),
            });
        }
        out.iter_mut().for_each(|x| *x = 0.0);
        for s in 1..=n_sub {
            let h = &mut out[(s - 1) * n..s * n];
            for k in s..self.lags {
                // u_b^{m0+s−k}: j = k − s rows before the newest.
                let j = k - s;
                if j >= self.pushed {
                    break;
                }
                self.add_lag(k, j, h);
            }
        }
        Ok(())
    }

    /// Floating-point operations of one [`ThkHistory2d::ghost_into`] once the history is full:
    /// 8 per lag, offset and ghost atom (two 2-vector dot products and two additions).
    pub fn flops_per_step(&self) -> u64 {
        8 * (self.lags * self.residues.len() * self.m) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thk::{HalfLattice, ThkHistory};

    #[test]
    fn offset_history_terms_equal_the_dense_split() {
        let lat = HexLattice {
            k_transverse: 0.2,
            ..HexLattice::harmonic(1.0, 1.0, 1.0, 8)
        };
        let k = ThkKernel2d::numeric_split(&lat, Side::Bottom, 0.1, 2.0)
            .expect("kernel")
            .truncated(None, Some(3))
            .expect("truncated");
        let dense = k.to_dense();
        let n = 16;
        let n_sub = 4;
        let row = |m: usize| -> Vec<f64> {
            (0..n)
                .map(|i| (((m * 31 + i * 17) % 23) as f64 - 11.0) * 1e-3)
                .collect()
        };
        let mut sparse = ThkHistory2d::new(&k).expect("history");
        let mut full = ThkHistory::new(&dense, &row(0)).expect("dense");
        sparse.push(&row(0)).expect("push");
        let mut worst = 0.0_f64;
        for step in 0..12 {
            let mut hs = vec![0.0; n_sub * n];
            sparse.history_terms_into(n_sub, &mut hs).expect("terms");
            let hd = full.history_terms(n_sub);
            for (a, b) in hs.iter().zip(&hd) {
                worst = worst.max((a - b).abs());
            }
            let rows: Vec<f64> = (1..=n_sub).flat_map(|s| row(step * n_sub + s)).collect();
            for r in rows.chunks_exact(n) {
                sparse.push(r).expect("push");
            }
            full.push(&rows).expect("push");
        }
        assert!(worst < 1e-15, "{worst}");
        let scale = full
            .history_terms(n_sub)
            .iter()
            .fold(0.0_f64, |m, x| m.max(x.abs()));
        assert!(scale > 1e-5, "history terms vanish: {scale}");
        let mut bad = vec![0.0; 3];
        assert!(sparse.history_terms_into(n_sub, &mut bad).is_err());
    }

    fn lattice(m: usize) -> HexLattice {
        HexLattice {
            k_transverse: 0.2,
            ..HexLattice::harmonic(1.0, 1.0, 1.0, m)
        }
    }

    #[test]
    fn one_atom_per_row_is_two_chains() {
        // M = 1: the in-row bonds act on the same atom; the four inter-row bonds give x- and y-chains with
        // k_x = 2·(k_r/4 + 3k_t/4), k_y = 2·(3k_r/4 + k_t/4), uncoupled (the xy parts of the two bonds cancel).
        let lat = lattice(1);
        let (kr, kt) = (lat.k_radial, lat.k_transverse);
        for form in [KernelForm::Velocity, KernelForm::Displacement] {
            let k2 = ThkKernel2d::numeric(&lat, Side::Top, 0.05, 10.0, form).expect("2d");
            let cx = ThkKernel::numeric(
                &HalfLattice::chain(1.0, 0.5 * kr + 1.5 * kt),
                0.05,
                10.0,
                form,
            )
            .expect("cx");
            let cy = ThkKernel::numeric(
                &HalfLattice::chain(1.0, 1.5 * kr + 0.5 * kt),
                0.05,
                10.0,
                form,
            )
            .expect("cy");
            assert_eq!(k2.offsets, vec![0]);
            let mut err = 0.0_f64;
            for k in 0..k2.lags() {
                let b = k2.block(k, 0);
                err = err
                    .max((b[0] - cx.coeffs[k]).abs())
                    .max((b[3] - cy.coeffs[k]).abs())
                    .max(b[1].abs())
                    .max(b[2].abs());
            }
            println!("{form:?}: M = 1 vs two chains, max |Δ| = {err:.2e}");
            assert!(err < 1e-14, "{err}");
        }
    }

    #[test]
    fn mirror_and_inversion_symmetry() {
        let m = 8;
        let lat = lattice(m);
        let top =
            ThkKernel2d::numeric(&lat, Side::Top, 0.1, 8.0, KernelForm::Displacement).expect("top");
        let bot = ThkKernel2d::numeric(&lat, Side::Bottom, 0.1, 8.0, KernelForm::Displacement)
            .expect("bottom");
        let mut scale = 0.0_f64;
        let (mut mirror, mut inversion) = (0.0_f64, 0.0_f64);
        for k in 0..top.lags() {
            for &j in &top.offsets {
                let t = top.theta(k, j).expect("j");
                scale = t.iter().fold(scale, |s, x| s.max(x.abs()));
                // Mirror x → −x: offset j ↔ −1−j (mod M), θ → PθP, P = diag(−1, 1).
                let jm = (-1 - j).rem_euclid(m as i64);
                let tm = top
                    .offsets
                    .iter()
                    .find(|&&o| o.rem_euclid(m as i64) == jm)
                    .and_then(|&o| top.theta(k, o))
                    .expect("mirror");
                let p = [tm[0], -tm[1], -tm[2], tm[3]];
                mirror = t
                    .iter()
                    .zip(&p)
                    .fold(mirror, |e, (a, b)| e.max((a - b).abs()));
                // Inversion: top at j = bottom at −j.
                let ji = (-j).rem_euclid(m as i64);
                let tb = bot
                    .offsets
                    .iter()
                    .find(|&&o| o.rem_euclid(m as i64) == ji)
                    .and_then(|&o| bot.theta(k, o))
                    .expect("inversion");
                inversion = t
                    .iter()
                    .zip(tb)
                    .fold(inversion, |e, (a, b)| e.max((a - b).abs()));
            }
        }
        println!(
            "max |θ| = {scale:.3e}; mirror defect {mirror:.2e}, inversion defect {inversion:.2e}"
        );
        assert!(scale > 1e-3);
        assert!(mirror <= 1e-14 * scale.max(1.0), "{mirror}");
        assert!(inversion <= 1e-14 * scale.max(1.0), "{inversion}");
    }

    #[test]
    fn plain_coefficients_settle_at_the_static_response_and_the_split_ones_decay() {
        // M = 4: the smallest gap of the q ≠ 0 modes is wide, so the step response settles by t = 120.
        let lat = lattice(4);
        let (dt, t_c) = (0.2, 120.0);
        let plain =
            ThkKernel2d::numeric(&lat, Side::Top, dt, t_c, KernelForm::Velocity).expect("plain");
        let split = ThkKernel2d::numeric_split(&lat, Side::Top, dt, t_c).expect("split");
        let s_inf = static_response(&lat.half_lattice(Side::Top).expect("half")).expect("static");
        let last = plain.lags() - 1;
        let (mut plain_tail, mut split_tail, mut split_head, mut s_scale) =
            (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
        for (oi, &j) in plain.offsets.iter().enumerate() {
            let g = j.rem_euclid(4) as usize;
            for q in 0..4 {
                s_scale = s_scale.max(s_inf[4 * g + q].abs());
                if j != 0 {
                    // Plain B_{K,j} ≈ −S_∞,j: does not decay.
                    plain_tail = plain_tail.max(plain.block(last, oi)[q].abs());
                }
                for k in last - 50..=last {
                    split_tail = split_tail.max(split.block(k, oi)[q].abs());
                }
                for k in 0..50 {
                    split_head = split_head.max(split.block(k, oi)[q].abs());
                }
                // And the split kernel's dynamic part is the plain one minus its static limit.
                let d = split.block(last, oi)[q];
                let b = plain.block(last, oi)[q];
                let id = if j == 0 && (q == 0 || q == 3) {
                    1.0
                } else {
                    0.0
                };
                assert!((d - (b - id + s_inf[4 * g + q])).abs() < 1e-14);
            }
        }
        println!(
            "M = 4, t = {t_c}: max |S_∞| = {s_scale:.3e}; plain |B_K,j≠0| = {plain_tail:.3e}; split |D| over the \
             first 10 and last 10 time units: {split_head:.3e}, {split_tail:.3e}"
        );
        assert!(plain_tail > 0.5 * s_scale.min(0.1), "{plain_tail}");
        assert!(
            split_tail < 5e-2 * split_head,
            "{split_tail} vs {split_head}"
        );
        assert!(split_tail < 0.1 * plain_tail);
        // Same convolution as the plain kernel up to lag K (the effective kernels differ only at K + 1).
        let (ep, es) = (
            plain.effective_displacement(),
            split.effective_displacement(),
        );
        let no = plain.n_offsets();
        let mut err = 0.0_f64;
        for i in 0..(last + 1) * no * 4 {
            err = err.max((ep[i] - es[i]).abs());
        }
        assert!(err < 1e-13, "{err}");
        let g = split.uniform_gain();
        assert!((g[0] - 1.0).abs() < 1e-12 && (g[3] - 1.0).abs() < 1e-12);
        assert!(g[1].abs() < 1e-12 && g[2].abs() < 1e-12);
    }

    #[test]
    fn split_truncation_lumps_far_offsets_and_keeps_gain_and_symmetry() {
        let m = 12;
        let lat = lattice(m);
        let full = ThkKernel2d::numeric_split(&lat, Side::Top, 0.1, 6.0).expect("split");
        full.validate().expect("valid");
        for jn in [0, 1, 3] {
            // Dropping the far offsets of a static-split kernel loses static gain: refused.
            let dropped = full.truncated_with(None, Some(jn), false).expect("drop");
            let e = dropped.validate().expect_err("gain lost");
            assert!(matches!(e, BridgeError::UnstableKernel { .. }), "{e}");
            let k = full.truncated(Some(3.0), Some(jn)).expect("lumped");
            k.validate().expect("lumped kernel keeps its gain");
            assert_eq!(k.n_offsets(), 2 * jn + 2);
            // Per lag, Σ_j over the kept offsets = Σ_j over all (the q = 0 response is exact).
            for lag in 0..k.lags() {
                for q in 0..4 {
                    let a: f64 = (0..k.n_offsets()).map(|oi| k.block(lag, oi)[q]).sum();
                    let b: f64 = (0..full.n_offsets()).map(|oi| full.block(lag, oi)[q]).sum();
                    assert!((a - b).abs() < 1e-14, "J = {jn}, lag {lag}: {a} vs {b}");
                }
            }
            // Mirror symmetry survives: offset j ↔ −1−j, θ → PθP.
            let g = k.static_map.as_ref().expect("static map");
            for (oi, &j) in k.offsets.iter().enumerate() {
                let mi = k
                    .offsets
                    .iter()
                    .position(|&o| o == -1 - j)
                    .expect("mirror offset");
                let (a, b) = (&g[4 * oi..4 * oi + 4], &g[4 * mi..4 * mi + 4]);
                assert!((a[0] - b[0]).abs() < 1e-14 && (a[3] - b[3]).abs() < 1e-14);
                assert!((a[1] + b[1]).abs() < 1e-14 && (a[2] + b[2]).abs() < 1e-14);
            }
            // A uniform translation leaves the ghosts translated once the history is constant.
            let mut h = ThkHistory2d::new(&k).expect("history");
            let row: Vec<f64> = (0..2 * m)
                .map(|i| if i % 2 == 0 { 0.4 } else { -0.9 })
                .collect();
            let mut out = vec![0.0; 2 * m];
            for _ in 0..k.lags() + 2 {
                h.push(&row).expect("push");
            }
            h.ghost_into(&mut out).expect("ghost");
            let worst = out
                .iter()
                .zip(&row)
                .fold(0.0_f64, |w, (a, b)| w.max((a - b).abs()));
            assert!(worst < 1e-13, "J = {jn}: {worst}");
        }
        // A static map on a displacement kernel, or of the wrong length, is refused.
        let mut bad = full.clone();
        bad.static_map.as_mut().expect("map").pop();
        assert!(matches!(bad.validate(), Err(BridgeError::Invalid { .. })));
        let mut bad = full.clone();
        bad.form = KernelForm::Displacement;
        assert!(matches!(bad.validate(), Err(BridgeError::Invalid { .. })));
        // Its dense form is the displacement form of the effective kernel: same ghost rows.
        let k = full.truncated(Some(2.0), Some(1)).expect("trunc");
        let dense = k.to_dense();
        assert_eq!(dense.form, KernelForm::Displacement);
        dense.validate().expect("dense valid");
        let n = 2 * m;
        let hist: Vec<f64> = (0..30 * n)
            .map(|i| ((i * 37 % 101) as f64 - 50.0) * 1e-3)
            .collect();
        let mut h = ThkHistory2d::new(&k).expect("h");
        let mut g = vec![0.0; n];
        let mut worst = 0.0_f64;
        for step in 0..30 {
            h.push(&hist[step * n..(step + 1) * n]).expect("push");
            h.ghost_into(&mut g).expect("ghost");
            let d = dense
                .convolve_direct(&hist[..(step + 1) * n])
                .expect("direct");
            worst = g
                .iter()
                .zip(&d)
                .fold(worst, |w, (a, b)| w.max((a - b).abs()));
        }
        assert!(worst < 1e-15, "{worst}");
    }

    #[test]
    fn velocity_gain_is_exact_and_displacement_gain_drifts_when_truncated() {
        let lat = lattice(8);
        let v = ThkKernel2d::numeric(&lat, Side::Top, 0.1, 20.0, KernelForm::Velocity).expect("v");
        let d =
            ThkKernel2d::numeric(&lat, Side::Top, 0.1, 20.0, KernelForm::Displacement).expect("d");
        // Uniform translation through the circulant convolution, velocity form, any truncation.
        for (tc, jn) in [
            (None, None),
            (Some(2.0), Some(0)),
            (Some(5.0), Some(1)),
            (None, Some(2)),
        ] {
            let kv = v.truncated(tc, jn).expect("trunc");
            let mut h = ThkHistory2d::new(&kv).expect("history");
            let row: Vec<f64> = (0..16)
                .map(|i| if i % 2 == 0 { 0.7 } else { -0.3 })
                .collect();
            let mut g = vec![0.0; 16];
            let mut worst = 0.0_f64;
            // Static: once the history has been constant over the whole effective kernel (L = K + 2 steps).
            for step in 0..kv.lags() + 5 {
                h.push(&row).expect("push");
                h.ghost_into(&mut g).expect("ghost");
                if step + 1 > kv.lags() {
                    worst = g
                        .iter()
                        .zip(&row)
                        .fold(worst, |w, (a, b)| w.max((a - b).abs()));
                }
            }
            println!("velocity form t_c = {tc:?}, J = {jn:?}: max |u_g − u_b| for a translation = {worst:.2e}");
            assert!(worst < 1e-14, "{worst}");
        }
        // The full velocity kernel equals the cumulative impulse response: B_{k,j} = δ_{j0}I − Σ_{i≤k} Θ_{i,j}.
        let mut err = 0.0_f64;
        for oi in 0..v.n_offsets() {
            let mut s = [0.0; 4];
            for k in 0..v.lags() {
                for q in 0..4 {
                    s[q] += d.block(k, oi)[q];
                    let id = if v.offsets[oi] == 0 && (q == 0 || q == 3) {
                        1.0
                    } else {
                        0.0
                    };
                    err = err.max((v.block(k, oi)[q] - (id - s[q])).abs());
                }
            }
        }
        assert!(err < 1e-12, "{err}");
        // A short displacement kernel with few neighbours loses gain and is refused.
        let short = d.truncated(Some(2.0), Some(0)).expect("trunc");
        let e = short.validate().expect_err("unstable");
        println!("refused: {e}");
        assert!(matches!(e, BridgeError::UnstableKernel { .. }));
    }

    #[test]
    fn circulant_convolution_matches_dense_kernel_and_history_split() {
        let lat = lattice(6);
        let full =
            ThkKernel2d::numeric(&lat, Side::Bottom, 0.1, 3.0, KernelForm::Velocity).expect("k");
        let k = full.truncated(None, Some(1)).expect("trunc");
        let dense = k.to_dense();
        dense.validate().expect("dense valid");
        let n = 12;
        let hist: Vec<f64> = (0..60 * n)
            .map(|i| ((i * 7919 % 104_729) as f64 / 104_729.0 - 0.5) * 0.01)
            .collect();
        let mut h2 = ThkHistory2d::new(&k).expect("h2");
        let mut g = vec![0.0; n];
        // Oracle: the dense kernel's direct convolution; and the lock-step split (ThkHistory + NearField).
        let n_sub = 5;
        let mut split = ThkHistory::new(&dense, &hist[..n]).expect("split");
        let near = split.near_field(n_sub);
        let mut worst = 0.0_f64;
        let mut worst_split = 0.0_f64;
        let mut h_terms = vec![0.0; n_sub * n];
        let mut gs = vec![0.0; n];
        for m in 0..60 {
            h2.push(&hist[m * n..(m + 1) * n]).expect("push");
            h2.ghost_into(&mut g).expect("ghost");
            let direct = dense.convolve_direct(&hist[..(m + 1) * n]).expect("direct");
            worst = g
                .iter()
                .zip(&direct)
                .fold(worst, |w, (a, b)| w.max((a - b).abs()));
            if m >= 1 {
                let s = (m - 1) % n_sub + 1;
                if s == 1 {
                    split
                        .history_terms_into(n_sub, &mut h_terms)
                        .expect("terms");
                }
                let base = m - s; // m0
                near.ghost_into(
                    s,
                    &hist[(base + 1) * n..(m + 1) * n],
                    &h_terms[(s - 1) * n..s * n],
                    &mut gs,
                )
                .expect("near");
                worst_split = gs
                    .iter()
                    .zip(&direct)
                    .fold(worst_split, |w, (a, b)| w.max((a - b).abs()));
                if s == n_sub {
                    split
                        .push(&hist[(base + 1) * n..(m + 1) * n])
                        .expect("push");
                }
            }
        }
        println!("circulant vs dense: {worst:.2e}; lock-step split vs dense: {worst_split:.2e}");
        assert!(worst < 1e-15, "{worst}");
        assert!(worst_split < 1e-15, "{worst_split}");
    }

    #[test]
    fn numeric_2d_kernel_is_bit_identical_for_any_thread_count() {
        let lat = lattice(5);
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool")
                .install(|| {
                    ThkKernel2d::numeric(&lat, Side::Top, 0.1, 4.0, KernelForm::Velocity)
                        .expect("k")
                })
        };
        let (one, two) = (run(1), run(2));
        assert!(one
            .coeffs
            .iter()
            .zip(&two.coeffs)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
