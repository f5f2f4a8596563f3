//! Explicit central-difference time integration with a lumped mass.
//!
//! One step from t_n to t_{n+1} (Belytschko, Liu & Moran, box 6.1):
//!
//! ```text
//!   a_n       = M⁻¹ (f_int(d_n) + f_ext,n)          accelerations()
//!   v_{n+½}   = v_{n−½} + Δt a_n                     advance()
//!   d_{n+1}   = d_n + Δt v_{n+½}
//! ```
//!
//! The two halves are separate functions so a coupled solver can replace forces on some particles
//! before [`advance`] and overwrite coefficients after it (projection from MD); [`step`] does both.
//! Stable for Δt < 2/ω_max ([`crate::RkpmBar::stable_dt`]).

use crate::material::Material1d;
use crate::model::{ModelError, RkpmBar};

/// What the integrator needs from a spatial discretisation.
pub trait ExplicitModel {
    /// Lumped (diagonal) mass per degree of freedom (mass, scene units).
    fn lumped_mass(&self) -> &[f64];
    /// Internal force at displacement coefficients `d`, written to `out` (force, scene units).
    fn internal_force(&self, d: &[f64], out: &mut [f64]) -> Result<(), ModelError>;
}

impl<M: Material1d> ExplicitModel for RkpmBar<M> {
    fn lumped_mass(&self) -> &[f64] {
        RkpmBar::lumped_mass(self)
    }
    fn internal_force(&self, d: &[f64], out: &mut [f64]) -> Result<(), ModelError> {
        RkpmBar::internal_force(self, d, out)
    }
}

/// Central-difference state (generalised coefficients, not nodal values: RK shape functions do not
/// interpolate). Between [`accelerations`] and [`advance`] the three fields refer to the same t_n:
/// `d` = d_n, `v_half` = v_{n−½}, `a` = a_n. After [`advance`], `d` = d_{n+1}, `v_half` = v_{n+½},
/// and `a` still holds a_n until the next [`accelerations`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ContinuumState {
    /// Displacement coefficients d_I at t_n (length, scene units).
    pub d: Vec<f64>,
    /// Velocity coefficients at the half step t_{n−½} (length per time).
    pub v_half: Vec<f64>,
    /// Acceleration coefficients a_n (length per time²).
    pub a: Vec<f64>,
}

impl ContinuumState {
    /// All zero, `n` degrees of freedom.
    pub fn at_rest(n: usize) -> Self {
        Self {
            d: vec![0.0; n],
            v_half: vec![0.0; n],
            a: vec![0.0; n],
        }
    }

    /// Starts from d_0, v_0: computes a_0 and sets v_{−½} = v_0 − ½Δt a_0, so that
    /// [`velocity_at_n`] returns v_0 at t_0.
    pub fn start<E: ExplicitModel>(
        model: &E,
        d0: Vec<f64>,
        v0: &[f64],
        dt: f64,
        f_ext: &[f64],
    ) -> Result<Self, ModelError> {
        let n = model.lumped_mass().len();
        if v0.len() != n {
            return Err(ModelError::Length {
                what: "initial velocity",
                expected: n,
                got: v0.len(),
            });
        }
        let mut a = vec![0.0; n];
        accelerations(model, &d0, f_ext, &mut a)?;
        let v_half = v0.iter().zip(&a).map(|(v, a)| v - 0.5 * dt * a).collect();
        Ok(Self { d: d0, v_half, a })
    }
}

/// a = M⁻¹ (f_int(d) + f_ext) into `out` (length per time²). `f_ext` (force) may be empty (= zero).
pub fn accelerations<E: ExplicitModel>(
    model: &E,
    d: &[f64],
    f_ext: &[f64],
    out: &mut [f64],
) -> Result<(), ModelError> {
    let m = model.lumped_mass();
    if !f_ext.is_empty() && f_ext.len() != m.len() {
        return Err(ModelError::Length {
            what: "external force",
            expected: m.len(),
            got: f_ext.len(),
        });
    }
    model.internal_force(d, out)?;
    if f_ext.is_empty() {
        out.iter_mut().zip(m).for_each(|(o, m)| *o /= m);
    } else {
        for i in 0..m.len() {
            out[i] = (out[i] + f_ext[i]) / m[i];
        }
    }
    Ok(())
}

/// v_{n+½} = v_{n−½} + Δt a_n, then d_{n+1} = d_n + Δt v_{n+½} (Δt in time units).
pub fn advance(state: &mut ContinuumState, dt: f64) {
    for ((v, a), d) in state
        .v_half
        .iter_mut()
        .zip(&state.a)
        .zip(state.d.iter_mut())
    {
        *v += dt * a;
        *d += dt * *v;
    }
}

/// One full step: [`accelerations`] at d_n (with `f_ext` at t_n), then [`advance`].
pub fn step<E: ExplicitModel>(
    model: &E,
    state: &mut ContinuumState,
    dt: f64,
    f_ext: &[f64],
) -> Result<(), ModelError> {
    let n = model.lumped_mass().len();
    if state.d.len() != n || state.v_half.len() != n || state.a.len() != n {
        return Err(ModelError::Length {
            what: "state",
            expected: n,
            got: state.d.len().min(state.v_half.len()).min(state.a.len()),
        });
    }
    let mut a = std::mem::take(&mut state.a);
    let r = accelerations(model, &state.d, f_ext, &mut a);
    state.a = a;
    r?;
    advance(state, dt);
    Ok(())
}

/// Velocity at t_n, v_n = v_{n−½} + ½Δt a_n (valid between [`accelerations`] and [`advance`]).
pub fn velocity_at_n(state: &ContinuumState, dt: f64) -> Vec<f64> {
    state
        .v_half
        .iter()
        .zip(&state.a)
        .map(|(v, a)| v + 0.5 * dt * a)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::tests::bar;
    use crate::quadrature::GaussQuadrature;
    use crate::shape::ShapeFunctions;
    use crate::LinearElastic1d;
    use crate::Material1d;
    use nalgebra::{DMatrix, DVector};

    const SIGMA: f64 = 1.0;

    fn pulse(x: f64) -> f64 {
        (-x * x / (2.0 * SIGMA * SIGMA)).exp()
    }

    /// Coefficients d with Σ_I N_I(x_J) d_I = g(x_J) at every particle J (square least-squares fit).
    fn fit(b: &RkpmBar<LinearElastic1d>, g: impl Fn(f64) -> f64) -> Vec<f64> {
        let x = &b.particles().x;
        let n = x.len();
        let t = ShapeFunctions::evaluate(b.particles(), x, false).expect("ok");
        let mut a = DMatrix::<f64>::zeros(n, n);
        for p in 0..n {
            for e in t.row(p) {
                a[(p, t.index[e] as usize)] = t.value[e];
            }
        }
        let rhs = DVector::from_iterator(n, x.iter().map(|&x| g(x)));
        let sol = a
            .lu()
            .solve(&rhs)
            .expect("shape table at the particles is invertible");
        sol.iter().cloned().collect()
    }

    fn energy(b: &RkpmBar<LinearElastic1d>, s: &ContinuumState, dt: f64) -> f64 {
        b.kinetic_energy(&velocity_at_n(s, dt)).expect("ok") + b.strain_energy(&s.d).expect("ok")
    }

    #[test]
    fn elastic_wave_conserves_energy() {
        let h = 0.1;
        let b = bar(-30.0, 30.0, h, 2.0, 4, &[], 4, 1.0, 1.0);
        let dt = 0.5 * b.stable_dt();
        let d0 = fit(&b, pulse);
        let n = b.len();
        let mut s = ContinuumState::start(&b, d0, &vec![0.0; n], dt, &[]).expect("ok");
        let mut energies = Vec::with_capacity(2001);
        // Shadow energy of linear central difference, exactly conserved:
        // E_{n+½} = ½ v_{n+½}ᵀ M v_{n+½} + ½ d_nᵀ K d_{n+1}, with K d_{n+1} = −M a_{n+1}.
        let m = b.lumped_mass().to_vec();
        let mut shadow: Vec<f64> = Vec::new();
        let mut d_prev = vec![0.0; n];
        for it in 0..2000 {
            accelerations(&b, &s.d, &[], &mut s.a).expect("ok");
            if it > 0 {
                let kin: f64 = 0.5
                    * (0..n)
                        .map(|i| m[i] * s.v_half[i] * s.v_half[i])
                        .sum::<f64>();
                let pot: f64 = -0.5 * (0..n).map(|i| d_prev[i] * m[i] * s.a[i]).sum::<f64>();
                shadow.push(kin + pot);
            }
            energies.push(energy(&b, &s, dt));
            d_prev.copy_from_slice(&s.d);
            advance(&mut s, dt);
        }
        accelerations(&b, &s.d, &[], &mut s.a).expect("ok");
        energies.push(energy(&b, &s, dt));
        let e0 = energies[0];
        let max_dev = energies.iter().map(|e| (e - e0).abs()).fold(0.0, f64::max) / e0;
        let w = 200;
        let first: f64 = energies[..w].iter().sum::<f64>() / w as f64;
        let last: f64 = energies[energies.len() - w..].iter().sum::<f64>() / w as f64;
        let drift = (last - first).abs() / e0;
        println!("energy: E0 = {e0:.6e}, dt = {dt:.4e}, t_end = {:.2}, max |E−E0|/E0 = {max_dev:.2e}, drift (mean of last vs first {w} steps) = {drift:.2e}, final rel = {:.2e}",
            2000.0 * dt, (energies[2000] - e0) / e0);
        let sh0 = shadow[0];
        let shadow_dev = shadow.iter().map(|e| (e - sh0).abs()).fold(0.0, f64::max) / sh0;
        println!("shadow energy ½v_{{n+½}}ᵀMv_{{n+½}} + ½d_nᵀKd_{{n+1}}: max relative deviation {shadow_dev:.2e}");
        assert!(drift < 1e-4, "{drift}");
        assert!(max_dev < 5e-3, "{max_dev}");
        assert!(shadow_dev < 1e-10, "{shadow_dev}");
    }

    #[test]
    fn elastic_wave_converges_to_dalembert() {
        // Fixed evaluation quadrature, independent of the refinement level.
        let (x_min, x_max, t_end) = (-30.0, 30.0, 20.0);
        let eval_bps: Vec<f64> = (0..=1200).map(|i| x_min + i as f64 * 0.05).collect();
        let eval = GaussQuadrature::cells_1d(&eval_bps, 4, &[]).expect("ok");
        let exact: Vec<f64> = eval
            .points
            .iter()
            .map(|&x| 0.5 * (pulse(x - t_end) + pulse(x + t_end)))
            .collect();
        let norm: f64 = eval
            .weights
            .iter()
            .zip(&exact)
            .map(|(w, u)| w * u * u)
            .sum::<f64>()
            .sqrt();
        let mut errors = Vec::new();
        println!("    h      particles  steps     dt         L2 rel error   rate");
        for h in [0.2, 0.1, 0.05, 0.025] {
            let b = bar(x_min, x_max, h, 2.0, 4, &[], 4, 1.0, 1.0);
            assert_eq!(b.material().stress(1.0), 1.0);
            let steps = (t_end / (0.5 * b.stable_dt())).ceil() as usize;
            let dt = t_end / steps as f64;
            let d0 = fit(&b, pulse);
            let n = b.len();
            let mut s = ContinuumState::start(&b, d0, &vec![0.0; n], dt, &[]).expect("ok");
            for _ in 0..steps {
                step(&b, &mut s, dt, &[]).expect("ok");
            }
            let table = ShapeFunctions::evaluate(b.particles(), &eval.points, false).expect("ok");
            let u = b.displacement_at(&table, &s.d).expect("ok");
            let err: f64 = eval
                .weights
                .iter()
                .zip(u.iter().zip(&exact))
                .map(|(w, (a, e))| w * (a - e) * (a - e))
                .sum::<f64>()
                .sqrt()
                / norm;
            let rate = errors.last().map(|&p: &f64| (p / err).log2());
            println!(
                "    {h:<6} {n:<10} {steps:<9} {dt:.4e}  {err:.4e}     {}",
                rate.map_or("-".into(), |r| format!("{r:.3}"))
            );
            errors.push(err);
        }
        for w in errors.windows(2) {
            let rate = (w[0] / w[1]).log2();
            assert!(rate >= 1.8, "convergence rate {rate} < 1.8: {errors:?}");
        }
    }
}
