//! One-dimensional constitutive laws.

use thiserror::Error;

/// Invalid material parameter.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MaterialError {
    /// A parameter that must be positive and finite is not.
    #[error("material: `{name}` must be positive and finite, got {value}")]
    NonPositive {
        /// Parameter name.
        name: &'static str,
        /// Offending value.
        value: f64,
    },
}

/// A 1D (uniaxial, small-strain) stress–strain law.
///
/// In a bar whose density is a mass per length, "stress" here is the axial force (stress × cross
/// section) and the energy density is per length; for a unit cross section both coincide with the
/// continuum quantities.
pub trait Material1d: Send + Sync {
    /// σ(ε): axial stress (force per area, or force for a bar; scene units) at strain ε (dimensionless).
    fn stress(&self, strain: f64) -> f64;
    /// W(ε) with σ = dW/dε: strain-energy density (energy per volume, or per length for a bar).
    fn energy_density(&self, strain: f64) -> f64;
    /// Tangent modulus dσ/dε (same unit as the stress).
    fn tangent(&self, strain: f64) -> f64;
}

/// Linear elasticity, σ = E ε, W = ½ E ε².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearElastic1d {
    /// Young's modulus E (force per area in the scene's unit system; for a bar with mass per length,
    /// the axial stiffness E·A, a force).
    pub youngs: f64,
}

impl LinearElastic1d {
    /// Validated constructor: `youngs` > 0 and finite.
    pub fn new(youngs: f64) -> Result<Self, MaterialError> {
        if youngs.is_finite() && youngs > 0.0 {
            Ok(Self { youngs })
        } else {
            Err(MaterialError::NonPositive {
                name: "youngs",
                value: youngs,
            })
        }
    }
}

impl Material1d for LinearElastic1d {
    fn stress(&self, strain: f64) -> f64 {
        self.youngs * strain
    }
    fn energy_density(&self, strain: f64) -> f64 {
        0.5 * self.youngs * strain * strain
    }
    fn tangent(&self, _strain: f64) -> f64 {
        self.youngs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stress_is_derivative_of_energy() {
        let m = LinearElastic1d::new(3.0).expect("valid");
        let (e, h) = (0.01, 1e-6);
        let fd = (m.energy_density(e + h) - m.energy_density(e - h)) / (2.0 * h);
        assert!((fd - m.stress(e)).abs() < 1e-9);
        assert!(LinearElastic1d::new(0.0).is_err());
        assert!(LinearElastic1d::new(f64::NAN).is_err());
    }
}
