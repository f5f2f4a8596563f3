//! Linearisation of a pair potential about the lattice: spring constant, Cauchy–Born modulus,
//! chain dispersion and the velocity-Verlet stability limit.

use crate::error::{finite, positive};
use crate::potential::PairPotential;
use crate::Result;

/// Linearised spring constant `k = φ''(r0)` (energy/length²) about the distance `r0` (length):
/// the constant of the harmonic chain the THK kernel is built for.
pub fn linear_spring_constant<P: PairPotential + ?Sized>(potential: &P, r0: f64) -> f64 {
    potential.curvature(r0)
}

/// Cauchy–Born Young's modulus of the 1D nearest-neighbour chain with spacing `a` (length):
/// `E = φ''(a)·a` (energy/length, i.e. force — the 1D "stress" is a force).
pub fn cauchy_born_modulus_1d<P: PairPotential + ?Sized>(potential: &P, a: f64) -> f64 {
    potential.curvature(a) * a
}

/// Dispersion of the nearest-neighbour harmonic chain: `ω(q) = 2√(k/m) |sin(q/2)|` (1/time) for
/// the dimensionless wavenumber `q = κ a ∈ [−π, π]`, spring `k` (energy/length²), mass `m`.
pub fn chain_frequency(k: f64, mass: f64, q: f64) -> f64 {
    2.0 * (k / mass).sqrt() * (0.5 * q).sin().abs()
}

/// The frequency at which velocity Verlet with step `dt` (time) makes a harmonic mode of exact
/// frequency `omega` (1/time) oscillate: `sin(ω_h dt / 2) = ω dt / 2`. `None` when
/// `ω dt > 2` (unstable: the discrete solution grows).
pub fn verlet_frequency(omega: f64, dt: f64) -> Option<f64> {
    let s = 0.5 * omega * dt;
    (s <= 1.0).then(|| 2.0 * s.asin() / dt)
}

/// Stability limit of velocity Verlet for the nearest-neighbour chain with spring `k_eff`
/// (energy/length²) and mass `mass` (mass): `dt_max = 2/ω_max` with `ω_max = 2√(k/m)` (the
/// zone-boundary mode `q = π`), i.e. `dt_max = √(m/k)` (time). Use a fraction of it.
///
/// Errors: `k_eff` or `mass` not finite and positive.
pub fn stable_dt(k_eff: f64, mass: f64) -> Result<f64> {
    let k = positive("k_eff", finite("k_eff", k_eff)?)?;
    let m = positive("mass", mass)?;
    let omega_max = 2.0 * (k / m).sqrt();
    Ok(2.0 / omega_max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::potential::{Harmonic, LennardJones, PairPotential};

    #[test]
    fn spring_constant_and_modulus() {
        let lj = LennardJones::new(1.0, 1.0).expect("valid");
        let a = lj.equilibrium().expect("LJ has a minimum");
        let k = linear_spring_constant(&lj, a);
        assert!((k - 72.0 / 2f64.powf(1.0 / 3.0)).abs() < 1e-12 * k);
        assert!((cauchy_born_modulus_1d(&lj, a) - k * a).abs() < 1e-15 * k);
        let h = Harmonic::new(3.0, 1.0).expect("valid");
        assert_eq!(linear_spring_constant(&h, 1.7), 3.0);
    }

    #[test]
    fn stable_dt_is_sqrt_m_over_k() {
        let dt = stable_dt(4.0, 1.0).expect("valid");
        assert!((dt - 0.5).abs() < 1e-15);
        // at the limit the zone-boundary mode is marginal: ω_max dt / 2 = 1
        assert!(verlet_frequency(chain_frequency(4.0, 1.0, std::f64::consts::PI), dt).is_some());
        assert!(
            verlet_frequency(chain_frequency(4.0, 1.0, std::f64::consts::PI), dt * 1.0001)
                .is_none()
        );
        assert!(stable_dt(-1.0, 1.0).is_err());
        assert!(stable_dt(1.0, 0.0).is_err());
    }
}
