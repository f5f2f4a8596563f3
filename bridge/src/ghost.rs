//! Ghost coarse field: the particle displacement at ghost and boundary atom sites over the MD sub-steps.

use continuum::ShapeTable;

use crate::table::{check_len, check_table};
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
