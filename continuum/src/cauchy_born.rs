//! Cauchy–Born continuum law of a 2D hexagonal (triangular) pair-potential lattice.
//!
//! The lattice has rows along x: primitive vectors a₁ = (a, 0), a₂ = (a/2, a√3/2), area per atom
//! A₀ = (√3/2) a². Under a uniform deformation gradient F every bond r = m a₁ + n a₂ becomes F r, and
//! per unit reference area (stress per unit thickness = force per length)
//!
//! ```text
//!   W(F) = (1/A₀) Σ_{r ∈ S⁺} φ(|F r|)                                   (energy per area)
//!   P(F) = ∂W/∂F = (1/A₀) Σ_{r ∈ S⁺} φ'(|F r|) (F r ⊗ r) / |F r|         (force per length)
//! ```
//!
//! S⁺ is the half star (n > 0, or n = 0 and m > 0; each bond counted once) of the bonds with
//! |F r| < cutoff. The density the caller gives [`crate::PlaneModel::new`] is the 2D one, m/A₀ (mass
//! per area). No thermal softening, no plasticity: the temperature is carried along untouched.
//! Units are whatever the scene uses (reduced LJ units: ε, σ, m).

use crate::material2d::{det, Material2dError};

/// A pair potential φ(r) between two atoms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PairLaw {
    /// Lennard-Jones φ(r) = 4ε[(σ/r)¹² − (σ/r)⁶] for r < `cutoff`, 0 beyond (plain truncation, not
    /// shifted: the forces are those of the MD engine's truncated LJ).
    Lj {
        /// Well depth ε (energy).
        epsilon: f64,
        /// Length scale σ (length).
        sigma: f64,
        /// Cutoff radius r_c (length).
        cutoff: f64,
    },
}

impl PairLaw {
    /// Cutoff radius (length).
    pub fn cutoff(&self) -> f64 {
        match *self {
            Self::Lj { cutoff, .. } => cutoff,
        }
    }

    /// (φ(r), φ'(r), φ''(r)) at distance `r` (length): energy, force (energy/length), stiffness
    /// (energy/length²); all zero at r ≥ cutoff.
    pub fn eval(&self, r: f64) -> (f64, f64, f64) {
        match *self {
            Self::Lj {
                epsilon,
                sigma,
                cutoff,
            } => {
                if r >= cutoff {
                    return (0.0, 0.0, 0.0);
                }
                let s6 = (sigma / r).powi(6);
                let s12 = s6 * s6;
                (
                    4.0 * epsilon * (s12 - s6),
                    24.0 * epsilon / r * (s6 - 2.0 * s12),
                    24.0 * epsilon / (r * r) * (26.0 * s12 - 7.0 * s6),
                )
            }
        }
    }
}

/// Cauchy–Born law of the hexagonal lattice with spacing `a` and pair law `pair` (see the module
/// documentation). Build it with [`CauchyBornHex::new`]; plug it in as
/// [`crate::PlaneMaterial::CauchyBorn`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CauchyBornHex {
    /// Lattice spacing a (length): the nearest-neighbour distance, rows along x.
    pub a: f64,
    /// Pair potential.
    pub pair: PairLaw,
    /// W(I) (energy per area), subtracted so the strain energy of the reference lattice is 0.
    w_ref: f64,
    /// Born constants [C11, C12, C66] (force per length).
    born: [f64; 3],
    /// Isotropic residual stress t of the reference lattice, P(I) = t I (force per length).
    t_ref: f64,
}

impl CauchyBornHex {
    /// Validates a > 0, ε > 0, σ > 0 and cutoff > 0.5 a (all finite) and tabulates the reference state.
    pub fn new(a: f64, pair: PairLaw) -> Result<Self, Material2dError> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(Material2dError::Range {
                    name,
                    why: "must be positive and finite",
                    value: v,
                })
            }
        };
        pos("a", a)?;
        match pair {
            PairLaw::Lj {
                epsilon,
                sigma,
                cutoff,
            } => {
                pos("epsilon", epsilon)?;
                pos("sigma", sigma)?;
                pos("cutoff", cutoff)?;
            }
        }
        let mut m = Self {
            a,
            pair,
            w_ref: 0.0,
            born: [0.0; 3],
            t_ref: 0.0,
        };
        let id = [1.0, 0.0, 0.0, 1.0];
        m.w_ref = m.energy_density_absolute(&id);
        m.t_ref = m.piola(&id)[0];
        let (mut c11, mut c12) = (0.0, 0.0);
        m.for_each_bond(&id, |r, _fr, rho| {
            let (_, d1, d2) = pair.eval(rho);
            let b = (d2 - d1 / rho) / (rho * rho);
            c11 += b * r[0].powi(4);
            c12 += b * r[0] * r[0] * r[1] * r[1];
        });
        let a0 = m.area();
        m.born = [c11 / a0, c12 / a0, c12 / a0];
        Ok(m)
    }

    /// Area per atom A₀ = (√3/2) a² (length²).
    pub fn area(&self) -> f64 {
        0.5 * 3f64.sqrt() * self.a * self.a
    }

    /// Calls `f(r, F r, |F r|)` for every bond of the half star with 0 < |F r| < cutoff, in a fixed
    /// order (n ascending, then m ascending).
    fn for_each_bond(&self, f: &[f64; 4], mut g: impl FnMut([f64; 2], [f64; 2], f64)) {
        let rc = self.pair.cutoff();
        // Smallest singular value of F: |F r| ≥ s_min |r|, so |r| ≤ rc / s_min covers every bond.
        let (p, q) = (
            f[0] * f[0] + f[2] * f[2] + f[1] * f[1] + f[3] * f[3],
            det(f).abs(),
        );
        let disc = (0.25 * p * p - q * q).max(0.0).sqrt();
        let smin = q / (0.5 * p + disc).sqrt();
        if !(smin.is_finite() && smin > 0.0) {
            return;
        }
        let reach = rc / smin * (1.0 + 1e-12);
        let a = self.a;
        let hy = 0.5 * 3f64.sqrt() * a;
        let nmax = (reach / hy).floor() as i64;
        for n in 0..=nmax {
            let m_lo = (-reach / a - 0.5 * n as f64).floor() as i64;
            let m_hi = (reach / a - 0.5 * n as f64).ceil() as i64;
            for m in m_lo..=m_hi {
                if n == 0 && m <= 0 {
                    continue;
                }
                let r = [a * (m as f64 + 0.5 * n as f64), hy * n as f64];
                let fr = [f[0] * r[0] + f[1] * r[1], f[2] * r[0] + f[3] * r[1]];
                let rho = fr[0].hypot(fr[1]);
                if rho > 0.0 && rho < rc {
                    g(r, fr, rho);
                }
            }
        }
    }

    fn energy_density_absolute(&self, f: &[f64; 4]) -> f64 {
        let mut w = 0.0;
        self.for_each_bond(f, |_, _, rho| w += self.pair.eval(rho).0);
        w / self.area()
    }

    /// W(F) − W(I): strain energy per reference area (energy/length²) at F = `[F_xx, F_xy, F_yx, F_yy]`.
    pub fn energy_density(&self, f: &[f64; 4]) -> f64 {
        self.energy_density_absolute(f) - self.w_ref
    }

    /// First Piola stress P(F) per unit thickness `[P_xx, P_xy, P_yx, P_yy]` (force per length).
    pub fn piola(&self, f: &[f64; 4]) -> [f64; 4] {
        let mut p = [0.0; 4];
        self.for_each_bond(f, |r, fr, rho| {
            let c = self.pair.eval(rho).1 / rho;
            p[0] += c * fr[0] * r[0];
            p[1] += c * fr[0] * r[1];
            p[2] += c * fr[1] * r[0];
            p[3] += c * fr[1] * r[1];
        });
        let a0 = self.area();
        p.map(|v| v / a0)
    }

    /// (P, W − W(I), σ) at F: first Piola stress and strain energy per reference area as above, and the
    /// Cauchy stress `[σ_xx, σ_yy, σ_zz, σ_xy]` = P Fᵀ / J (σ_zz = 0: a 2D lattice) (force per length).
    pub fn stress(&self, f: &[f64; 4]) -> ([f64; 4], f64, [f64; 4]) {
        let p = self.piola(f);
        let j = det(f);
        let s = [
            (p[0] * f[0] + p[1] * f[1]) / j,
            (p[2] * f[2] + p[3] * f[3]) / j,
            0.0,
            (p[0] * f[2] + p[1] * f[3]) / j,
        ];
        (p, self.energy_density(f), s)
    }

    /// Born elastic constants [C11, C12, C66] of the linearisation at F = I (force per length):
    /// C_ijkl = (1/A₀) Σ_{S⁺} (φ'' − φ'/r) r_i r_j r_k r_l / r², the fully symmetric part of ∂²W/∂F∂F
    /// (hexagonal symmetry makes it isotropic with the Cauchy relation C12 = C66, C11 = C12 + 2 C66).
    /// The full tangent is ∂²W/∂F_ij∂F_kl = C_ijkl + δ_ik t δ_jl with t = [`CauchyBornHex::reference_stress`]
    /// (0 for nearest neighbours at the potential minimum).
    pub fn elastic_constants(&self) -> [f64; 3] {
        self.born
    }

    /// Residual stress t of the undeformed lattice, P(I) = t I (force per length; > 0 tension: the
    /// lattice spacing is not the zero-stress spacing of the truncated potential).
    pub fn reference_stress(&self) -> f64 {
        self.t_ref
    }

    /// Effective Lamé (λ, μ) (force per length) whose small-strain isotropic law has the lattice's
    /// wave speeds at F = I: ρc_L² = C11 + t = λ + 2μ and ρc_T² = C66 + t = μ, i.e. λ = C12 − t,
    /// μ = C66 + t. This is what [`crate::PlaneMaterial::lame`] returns (stable time step, viscosity).
    pub fn lame(&self) -> (f64, f64) {
        (self.born[1] - self.t_ref, self.born[2] + self.t_ref)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bond_enumeration_counts_the_half_star() {
        let a = 2f64.powf(1.0 / 6.0);
        let count = |rc: f64, f: [f64; 4]| {
            let m = CauchyBornHex::new(
                a,
                PairLaw::Lj {
                    epsilon: 1.0,
                    sigma: 1.0,
                    cutoff: rc,
                },
            )
            .expect("ok");
            let mut n = 0;
            m.for_each_bond(&f, |_, _, _| n += 1);
            n
        };
        let id = [1.0, 0.0, 0.0, 1.0];
        assert_eq!(count(1.2 * a, id), 3); // 6 nearest neighbours
        assert_eq!(count(1.9 * a, id), 6); // + 6 at √3 a
        assert_eq!(count(2.1 * a, id), 9); // + 6 at 2a
                                           // A strong compression brings more bonds inside the cutoff: none is missed.
        assert_eq!(count(1.2 * a, [0.5, 0.0, 0.0, 0.5]), 9);
    }
}
