//! Ghost coarse field: the particle displacement at ghost and boundary atom sites over the MD sub-steps, and
//! the assembled 2D ghost row ([`GhostRow2d`]): coarse part + THK fine part.

use continuum::ShapeTable;

use crate::table::{check_len, check_table};
use crate::thk::fourier::RowThk;
use crate::thk::ThkKernel2d;
use crate::BridgeError;

/// Coarse-field interpolation at fixed atom sites (ghosts and boundary atoms), from a shape table built once
/// in the reference configuration (values only are used).
#[derive(Debug, Clone)]
pub struct CoarseField {
    table: ShapeTable,
    n_sites: usize,
    n_particles: usize,
    /// Per site and component: Σ N_I d_I, Σ N_I v_I, Σ N_I a_I at t_n [length, length/time, length/time²].
    scratch: Vec<f64>,
}

impl CoarseField {
    /// Wraps `table` (evaluation points = sites; spatial dimension = components of the displacement) for
    /// coefficient arrays of `n_particles` particles. Errors: malformed table, particle index out of range.
    pub fn new(table: ShapeTable, n_particles: usize) -> Result<Self, BridgeError> {
        let n_sites = check_table(&table, n_particles)?;
        if table.dim == 0 {
            return Err(BridgeError::Invalid {
                what: "shape table",
                reason: "dim = 0".into(),
            });
        }
        let scratch = vec![0.0; 3 * n_sites * table.dim];
        Ok(Self {
            table,
            n_sites,
            n_particles,
            scratch,
        })
    }

    /// Number of sites.
    pub fn n_sites(&self) -> usize {
        self.n_sites
    }

    /// Coarse displacement over one particle step, using the paper's constant-acceleration predictor:
    /// ū(x, t_n + τ) = Σ_I N_I(x) (d_I + v_I τ + ½ a_I τ²), τ = s δt, s = 1..=n_sub (MD substeps of particle
    /// step n; ū at t_n itself is s = 0 of the previous step's s = n_sub).
    ///
    /// `d`, `v`, `a`: particle coefficients at t_n, flat [particle][dim] [length, length/time, length/time²];
    /// `dt`: MD step δt [time]. Output `out`: flat [s−1][site][dim] [length], length n_sub·n_sites·dim.
    /// Allocation-free; sums over each site's table row in stored order.
    pub fn trajectory_into(
        &mut self,
        d: &[f64],
        v: &[f64],
        a: &[f64],
        dt: f64,
        n_sub: usize,
        out: &mut [f64],
    ) -> Result<(), BridgeError> {
        let dim = self.table.dim;
        let n = self.n_particles * dim;
        check_len("coarse displacement coefficients d", n, d.len())?;
        check_len("coarse velocity coefficients v", n, v.len())?;
        check_len("coarse acceleration coefficients a", n, a.len())?;
        check_len(
            "ghost coarse trajectory",
            n_sub * self.n_sites * dim,
            out.len(),
        )?;
        if !dt.is_finite() || dt <= 0.0 {
            return Err(BridgeError::InvalidParameter {
                name: "dt",
                value: dt,
                reason: "must be finite and > 0",
            });
        }
        let stride = self.n_sites * dim;
        let (sd, rest) = self.scratch.split_at_mut(stride);
        let (sv, sa) = rest.split_at_mut(stride);
        for p in 0..self.n_sites {
            for c in 0..dim {
                let (mut xd, mut xv, mut xa) = (0.0, 0.0, 0.0);
                for e in self.table.offsets[p]..self.table.offsets[p + 1] {
                    let i = self.table.index[e] as usize * dim + c;
                    let w = self.table.value[e];
                    xd += w * d[i];
                    xv += w * v[i];
                    xa += w * a[i];
                }
                sd[p * dim + c] = xd;
                sv[p * dim + c] = xv;
                sa[p * dim + c] = xa;
            }
        }
        for s in 1..=n_sub {
            let tau = s as f64 * dt;
            let o = &mut out[(s - 1) * stride..s * stride];
            for q in 0..stride {
                o[q] = sd[q] + sv[q] * tau + 0.5 * sa[q] * tau * tau;
            }
        }
        Ok(())
    }

    /// Coarse displacement at the sites at t_n itself: ū(x_p) = Σ_I N_I(x_p) d_I (flat [site][dim]
    /// [length]). `d` as in [`CoarseField::trajectory_into`]. Allocation-free.
    pub fn displacement_into(&self, d: &[f64], out: &mut [f64]) -> Result<(), BridgeError> {
        let dim = self.table.dim;
        check_len(
            "coarse displacement coefficients d",
            self.n_particles * dim,
            d.len(),
        )?;
        check_len(
            "coarse displacement at sites",
            self.n_sites * dim,
            out.len(),
        )?;
        for p in 0..self.n_sites {
            for c in 0..dim {
                let mut x = 0.0;
                for e in self.table.offsets[p]..self.table.offsets[p + 1] {
                    x += self.table.value[e] * d[self.table.index[e] as usize * dim + c];
                }
                out[p * dim + c] = x;
            }
        }
        Ok(())
    }

    /// Allocating [`CoarseField::trajectory_into`].
    pub fn trajectory(
        &mut self,
        d: &[f64],
        v: &[f64],
        a: &[f64],
        dt: f64,
        n_sub: usize,
    ) -> Result<Vec<f64>, BridgeError> {
        let mut out = vec![0.0; n_sub * self.n_sites * self.table.dim];
        self.trajectory_into(d, v, a, dt, n_sub, &mut out)?;
        Ok(out)
    }
}

/// One 2D ghost row of the bridging-scale boundary (seed §2.2): ghost displacement = coarse part ū(x_g) from
/// the particle field (RK shape functions at the ghost sites, constant-acceleration predictor over the MD
/// sub-steps) + fine part from the THK convolution of the boundary row's fine-scale history u_b − ū(x_b)
/// ([`crate::thk::ThkHistory2d`], or [`crate::thk::ThkFourier2d`] when the kernel keeps all offsets).
///
/// Sites: M ghost atoms and the M boundary atoms they are paired with, in the kernel's order (atom i of the
/// row, `[atom][x, y]`). Call sequence: [`GhostRow2d::start_step`] at the start of every particle step,
/// then [`GhostRow2d::ghost_into`] once per MD step: s = 0 once at MD step 0 (the initial state), then
/// s = 1..=n_sub in every particle step (s = n_sub of one step is the same MD step as s = 0 of the next, so
/// s = 0 is never called again).
#[derive(Debug, Clone)]
pub struct GhostRow2d {
    history: RowThk,
    ghost: CoarseField,
    boundary: CoarseField,
    m: usize,
    n_sub: usize,
    /// ū at ghost and boundary sites for s = 0..=n_sub, flat [s][atom][x, y] [length].
    coarse_g: Vec<f64>,
    coarse_b: Vec<f64>,
    fine_b: Vec<f64>,
    fine_g: Vec<f64>,
    started: bool,
}

impl GhostRow2d {
    /// A ghost row for `kernel` (validated) with shape tables at the M ghost sites and the M boundary sites
    /// (dim 2, one row per atom) over `n_particles` particles. Errors: invalid kernel, malformed table,
    /// table dimension ≠ 2 or site count ≠ M.
    pub fn new(
        kernel: &ThkKernel2d,
        ghost_table: ShapeTable,
        boundary_table: ShapeTable,
        n_particles: usize,
    ) -> Result<Self, BridgeError> {
        let history = RowThk::new(kernel)?;
        let m = kernel.atoms_per_row;
        let ghost = CoarseField::new(ghost_table, n_particles)?;
        let boundary = CoarseField::new(boundary_table, n_particles)?;
        for (what, f) in [("ghost", &ghost), ("boundary", &boundary)] {
            if f.table.dim != 2 || f.n_sites() != m {
                return Err(BridgeError::Invalid {
                    what: "ghost row shape table",
                    reason: format!(
                        "{what} table has {} sites of dim {}, the kernel needs {m} sites of dim 2",
                        f.n_sites(),
                        f.table.dim
                    ),
                });
            }
        }
        Ok(Self {
            history,
            ghost,
            boundary,
            m,
            n_sub: 0,
            coarse_g: Vec::new(),
            coarse_b: Vec::new(),
            fine_b: vec![0.0; 2 * m],
            fine_g: vec![0.0; 2 * m],
            started: false,
        })
    }

    /// Predicts the coarse field at the ghost and boundary sites over the particle step from the particle
    /// coefficients at t_n (`d`, `v`, `a`, flat [particle][x, y]; [`CoarseField::trajectory_into`]), for
    /// `n_sub` MD steps of `dt`. Allocates only when n_sub grows.
    pub fn start_step(
        &mut self,
        d: &[f64],
        v: &[f64],
        a: &[f64],
        dt: f64,
        n_sub: usize,
    ) -> Result<(), BridgeError> {
        if n_sub == 0 {
            return Err(BridgeError::InvalidParameter {
                name: "n_sub",
                value: 0.0,
                reason: "must be ≥ 1",
            });
        }
        let row = 2 * self.m;
        self.coarse_g.resize((n_sub + 1) * row, 0.0);
        self.coarse_b.resize((n_sub + 1) * row, 0.0);
        self.ghost.displacement_into(d, &mut self.coarse_g[..row])?;
        self.boundary
            .displacement_into(d, &mut self.coarse_b[..row])?;
        self.ghost
            .trajectory_into(d, v, a, dt, n_sub, &mut self.coarse_g[row..])?;
        self.boundary
            .trajectory_into(d, v, a, dt, n_sub, &mut self.coarse_b[row..])?;
        self.n_sub = n_sub;
        Ok(())
    }

    /// Ghost displacement at substep `s` of the current particle step (module docs for the call sequence):
    /// pushes the boundary fine part u_b − ū(x_b) of MD step s (`u_boundary`, total displacements of the M
    /// boundary atoms, 2M values [length]) into the THK history and writes ū(x_g) + u_g^fine into `out`
    /// (2M values [length]). Allocation-free.
    pub fn ghost_into(
        &mut self,
        s: usize,
        u_boundary: &[f64],
        out: &mut [f64],
    ) -> Result<(), BridgeError> {
        let row = 2 * self.m;
        if self.n_sub == 0 {
            return Err(BridgeError::Invalid {
                what: "ghost row",
                reason: "ghost_into before start_step".into(),
            });
        }
        if s > self.n_sub || (s == 0) == self.started {
            return Err(BridgeError::InvalidParameter {
                name: "substep s",
                value: s as f64,
                reason: "s = 0 only once at MD step 0, then 1..=n_sub",
            });
        }
        check_len("ghost row boundary displacement", row, u_boundary.len())?;
        check_len("ghost row output", row, out.len())?;
        let cb = &self.coarse_b[s * row..(s + 1) * row];
        for ((f, u), c) in self.fine_b.iter_mut().zip(u_boundary).zip(cb) {
            *f = u - c;
        }
        self.history.push(&self.fine_b)?;
        self.history.ghost_into(&mut self.fine_g)?;
        let cg = &self.coarse_g[s * row..(s + 1) * row];
        for ((o, f), c) in out.iter_mut().zip(&self.fine_g).zip(cg) {
            *o = c + f;
        }
        self.started = true;
        Ok(())
    }

    /// The fine part u_g^fine of the last [`GhostRow2d::ghost_into`] (2M values [length]).
    pub fn fine_ghost(&self) -> &[f64] {
        &self.fine_g
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::hat_table;

    #[test]
    fn hat_field_reproduces_a_quadratic_in_time_linear_in_space_field() {
        // d_I = 1 + 2X_I, v_I = 0.5 − X_I, a_I = 3X_I: hat functions reproduce linear fields exactly.
        let h = 0.5;
        let xs: Vec<f64> = (0..5).map(|i| i as f64 * h).collect();
        let d: Vec<f64> = xs.iter().map(|x| 1.0 + 2.0 * x).collect();
        let v: Vec<f64> = xs.iter().map(|x| 0.5 - x).collect();
        let a: Vec<f64> = xs.iter().map(|x| 3.0 * x).collect();
        let sites = [0.1, 0.77, 1.9];
        let mut f = CoarseField::new(hat_table(&sites, h, 5), 5).expect("field");
        let (dt, n_sub) = (0.01, 4);
        let u = f.trajectory(&d, &v, &a, dt, n_sub).expect("trajectory");
        for s in 1..=n_sub {
            let tau = s as f64 * dt;
            for (p, x) in sites.iter().enumerate() {
                let want = 1.0 + 2.0 * x + (0.5 - x) * tau + 1.5 * x * tau * tau;
                assert!((u[(s - 1) * 3 + p] - want).abs() < 1e-14);
            }
        }
        assert!(matches!(
            f.trajectory(&d[..4], &v, &a, dt, 2),
            Err(BridgeError::LengthMismatch { .. })
        ));
        assert!(CoarseField::new(hat_table(&sites, h, 5), 3).is_err());
    }
}
