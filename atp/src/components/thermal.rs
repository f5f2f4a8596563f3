//! The thermal coupling's bridge side (seed Eq. 4–6): a finite-volume grid over Ω_md whose faces take
//! the particles' temperature, and velocity increments per rescaling cell that put the heat that crossed
//! Γ_md into the atoms (`bridge::thermal`). The md role applies the increments; the continuum conducts.

use super::engine::HEAT_CAPACITY_PER_ATOM;
use super::region::Region;
use crate::roles::{berr, PResult};
use crate::scene::Scene;
use bridge::thermal::{CellBinning, StripGrid, StripGridParams, VelocityRescale};
use continuum::ShapeTable;
use schemas::SetupMd;

/// Thermal side of the bridge.
pub struct Thermal {
    grid: StripGrid,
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
        let Region::Strip(h) = region else {
            return Err("the thermal coupling runs on the hex strip only".into());
        };
        let period = sm.period.first().copied().unwrap_or(0.0);
        let (lo, hi) = sm
            .x0
            .chunks_exact(2)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| (l.min(x[1]), h.max(x[1])));
        // Ω_md as the atoms' area: rows·h_r high, from half a row below the bottom boundary row;
        // periodic along x, the plate's temperature on the bottom and top faces.
        let t = &s.thermal;
        let h_r = h.row_spacing();
        let origin = [0.0, lo - 0.5 * h_r];
        let lengths = [period, hi - lo + h_r];
        let area = 3f64.sqrt() / 2.0 * h.a * h.a;
        let grid = StripGrid::new(
            StripGridParams {
                origin,
                lengths,
                cells: [t.cells[0] * t.nodes_per_cell[0], t.cells[1] * t.nodes_per_cell[1]],
                rho_cp: HEAT_CAPACITY_PER_ATOM / area,
                kappa: if t.grid_kappa > 0.0 { t.grid_kappa } else { t.kappa },
            },
            s.md().temperature,
        )
        .map_err(berr)?;
        let cells = CellBinning {
            origin,
            lengths,
            cells: t.cells,
        };
        let faces: Vec<f64> = grid.face_midpoints().into_iter().flatten().collect();
        let table = table(&faces)?;
        let x = sm
            .x0
            .chunks_exact(2)
            .zip(sm.u0.chunks_exact(2))
            .flat_map(|(x, u)| [(x[0] + u[0]).rem_euclid(period), x[1] + u[1]])
            .collect();
        Ok(Some(Thermal {
            grid,
            rescale: VelocityRescale {
                cells: cells.clone(),
                dim: 2,
            },
            cells,
            table,
            x,
            v: sm.v0.clone(),
        }))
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

    /// The atoms at t_{n+1} from `md_out` (positions x0 + u wrapped into the period along x).
    pub fn atoms_moved(&mut self, x0: &[f64], u: &[f64], v: &[f64], period: f64) {
        for (k, (x, u)) in x0.chunks_exact(2).zip(u.chunks_exact(2)).enumerate() {
            self.x[2 * k] = (x[0] + u[0]).rem_euclid(period);
            self.x[2 * k + 1] = x[1] + u[1];
        }
        self.v.copy_from_slice(v);
    }

    /// The grid over the particle step starting at t_n: boundary temperatures from the particles
    /// (`temperature`, per particle), diffusion, cell energy targets, velocity increments from the atoms
    /// at t_n. Returns (μ, Q, grid cell temperatures).
    pub fn step(
        &mut self,
        temperature: &[f64],
        masses: &[f64],
        dt: f64,
    ) -> PResult<(Vec<f64>, f64, Vec<f64>)> {
        let mut tb = vec![0.0; self.table.n_points()];
        self.table
            .interpolate(temperature, 1, &mut tb)
            .ok_or("thermal boundary table")?;
        let nx = tb.len() / 2;
        self.grid.set_boundary(&tb[..nx], &tb[nx..]).map_err(berr)?;
        let step = self.grid.step(dt).map_err(berr)?;
        let targets = self.cells.targets_strip(&self.grid, &step).map_err(berr)?;
        // μ_c = λ_c − 1: small heat inputs keep their precision (bridge::thermal).
        let lambda = self
            .rescale
            .increments(&self.x, masses, &self.v, &targets)
            .map_err(berr)?;
        let nc = self.cells.len();
        let (mut sum, mut count) = (vec![0.0; nc], vec![0usize; nc]);
        for (k, temp) in self.grid.temperature.iter().enumerate() {
            if let Some(c) = self.cells.cell_of(self.grid.cell_centre(k)) {
                sum[c] += temp;
                count[c] += 1;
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
    let t = &s.thermal;
    let err = |m: String| crate::scene::SceneError(m);
    let (lx, ly) = (h.period(), h.rows as f64 * h.row_spacing());
    let atoms = h.atoms_per_row * h.rows;
    let atoms_per_cell = atoms as f64 / (t.cells[0] * t.cells[1]) as f64;
    if atoms_per_cell < 8.0 {
        return Err(err(format!(
            "key `thermal.cells` = {:?}: a rescaling cell would hold about {atoms_per_cell:.1} atoms; the lattice allows at most {} cells (≥ 8 atoms each)",
            t.cells,
            atoms / 8
        )));
    }
    let hx = lx / (t.cells[0] * t.nodes_per_cell[0]) as f64;
    let hy = ly / (t.cells[1] * t.nodes_per_cell[1]) as f64;
    if hx.min(hy) < h.a {
        return Err(err(format!(
            "keys `thermal.cells`/`thermal.nodes_per_cell`: grid spacing {:.3} × {:.3} is finer than the lattice spacing a = {:.3}",
            hx, hy, h.a
        )));
    }
    Ok(())
}
