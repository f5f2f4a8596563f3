//! Pair potentials φ(r) as small parameter types behind [`PairPotential`].
//!
//! Each type holds parameters only (from the scene, validated by `new`/`validate`); the bond and
//! neighbour loops call [`PairPotential::energy_force`] (or the force-only
//! [`PairPotential::force`] when energy was not asked for).

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive};
use crate::Result;

/// A central pair potential φ(r) of the distance `r` (length); energies in energy units.
pub trait PairPotential {
    /// `(φ(r), −dφ/dr)` (energy, energy/length). A positive second value is repulsive.
    fn energy_force(&self, r: f64) -> (f64, f64);

    /// `−dφ/dr` (energy/length) alone; the default calls [`PairPotential::energy_force`].
    fn force(&self, r: f64) -> f64 {
        self.energy_force(r).1
    }

    /// `φ''(r)` (energy/length²): the linearised spring constant at `r`.
    fn curvature(&self, r: f64) -> f64;

    /// The distance where `φ'(r) = 0` (length), if the potential has one.
    fn equilibrium(&self) -> Option<f64>;

    /// Check the parameters; the error names the offending one.
    fn validate(&self) -> Result<()>;
}

/// Harmonic spring `φ(r) = ½ k (r − r0)²`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Harmonic {
    /// Spring constant `k` (energy/length²), > 0.
    pub k: f64,
    /// Rest length `r0` (length), ≥ 0.
    pub r0: f64,
}

impl Harmonic {
    /// A validated harmonic spring.
    pub fn new(k: f64, r0: f64) -> Result<Self> {
        let p = Harmonic { k, r0 };
        p.validate()?;
        Ok(p)
    }
}

impl PairPotential for Harmonic {
    fn energy_force(&self, r: f64) -> (f64, f64) {
        let dr = r - self.r0;
        (0.5 * self.k * dr * dr, -self.k * dr)
    }

    fn force(&self, r: f64) -> f64 {
        -self.k * (r - self.r0)
    }

    fn curvature(&self, _r: f64) -> f64 {
        self.k
    }

    fn equilibrium(&self) -> Option<f64> {
        Some(self.r0)
    }

    fn validate(&self) -> Result<()> {
        positive("harmonic.k", self.k)?;
        non_negative("harmonic.r0", self.r0)?;
        Ok(())
    }
}

/// Lennard-Jones 12-6, `φ(r) = 4ε[(σ/r)¹² − (σ/r)⁶]`, minimum `−ε` at `r0 = 2^{1/6} σ`.
/// No cutoff here (bonded use); the neighbour-list form with a cutoff comes later.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LennardJones {
    /// Well depth ε (energy), > 0.
    pub epsilon: f64,
    /// Zero-crossing distance σ (length), > 0.
    pub sigma: f64,
}

impl LennardJones {
    /// A validated Lennard-Jones potential.
    pub fn new(epsilon: f64, sigma: f64) -> Result<Self> {
        let p = LennardJones { epsilon, sigma };
        p.validate()?;
        Ok(p)
    }
}

impl PairPotential for LennardJones {
    /// `φ = 4ε(s¹² − s⁶)`, `−φ' = 24ε(2s¹² − s⁶)/r` with `s = σ/r`.
    fn energy_force(&self, r: f64) -> (f64, f64) {
        let s2 = (self.sigma / r).powi(2);
        let s6 = s2 * s2 * s2;
        let s12 = s6 * s6;
        (
            4.0 * self.epsilon * (s12 - s6),
            24.0 * self.epsilon * (2.0 * s12 - s6) / r,
        )
    }

    fn force(&self, r: f64) -> f64 {
        let s2 = (self.sigma / r).powi(2);
        let s6 = s2 * s2 * s2;
        24.0 * self.epsilon * (2.0 * s6 * s6 - s6) / r
    }

    /// `φ'' = 4ε(156 s¹² − 42 s⁶)/r²`; at `r0`: `72 ε / (2^{1/3} σ²)`.
    fn curvature(&self, r: f64) -> f64 {
        let s2 = (self.sigma / r).powi(2);
        let s6 = s2 * s2 * s2;
        4.0 * self.epsilon * (156.0 * s6 * s6 - 42.0 * s6) / (r * r)
    }

    fn equilibrium(&self) -> Option<f64> {
        Some(2f64.powf(1.0 / 6.0) * self.sigma)
    }

    fn validate(&self) -> Result<()> {
        positive("lennard_jones.epsilon", self.epsilon)?;
        positive("lennard_jones.sigma", self.sigma)?;
        Ok(())
    }
}

/// Morse, `φ(r) = D0[e^{−2α(r−r0)} − 2e^{−α(r−r0)}]`, minimum `−D0` at `r0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Morse {
    /// Well depth D0 (energy), > 0.
    pub d0: f64,
    /// Inverse width α (1/length), > 0.
    pub alpha: f64,
    /// Equilibrium distance r0 (length), > 0.
    pub r0: f64,
}

impl Morse {
    /// A validated Morse potential.
    pub fn new(d0: f64, alpha: f64, r0: f64) -> Result<Self> {
        let p = Morse { d0, alpha, r0 };
        p.validate()?;
        Ok(p)
    }
}

impl PairPotential for Morse {
    /// With `e = e^{−α(r−r0)}`: `φ = D0(e² − 2e)`, `−φ' = 2αD0(e² − e)`.
    fn energy_force(&self, r: f64) -> (f64, f64) {
        let e = (-self.alpha * (r - self.r0)).exp();
        (
            self.d0 * (e * e - 2.0 * e),
            2.0 * self.alpha * self.d0 * (e * e - e),
        )
    }

    /// `φ'' = 2α²D0(2e² − e)`; at `r0`: `2α²D0`.
    fn curvature(&self, r: f64) -> f64 {
        let e = (-self.alpha * (r - self.r0)).exp();
        2.0 * self.alpha * self.alpha * self.d0 * (2.0 * e * e - e)
    }

    fn equilibrium(&self) -> Option<f64> {
        Some(self.r0)
    }

    fn validate(&self) -> Result<()> {
        positive("morse.d0", self.d0)?;
        positive("morse.alpha", self.alpha)?;
        positive("morse.r0", self.r0)?;
        Ok(())
    }
}

/// Any of the pair potentials, as a scene selects it (`style = "harmonic"`, …).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "style", rename_all = "snake_case")]
pub enum PairStyle {
    /// [`Harmonic`].
    Harmonic(Harmonic),
    /// [`LennardJones`].
    LennardJones(LennardJones),
    /// [`Morse`].
    Morse(Morse),
}

impl PairPotential for PairStyle {
    fn energy_force(&self, r: f64) -> (f64, f64) {
        match self {
            PairStyle::Harmonic(p) => p.energy_force(r),
            PairStyle::LennardJones(p) => p.energy_force(r),
            PairStyle::Morse(p) => p.energy_force(r),
        }
    }

    fn force(&self, r: f64) -> f64 {
        match self {
            PairStyle::Harmonic(p) => p.force(r),
            PairStyle::LennardJones(p) => p.force(r),
            PairStyle::Morse(p) => p.force(r),
        }
    }

    fn curvature(&self, r: f64) -> f64 {
        match self {
            PairStyle::Harmonic(p) => p.curvature(r),
            PairStyle::LennardJones(p) => p.curvature(r),
            PairStyle::Morse(p) => p.curvature(r),
        }
    }

    fn equilibrium(&self) -> Option<f64> {
        match self {
            PairStyle::Harmonic(p) => p.equilibrium(),
            PairStyle::LennardJones(p) => p.equilibrium(),
            PairStyle::Morse(p) => p.equilibrium(),
        }
    }

    fn validate(&self) -> Result<()> {
        match self {
            PairStyle::Harmonic(p) => p.validate(),
            PairStyle::LennardJones(p) => p.validate(),
            PairStyle::Morse(p) => p.validate(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn styles() -> Vec<PairStyle> {
        vec![
            PairStyle::Harmonic(Harmonic::new(2.0, 1.1).expect("valid")),
            PairStyle::LennardJones(LennardJones::new(0.7, 0.9).expect("valid")),
            PairStyle::Morse(Morse::new(0.5, 1.7, 1.2).expect("valid")),
        ]
    }

    /// −dφ/dr and φ'' against central differences of φ, over a range of distances.
    #[test]
    fn derivatives_match_finite_differences() {
        for p in styles() {
            let r0 = p.equilibrium().expect("has minimum");
            let scale = p.curvature(r0) * r0;
            for t in [0.9, 0.97, 1.0, 1.05, 1.3] {
                let r = t * r0;
                let h = 1e-5 * r0;
                let e = |r: f64| p.energy_force(r).0;
                let f = |r: f64| p.energy_force(r).1;
                let fd_force = -(e(r + h) - e(r - h)) / (2.0 * h);
                let fd_curv = -(f(r + h) - f(r - h)) / (2.0 * h);
                assert!(
                    (fd_force - f(r)).abs() <= 1e-8 * scale,
                    "{p:?} r={r}: force {} vs fd {fd_force}",
                    f(r)
                );
                assert!((p.force(r) - f(r)).abs() <= 1e-14 * scale, "{p:?}");
                assert!(
                    (fd_curv - p.curvature(r)).abs() <= 1e-7 * p.curvature(r0),
                    "{p:?} r={r}: curvature {} vs fd {fd_curv}",
                    p.curvature(r)
                );
            }
            // zero force at the equilibrium distance
            assert!(p.force(r0).abs() <= 1e-12 * scale, "{p:?}");
        }
    }

    #[test]
    fn closed_form_curvatures() {
        let lj = LennardJones::new(1.0, 1.0).expect("valid");
        let r0 = lj.equilibrium().expect("has minimum");
        let expect = 72.0 / 2f64.powf(1.0 / 3.0);
        assert!((lj.curvature(r0) - expect).abs() < 1e-12 * expect);
        assert!((lj.energy_force(r0).0 + 1.0).abs() < 1e-14);
        let m = Morse::new(0.5, 2.0, 1.0).expect("valid");
        assert!((m.curvature(1.0) - 2.0 * 4.0 * 0.5).abs() < 1e-14);
        assert!((m.energy_force(1.0).0 + 0.5).abs() < 1e-15);
    }

    #[test]
    fn invalid_parameters_are_named() {
        let cases: Vec<(crate::Result<()>, &str)> = vec![
            (Harmonic::new(0.0, 1.0).map(|_| ()), "harmonic.k"),
            (Harmonic::new(1.0, -1.0).map(|_| ()), "harmonic.r0"),
            (
                LennardJones::new(-1.0, 1.0).map(|_| ()),
                "lennard_jones.epsilon",
            ),
            (
                LennardJones::new(1.0, f64::NAN).map(|_| ()),
                "lennard_jones.sigma",
            ),
            (Morse::new(0.0, 1.0, 1.0).map(|_| ()), "morse.d0"),
            (Morse::new(1.0, -2.0, 1.0).map(|_| ()), "morse.alpha"),
            (Morse::new(1.0, 1.0, 0.0).map(|_| ()), "morse.r0"),
        ];
        for (res, name) in cases {
            let e = res.expect_err(name);
            assert!(e.to_string().contains(name), "{e} should name {name}");
        }
    }
}
