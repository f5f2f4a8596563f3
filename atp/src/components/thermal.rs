//! The thermal coupling's bridge side (seed Eq. 4–6): a diffusion grid over Ω_md whose boundary takes
//! the particles' temperature, and velocity increments per rescaling cell that put the heat that crossed
//! Γ_md into the atoms (`bridge::thermal`). The md role applies the increments; the continuum conducts.
//!
//! Grids: the strip's cell-centred [`StripGrid`] (periodic along x, the particles' temperature on the
//! bottom and top faces); around a closed patch the node-centred [`ThermalGrid`] over the patch's
//! bounding box (Dirichlet nodes on its whole boundary, at the particles' temperature there). The patch
//! is a parallelogram, so the box's two corner triangles beyond the sheared edges hold grid nodes but no
//! atoms: their heat is attributed to the rescaling cell they lie in, which keeps the ledger exact
//! (Σ ΔK = Q) while the grid's temperature there is not the atoms'.

use super::engine::HEAT_CAPACITY_PER_ATOM;
use super::region::Region;
use super::slab::Slab;
use crate::roles::{berr, PResult};
use crate::scene::Scene;
use bridge::thermal::{
    CellBinning, StripGrid, StripGridParams, ThermalGrid, ThermalGridParams, ThermalStep,
    VelocityRescale,
};
use continuum::ShapeTable;
use schemas::SetupMd;

enum Grid {
    Strip(StripGrid),
    Box(ThermalGrid),
}

/// Thermal side of the bridge.
pub struct Thermal {
    grid: Grid,
    /// Period along x of the atoms' positions (0: none).
    period: f64,
    /// Components per atom of the positions and velocities (2; the slab 3, binned by x and y).
    dim: usize,
    /// The atoms' masses in energy·time²/length² (amu × mvv2e in metal): kinetic energies in the grid's
    /// energy unit.
    inertia: Vec<f64>,
    cells: CellBinning,
    rescale: VelocityRescale,
    /// Shape table at the grid's boundary faces.
    table: ShapeTable,
    /// Atoms' wrapped positions and velocities at t_n (from setup/md or the last md_out).
    x: Vec<f64>,
    v: Vec<f64>,
}

impl Thermal {
    /// The thermal coupling of a scene (`None` when `thermal.enabled` is false). `table` evaluates the
    /// particles' shape functions at points.
    pub fn new(
        s: &Scene,
        region: &Region,
        sm: &SetupMd,
        table: &dyn Fn(&[f64]) -> PResult<ShapeTable>,
    ) -> PResult<Option<Thermal>> {
        if !s.thermal.enabled {
            return Ok(None);
        }
        let period = sm.period.first().copied().unwrap_or(0.0);
        let t = &s.thermal;
        let dim = sm.dim as usize;
        // Row spacing, heat capacity per unit area of the x–y plane and the grid's conductivity per unit
        // thickness (the slab's: its 3D κ times its thickness along z).
        let kappa = if t.grid_kappa > 0.0 {
            t.grid_kappa
        } else {
            super::thermal_kappa(s)
        };
        let (h_r, rho_cp, kappa) = match region {
            Region::Strip(h) | Region::Patch(h) => {
                let area = 3f64.sqrt() / 2.0 * h.a * h.a;
                (h.row_spacing(), HEAT_CAPACITY_PER_ATOM / area, kappa)
            }
            Region::Slab(slab) => {
                let [px, pz] = slab.period();
                let per_area = slab.sites() as f64 / (px * slab.spacing());
                (
                    slab.spacing(),
                    slab_heat_capacity_per_atom(s) * per_area,
                    kappa * pz,
                )
            }
            Region::Chain => {
                return Err("the thermal coupling runs on the hex lattice or the slab".into())
            }
        };
        let nodes = [
            t.cells[0] * t.nodes_per_cell[0],
            t.cells[1] * t.nodes_per_cell[1],
        ];
        let (origin, lengths) = box_of(sm, h_r, period, dim);
        let grid = if period > 0.0 {
            // Ω_md as the atoms' area: rows·h_r high, from half a row below the bottom boundary row;
            // periodic along x, the plate's temperature on the bottom and top faces.
            Grid::Strip(
                StripGrid::new(
                    StripGridParams {
                        origin,
                        lengths,
                        cells: nodes,
                        rho_cp,
                        kappa,
                    },
                    s.md().temperature,
                )
                .map_err(berr)?,
            )
        } else {
            // The patch's bounding box, half a lattice row beyond its outer atoms on every side.
            Grid::Box(
                ThermalGrid::new(
                    ThermalGridParams {
                        origin,
                        lengths,
                        nodes: [nodes[0] + 1, nodes[1] + 1],
                        rho_cp,
                        kappa,
                    },
                    s.md().temperature,
                )
                .map_err(berr)?,
            )
        };
        let cells = CellBinning {
            origin,
            lengths,
            cells: t.cells,
        };
        let faces: Vec<f64> = match &grid {
            Grid::Strip(g) => g.face_midpoints().into_iter().flatten().collect(),
            Grid::Box(g) => g
                .boundary_nodes()
                .iter()
                .flat_map(|&k| g.node_position(k))
                .collect(),
        };
        let table = table(&faces)?;
        let mut th = Thermal {
            grid,
            period,
            dim,
            inertia: super::inertia(&sm.mass, s.units()),
            rescale: VelocityRescale {
                cells: cells.clone(),
                dim,
            },
            cells,
            table,
            x: vec![0.0; sm.x0.len()],
            v: vec![0.0; sm.v0.len()],
        };
        th.atoms_moved(&sm.x0, &sm.u0, &sm.v0);
        Ok(Some(th))
    }

    /// The dynamic state (a snapshot): the grid's temperatures, the atoms' wrapped positions and
    /// velocities.
    pub fn state(&self) -> [Vec<f64>; 3] {
        let t = match &self.grid {
            Grid::Strip(g) => g.temperature.clone(),
            Grid::Box(g) => g.temperature.clone(),
        };
        [t, self.x.clone(), self.v.clone()]
    }

    /// Continues from [`Thermal::state`] of the same scene.
    pub fn restore(&mut self, [t, x, v]: &[Vec<f64>; 3]) -> PResult<()> {
        let grid = match &mut self.grid {
            Grid::Strip(g) => &mut g.temperature,
            Grid::Box(g) => &mut g.temperature,
        };
        crate::roles::put("thermal grid temperatures", grid, t)?;
        crate::roles::put("thermal atom positions", &mut self.x, x)?;
        crate::roles::put("thermal atom velocities", &mut self.v, v)
    }

    /// Particles whose coefficients the grid's boundary needs (added to the coarse set).
    pub fn coarse_particles(&self) -> &[u32] {
        &self.table.index
    }

    /// The rescaling cells for `setup/bridge`: [x0, y0, lx, ly, nx, ny].
    pub fn grid_message(&self) -> Vec<f64> {
        let c = &self.cells;
        vec![
            c.origin[0],
            c.origin[1],
            c.lengths[0],
            c.lengths[1],
            c.cells[0] as f64,
            c.cells[1] as f64,
        ]
    }

    /// The atoms at t_{n+1} from `md_out` (positions x0 + u, wrapped into the period along x).
    pub fn atoms_moved(&mut self, x0: &[f64], u: &[f64], v: &[f64]) {
        let d = self.dim;
        for (k, (x, u)) in x0.chunks_exact(d).zip(u.chunks_exact(d)).enumerate() {
            let p = x[0] + u[0];
            self.x[d * k] = if self.period > 0.0 {
                p.rem_euclid(self.period)
            } else {
                p
            };
            for c in 1..d {
                self.x[d * k + c] = x[c] + u[c];
            }
        }
        self.v.copy_from_slice(v);
    }

    /// Mean particle temperature on the grid's bottom and top faces (strip grids; `None` around a
    /// patch): the temperature of the continuum on the two faces of Γ_md, which the phonon baths take.
    pub fn face_temperatures(&self, temperature: &[f64]) -> PResult<Option<[f64; 2]>> {
        let Grid::Strip(_) = &self.grid else {
            return Ok(None);
        };
        let mut tb = vec![0.0; self.table.n_points()];
        self.table
            .interpolate(temperature, 1, &mut tb)
            .ok_or("thermal boundary table")?;
        let nx = tb.len() / 2;
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        Ok(Some([mean(&tb[..nx]), mean(&tb[nx..])]))
    }

    /// The grid over the particle step starting at t_n: boundary temperatures from the particles
    /// (`temperature`, per particle), diffusion, cell energy targets, velocity increments from the atoms
    /// at t_n. Returns (μ, Q, grid cell temperatures).
    pub fn step(&mut self, temperature: &[f64], dt: f64) -> PResult<(Vec<f64>, f64, Vec<f64>)> {
        let mut tb = vec![0.0; self.table.n_points()];
        self.table
            .interpolate(temperature, 1, &mut tb)
            .ok_or("thermal boundary table")?;
        let (step, targets): (ThermalStep, Vec<f64>) = match &mut self.grid {
            Grid::Strip(g) => {
                let nx = tb.len() / 2;
                g.set_boundary(&tb[..nx], &tb[nx..]).map_err(berr)?;
                let step = g.step(dt).map_err(berr)?;
                let targets = self.cells.targets_strip(g, &step).map_err(berr)?;
                (step, targets)
            }
            Grid::Box(g) => {
                g.set_boundary(&tb).map_err(berr)?;
                let step = g.step(dt).map_err(berr)?;
                let targets = self.cells.targets(g, &step).map_err(berr)?;
                (step, targets)
            }
        };
        // μ_c = λ_c − 1: small heat inputs keep their precision (bridge::thermal).
        let lambda = self
            .rescale
            .increments(&self.x, &self.inertia, &self.v, &targets)
            .map_err(berr)?;
        let nc = self.cells.len();
        let (mut sum, mut count) = (vec![0.0; nc], vec![0usize; nc]);
        let mut add = |x: [f64; 2], temp: f64| {
            if let Some(c) = self.cells.cell_of(x) {
                sum[c] += temp;
                count[c] += 1;
            }
        };
        match &self.grid {
            Grid::Strip(g) => {
                for (k, temp) in g.temperature.iter().enumerate() {
                    add(g.cell_centre(k), *temp);
                }
            }
            Grid::Box(g) => {
                // Interior nodes only (the boundary nodes hold the particles' temperature).
                let boundary = g.boundary_nodes();
                for (k, temp) in g.temperature.iter().enumerate() {
                    if boundary.binary_search(&k).is_err() {
                        add(g.node_position(k), *temp);
                    }
                }
            }
        }
        let cell_t = sum
            .iter()
            .zip(&count)
            .map(|(s, &c)| if c > 0 { s / c as f64 } else { 0.0 })
            .collect();
        Ok((lambda, step.heat_in, cell_t))
    }
}

/// The rescaling cells and grid of the scene must fit the lattice: at least 8 atoms per cell on average,
/// grid spacing not finer than a. One line naming the key otherwise.
pub fn check_cells(s: &Scene, h: &super::region::Hex) -> Result<(), crate::scene::SceneError> {
    let (lx, ly, atoms) = if h.is_patch() {
        // The bounding box of the patch's sites, half a row beyond them (as [`box_of`]).
        let (c, r) = (h.columns as f64 - 1.0, h.rows as f64 - 1.0);
        let h_r = h.row_spacing();
        (
            (h.site_f(c, r)[0] - h.site_f(0.0, 0.0)[0]) + h_r,
            r * h_r + h_r,
            h.columns * h.rows,
        )
    } else {
        (
            h.period(),
            h.rows as f64 * h.row_spacing(),
            h.atoms_per_row * h.rows,
        )
    };
    check_fit(s, lx, ly, atoms, h.a)
}

/// The classical heat capacity of a slab atom, 3 k_B (eV/K in metal): the plate's and the grid's.
pub fn slab_heat_capacity_per_atom(s: &Scene) -> f64 {
    3.0 * super::kb(s)
}

/// The slab's rescaling cells and grid must fit it: at least 8 atoms per cell on average, grid spacing
/// not finer than a. One line naming the key otherwise.
pub fn check_slab_cells(s: &Scene, slab: &Slab) -> Result<(), crate::scene::SceneError> {
    let atoms = slab.sites() * s.md().rows;
    let (lx, ly) = (slab.period()[0], s.md().rows as f64 * slab.spacing());
    check_fit(s, lx, ly, atoms, slab.a)
}

/// The rescaling cells over an lx × ly Ω_md of `atoms` atoms: at least 8 atoms per cell on average, grid
/// spacing not finer than the lattice constant `a`. One line naming the key otherwise.
fn check_fit(
    s: &Scene,
    lx: f64,
    ly: f64,
    atoms: usize,
    a: f64,
) -> Result<(), crate::scene::SceneError> {
    let t = &s.thermal;
    let err = |m: String| crate::scene::SceneError(m);
    let atoms_per_cell = atoms as f64 / (t.cells[0] * t.cells[1]) as f64;
    if atoms_per_cell < 8.0 {
        return Err(err(format!(
            "key `thermal.cells` = {:?}: a rescaling cell would hold about {atoms_per_cell:.1} atoms; Ω_md allows at most {} cells (≥ 8 atoms each)",
            t.cells,
            atoms / 8
        )));
    }
    let hx = lx / (t.cells[0] * t.nodes_per_cell[0]) as f64;
    let hy = ly / (t.cells[1] * t.nodes_per_cell[1]) as f64;
    if hx.min(hy) < a {
        return Err(err(format!(
            "keys `thermal.cells`/`thermal.nodes_per_cell`: grid spacing {hx:.3} × {hy:.3} is finer than the lattice spacing a = {a:.4}"
        )));
    }
    Ok(())
}

/// The grid's rectangle (origin, lengths) in the x–y plane: the strip's period × rows·h_r from half a
/// row below the bottom boundary row; around a patch the bounding box of its sites, half a row beyond
/// them. `dim` components per atom in `sm.x0`.
fn box_of(sm: &SetupMd, h_r: f64, period: f64, dim: usize) -> ([f64; 2], [f64; 2]) {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for x in sm.x0.chunks_exact(dim) {
        for d in 0..2 {
            lo[d] = lo[d].min(x[d]);
            hi[d] = hi[d].max(x[d]);
        }
    }
    if period > 0.0 {
        ([0.0, lo[1] - 0.5 * h_r], [period, hi[1] - lo[1] + h_r])
    } else {
        (
            [lo[0] - 0.5 * h_r, lo[1] - 0.5 * h_r],
            [hi[0] - lo[0] + h_r, hi[1] - lo[1] + h_r],
        )
    }
}
