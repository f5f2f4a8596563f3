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
