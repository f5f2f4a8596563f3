//! Thermal coupling (seed §2.2, Eq. 4–6; DESIGN §8 "Thermal"): heat diffusion on a uniform finite-difference
//! grid over Ω_md with the continuum temperature on Γ_md, and velocity rescaling per cell so that the kinetic
//! energy added over a particle step equals the heat that crossed Γ_md in it, each cell's momentum unchanged.
//!
//! Units: the scene's. In 2D every extensive quantity is per unit thickness (ρc_p (energy/(length²·T)),
//! κ (energy/(time·T)), Q (energy)); in 1D the cross-section `lengths[1]` (length) multiplies volumes and
//! faces. [`ThermalGrid`] is node-centred with Dirichlet nodes on the whole boundary; [`StripGrid`] is the
//! cell-centred grid of the periodic MD strip (periodic along x, Dirichlet faces at the bottom and top, every
//! cell part of the heat capacity). Boltzmann constant [`KB_LJ`] = 1 (lj), [`KB_METAL`] = 8.617333262e-5 eV/K (metal).

use crate::BridgeError;

mod strip;
pub use strip::{StripGrid, StripGridParams};

/// k_B in lj units (energy/temperature).
pub const KB_LJ: f64 = 1.0;
/// k_B in metal units (eV/K).
pub const KB_METAL: f64 = 8.617_333_262e-5;

/// Uniform grid over the rectangle Ω_md (node-centred, boundary nodes on Γ_md).
#[derive(Debug, Clone, PartialEq)]
pub struct ThermalGridParams {
    /// Lower-left corner of Ω_md (length).
    pub origin: [f64; 2],
    /// Extent of Ω_md (length); in 1D `lengths[1]` is the cross-section.
    pub lengths: [f64; 2],
    /// Nodes per direction including the boundary nodes (≥ 3; `nodes[1] == 1` makes the grid 1D).
    pub nodes: [usize; 2],
    /// Volumetric heat capacity ρc_p (energy/(length^dim · temperature)).
    pub rho_cp: f64,
    /// Conductivity κ (energy/(time · length^(dim−2) · temperature)).
    pub kappa: f64,
}

/// Result of one particle step of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct ThermalStep {
    /// Heat that crossed Γ_md into the interior, Q = Σ_substeps Σ_boundary faces κ A/h (T_b − T_i) δt_s
    /// (energy); for a [`StripGrid`] the heat through its bottom and top faces (h = h_y/2 there).
    pub heat_in: f64,
    /// Sub-steps taken.
    pub substeps: usize,
    /// Energy change of each node's control volume over the step (0 on boundary nodes); for a [`StripGrid`]
    /// of each cell, ρc_p h_x h_y ΔT (energy).
    pub node_energy_change: Vec<f64>,
}

/// Explicit heat diffusion ρc_p Ṫ = ∇·κ∇T on the interior nodes, Dirichlet T on the boundary nodes.
#[derive(Debug, Clone)]
pub struct ThermalGrid {
    p: ThermalGridParams,
    h: [f64; 2],
    dim: usize,
    /// Temperature per node, row-major (x fastest) (temperature).
    pub temperature: Vec<f64>,
    boundary: Vec<usize>,
    flux: Vec<f64>,
}

impl ThermalGrid {
    /// A grid at uniform temperature `t0`. Errors: fewer than 3 nodes along an active direction, non-positive
    /// lengths, ρc_p or κ.
    pub fn new(p: ThermalGridParams, t0: f64) -> Result<Self, BridgeError> {
        for (name, v) in [
            ("thermal lengths[0]", p.lengths[0]),
            ("thermal lengths[1]", p.lengths[1]),
            ("rho_cp", p.rho_cp),
            ("kappa", p.kappa),
        ] {
            crate::thk::positive_param(name, v)?;
        }
        let dim = if p.nodes[1] == 1 { 1 } else { 2 };
        if p.nodes[0] < 3 || (dim == 2 && p.nodes[1] < 3) {
            return Err(BridgeError::Invalid {
                what: "thermal grid",
                reason: format!(
                    "{:?} nodes: need ≥ 3 per direction (1 along y for 1D)",
                    p.nodes
                ),
            });
        }
        let h = [
            p.lengths[0] / (p.nodes[0] - 1) as f64,
            if dim == 2 {
                p.lengths[1] / (p.nodes[1] - 1) as f64
            } else {
                p.lengths[1]
            },
        ];
        let n = p.nodes[0] * p.nodes[1];
        let boundary = (0..n)
            .filter(|&k| {
                let (i, j) = (k % p.nodes[0], k / p.nodes[0]);
                i == 0 || i == p.nodes[0] - 1 || (dim == 2 && (j == 0 || j == p.nodes[1] - 1))
            })
            .collect();
        Ok(Self {
            h,
            dim,
            temperature: vec![t0; n],
            boundary,
            flux: vec![0.0; n],
            p,
        })
    }

    /// Spatial dimension (1 or 2).
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Node spacing (length; h_y = the cross-section in 1D).
    pub fn spacing(&self) -> [f64; 2] {
        self.h
    }

    /// Boundary (Γ_md) node indices in ascending order: the order of [`ThermalGrid::set_boundary`].
    pub fn boundary_nodes(&self) -> &[usize] {
        &self.boundary
    }

    /// Position of node k (length).
    pub fn node_position(&self, k: usize) -> [f64; 2] {
        let (i, j) = (k % self.p.nodes[0], k / self.p.nodes[0]);
        [
            self.p.origin[0] + i as f64 * self.h[0],
            self.p.origin[1]
                + if self.dim == 2 {
                    j as f64 * self.h[1]
                } else {
                    0.5 * self.h[1]
                },
        ]
    }

    /// Control volume of an interior node V = h_x h_y (length^dim; h_x × the cross-section in 1D).
    pub fn cell_volume(&self) -> f64 {
        self.h[0] * self.h[1]
    }

    /// Sets the continuum temperature on Γ_md, one value per [`ThermalGrid::boundary_nodes`] entry.
    pub fn set_boundary(&mut self, t: &[f64]) -> Result<(), BridgeError> {
        if t.len() != self.boundary.len() {
            return Err(BridgeError::LengthMismatch {
                what: "thermal boundary temperatures",
                expected: self.boundary.len(),
                got: t.len(),
            });
        }
        for (&k, &v) in self.boundary.iter().zip(t) {
            self.temperature[k] = v;
        }
        Ok(())
    }

    /// Stability limit of the explicit (FTCS) scheme: δt_s ≤ ρc_p / (2κ Σ_d 1/h_d²) (time).
    pub fn stable_substep(&self) -> f64 {
        let s: f64 = (0..self.dim).map(|d| 1.0 / (self.h[d] * self.h[d])).sum();
        self.p.rho_cp / (2.0 * self.p.kappa * s)
    }

    /// Advances the interior over one particle step `dt` in n = ⌈dt / δt_stable⌉ equal sub-steps:
    /// ρc_p V (T_p' − T_p) = δt_s Σ_faces κ A_f/h_f (T_q − T_p) (5-point stencil; A_x = h_y, A_y = h_x in 2D,
    /// the cross-section in 1D). The face fluxes between two interior nodes enter both nodes with opposite sign
    /// (bit-exact antisymmetric), so Σ_p ΔE_p = Q up to the summation round-off, and the grid's energy change
    /// Σ_p ρc_p V ΔT_p equals Q to round-off.
    pub fn step(&mut self, dt: f64) -> Result<ThermalStep, BridgeError> {
        crate::thk::positive_param("thermal dt", dt)?;
        let n_sub = (dt / self.stable_substep()).ceil().max(1.0) as usize;
        let ds = dt / n_sub as f64;
        let (nx, ny) = (self.p.nodes[0], self.p.nodes[1]);
        // Face area of an x-face: h_y (the cross-section in 1D, see `spacing`).
        let cx = self.p.kappa * self.h[1] / self.h[0] * ds;
        let cy = if self.dim == 2 {
            self.p.kappa * self.h[0] / self.h[1] * ds
        } else {
            0.0
        };
        let heat_cap = self.p.rho_cp * self.cell_volume();
        let mut node_de = vec![0.0; nx * ny];
        let mut q = 0.0;
        let (j_lo, j_hi) = if self.dim == 2 { (1, ny - 1) } else { (0, 1) };
        for _ in 0..n_sub {
            let t = &self.temperature;
            for j in j_lo..j_hi {
                for i in 1..nx - 1 {
                    let p = j * nx + i;
                    let mut f = 0.0;
                    let mut nbrs = [
                        (p - 1, cx, i == 1),
                        (p + 1, cx, i == nx - 2),
                        (0, 0.0, false),
                        (0, 0.0, false),
                    ];
                    if self.dim == 2 {
                        nbrs[2] = (p - nx, cy, j == 1);
                        nbrs[3] = (p + nx, cy, j == ny - 2);
                    }
                    for &(nb, c, on_boundary) in &nbrs[..2 * self.dim] {
                        let face = c * (t[nb] - t[p]);
                        f += face;
                        if on_boundary {
                            q += face;
                        }
                    }
                    self.flux[p] = f;
                }
            }
            for j in j_lo..j_hi {
                for i in 1..nx - 1 {
                    let p = j * nx + i;
                    self.temperature[p] += self.flux[p] / heat_cap;
                    node_de[p] += self.flux[p];
                }
            }
        }
        Ok(ThermalStep {
            heat_in: q,
            substeps: n_sub,
            node_energy_change: node_de,
        })
    }

    /// Thermal energy of the interior, Σ_p ρc_p V T_p (energy, relative to T = 0).
    pub fn interior_energy(&self) -> f64 {
        let cap = self.p.rho_cp * self.cell_volume();
        let b = &self.boundary;
        let mut bi = 0;
        let mut e = 0.0;
        for (k, t) in self.temperature.iter().enumerate() {
            if bi < b.len() && b[bi] == k {
                bi += 1;
                continue;
            }
            e += cap * t;
        }
        e
    }
}

/// Uniform binning of Ω_md into rescaling cells (x fastest).
#[derive(Debug, Clone, PartialEq)]
pub struct CellBinning {
    /// Lower-left corner (length).
    pub origin: [f64; 2],
    /// Extent (length).
    pub lengths: [f64; 2],
    /// Cells per direction (`cells[1] == 1` in 1D).
    pub cells: [usize; 2],
}

impl CellBinning {
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells[0] * self.cells[1]
    }

    /// Whether there are no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Cell of point x (y ignored when `cells[1] == 1`); points on the upper edges belong to the last cell;
    /// `None` outside.
    pub fn cell_of(&self, x: [f64; 2]) -> Option<usize> {
        let mut idx = [0usize; 2];
        for d in 0..2 {
            if d == 1 && self.cells[1] == 1 {
                continue;
            }
            let s = (x[d] - self.origin[d]) / self.lengths[d];
            if !(0.0..=1.0).contains(&s) {
                return None;
            }
            idx[d] = ((s * self.cells[d] as f64) as usize).min(self.cells[d] - 1);
        }
        Some(idx[1] * self.cells[0] + idx[0])
    }

    /// Target ΔK_c per cell from a grid step: the energy change of the grid nodes in each cell, then the
    /// round-off residual r = Q − Σ_c ΔE_c spread ∝ |ΔE_c| so that Σ_c ΔK_c = Q (seed Eq. 6) to the last
    /// bits (energy). [`CellBinning::targets_at`] with the node positions.
    pub fn targets(&self, grid: &ThermalGrid, step: &ThermalStep) -> Result<Vec<f64>, BridgeError> {
        let positions: Vec<[f64; 2]> = (0..step.node_energy_change.len())
            .map(|k| grid.node_position(k))
            .collect();
        self.targets_at(&positions, &step.node_energy_change, step.heat_in)
    }

    /// [`CellBinning::targets`] for a [`StripGrid`] step: the cells' energy changes binned by cell centre.
    pub fn targets_strip(
        &self,
        grid: &StripGrid,
        step: &ThermalStep,
    ) -> Result<Vec<f64>, BridgeError> {
        self.targets_at(&grid.cell_centres(), &step.node_energy_change, step.heat_in)
    }

    /// Target ΔK_c per rescaling cell from any grid: `energy_change[k]` (energy) at `positions[k]` (length)
    /// summed per cell (entries exactly 0 are skipped, wherever they lie), then the residual
    /// r = `heat_in` − Σ_c ΔE_c spread ∝ |ΔE_c| so that Σ_c ΔK_c = `heat_in` to the last bits (energy).
    /// Errors: length mismatch; a nonzero entry outside the cells ([`BridgeError::OutsideGrid`], `atom` = k).
    pub fn targets_at(
        &self,
        positions: &[[f64; 2]],
        energy_change: &[f64],
        heat_in: f64,
    ) -> Result<Vec<f64>, BridgeError> {
        if positions.len() != energy_change.len() {
            return Err(BridgeError::LengthMismatch {
                what: "grid positions for the energy changes",
                expected: energy_change.len(),
                got: positions.len(),
            });
        }
        let mut dk = vec![0.0; self.len()];
        for (k, (de, x)) in energy_change.iter().zip(positions).enumerate() {
            if *de == 0.0 {
                continue;
            }
            let c = self.cell_of(*x).ok_or(BridgeError::OutsideGrid {
                atom: k,
                x: x[0],
                y: x[1],
            })?;
            dk[c] += de;
        }
        let sum: f64 = dk.iter().sum();
        let abs: f64 = dk.iter().map(|x| x.abs()).sum();
        if abs > 0.0 {
            let r = heat_in - sum;
            for x in dk.iter_mut() {
                *x += r * x.abs() / abs;
            }
        }
        Ok(dk)
    }
}

/// Per-cell outcome of a rescale.
#[derive(Debug, Clone, PartialEq)]
pub struct RescaleReport {
    /// λ_c per cell (1 where skipped) (dimensionless).
    pub lambda: Vec<f64>,
    /// Kinetic energy change realised per cell, computed as Σ ½ m (v' − v)·(v' + v) over the stored velocities
    /// (free of the cancellation of ½Σm|v'|² − ½Σm|v|²) (energy).
    pub realised: Vec<f64>,
    /// Largest |Δp_c| over cells divided by the scale Σ_α m_α |v_α| of that cell (dimensionless).
    pub momentum_change_max: f64,
}

/// Velocity rescaling about each cell's centre-of-mass velocity (seed Eq. 6, DESIGN §8).
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityRescale {
    /// The cells.
    pub cells: CellBinning,
    /// Spatial dimension of positions and velocities (1 or 2; 3 works as well).
    pub dim: usize,
}

impl VelocityRescale {
    /// Cell of every atom. An atom that its thermal motion has carried past the domain's edge by less
    /// than half a cell belongs to the edge cell (at finite temperature the boundary layer vibrates across
    /// the half-row margin of the grid); farther out is an error.
    fn bin(&self, positions: &[f64], n: usize) -> Result<Vec<usize>, BridgeError> {
        let d = self.dim;
        let c = &self.cells;
        (0..n)
            .map(|a| {
                let x = [
                    positions[a * d],
                    if d > 1 { positions[a * d + 1] } else { 0.0 },
                ];
                let mut xc = x;
                for k in 0..2 {
                    let slack = 0.5 * c.lengths[k] / c.cells[k].max(1) as f64;
                    let (lo, hi) = (c.origin[k], c.origin[k] + c.lengths[k]);
                    if xc[k] < lo && xc[k] >= lo - slack {
                        xc[k] = lo;
                    } else if xc[k] > hi && xc[k] <= hi + slack {
                        xc[k] = hi;
                    }
                }
                c.cell_of(xc).ok_or(BridgeError::OutsideGrid {
                    atom: a,
                    x: x[0],
                    y: x[1],
                })
            })
            .collect()
    }

    fn check(
        &self,
        positions: &[f64],
        masses: &[f64],
        velocities: &[f64],
    ) -> Result<usize, BridgeError> {
        let n = masses.len();
        for (what, len) in [
            ("atom positions", positions.len()),
            ("atom velocities", velocities.len()),
        ] {
            if len != n * self.dim {
                return Err(BridgeError::LengthMismatch {
                    what,
                    expected: n * self.dim,
                    got: len,
                });
            }
        }
        Ok(n)
    }

    /// Per cell: atoms, mass (mass), momentum (dim values; mass·length/time), peculiar kinetic energy
    /// K_c = ½ Σ m |v − v_cm|² (energy); summed in atom order.
    fn cell_sums(
        &self,
        cell: &[usize],
        masses: &[f64],
        v: &[f64],
    ) -> (Vec<usize>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let (d, nc) = (self.dim, self.cells.len());
        let (mut count, mut mass, mut p, mut k) =
            (vec![0; nc], vec![0.0; nc], vec![0.0; nc * d], vec![0.0; nc]);
        for (a, &c) in cell.iter().enumerate() {
            count[c] += 1;
            mass[c] += masses[a];
            for x in 0..d {
                p[c * d + x] += masses[a] * v[a * d + x];
            }
        }
        for (a, &c) in cell.iter().enumerate() {
            let mut w2 = 0.0;
            for x in 0..d {
                let w = v[a * d + x] - p[c * d + x] / mass[c];
                w2 += w * w;
            }
            k[c] += 0.5 * masses[a] * w2;
        }
        (count, mass, p, k)
    }

    /// Cell temperatures from the peculiar kinetic energy, T_c = 2K_c / (dim (n_c − 1) k_B) (the centre-of-mass
    /// motion removes dim degrees of freedom) (temperature); `None` for cells with fewer than 2 atoms.
    pub fn temperatures(
        &self,
        positions: &[f64],
        masses: &[f64],
        velocities: &[f64],
        k_b: f64,
    ) -> Result<Vec<Option<f64>>, BridgeError> {
        let n = self.check(positions, masses, velocities)?;
        let cell = self.bin(positions, n)?;
        let (count, _, _, k) = self.cell_sums(&cell, masses, velocities);
        Ok(count
            .iter()
            .zip(&k)
            .map(|(&n, &k)| (n >= 2).then(|| 2.0 * k / ((self.dim * (n - 1)) as f64 * k_b)))
            .collect())
    }

    /// Binning and per-cell sums of the current velocities, after the length checks.
    fn prepare(
        &self,
        positions: &[f64],
        masses: &[f64],
        velocities: &[f64],
    ) -> Result<CellState, BridgeError> {
        let n = self.check(positions, masses, velocities)?;
        let cell = self.bin(positions, n)?;
        let (count, mass, p, k) = self.cell_sums(&cell, masses, velocities);
        Ok(CellState {
            cell,
            count,
            mass,
            p,
            k,
        })
    }

    /// λ_c = √(1 + ΔK_c / K_c) per cell from the targets (1 where ΔK_c = 0), with the errors of
    /// [`VelocityRescale::apply`].
    fn lambdas(&self, st: &CellState, targets: &[f64]) -> Result<Vec<f64>, BridgeError> {
        let nc = self.cells.len();
        if targets.len() != nc {
            return Err(BridgeError::LengthMismatch {
                what: "cell energy targets",
                expected: nc,
                got: targets.len(),
            });
        }
        let mut lambda = vec![1.0; nc];
        for c in 0..nc {
            let dk = targets[c];
            if dk == 0.0 {
                continue;
            }
            if !(st.k[c] > 0.0) {
                return Err(BridgeError::CellCannotAbsorb {
                    cell: c,
                    atoms: st.count[c],
                    dk,
                });
            }
            if dk < -st.k[c] {
                return Err(BridgeError::CellEnergyDeficit {
                    cell: c,
                    dk,
                    neg_k: -st.k[c],
                });
            }
            lambda[c] = (1.0 + dk / st.k[c]).sqrt();
        }
        Ok(lambda)
    }

    /// v ← v + μ_c (v − v_cm) with μ_c = λ_c − 1 (μ_c = 0: untouched) and the report; `mu` already validated.
    /// The realised ΔK per cell is Σ ½ m (v' − v)·(v' + v) over the stored velocities: v' − v is exact
    /// (Sterbenz) for the small increments of a rescale, so the sum carries round-off ~eps·|ΔK| instead of
    /// the ~eps·K of a difference of kinetic-energy sums.
    fn scale(
        &self,
        st: &CellState,
        masses: &[f64],
        velocities: &mut [f64],
        lambda: Vec<f64>,
        mu: &[f64],
    ) -> RescaleReport {
        let (d, nc) = (self.dim, self.cells.len());
        let (mass, p) = (&st.mass, &st.p);
        let mut realised = vec![0.0; nc];
        let mut p_new = vec![0.0; nc * d];
        let mut scale = vec![0.0; nc];
        for (a, &c) in st.cell.iter().enumerate() {
            let mut dk = 0.0;
            let mut speed = 0.0;
            for x in 0..d {
                let i = a * d + x;
                let old = velocities[i];
                let vcm = p[c * d + x] / mass[c];
                let new = if mu[c] == 0.0 {
                    old
                } else {
                    old + mu[c] * (old - vcm)
                };
                velocities[i] = new;
                dk += (new - old) * (new + old);
                p_new[c * d + x] += masses[a] * new;
                speed += old * old;
            }
            realised[c] += 0.5 * masses[a] * dk;
            scale[c] += masses[a] * speed.sqrt();
        }
        let mut worst = 0.0_f64;
        for c in 0..nc {
            if scale[c] > 0.0 {
                let dp = (0..d)
                    .map(|x| (p_new[c * d + x] - p[c * d + x]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                worst = worst.max(dp / scale[c]);
            }
        }
        RescaleReport {
            lambda,
            realised,
            momentum_change_max: worst,
        }
    }

    /// μ_c = λ_c − 1 = x/(1 + √(1 + x)), x = ΔK_c/K_c, per cell (0 where ΔK_c = 0), without the cancellation of
    /// forming λ_c first; errors as [`VelocityRescale::lambdas`].
    fn increments_of(&self, st: &CellState, targets: &[f64]) -> Result<Vec<f64>, BridgeError> {
        let lambda = self.lambdas(st, targets)?;
        Ok(lambda
            .iter()
            .zip(targets)
            .zip(&st.k)
            .map(|((&l, &dk), &k)| {
                if l == 1.0 && dk == 0.0 {
                    0.0
                } else {
                    let x = dk / k;
                    x / (1.0 + (1.0 + x).sqrt())
                }
            })
            .collect())
    }

    /// The velocity increments μ_c = λ_c − 1 (dimensionless, one per cell) for these `targets`, computed as
    /// x/(1 + √(1 + x)) with x = ΔK_c/K_c: unlike λ_c, whose f64 spacing limits ΔK_c to a relative precision of
    /// ~eps·K_c/ΔK_c, μ_c carries the target to ~eps relative however small ΔK_c/K_c. Same errors as
    /// [`VelocityRescale::factors`]; nothing is mutated. Apply with [`VelocityRescale::apply_increments`].
    pub fn increments(
        &self,
        positions: &[f64],
        masses: &[f64],
        velocities: &[f64],
        targets: &[f64],
    ) -> Result<Vec<f64>, BridgeError> {
        let st = self.prepare(positions, masses, velocities)?;
        self.increments_of(&st, targets)
    }

    /// Applies given increments: v ← v + μ_c (v − v_cm) per cell (`mu` one per cell, dimensionless, each
    /// finite and ≥ −1); μ_c = 0 leaves the cell untouched bit for bit. The report's `lambda` is 1 + μ_c.
    /// [`VelocityRescale::apply_factors`] with λ is this with μ = λ − 1 (same bytes).
    pub fn apply_increments(
        &self,
        positions: &[f64],
        masses: &[f64],
        velocities: &mut [f64],
        mu: &[f64],
    ) -> Result<RescaleReport, BridgeError> {
        let nc = self.cells.len();
        if mu.len() != nc {
            return Err(BridgeError::LengthMismatch {
                what: "cell velocity increments",
                expected: nc,
                got: mu.len(),
            });
        }
        if let Some((c, m)) = mu
            .iter()
            .enumerate()
            .find(|(_, m)| !(m.is_finite() && **m >= -1.0))
        {
            return Err(BridgeError::Invalid {
                what: "velocity increment",
                reason: format!("cell {c}: μ = {m} (must be finite and ≥ −1)"),
            });
        }
        let st = self.prepare(positions, masses, velocities)?;
        let lambda = mu.iter().map(|m| 1.0 + m).collect();
        Ok(self.scale(&st, masses, velocities, lambda, mu))
    }

    /// The velocity scale factors λ_c (dimensionless, one per cell) that [`VelocityRescale::apply`] would use
    /// for these `targets` (ΔK_c per cell, energy): λ_c = √(1 + ΔK_c / K_c) about each cell's centre-of-mass
    /// velocity, 1 where ΔK_c = 0. Same errors as `apply`; nothing is mutated. The bridge's half of the
    /// split rescale (it sends these in `md_bc.lambda`; the MD applies them with
    /// [`VelocityRescale::apply_factors`]).
    pub fn factors(
        &self,
        positions: &[f64],
        masses: &[f64],
        velocities: &[f64],
        targets: &[f64],
    ) -> Result<Vec<f64>, BridgeError> {
        let st = self.prepare(positions, masses, velocities)?;
        self.lambdas(&st, targets)
    }

    /// Applies given scale factors: v ← v_cm + λ_c (v − v_cm) per cell, evaluated as v + (λ_c − 1)(v − v_cm)
    /// (`lambda` one per cell, dimensionless), v_cm the cell's centre-of-mass velocity computed from
    /// `velocities`; cells with
    /// λ_c = 1 are left untouched bit for bit. Returns the realised ΔK per cell (energy) and the
    /// momentum-change figure of [`RescaleReport`] (`lambda` copied into the report). The MD's half of the
    /// split rescale.
    ///
    /// Errors, with `velocities` unchanged: length mismatches ([`BridgeError::LengthMismatch`]); an atom
    /// outside the cells ([`BridgeError::OutsideGrid`]); a non-finite or negative λ_c
    /// ([`BridgeError::Invalid`], naming the cell).
    pub fn apply_factors(
        &self,
        positions: &[f64],
        masses: &[f64],
        velocities: &mut [f64],
        lambda: &[f64],
    ) -> Result<RescaleReport, BridgeError> {
        let nc = self.cells.len();
        if lambda.len() != nc {
            return Err(BridgeError::LengthMismatch {
                what: "cell velocity scale factors",
                expected: nc,
                got: lambda.len(),
            });
        }
        if let Some((c, l)) = lambda
            .iter()
            .enumerate()
            .find(|(_, l)| !(l.is_finite() && **l >= 0.0))
        {
            return Err(BridgeError::Invalid {
                what: "velocity scale factor",
                reason: format!("cell {c}: λ = {l} (must be finite and ≥ 0)"),
            });
        }
        let st = self.prepare(positions, masses, velocities)?;
        let mu: Vec<f64> = lambda.iter().map(|l| l - 1.0).collect();
        Ok(self.scale(&st, masses, velocities, lambda.to_vec(), &mu))
    }

    /// Rescales peculiar velocities: v ← v_cm + λ_c (v − v_cm), λ_c = √(1 + ΔK_c / K_c), so the cell's kinetic
    /// energy changes by ΔK_c (`targets`, one per cell, energy) and its momentum does not change.
    /// Equivalent to [`VelocityRescale::factors`] then [`VelocityRescale::apply_factors`] (same bytes), with
    /// the cell sums computed once.
    ///
    /// Cells with ΔK_c = 0 are skipped (λ = 1, whatever their content). Errors, naming the cell:
    /// ΔK_c < −K_c ([`BridgeError::CellEnergyDeficit`]); ΔK_c ≠ 0 in a cell with no peculiar kinetic energy —
    /// empty, one atom, or all atoms moving together ([`BridgeError::CellCannotAbsorb`]). On error nothing is
    /// changed.
    pub fn apply(
        &self,
        positions: &[f64],
        masses: &[f64],
        velocities: &mut [f64],
        targets: &[f64],
    ) -> Result<RescaleReport, BridgeError> {
        let st = self.prepare(positions, masses, velocities)?;
        let lambda = self.lambdas(&st, targets)?;
        let mu: Vec<f64> = lambda.iter().map(|l| l - 1.0).collect();
        Ok(self.scale(&st, masses, velocities, lambda, &mu))
    }
}

/// Per-cell sums of one velocity state (see `VelocityRescale::cell_sums`).
struct CellState {
    /// Cell of every atom.
    cell: Vec<usize>,
    /// Atoms per cell.
    count: Vec<usize>,
    /// Mass per cell (mass).
    mass: Vec<f64>,
    /// Momentum per cell, `[cell][dim]` (mass·length/time).
    p: Vec<f64>,
    /// Peculiar kinetic energy per cell (energy).
    k: Vec<f64>,
}

#[cfg(test)]
mod tests;
