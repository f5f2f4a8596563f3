//! Static-split THK kernels of any layered half-lattice whose layers are periodic along the interface
//! (issue 11): force constants from any potential (e.g. `atomistic::force_constants`), block-diagonalised
//! by the in-layer translations.
//!
//! # Lattice
//!
//! [`LayeredLattice`] is a [`HalfLattice`] (layers j ≤ 0 MD, j ≥ 1 eliminated, blocks Φ_o per layer
//! offset o = 0..=R, dofs `[site][component]`) whose layer is a periodic grid of `cells[0] × cells[1]`
//! cells (the two in-layer directions, e.g. x and z of a slab; `cells[1] = 1` for a strip) of `basis`
//! sites each, site s = (i0·cells\[1\] + i1)·basis + b, and whose blocks are invariant under the in-layer
//! translations (block circulant over the cells). A Fourier mode q = (n0, n1),
//! u_{j,(i0,i1,b),c} = e^{iq·i} ξ_{j,(b,c)}, q·i = 2π(n0 i0/cells\[0\] + n1 i1/cells\[1\]), turns each block into
//! one (basis·components)² complex block Φ̂_o(q), so the half-lattice falls apart into N = cells\[0\]·cells\[1\]
//! independent layered chains of basis·components dofs per layer.
//!
//! # Kernel
//!
//! Boundary dofs: layers 0, −1, …, −(R−1); ghost dofs: layers 1, …, R, each `[layer][site][component]`
//! as [`HalfLattice`] orders them. Per cell, w = R·basis·components of each (`[layer][b][c]`). The kernel
//! maps the boundary dofs of cell i − Δ to the ghost dofs of cell i through one w × w block per in-layer
//! cell offset Δ, static-split exactly as [`super::ThkKernel2d::numeric_split`] does for the hexagonal strip
//! (same conventions, same integrator):
//!
//!   u_g^m[i] = Σ_Δ G_Δ u_b^m[i−Δ] − Σ_{k=0}^{K} Σ_Δ B_{k,Δ} (u_b^{m−k}[i−Δ] − u_b^{m−k−1}[i−Δ]),
//!
//! G_Δ = S_{∞,Δ} the static response of the half-lattice, B_{k,Δ} = S_{∞,Δ} − S_{k,Δ} the decaying dynamic
//! part, S_k the step response of velocity Verlet with step δt. It is evaluated in its displacement form
//! ([`KernelForm::Displacement`] of the effective kernel E, [`ThkLayeredKernel::effective_displacement`]):
//! u_g^m[i] = Σ_{k=0}^{K+1} Σ_Δ E_{k,Δ} u_b^{m−k}[i−Δ].
//!
//! - Step response, per mode ([`ThkLayeredKernel::numeric_split`]): the layered chain of mode q driven by a
//!   unit step of each boundary dof (all w columns at once), integrated as [`ThkKernel::numeric`] does
//!   (x^m = x^{m−1} + δt v + ½δt² a, v^0 = ½δt a^0). The eliminated chain is N_e =
//!   [`HalfLattice::eliminated_layers`] long (far end fixed, never reached), but only the layers the
//!   response has reached are integrated: beyond the last layer with an entry above 1e-30 of the largest
//!   one the state is set to zero. This changes the coefficients by less than 1e-25 of their scale and makes
//!   the cost follow the physical sound cone instead of the integrator's light cone of R layers per step.
//! - Static response, per mode: the eliminated layers grouped R at a time into super-layers (range 1),
//!   A ξ_{J−1} + B ξ_J + C ξ_{J+1} = 0, ξ_J = T^J ξ_0, with T the limit of X ← −(B + C X)⁻¹A from X = 0
//!   (q ≠ 0) or X = I (q = 0: the far end follows, so a translation stays a translation exactly and the
//!   strain mode, which the fixed end would mix in as 1/N, never enters). The bounded solution at q = 0 is
//!   the translation plus the decaying modes of a range-R lattice (for R = 1, T(0) = I as in
//!   [`super::static_response`]). Force constants that obey the acoustic sum rule only to their FD error
//!   get a rank-`components` correction of the q = 0 on-super-layer block (of the order of the residue)
//!   that makes the translations exact static solutions.
//! - Real space: S_{k,Δ} = (1/N) Σ_q Ŝ_k(q) e^{iq·Δ} (real; only one of each pair q, −q is computed).
//!
//! Cost of the build: per mode and lag, (2R+1)·(basis·c)²·w complex products per active layer; the modes
//! run in parallel (rayon), each independent: the result does not depend on the thread count. Measured
//! (tests/layered.rs, 2 cores shared): bcc Fe EAM slab, 6 × 4 cells, R = 4, δt = 2 fs, t_c = 1 ps
//! (K = 500): both sides in 2.5 s; the hexagonal strip of scenes/lattice2d.toml (M = 32, K = 402) in
//! 0.03 s per side.
//!
//! Verified (tests/layered.rs): from the analytic hexagonal blocks the kernel equals
//! [`super::ThkKernel2d::numeric_split`] to 3e-15 (from finite-difference constants to 5e-11 relative);
//! the Fe step response equals the dense integrator of [`ThkKernel::numeric`] to 7e-14.
//!
//! [`ThkKernel::numeric`]: super::ThkKernel::numeric
//!
//! # Evaluation
//!
//! [`LayeredThk`] holds the history and evaluates the convolution per MD step with the API of
//! [`super::RowThk`] (`push`, `ghost_into`, `history_terms_into`): per Fourier mode when the kernel keeps
//! every cell offset (one w × w complex block per mode and lag: L·(N/2+1)·w² complex products per step
//! instead of a dense (R·sites·c)² matrix per lag), in real space over the kept offsets otherwise.
//!
//! # Truncation
//!
//! In time (t_c: K = round(t_c/δt)), with the [`Taper`] windows of the hexagonal kernels on the dynamic
//! part, and in the in-layer offsets kept ([`ThkLayeredKernel::truncated`]): offsets with
//! |Δ0| ≤ J0 and |Δ1| ≤ J1 (canonical representatives in (−cells/2, cells/2]); the blocks of the dropped
//! offsets are lumped into Δ = 0 (every lag and the static map), so the response to a uniform boundary
//! motion stays exact.

use std::path::{Path, PathBuf};

use nalgebra::{Complex, DMatrix};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::cache::{fnv1a64, CacheStatus, KernelCache, KernelKey};
use super::half_lattice::{HalfLattice, LayerCoupling};
use super::history::NearField;
use super::kernel::{truncation, KernelForm, GAIN_TOLERANCE};
use super::kernel2d::Taper;
use crate::BridgeError;

type C = Complex<f64>;

/// Relative amplitude below which the front of a step response is dropped (module docs).
const FRONT_TOLERANCE: f64 = 1e-30;
/// Largest number of super-layer sweeps of the static solve.
const MAX_SWEEPS: usize = 100_000;

fn invalid(what: &'static str, reason: String) -> BridgeError {
    BridgeError::Invalid { what, reason }
}

/// The checks of [`HalfLattice`]'s numeric kernels: mass > 0, sizes, range ≥ 1, finite blocks, Φ_0
/// symmetric to 1e-12 relative.
fn check_half(h: &HalfLattice) -> Result<(), BridgeError> {
    super::kernel::positive("mass", h.mass)?;
    let n = h.dofs_per_layer;
    let bad = |reason: String| Err(invalid("half lattice", reason));
    if h.components == 0 || n % h.components != 0 {
        return bad(format!(
            "dofs_per_layer = {n} with components = {}",
            h.components
        ));
    }
    if h.range() == 0 {
        return bad("no coupling with layer_offset ≥ 1".into());
    }
    for c in &h.couplings {
        if c.matrix.len() != n * n || c.matrix.iter().any(|x| !x.is_finite()) {
            return bad(format!(
                "coupling at offset {} has {} entries (want {}) or a non-finite one",
                c.layer_offset,
                c.matrix.len(),
                n * n
            ));
        }
        if c.layer_offset == 0 {
            for i in 0..n {
                for j in 0..i {
                    let (a, b) = (c.matrix[i * n + j], c.matrix[j * n + i]);
                    if (a - b).abs() > 1e-12 * (a.abs() + b.abs()).max(1e-300) {
                        return bad(format!("on-layer block Φ_0 not symmetric at ({i}, {j})"));
                    }
                }
            }
        }
    }
    Ok(())
}

/// A layered half-lattice whose layers are periodic in the interface directions (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LayeredLattice {
    /// The half-lattice; `dofs_per_layer` = cells\[0\]·cells\[1\]·basis·components.
    pub half: HalfLattice,
    /// Cells per layer along the two in-layer directions (cells\[1\] = 1 for a strip).
    pub cells: [usize; 2],
    /// Sites per cell.
    pub basis: usize,
}

impl LayeredLattice {
    /// A checked layered lattice: sizes consistent, Φ_0 symmetric ([`HalfLattice`]'s checks) and every
    /// block circulant over the cells to 1e-9 of the largest entry ([`LayeredLattice::circulant_defect`]).
    pub fn new(half: HalfLattice, cells: [usize; 2], basis: usize) -> Result<Self, BridgeError> {
        let n = cells[0] * cells[1] * basis * half.components;
        if n == 0 || n != half.dofs_per_layer {
            return Err(invalid(
                "layered lattice",
                format!(
                    "dofs_per_layer = {} but cells {cells:?} × basis {basis} × components {} = {n}",
                    half.dofs_per_layer, half.components
                ),
            ));
        }
        check_half(&half)?;
        let lat = Self { half, cells, basis };
        let scale = lat
            .half
            .couplings
            .iter()
            .flat_map(|c| c.matrix.iter())
            .fold(0.0_f64, |m, x| m.max(x.abs()));
        let defect = lat.circulant_defect();
        if defect > 1e-9 * scale {
            return Err(invalid(
                "layered lattice",
                format!("blocks are not invariant under the in-layer translations (defect {defect:.2e} of {scale:.2e})"),
            ));
        }
        Ok(lat)
    }

    /// From plain blocks (o, Φ_o) (e.g. `atomistic::LayeredForceConstants::blocks`), `components` per
    /// site; Φ_o as in [`LayerCoupling`] [energy/length²]. `mass` is the m of m ü = −Φ u in
    /// energy·time²/length² (`atomistic::LayeredForceConstants::inertia`: the atomic mass in `lj`, the
    /// mass in amu × 1.0364e-4 in `metal`, where the MD converts force/mass with ftm2v).
    pub fn from_blocks(
        mass: f64,
        components: usize,
        cells: [usize; 2],
        basis: usize,
        blocks: &[(usize, Vec<f64>)],
    ) -> Result<Self, BridgeError> {
        let n = cells[0] * cells[1] * basis * components;
        Self::new(
            HalfLattice {
                dofs_per_layer: n,
                components,
                mass,
                couplings: blocks
                    .iter()
                    .map(|(o, m)| LayerCoupling {
                        layer_offset: *o,
                        matrix: m.clone(),
                    })
                    .collect(),
            },
            cells,
            basis,
        )
    }

    /// Number of cells per layer N.
    pub fn n_cells(&self) -> usize {
        self.cells[0] * self.cells[1]
    }

    /// Dofs per cell and layer, basis·components.
    pub fn cell_dofs(&self) -> usize {
        self.basis * self.half.components
    }

    /// Range R (largest layer offset).
    pub fn range(&self) -> usize {
        self.half.range()
    }

    /// Largest deviation of any block from block-circulant form over the cells [energy/length²].
    pub fn circulant_defect(&self) -> f64 {
        let n = self.half.dofs_per_layer;
        let nc = self.cell_dofs();
        let [m0, m1] = self.cells;
        let mut worst = 0.0_f64;
        for c in &self.half.couplings {
            let phi = &c.matrix;
            for i0 in 0..m0 {
                for i1 in 0..m1 {
                    let ci = i0 * m1 + i1;
                    for j0 in 0..m0 {
                        for j1 in 0..m1 {
                            let cj = j0 * m1 + j1;
                            let c0 = ((j0 + m0 - i0) % m0) * m1 + (j1 + m1 - i1) % m1;
                            for p in 0..nc {
                                for q in 0..nc {
                                    let a = phi[(ci * nc + p) * n + cj * nc + q];
                                    let b = phi[p * n + c0 * nc + q];
                                    worst = worst.max((a - b).abs());
                                }
                            }
                        }
                    }
                }
            }
        }
        worst
    }

    /// Phase index of cell c for mode `mode` (index into N·… twiddles): (n0 i0 m1 + n1 i1 m0) mod (m0 m1),
    /// the phase being 2π·index/(m0 m1).
    fn phase_index(&self, mode: usize, cell: usize) -> usize {
        let [m0, m1] = self.cells;
        let (n0, n1) = (mode / m1, mode % m1);
        let (i0, i1) = (cell / m1, cell % m1);
        (n0 * i0 * m1 + n1 * i1 * m0) % (m0 * m1)
    }

    /// Fourier blocks of mode `mode` (index n0·cells\[1\] + n1): for o = 0..=R, Φ̂_o(q)[p][p'] =
    /// Σ_{cell} Φ_o[(0, p), (cell, p')] e^{iq·cell} and its transposed-row form
    /// Σ_{cell} Φ_o[(cell, p'), (0, p)] e^{iq·cell} (repeated offsets added).
    fn mode_blocks(&self, mode: usize) -> (Vec<DMatrix<C>>, Vec<DMatrix<C>>) {
        let r = self.range();
        let nc = self.cell_dofs();
        let n = self.half.dofs_per_layer;
        let nn = self.n_cells();
        let mut direct = vec![DMatrix::<C>::zeros(nc, nc); r + 1];
        let mut trans = vec![DMatrix::<C>::zeros(nc, nc); r + 1];
        for c in &self.half.couplings {
            let o = c.layer_offset;
            let phi = &c.matrix;
            for cell in 0..nn {
                let ph =
                    2.0 * std::f64::consts::PI * self.phase_index(mode, cell) as f64 / nn as f64;
                let e = C::new(ph.cos(), ph.sin());
                for p in 0..nc {
                    for q in 0..nc {
                        let d = phi[p * n + cell * nc + q];
                        if d != 0.0 {
                            direct[o][(p, q)] += e * d;
                        }
                        let t = phi[(cell * nc + q) * n + p];
                        if t != 0.0 {
                            trans[o][(p, q)] += e * t;
                        }
                    }
                }
            }
        }
        (direct, trans)
    }

    /// Modes computed (one of each pair q, −q) with their weight in the real inverse transform (1 for a
    /// self-conjugate mode, 2 otherwise), ascending index.
    fn representative_modes(&self) -> Vec<(usize, f64)> {
        let [m0, m1] = self.cells;
        let mut out = vec![];
        for n0 in 0..m0 {
            for n1 in 0..m1 {
                let idx = n0 * m1 + n1;
                let conj = ((m0 - n0) % m0) * m1 + (m1 - n1) % m1;
                if idx < conj {
                    out.push((idx, 2.0));
                } else if idx == conj {
                    out.push((idx, 1.0));
                }
            }
        }
        out
    }
}

/// A static-split THK kernel of a [`LayeredLattice`], one w × w block per in-layer cell offset (module
/// docs). Serialisable for caching ([`ThkLayeredKernel::cached`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThkLayeredKernel {
    /// MD time step δt [time].
    pub dt: f64,
    /// Cells per layer (in-layer period).
    pub cells: [usize; 2],
    /// Sites per cell.
    pub basis: usize,
    /// Components per site.
    pub components: usize,
    /// Range R: boundary and ghost layers.
    pub range: usize,
    /// Kept cell offsets Δ (ghost cell = boundary cell + Δ), canonical in (−cells/2, cells/2]; distinct
    /// mod cells; always holds \[0, 0\].
    pub offsets: Vec<[i64; 2]>,
    /// Static map G_Δ per kept offset, w × w row-major [ghost dof][boundary dof] [dimensionless].
    pub static_map: Vec<f64>,
    /// Dynamic part B_{k,Δ}: [lag k = 0..=K][offset][ghost dof][boundary dof] [dimensionless].
    pub coeffs: Vec<f64>,
}

/// Per-mode step responses and static maps (internal): Ŝ_k(q), Ĝ(q) as w × w complex blocks.
struct ModeResponse {
    mode: usize,
    weight: f64,
    /// [k][g][b] (re, im).
    steps: Vec<C>,
    stat: Vec<C>,
}

impl ThkLayeredKernel {
    /// Dofs per cell on each side, w = R·basis·components.
    pub fn w(&self) -> usize {
        self.range * self.basis * self.components
    }

    /// Number of cells N.
    pub fn n_cells(&self) -> usize {
        self.cells[0] * self.cells[1]
    }

    /// Boundary (= ghost) dofs in all: R·sites·components.
    pub fn n_dofs(&self) -> usize {
        self.w() * self.n_cells()
    }

    /// Number of kept offsets.
    pub fn n_offsets(&self) -> usize {
        self.offsets.len()
    }

    /// Number of lags K + 1.
    pub fn lags(&self) -> usize {
        let b = self.w() * self.w() * self.n_offsets();
        self.coeffs.len().checked_div(b).unwrap_or(0)
    }

    /// Truncation time K δt [time].
    pub fn t_c(&self) -> f64 {
        self.lags().saturating_sub(1) as f64 * self.dt
    }

    /// Block B_{k,Δ} of lag k and offset index `oi` (w × w row-major).
    pub fn block(&self, k: usize, oi: usize) -> &[f64] {
        let ww = self.w() * self.w();
        let at = (k * self.n_offsets() + oi) * ww;
        &self.coeffs[at..at + ww]
    }

    /// Static block G_Δ of offset index `oi`.
    pub fn static_block(&self, oi: usize) -> &[f64] {
        let ww = self.w() * self.w();
        &self.static_map[oi * ww..(oi + 1) * ww]
    }

    /// Index of offset Δ (compared mod cells), if kept.
    pub fn offset_index(&self, d: [i64; 2]) -> Option<usize> {
        let (m0, m1) = (self.cells[0] as i64, self.cells[1] as i64);
        self.offsets
            .iter()
            .position(|o| (o[0] - d[0]).rem_euclid(m0) == 0 && (o[1] - d[1]).rem_euclid(m1) == 0)
    }

    /// The static-split kernel of `lattice` for velocity Verlet with step `dt` [time], all offsets,
    /// truncated at K = round(t_c/δt) (`t_c` [time]); module docs. Errors: invalid lattice or parameters, a
    /// mode without a decaying static solution (unstable lattice).
    pub fn numeric_split(lattice: &LayeredLattice, dt: f64, t_c: f64) -> Result<Self, BridgeError> {
        super::kernel::positive("dt", dt)?;
        let k_max = truncation(dt, t_c)?;
        let r = lattice.range();
        let nc = lattice.cell_dofs();
        let w = r * nc;
        let nn = lattice.n_cells();
        let modes = lattice.representative_modes();
        let responses: Vec<ModeResponse> = modes
            .par_iter()
            .map(|&(mode, weight)| -> Result<ModeResponse, BridgeError> {
                let (direct, trans) = lattice.mode_blocks(mode);
                let steps = mode_step_response(lattice, &direct, &trans, dt, k_max);
                let stat = mode_static(lattice, &direct, &trans, mode == 0).ok_or_else(|| {
                    invalid(
                        "layered static response",
                        format!("no decaying static solution in mode {mode} (unstable lattice?)"),
                    )
                })?;
                Ok(ModeResponse {
                    mode,
                    weight,
                    steps,
                    stat,
                })
            })
            .collect::<Result<_, _>>()?;
        // Offsets: every cell, canonical, in cell order.
        let [m0, m1] = lattice.cells;
        let canon = |i: usize, m: usize| -> i64 {
            let i = i as i64;
            let m = m as i64;
            if 2 * i > m {
                i - m
            } else {
                i
            }
        };
        let offsets: Vec<[i64; 2]> = (0..nn)
            .map(|c| [canon(c / m1, m0), canon(c % m1, m1)])
            .collect();
        let ww = w * w;
        let lags = k_max + 1;
        // Twiddles e^{iq·Δ} per representative mode and offset.
        let tw: Vec<Vec<C>> = responses
            .iter()
            .map(|resp| {
                (0..nn)
                    .map(|c| {
                        let ph =
                            2.0 * std::f64::consts::PI * lattice.phase_index(resp.mode, c) as f64
                                / nn as f64;
                        C::new(ph.cos(), ph.sin()) * (resp.weight / nn as f64)
                    })
                    .collect()
            })
            .collect();
        // Real part of Σ_q weight/N · X(q) e^{iq·Δ}, X = the static map (lag None) or Ŝ_k.
        let to_real = |lag: Option<usize>, c: usize, out: &mut [f64]| {
            for (ri, resp) in responses.iter().enumerate() {
                let e = tw[ri][c];
                let src = match lag {
                    None => &resp.stat[..],
                    Some(k) => &resp.steps[k * ww..(k + 1) * ww],
                };
                for (o, z) in out.iter_mut().zip(src) {
                    *o += z.re * e.re - z.im * e.im;
                }
            }
        };
        let mut static_map = vec![0.0; nn * ww];
        for c in 0..nn {
            to_real(None, c, &mut static_map[c * ww..(c + 1) * ww]);
        }
        let mut coeffs = vec![0.0; lags * nn * ww];
        coeffs
            .par_chunks_mut(nn * ww)
            .enumerate()
            .for_each(|(k, lag)| {
                for c in 0..nn {
                    let out = &mut lag[c * ww..(c + 1) * ww];
                    to_real(Some(k), c, out);
                    // B = S_∞ − S_k
                    for (o, g) in out.iter_mut().zip(&static_map[c * ww..(c + 1) * ww]) {
                        *o = g - *o;
                    }
                }
            });
        Ok(Self {
            dt,
            cells: lattice.cells,
            basis: lattice.basis,
            components: lattice.half.components,
            range: r,
            offsets,
            static_map,
            coeffs,
        })
    }

    /// The kernel truncated in time (`t_c` [time]: K' = round(t_c/δt) ≤ K; `None` keeps all lags) and in
    /// the in-layer offsets (`offsets` = \[J0, J1\]: keep |Δ0| ≤ J0, |Δ1| ≤ J1; `None` keeps all), the
    /// dropped offsets lumped into Δ = 0 (module docs).
    pub fn truncated(
        &self,
        t_c: Option<f64>,
        offsets: Option<[usize; 2]>,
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
            .filter(|&oi| match offsets {
                None => true,
                Some(j) => {
                    let d = self.offsets[oi];
                    d[0].unsigned_abs() as usize <= j[0] && d[1].unsigned_abs() as usize <= j[1]
                }
            })
            .collect();
        let zero = self
            .offset_index([0, 0])
            .ok_or_else(|| invalid("layered THK kernel", "offset 0 missing".into()))?;
        let ww = self.w() * self.w();
        let kz = keep
            .iter()
            .position(|&oi| oi == zero)
            .ok_or_else(|| invalid("layered THK kernel", "offset 0 missing".into()))?;
        let nk = keep.len();
        let mut coeffs = vec![0.0; lags * nk * ww];
        let mut static_map = vec![0.0; nk * ww];
        for oi in 0..self.n_offsets() {
            let slot = keep.iter().position(|&x| x == oi).unwrap_or(kz);
            for (a, b) in static_map[slot * ww..(slot + 1) * ww]
                .iter_mut()
                .zip(self.static_block(oi))
            {
                *a += b;
            }
            for k in 0..lags {
                let dst = &mut coeffs[(k * nk + slot) * ww..(k * nk + slot + 1) * ww];
                for (a, b) in dst.iter_mut().zip(self.block(k, oi)) {
                    *a += b;
                }
            }
        }
        Ok(Self {
            offsets: keep.iter().map(|&oi| self.offsets[oi]).collect(),
            static_map,
            coeffs,
            ..self.clone()
        })
    }

    /// The kernel with its dynamic part B_{k,Δ} multiplied by the window `taper` at x = k/(K+1) (as
    /// [`super::ThkKernel2d::tapered`]); the static map, and so the static gain, unchanged.
    pub fn tapered(&self, taper: Taper) -> Self {
        let mut k = self.clone();
        let lags = self.lags();
        let per = self.n_offsets() * self.w() * self.w();
        for lag in 0..lags {
            let wgt = taper.weight(lag as f64 / lags as f64);
            for c in &mut k.coeffs[lag * per..(lag + 1) * per] {
                *c *= wgt;
            }
        }
        k
    }

    /// Ghost response to a uniform boundary translation, per ghost dof (in-cell index g = (layer, b, c))
    /// and translation component d: Σ_Δ Σ_{boundary dofs of component d} G_Δ[g][·], flat [g][d]
    /// [dimensionless]; the identity δ_{c d} when a translation is transmitted exactly.
    pub fn uniform_gain(&self) -> Vec<f64> {
        let w = self.w();
        let nc = self.components;
        let mut g = vec![0.0; w * nc];
        for oi in 0..self.n_offsets() {
            let blk = self.static_block(oi);
            for gi in 0..w {
                for b in 0..w {
                    g[gi * nc + b % nc] += blk[gi * w + b];
                }
            }
        }
        g
    }

    /// Largest |uniform gain − δ| ([`ThkLayeredKernel::uniform_gain`]).
    pub fn gain_defect(&self) -> f64 {
        let nc = self.components;
        self.uniform_gain()
            .iter()
            .enumerate()
            .map(|(i, x)| {
                let (g, d) = (i / nc, i % nc);
                let want = if g % nc == d { 1.0 } else { 0.0 };
                (x - want).abs()
            })
            .fold(0.0, f64::max)
    }

    /// Shapes, finiteness, offset 0 kept and distinct; a uniform gain off the identity by more than
    /// [`GAIN_TOLERANCE`] is refused ([`BridgeError::UnstableKernel`]).
    pub fn validate(&self) -> Result<(), BridgeError> {
        let ww = self.w() * self.w();
        let no = self.n_offsets();
        if ww == 0 || no == 0 || self.n_cells() == 0 {
            return Err(invalid("layered THK kernel", "empty kernel".into()));
        }
        if self.static_map.len() != no * ww
            || self.coeffs.is_empty()
            || self.coeffs.len() % (no * ww) != 0
        {
            return Err(invalid(
                "layered THK kernel",
                format!(
                    "{} static and {} dynamic coefficients for {no} offsets of {ww}",
                    self.static_map.len(),
                    self.coeffs.len()
                ),
            ));
        }
        if self.offset_index([0, 0]).is_none() {
            return Err(invalid("layered THK kernel", "offset 0 missing".into()));
        }
        for (i, a) in self.offsets.iter().enumerate() {
            if self.offset_index(*a) != Some(i) {
                return Err(invalid(
                    "layered THK kernel",
                    "two offsets are the same mod cells".into(),
                ));
            }
        }
        if self
            .coeffs
            .iter()
            .chain(&self.static_map)
            .any(|c| !c.is_finite())
        {
            return Err(invalid(
                "layered THK kernel",
                "a coefficient is not finite".into(),
            ));
        }
        let d = self.gain_defect();
        if d > GAIN_TOLERANCE {
            return Err(BridgeError::UnstableKernel {
                t_c: self.t_c(),
                gain: 1.0 + d,
            });
        }
        Ok(())
    }

    /// Effective displacement kernel E_{k,Δ}, k = 0..=K+1, layout [k][offset][g][b] [dimensionless]:
    /// E_0 = G − B_0, E_k = B_{k−1} − B_k, E_{K+1} = B_K; Σ_k E_{k,Δ} = G_Δ.
    pub fn effective_displacement(&self) -> Vec<f64> {
        let lags = self.lags();
        let per = self.n_offsets() * self.w() * self.w();
        let mut e = vec![0.0; (lags + 1) * per];
        for k in 0..=lags {
            for i in 0..per {
                let mut x = 0.0;
                if k < lags {
                    x -= self.coeffs[k * per + i];
                }
                if k == 0 {
                    x += self.static_map[i];
                } else {
                    x += self.coeffs[(k - 1) * per + i];
                }
                e[k * per + i] = x;
            }
        }
        e
    }

    /// The near field E_0..E_{n_sub−1} as a dense [`NearField`] over all R·sites·components boundary and
    /// ghost dofs (`[layer][site][component]`), for the MD side of the lock-step split.
    pub fn near_field(&self, n_sub: usize) -> NearField {
        let e = self.effective_displacement();
        let (w, nn) = (self.w(), self.n_cells());
        let n = w * nn;
        let per = self.n_offsets() * w * w;
        let lags = e.len() / per;
        let mut coeffs = vec![0.0; n_sub * n * n];
        let layer_dofs = nn * self.basis * self.components;
        let cd = self.basis * self.components;
        let full = |cell: usize, p: usize| (p / cd) * layer_dofs + cell * cd + p % cd;
        let [m0, m1] = self.cells;
        for k in 0..n_sub.min(lags) {
            let blk = &mut coeffs[k * n * n..(k + 1) * n * n];
            for (oi, d) in self.offsets.iter().enumerate() {
                let eb = &e[k * per + oi * w * w..k * per + (oi + 1) * w * w];
                for cb in 0..nn {
                    let (b0, b1) = ((cb / m1) as i64, (cb % m1) as i64);
                    let cg = ((b0 + d[0]).rem_euclid(m0 as i64) as usize) * m1
                        + (b1 + d[1]).rem_euclid(m1 as i64) as usize;
                    for g in 0..w {
                        for b in 0..w {
                            blk[full(cg, g) * n + full(cb, b)] += eb[g * w + b];
                        }
                    }
                }
            }
        }
        NearField {
            n_ghost: n,
            n_boundary: n,
            n_sub,
            coeffs,
        }
    }

    /// The cache key of [`ThkLayeredKernel::cached`]: the lattice named by the FNV-1a 64 hash of its
    /// blocks' bytes (offset as u64, then the f64 bits), mass, cells, basis, components, range; dt, t_c;
    /// all offsets; velocity form.
    pub fn cache_key(lattice: &LayeredLattice, dt: f64, t_c: f64) -> KernelKey {
        let mut bytes = vec![];
        for c in &lattice.half.couplings {
            bytes.extend_from_slice(&(c.layer_offset as u64).to_le_bytes());
            for x in &c.matrix {
                bytes.extend_from_slice(&x.to_bits().to_le_bytes());
            }
        }
        KernelKey {
            lattice: format!("layered-split/{:016x}", fnv1a64(&bytes)),
            potential: vec![
                ("mass".into(), lattice.half.mass),
                ("cells0".into(), lattice.cells[0] as f64),
                ("cells1".into(), lattice.cells[1] as f64),
                ("basis".into(), lattice.basis as f64),
                ("components".into(), lattice.half.components as f64),
                ("range".into(), lattice.range() as f64),
            ],
            dt,
            t_c,
            neighbours: None,
            atoms_per_row: lattice.n_cells().min(u32::MAX as usize) as u32,
            form: KernelForm::Velocity,
        }
    }

    /// [`ThkLayeredKernel::numeric_split`] through the disk cache in `dir` (the format of
    /// [`super::cache`]; the file holds the static map then the dynamic coefficients, all offsets). Returns
    /// the kernel, what the cache did and the file's path. Truncate or taper after loading (cheap).
    pub fn cached(
        dir: &Path,
        lattice: &LayeredLattice,
        dt: f64,
        t_c: f64,
    ) -> Result<(Self, CacheStatus, PathBuf), BridgeError> {
        let key = Self::cache_key(lattice, dt, t_c);
        let lags = truncation(dt, t_c)? + 1;
        let w = lattice.range() * lattice.cell_dofs();
        let n_static = lattice.n_cells() * w * w;
        let want = n_static * (1 + lags);
        let got = KernelCache::load_or_compute(
            dir,
            &key,
            |n| (n != want).then_some(want),
            || {
                let k = Self::numeric_split(lattice, dt, t_c)?;
                let mut data = k.static_map;
                data.extend_from_slice(&k.coeffs);
                Ok(data)
            },
        )?;
        let mut data = got.data;
        let coeffs = data.split_off(n_static.min(data.len()));
        let [m0, m1] = lattice.cells;
        let canon = |i: usize, m: usize| -> i64 {
            let (i, m) = (i as i64, m as i64);
            if 2 * i > m {
                i - m
            } else {
                i
            }
        };
        let kernel = Self {
            dt,
            cells: lattice.cells,
            basis: lattice.basis,
            components: lattice.half.components,
            range: lattice.range(),
            offsets: (0..m0 * m1)
                .map(|c| [canon(c / m1, m0), canon(c % m1, m1)])
                .collect(),
            static_map: data,
            coeffs,
        };
        kernel.validate()?;
        Ok((kernel, got.status, got.path))
    }
}

/// Step response Ŝ_k(q), k = 0..=K, of one mode: [k][g][b] with g, b ∈ 0..w (module docs).
fn mode_step_response(
    lat: &LayeredLattice,
    direct: &[DMatrix<C>],
    trans: &[DMatrix<C>],
    dt: f64,
    k_max: usize,
) -> Vec<C> {
    let r = lat.range();
    let nc = lat.cell_dofs();
    let w = r * nc;
    let ne = lat.half.eliminated_layers(k_max);
    let off = r - 1;
    let total = ne + r;
    // State per layer: nc rows × w columns, row-major.
    let lw = nc * w;
    let zero = C::new(0.0, 0.0);
    let mut x = vec![zero; total * lw];
    let mut v = vec![zero; total * lw];
    let mut a = vec![zero; total * lw];
    let mut a_new = vec![zero; total * lw];
    let inv_m = 1.0 / lat.half.mass;
    // Boundary: column b = (layer r_b, dof e) is 1 at layer −r_b, dof e.
    for b in 0..w {
        let (rb, e) = (b / nc, b % nc);
        x[(off - rb) * lw + e * w + b] = C::new(1.0, 0.0);
    }
    // Dense blocks as plain arrays (row-major nc × nc), zero blocks skipped.
    let blk = |m: &DMatrix<C>| -> Option<Vec<C>> {
        let v: Vec<C> = (0..nc * nc).map(|i| m[(i / nc, i % nc)]).collect();
        v.iter().any(|z| z.re != 0.0 || z.im != 0.0).then_some(v)
    };
    let dir: Vec<(usize, Vec<C>)> = direct
        .iter()
        .enumerate()
        .filter_map(|(o, m)| blk(m).map(|v| (o, v)))
        .collect();
    let tra: Vec<(usize, Vec<C>)> = trans
        .iter()
        .enumerate()
        .filter(|(o, _)| *o >= 1)
        .filter_map(|(o, m)| blk(m).map(|v| (o, v)))
        .collect();
    let forces = |x: &[C], acc: &mut [C], active: usize| {
        for j in 1..=active {
            let row = (j + off) * lw;
            let acc_j = &mut acc[row..row + lw];
            acc_j.iter_mut().for_each(|f| *f = C::new(0.0, 0.0));
            let mut add = |phi: &[C], l: usize| {
                let u = &x[l * lw..(l + 1) * lw];
                for p in 0..nc {
                    let out = &mut acc_j[p * w..(p + 1) * w];
                    for q in 0..nc {
                        let f = phi[p * nc + q];
                        if f.re == 0.0 && f.im == 0.0 {
                            continue;
                        }
                        for (o, uu) in out.iter_mut().zip(&u[q * w..(q + 1) * w]) {
                            *o -= f * uu;
                        }
                    }
                }
            };
            for (o, phi) in &dir {
                if j + o <= ne {
                    add(phi, j + o + off);
                }
            }
            for (o, phi) in &tra {
                add(phi, j + off - o);
            }
            acc_j.iter_mut().for_each(|f| *f *= inv_m);
        }
    };
    let mut out = vec![zero; (k_max + 1) * w * w];
    let mut front = 0usize; // last eliminated layer that holds a significant value
    let mut peak = 0.0_f64;
    let initial = ne.min(r);
    forces(&x, &mut a, initial);
    for (vp, ap) in v.iter_mut().zip(&a) {
        *vp = ap * (0.5 * dt);
    }
    front = front.max(initial);
    let half = 0.5 * dt * dt;
    for m in 1..=k_max {
        let active = ne.min(r * m).min(front + r);
        for j in 1..=active {
            let row = (j + off) * lw;
            for p in row..row + lw {
                x[p] += v[p] * dt + a[p] * half;
            }
        }
        let active_f = ne.min(r * (m + 1)).min(active + r);
        forces(&x, &mut a_new, active_f);
        for j in 1..=active_f {
            let row = (j + off) * lw;
            for p in row..row + lw {
                v[p] += (a[p] + a_new[p]) * (0.5 * dt);
            }
        }
        std::mem::swap(&mut a, &mut a_new);
        for g in 0..w {
            let (rg, e) = (g / nc, g % nc);
            let src = (1 + rg + off) * lw + e * w;
            out[(m * w + g) * w..(m * w + g + 1) * w].copy_from_slice(&x[src..src + w]);
        }
        // Front: the last layer with an entry above FRONT_TOLERANCE of the largest; beyond it, zero.
        let layer_max = |j: usize| -> f64 {
            let row = (j + off) * lw;
            let mut s = 0.0_f64;
            for arr in [&x, &v, &a] {
                for z in &arr[row..row + lw] {
                    s = s.max(z.re.abs()).max(z.im.abs());
                }
            }
            s
        };
        for j in 1..=active_f {
            peak = peak.max(layer_max(j));
        }
        let mut f = active_f;
        while f > r && layer_max(f) <= FRONT_TOLERANCE * peak {
            f -= 1;
        }
        for j in f + 1..=active_f {
            let row = (j + off) * lw;
            for arr in [&mut x, &mut v, &mut a, &mut a_new] {
                arr[row..row + lw].iter_mut().for_each(|z| *z = zero);
            }
        }
        front = f;
    }
    out
}

/// Static ghost response Ĝ(q) of one mode, [g][b] (w × w, boundary order 0, −1, …), module docs.
fn mode_static(
    lat: &LayeredLattice,
    direct: &[DMatrix<C>],
    trans: &[DMatrix<C>],
    q_zero: bool,
) -> Option<Vec<C>> {
    let r = lat.range();
    let nc = lat.cell_dofs();
    let w = r * nc;
    // Φ̂(o) for o ∈ [−R, R]: direct for o ≥ 0, transposed-row form of |o| for o < 0.
    let phi = |o: i64| -> Option<&DMatrix<C>> {
        if o.unsigned_abs() as usize > r {
            None
        } else if o >= 0 {
            Some(&direct[o as usize])
        } else {
            Some(&trans[(-o) as usize])
        }
    };
    let ri = r as i64;
    let super_block = |shift: i64| -> DMatrix<C> {
        let mut m = DMatrix::<C>::zeros(w, w);
        for a in 0..ri {
            for ap in 0..ri {
                if let Some(f) = phi(ap + shift - a) {
                    for p in 0..nc {
                        for q in 0..nc {
                            m[(a as usize * nc + p, ap as usize * nc + q)] = f[(p, q)];
                        }
                    }
                }
            }
        }
        m
    };
    let a = super_block(-ri);
    let mut b = super_block(0);
    let c = super_block(ri);
    if q_zero {
        // Force constants from finite differences obey the acoustic sum rule only to their error: make the
        // translations u_d (component d at every site of the super-layer) exact static solutions,
        // B ← B − Σ_d r_d u_dᵀ/|u_d|² with r_d = (A + B + C) u_d (a change of the order of the residue),
        // else the q = 0 mode would hold a slowly decaying instead of a translation mode.
        let comps = lat.half.components;
        let sum = &a + &b + &c;
        for d in 0..comps {
            let u = DMatrix::<C>::from_fn(w, 1, |i, _| {
                if i % comps == d {
                    C::new(1.0, 0.0)
                } else {
                    C::new(0.0, 0.0)
                }
            });
            let rd = &sum * &u;
            let norm2 = (w / comps) as f64;
            b -= &rd * u.transpose() * C::new(1.0 / norm2, 0.0);
        }
    }
    let scale = [&a, &b, &c]
        .iter()
        .flat_map(|m| m.iter())
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    let mut x = if q_zero {
        DMatrix::<C>::identity(w, w)
    } else {
        DMatrix::<C>::zeros(w, w)
    };
    let mut converged = false;
    for _ in 0..MAX_SWEEPS {
        let lhs = &b + &c * &x;
        let next = -(lhs.lu().solve(&a)?);
        let diff = (&next - &x).iter().map(|z| z.norm()).fold(0.0, f64::max);
        let size = next.iter().map(|z| z.norm()).fold(1.0, f64::max);
        x = next;
        if diff <= 1e-14 * size {
            converged = true;
            break;
        }
    }
    if !converged {
        return None;
    }
    let res = &a + &b * &x + &c * &x * &x;
    if res.iter().map(|z| z.norm()).fold(0.0, f64::max) > 1e-9 * scale {
        return None;
    }
    // Ghost super-layer index a = ghost layer r'; boundary super-layer index a = R−1−r.
    let mut g = vec![C::new(0.0, 0.0); w * w];
    for gi in 0..w {
        for bi in 0..w {
            let (rb, e) = (bi / nc, bi % nc);
            g[gi * w + bi] = x[(gi, (r - 1 - rb) * nc + e)];
        }
    }
    Some(g)
}

/// The per-step convolution of a [`ThkLayeredKernel`]: per Fourier mode when every offset is kept,
/// in real space over the kept offsets otherwise; API of [`super::RowThk`]. Vectors are the R·sites·
/// components boundary or ghost dofs `[layer][site][component]` [length].
#[derive(Debug, Clone)]
pub enum LayeredThk {
    /// Real space over the kept offsets.
    Real(LayeredReal),
    /// Per Fourier mode (all offsets).
    Fourier(LayeredFourier),
}

impl LayeredThk {
    /// The dynamic state of the evaluation.
    pub fn history_state(&self) -> crate::thk::HistoryState {
        match self {
            LayeredThk::Real(h) => h.history_state(),
            LayeredThk::Fourier(h) => h.history_state(),
        }
    }

    /// Continues from `s`, taken from a history of the same kernel.
    pub fn restore_history(&mut self, s: &crate::thk::HistoryState) -> Result<(), BridgeError> {
        match self {
            LayeredThk::Real(h) => h.restore_history(s),
            LayeredThk::Fourier(h) => h.restore_history(s),
        }
    }
    /// The cheaper evaluation of `k` (validated): Fourier when it keeps all N offsets and N > 1.
    pub fn new(k: &ThkLayeredKernel) -> Result<Self, BridgeError> {
        if k.n_offsets() == k.n_cells() && k.n_cells() > 1 {
            Self::fourier(k)
        } else {
            Self::real(k)
        }
    }

    /// The real-space evaluation over the kept offsets (validated kernel).
    pub fn real(k: &ThkLayeredKernel) -> Result<Self, BridgeError> {
        k.validate()?;
        Ok(LayeredThk::Real(LayeredReal::new(k)))
    }

    /// The per-mode evaluation (validated kernel; any set of kept offsets: the convolution over them is
    /// still circulant). Cost per step independent of the offsets kept.
    pub fn fourier(k: &ThkLayeredKernel) -> Result<Self, BridgeError> {
        Self::fourier_batched(k, 1)
    }

    /// The per-mode evaluation of `batch` independent boundaries that share the kernel `k` (the faces of
    /// a closed patch, [`super::PatchThk`]): vectors are `batch` boundary (ghost) vectors one after the
    /// other. Each kernel block is read once per step for all of them; each vector's sums are those of
    /// [`LayeredThk::fourier`] in the same order (the same bits).
    pub fn fourier_batched(k: &ThkLayeredKernel, batch: usize) -> Result<Self, BridgeError> {
        k.validate()?;
        if batch == 0 {
            return Err(invalid("layered THK kernel", "a batch of 0 vectors".into()));
        }
        Ok(LayeredThk::Fourier(LayeredFourier::new(k, batch)))
    }

    /// Forgets every step pushed (as new), without reallocating.
    pub fn reset(&mut self) {
        match self {
            LayeredThk::Real(h) => {
                h.ring.iter_mut().for_each(|x| *x = 0.0);
                h.pushed = 0;
            }
            LayeredThk::Fourier(h) => {
                h.ring_re.iter_mut().for_each(|x| *x = 0.0);
                h.ring_im.iter_mut().for_each(|x| *x = 0.0);
                h.pushed = 0;
            }
        }
    }

    /// Appends the boundary dofs u_b^m of the next MD step [length].
    pub fn push(&mut self, u: &[f64]) -> Result<(), BridgeError> {
        match self {
            LayeredThk::Real(h) => h.push(u),
            LayeredThk::Fourier(h) => h.push(u),
        }
    }

    /// Ghost dofs u_g^m for the newest step pushed [length].
    pub fn ghost_into(&mut self, out: &mut [f64]) -> Result<(), BridgeError> {
        match self {
            LayeredThk::Real(h) => h.ghost_into(out),
            LayeredThk::Fourier(h) => h.ghost_into(out),
        }
    }

    /// History terms of the lock-step split ([`super::ThkHistory`] module docs) for the particle step after
    /// the newest vector pushed (MD step m0 = pushed − 1): h_s = Σ_{k=s}^{L−1} E_k u_b^{m0+s−k}, s =
    /// 1..=n_sub, flat [s−1][ghost dof] [length]; the MD adds the near field
    /// ([`ThkLayeredKernel::near_field`]).
    pub fn history_terms_into(&mut self, n_sub: usize, out: &mut [f64]) -> Result<(), BridgeError> {
        match self {
            LayeredThk::Real(h) => h.history_terms_into(n_sub, out),
            LayeredThk::Fourier(h) => h.history_terms_into(n_sub, out),
        }
    }

    /// Floating-point operations of one push + ghost_into with a full history.
    pub fn flops_per_step(&self) -> u64 {
        match self {
            LayeredThk::Real(h) => h.flops_per_step(),
            LayeredThk::Fourier(h) => h.flops_per_step(),
        }
    }
}

pub(crate) fn check_len(
    what: &'static str,
    expected: usize,
    got: usize,
) -> Result<(), BridgeError> {
    if expected == got {
        Ok(())
    } else {
        Err(BridgeError::LengthMismatch {
            what,
            expected,
            got,
        })
    }
}

/// Real-space evaluation over the kept offsets ([`LayeredThk::Real`]).
#[derive(Debug, Clone)]
pub struct LayeredReal {
    w: usize,
    cd: usize,
    cells: [usize; 2],
    lags: usize,
    /// For each kept offset and boundary cell, the ghost cell.
    targets: Vec<Vec<usize>>,
    eff: Vec<f64>,
    /// Last `lags` boundary vectors, per cell blocks [cell][w] (gathered).
    ring: Vec<f64>,
    pushed: usize,
}

impl LayeredReal {
    /// The dynamic state ([`crate::thk::HistoryState`]: ring, [pushed]).
    pub fn history_state(&self) -> crate::thk::HistoryState {
        crate::thk::HistoryState::of_ring(&self.ring, self.pushed)
    }

    /// Continues from `s`, taken from a history of the same kernel.
    pub fn restore_history(&mut self, s: &crate::thk::HistoryState) -> Result<(), BridgeError> {
        s.restore_ring(&mut self.ring, &mut self.pushed)
    }
    fn new(k: &ThkLayeredKernel) -> Self {
        let eff = k.effective_displacement();
        let per = k.n_offsets() * k.w() * k.w();
        let [m0, m1] = k.cells;
        let targets = k
            .offsets
            .iter()
            .map(|d| {
                (0..m0 * m1)
                    .map(|cb| {
                        let (b0, b1) = ((cb / m1) as i64, (cb % m1) as i64);
                        ((b0 + d[0]).rem_euclid(m0 as i64) as usize) * m1
                            + (b1 + d[1]).rem_euclid(m1 as i64) as usize
                    })
                    .collect()
            })
            .collect();
        let lags = eff.len() / per;
        Self {
            w: k.w(),
            cd: k.basis * k.components,
            cells: k.cells,
            lags,
            targets,
            eff,
            ring: vec![0.0; lags * k.n_dofs()],
            pushed: 0,
        }
    }

    fn n(&self) -> usize {
        self.w * self.cells[0] * self.cells[1]
    }

    /// Full-vector index of in-cell dof p of cell c.
    fn full(&self, c: usize, p: usize) -> usize {
        let nn = self.cells[0] * self.cells[1];
        (p / self.cd) * nn * self.cd + c * self.cd + p % self.cd
    }

    fn push(&mut self, u: &[f64]) -> Result<(), BridgeError> {
        let n = self.n();
        check_len("layered THK boundary vector", n, u.len())?;
        let slot = self.pushed % self.lags;
        let nn = self.cells[0] * self.cells[1];
        for c in 0..nn {
            for p in 0..self.w {
                self.ring[slot * n + c * self.w + p] = u[self.full(c, p)];
            }
        }
        self.pushed += 1;
        Ok(())
    }

    fn add_lag(&self, k: usize, back: usize, out: &mut [f64]) {
        let (n, w) = (self.n(), self.w);
        let slot = (self.pushed - 1 - back) % self.lags;
        let row = &self.ring[slot * n..(slot + 1) * n];
        let no = self.targets.len();
        for (oi, tg) in self.targets.iter().enumerate() {
            let e = &self.eff[(k * no + oi) * w * w..(k * no + oi + 1) * w * w];
            for (cb, &cg) in tg.iter().enumerate() {
                let u = &row[cb * w..(cb + 1) * w];
                for g in 0..w {
                    let er = &e[g * w..(g + 1) * w];
                    let mut s = 0.0;
                    for (a, b) in er.iter().zip(u) {
                        s += a * b;
                    }
                    out[cg * w + g] += s;
                }
            }
        }
    }

    fn scatter(&self, acc: &[f64], out: &mut [f64]) {
        let nn = self.cells[0] * self.cells[1];
        for c in 0..nn {
            for p in 0..self.w {
                out[self.full(c, p)] = acc[c * self.w + p];
            }
        }
    }

    fn ghost_into(&mut self, out: &mut [f64]) -> Result<(), BridgeError> {
        let n = self.n();
        check_len("layered THK ghost vector", n, out.len())?;
        let mut acc = vec![0.0; n];
        for k in 0..self.lags.min(self.pushed) {
            self.add_lag(k, k, &mut acc);
        }
        self.scatter(&acc, out);
        Ok(())
    }

    fn history_terms_into(&mut self, n_sub: usize, out: &mut [f64]) -> Result<(), BridgeError> {
        let n = self.n();
        check_len("layered THK history terms", n_sub * n, out.len())?;
        let mut acc = vec![0.0; n];
        for s in 1..=n_sub {
            acc.iter_mut().for_each(|x| *x = 0.0);
            for k in s..self.lags {
                let j = k - s;
                if j >= self.pushed {
                    break;
                }
                self.add_lag(k, j, &mut acc);
            }
            self.scatter(&acc, &mut out[(s - 1) * n..s * n]);
        }
        Ok(())
    }

    fn flops_per_step(&self) -> u64 {
        (2 * self.lags * self.targets.len() * self.n() * self.w) as u64
    }
}

/// Per-Fourier-mode evaluation ([`LayeredThk::Fourier`]).
///
/// Storage is split into real and imaginary parts and the kernel blocks transposed ([b][g]), so that the
/// inner loop of the convolution is a run of independent multiply–adds over the ghost dofs of one
/// column (contiguous, vectorisable, no dependency chain through one accumulator). Each ghost value is
/// the sum over boundary dofs in ascending order, then over lags.
#[derive(Debug, Clone)]
pub struct LayeredFourier {
    w: usize,
    /// Vectors evaluated together (they share the kernel).
    batch: usize,
    cd: usize,
    nn: usize,
    lags: usize,
    /// Representative modes' weights / N.
    weight: Vec<f64>,
    /// Twiddles e^{−iq·cell}: [mode][cell].
    tw: Vec<C>,
    /// Ê_k(q) transposed, real and imaginary parts: [k][mode][b][g].
    eff_re: Vec<f64>,
    eff_im: Vec<f64>,
    /// û_b of the last `lags` steps: [slot][mode][vector][b].
    ring_re: Vec<f64>,
    ring_im: Vec<f64>,
    pushed: usize,
    /// [mode][vector][g].
    acc_re: Vec<f64>,
    acc_im: Vec<f64>,
}

impl LayeredFourier {
    /// The dynamic state ([`crate::thk::HistoryState`]: ring as (re, im) pairs in [slot][mode][vector][b]
    /// order, [pushed]).
    pub fn history_state(&self) -> crate::thk::HistoryState {
        crate::thk::HistoryState {
            ring: self
                .ring_re
                .iter()
                .zip(&self.ring_im)
                .flat_map(|(r, i)| [*r, *i])
                .collect(),
            counters: vec![self.pushed as u64],
        }
    }

    /// Continues from `s`, taken from a history of the same kernel.
    pub fn restore_history(&mut self, s: &crate::thk::HistoryState) -> Result<(), BridgeError> {
        s.check(2 * self.ring_re.len(), 1)?;
        self.pushed = s.counter(0, usize::MAX / 2)?;
        for ((r, i), p) in self
            .ring_re
            .iter_mut()
            .zip(self.ring_im.iter_mut())
            .zip(s.ring.chunks_exact(2))
        {
            *r = p[0];
            *i = p[1];
        }
        Ok(())
    }

    fn new(k: &ThkLayeredKernel, batch: usize) -> Self {
        // The same representatives as the build.
        let [m0, m1] = k.cells;
        let mut lat_modes = vec![];
        for n0 in 0..m0 {
            for n1 in 0..m1 {
                let idx = n0 * m1 + n1;
                let conj = ((m0 - n0) % m0) * m1 + (m1 - n1) % m1;
                if idx < conj {
                    lat_modes.push((idx, 2.0));
                } else if idx == conj {
                    lat_modes.push((idx, 1.0));
                }
            }
        }
        let nn = m0 * m1;
        let phase = |mode: usize, cell: usize| -> f64 {
            let (n0, n1) = (mode / m1, mode % m1);
            let (i0, i1) = (cell / m1, cell % m1);
            2.0 * std::f64::consts::PI * ((n0 * i0 * m1 + n1 * i1 * m0) % nn) as f64 / nn as f64
        };
        let nm = lat_modes.len();
        let mut tw = vec![C::new(0.0, 0.0); nm * nn];
        for (mi, &(mode, _)) in lat_modes.iter().enumerate() {
            for c in 0..nn {
                let ph = phase(mode, c);
                tw[mi * nn + c] = C::new(ph.cos(), -ph.sin());
            }
        }
        let e = k.effective_displacement();
        let w = k.w();
        let ww = w * w;
        let no = k.n_offsets();
        let lags = e.len() / (no * ww);
        let mut eff_re = vec![0.0; lags * nm * ww];
        let mut eff_im = vec![0.0; lags * nm * ww];
        let mut blk = vec![C::new(0.0, 0.0); ww];
        for lag in 0..lags {
            for mi in 0..nm {
                blk.iter_mut().for_each(|z| *z = C::new(0.0, 0.0));
                for (oi, d) in k.offsets.iter().enumerate() {
                    let cell = (d[0].rem_euclid(m0 as i64) as usize) * m1
                        + d[1].rem_euclid(m1 as i64) as usize;
                    let t = tw[mi * nn + cell];
                    let src = &e[(lag * no + oi) * ww..(lag * no + oi + 1) * ww];
                    for (o, s) in blk.iter_mut().zip(src) {
                        *o += t * *s;
                    }
                }
                let at = (lag * nm + mi) * ww;
                for g in 0..w {
                    for b in 0..w {
                        eff_re[at + b * w + g] = blk[g * w + b].re;
                        eff_im[at + b * w + g] = blk[g * w + b].im;
                    }
                }
            }
        }
        let ring = lags * nm * w * batch;
        Self {
            w,
            batch,
            cd: k.basis * k.components,
            nn,
            lags,
            weight: lat_modes.iter().map(|m| m.1 / nn as f64).collect(),
            tw,
            eff_re,
            eff_im,
            ring_re: vec![0.0; ring],
            ring_im: vec![0.0; ring],
            pushed: 0,
            acc_re: vec![0.0; nm * w * batch],
            acc_im: vec![0.0; nm * w * batch],
        }
    }

    /// Values of one vector.
    fn n(&self) -> usize {
        self.w * self.nn
    }

    fn full(&self, c: usize, p: usize) -> usize {
        (p / self.cd) * self.nn * self.cd + c * self.cd + p % self.cd
    }

    fn push(&mut self, u: &[f64]) -> Result<(), BridgeError> {
        let (n, nb) = (self.n(), self.batch);
        check_len("layered THK boundary vector", nb * n, u.len())?;
        let nm = self.weight.len();
        let w = self.w;
        let slot = self.pushed % self.lags;
        for (v, u) in u.chunks_exact(n).enumerate() {
            for mi in 0..nm {
                for p in 0..w {
                    let mut s = C::new(0.0, 0.0);
                    for c in 0..self.nn {
                        s += self.tw[mi * self.nn + c] * u[self.full(c, p)];
                    }
                    let at = ((slot * nm + mi) * nb + v) * w + p;
                    self.ring_re[at] = s.re;
                    self.ring_im[at] = s.im;
                }
            }
        }
        self.pushed += 1;
        Ok(())
    }

    /// acc += Σ Ê_k û(slot) over the (lag k, ring slot) pairs in order, per mode (the modes in parallel:
    /// each mode's sums are the same for any thread count), for every vector of the batch.
    fn accumulate(&mut self, pairs: &[(usize, usize)]) {
        let nm = self.weight.len();
        let (w, nb) = (self.w, self.batch);
        let (wn, ww) = (w * nb, w * w);
        let (eff_re, eff_im) = (&self.eff_re, &self.eff_im);
        let (ring_re, ring_im) = (&self.ring_re, &self.ring_im);
        let one = |mi: usize, ar: &mut [f64], ai: &mut [f64]| {
            for &(k, slot) in pairs {
                let er = &eff_re[(k * nm + mi) * ww..(k * nm + mi + 1) * ww];
                let ei = &eff_im[(k * nm + mi) * ww..(k * nm + mi + 1) * ww];
                let ur = &ring_re[(slot * nm + mi) * wn..(slot * nm + mi + 1) * wn];
                let ui = &ring_im[(slot * nm + mi) * wn..(slot * nm + mi + 1) * wn];
                for (((avr, avi), uvr), uvi) in ar
                    .chunks_exact_mut(w)
                    .zip(ai.chunks_exact_mut(w))
                    .zip(ur.chunks_exact(w))
                    .zip(ui.chunks_exact(w))
                {
                    for (((&xr, &xi), ebr), ebi) in uvr
                        .iter()
                        .zip(uvi)
                        .zip(er.chunks_exact(w))
                        .zip(ei.chunks_exact(w))
                    {
                        for (((a_r, a_i), &e_r), &e_i) in
                            avr.iter_mut().zip(avi.iter_mut()).zip(ebr).zip(ebi)
                        {
                            *a_r += e_r * xr - e_i * xi;
                            *a_i += e_r * xi + e_i * xr;
                        }
                    }
                }
            }
        };
        // Parallel only when there is enough work per call to pay for the threads.
        if pairs.len() * nm * ww * nb >= 1 << 16 {
            self.acc_re
                .par_chunks_mut(wn)
                .zip(self.acc_im.par_chunks_mut(wn))
                .enumerate()
                .for_each(|(mi, (ar, ai))| one(mi, ar, ai));
        } else {
            for (mi, (ar, ai)) in self
                .acc_re
                .chunks_mut(wn)
                .zip(self.acc_im.chunks_mut(wn))
                .enumerate()
            {
                one(mi, ar, ai);
            }
        }
    }

    fn clear(&mut self) {
        self.acc_re.iter_mut().for_each(|x| *x = 0.0);
        self.acc_im.iter_mut().for_each(|x| *x = 0.0);
    }

    fn inverse(&self, out: &mut [f64]) {
        let nm = self.weight.len();
        let (n, nb, w) = (self.n(), self.batch, self.w);
        for (v, out) in out.chunks_exact_mut(n).enumerate() {
            for c in 0..self.nn {
                for p in 0..w {
                    let mut x = 0.0;
                    for mi in 0..nm {
                        // e^{+iq·cell} = conj(twiddle)
                        let t = self.tw[mi * self.nn + c];
                        let at = (mi * nb + v) * w + p;
                        x += self.weight[mi] * (self.acc_re[at] * t.re + self.acc_im[at] * t.im);
                    }
                    out[self.full(c, p)] = x;
                }
            }
        }
    }

    fn ghost_into(&mut self, out: &mut [f64]) -> Result<(), BridgeError> {
        check_len("layered THK ghost vector", self.batch * self.n(), out.len())?;
        self.clear();
        let pairs: Vec<(usize, usize)> = (0..self.lags.min(self.pushed))
            .map(|k| (k, (self.pushed - 1 - k) % self.lags))
            .collect();
        self.accumulate(&pairs);
        self.inverse(out);
        Ok(())
    }

    fn history_terms_into(&mut self, n_sub: usize, out: &mut [f64]) -> Result<(), BridgeError> {
        let n = self.batch * self.n();
        check_len("layered THK history terms", n_sub * n, out.len())?;
        for s in 1..=n_sub {
            self.clear();
            let pairs: Vec<(usize, usize)> = (s..self.lags)
                .take_while(|&k| k - s < self.pushed)
                .map(|k| (k, (self.pushed - 1 - (k - s)) % self.lags))
                .collect();
            self.accumulate(&pairs);
            self.inverse(&mut out[(s - 1) * n..s * n]);
        }
        Ok(())
    }

    fn flops_per_step(&self) -> u64 {
        let nm = self.weight.len();
        (self.batch * (8 * self.lags * nm * self.w * self.w + 8 * nm * self.n() * 2)) as u64
    }
}
