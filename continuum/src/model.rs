//! The 1D small-strain RKPM bar (total Lagrangian).

use crate::material::Material1d;
use crate::particles::ParticleSet;
use crate::quadrature::Quadrature;
use crate::shape::{ShapeError, ShapeFunctions};
use crate::table::ShapeTable;
use thiserror::Error;

/// Why a model could not be built or evaluated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// An input has the wrong spatial dimension.
    #[error("RKPM bar: {what} has dimension {dim}, expected 1")]
    Dimension {
        /// Which input.
        what: &'static str,
        /// Its dimension.
        dim: usize,
    },
    /// A parameter that must be positive and finite is not.
    #[error("RKPM bar: `{name}` must be positive and finite, got {value}")]
    NonPositive {
        /// Parameter name.
        name: &'static str,
        /// Offending value.
        value: f64,
    },
    /// Row-sum lumping gave a non-positive mass (mass quadrature does not cover the particle's support).
    #[error("RKPM bar: lumped mass of particle {particle} is {mass} (mass quadrature must cover the whole domain)")]
    NonPositiveMass {
        /// Particle index.
        particle: usize,
        /// Lumped mass (mass, scene units).
        mass: f64,
    },
    /// An array has the wrong length.
    #[error("RKPM bar: {what} has length {got}, expected {expected}")]
    Length {
        /// Which array.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// Shape functions failed at a quadrature point.
    #[error("RKPM bar: {0}")]
    Shape(#[from] ShapeError),
}

/// Outcome of the power iteration behind [`RkpmBar::stable_dt`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PowerIteration {
    /// Rayleigh-quotient estimate of ω²_max, the largest eigenvalue of M⁻¹K (1/time², scene units).
    pub omega_sq: f64,
    /// Iterations done.
    pub iterations: usize,
    /// Whether the relative change of the estimate fell below the tolerance.
    pub converged: bool,
}

/// 1D small-strain bar discretised with RKPM, total Lagrangian (Xu, Yu & Chen 2013).
///
/// Shape functions and their gradients are tabulated once in the reference configuration at the
/// stiffness quadrature points (which may exclude the MD overlap region) and the mass quadrature points
/// (the whole domain). With B_I(x) = ∂N_I/∂X:
///
/// ```text
///   ε_q   = Σ_J B_J(x_q) d_J
///   f_I   = −Σ_q w_q B_I(x_q) σ(ε_q)          (so that M a = f_int + f_ext)
///   m_I   = Σ_q w_q ρ N_I(x_q)                (row-sum lumped mass)
///   U     = Σ_q w_q W(ε_q),   T = ½ Σ_I m_I v_I²
/// ```
///
/// Summation order is fixed (quadrature points ascending, entries by particle index): results are
/// bit-identical run to run.
///
/// Quadrature advice (measured by the patch test in this module): use support factor 2 (the kernel
/// knots then fall on particles, so cells between particles see smooth integrands), Gauss order ≥ 4,
/// and split the cells within 2a of every end of the integration domain (bar ends, excluded-interval
/// ends) with [`crate::GaussQuadrature::refine_near`]: order 8 with 4 sub-cells passes the linear patch
/// test to ~1e-13, order 4 without refinement leaves a force imbalance of ~5e-5 Eβ near the ends.
#[derive(Debug, Clone)]
pub struct RkpmBar<M: Material1d> {
    particles: ParticleSet,
    stiffness: Quadrature,
    stiffness_table: ShapeTable,
    density: f64,
    material: M,
    mass: Vec<f64>,
}

impl<M: Material1d> RkpmBar<M> {
    /// Builds the bar: `stiffness` quadrature for the internal force (may exclude intervals), `mass`
    /// quadrature over the whole domain, `density` ρ (mass per length, scene units).
    pub fn new(
        particles: ParticleSet,
        stiffness: Quadrature,
        mass: &Quadrature,
        density: f64,
        material: M,
    ) -> Result<Self, ModelError> {
        for (what, dim) in [
            ("particle set", particles.dim),
            ("stiffness quadrature", stiffness.dim),
            ("mass quadrature", mass.dim),
        ] {
            if dim != 1 {
                return Err(ModelError::Dimension { what, dim });
            }
        }
        if !(density.is_finite() && density > 0.0) {
            return Err(ModelError::NonPositive {
                name: "density",
                value: density,
            });
        }
        for (what, q) in [
            ("stiffness quadrature weights", &stiffness),
            ("mass quadrature weights", mass),
        ] {
            if q.points.len() != q.weights.len() {
                return Err(ModelError::Length {
                    what,
                    expected: q.points.len(),
                    got: q.weights.len(),
                });
            }
        }
        let stiffness_table = ShapeFunctions::evaluate(&particles, &stiffness.points, true)?;
        let mass_table = ShapeFunctions::evaluate(&particles, &mass.points, false)?;
        let mut lumped = vec![0.0; particles.len()];
        for (q, &w) in mass.weights.iter().enumerate() {
            for e in mass_table.row(q) {
                lumped[mass_table.index[e] as usize] += w * density * mass_table.value[e];
            }
        }
        if let Some(particle) = lumped.iter().position(|&m| !m.is_finite() || m <= 0.0) {
            return Err(ModelError::NonPositiveMass {
                particle,
                mass: lumped[particle],
            });
        }
        Ok(Self {
            particles,
            stiffness,
            stiffness_table,
            density,
            material,
            mass: lumped,
        })
    }

    /// Number of particles (= degrees of freedom).
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// Whether the bar has no particles (never true for a built bar).
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// The particles (reference configuration).
    pub fn particles(&self) -> &ParticleSet {
        &self.particles
    }

    /// The stiffness quadrature.
    pub fn stiffness_quadrature(&self) -> &Quadrature {
        &self.stiffness
    }

    /// Shape values and gradients at the stiffness quadrature points.
    pub fn stiffness_table(&self) -> &ShapeTable {
        &self.stiffness_table
    }

    /// The material law.
    pub fn material(&self) -> &M {
        &self.material
    }

    /// Density ρ (mass per length, scene units).
    pub fn density(&self) -> f64 {
        self.density
    }

    /// Row-sum lumped masses m_I = Σ_q w_q ρ N_I(x_q) (mass, scene units).
    pub fn lumped_mass(&self) -> &[f64] {
        &self.mass
    }

    fn check(&self, what: &'static str, v: &[f64]) -> Result<(), ModelError> {
        if v.len() == self.len() {
            Ok(())
        } else {
            Err(ModelError::Length {
                what,
                expected: self.len(),
                got: v.len(),
            })
        }
    }

    #[inline]
    fn strain_q(&self, q: usize, d: &[f64]) -> f64 {
        let t = &self.stiffness_table;
        let mut eps = 0.0;
        for e in t.row(q) {
            eps += t.grad[e] * d[t.index[e] as usize];
        }
        eps
    }

    /// Strains ε_q = Σ_J ∂N_J/∂X(x_q) d_J at the stiffness quadrature points (dimensionless).
    pub fn quadrature_strains(&self, d: &[f64], out: &mut [f64]) -> Result<(), ModelError> {
        self.check("displacement", d)?;
        if out.len() != self.stiffness.len() {
            return Err(ModelError::Length {
                what: "strain output",
                expected: self.stiffness.len(),
                got: out.len(),
            });
        }
        for (q, o) in out.iter_mut().enumerate() {
            *o = self.strain_q(q, d);
        }
        Ok(())
    }

    /// Internal force f_I = −Σ_q w_q ∂N_I/∂X(x_q) σ(ε_q) (force, scene units) for displacement
    /// coefficients `d` (length); overwrites `out`. No allocation.
    pub fn internal_force(&self, d: &[f64], out: &mut [f64]) -> Result<(), ModelError> {
        self.check("displacement", d)?;
        self.check("force output", out)?;
        out.fill(0.0);
        let t = &self.stiffness_table;
        for (q, &w) in self.stiffness.weights.iter().enumerate() {
            let s = w * self.material.stress(self.strain_q(q, d));
            for e in t.row(q) {
                out[t.index[e] as usize] -= t.grad[e] * s;
            }
        }
        Ok(())
    }

    /// Linearised stiffness about `about`: `out = K v`, K = Σ_q w_q B_qᵀ C_t(ε_q) B_q (force per length).
    pub fn stiffness_apply(
        &self,
        about: &[f64],
        v: &[f64],
        out: &mut [f64],
    ) -> Result<(), ModelError> {
        self.check("linearisation state", about)?;
        self.check("direction", v)?;
        self.check("stiffness output", out)?;
        out.fill(0.0);
        let t = &self.stiffness_table;
        for (q, &w) in self.stiffness.weights.iter().enumerate() {
            let s = w * self.material.tangent(self.strain_q(q, about)) * self.strain_q(q, v);
            for e in t.row(q) {
                out[t.index[e] as usize] += t.grad[e] * s;
            }
        }
        Ok(())
    }

    /// Strain energy U = Σ_q w_q W(ε_q) (energy, scene units).
    pub fn strain_energy(&self, d: &[f64]) -> Result<f64, ModelError> {
        self.check("displacement", d)?;
        let mut u = 0.0;
        for (q, &w) in self.stiffness.weights.iter().enumerate() {
            u += w * self.material.energy_density(self.strain_q(q, d));
        }
        Ok(u)
    }

    /// Kinetic energy T = ½ Σ_I m_I v_I² with the lumped mass (energy, scene units).
    pub fn kinetic_energy(&self, v: &[f64]) -> Result<f64, ModelError> {
        self.check("velocity", v)?;
        Ok(0.5 * self.mass.iter().zip(v).map(|(m, v)| m * v * v).sum::<f64>())
    }

    /// Largest eigenvalue ω²_max of M⁻¹K(about) by power iteration.
    ///
    /// Iterates on the symmetric A = M^{-½} K M^{-½} (same spectrum as M⁻¹K): y ← A y / |A y|, with the
    /// Rayleigh quotient θ = yᵀAy / yᵀy as the estimate. Deterministic start v_I = (−1)^I (1 + I/(2n)),
    /// y = M^{½}v (near the highest, sawtooth mode; the ramp breaks mirror symmetry so the start is not
    /// orthogonal to the top mode). Stops when |θ_k − θ_{k−1}| ≤ 1e-6 θ_k, at most 100 000 iterations.
    /// θ never exceeds ω²_max (Rayleigh quotient), so the estimate approaches from below.
    pub fn max_frequency_squared(&self, about: &[f64]) -> Result<PowerIteration, ModelError> {
        self.check("linearisation state", about)?;
        let n = self.len();
        let sqm: Vec<f64> = self.mass.iter().map(|m| m.sqrt()).collect();
        let mut y: Vec<f64> = (0..n)
            .map(|i| {
                let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                sign * (1.0 + i as f64 / (2 * n) as f64) * sqm[i]
            })
            .collect();
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let ny = norm(&y);
        y.iter_mut().for_each(|v| *v /= ny);
        let mut v = vec![0.0; n];
        let mut kv = vec![0.0; n];
        let mut theta_old = f64::NAN;
        let mut out = PowerIteration {
            omega_sq: 0.0,
            iterations: 0,
            converged: false,
        };
        for it in 1..=100_000 {
            for i in 0..n {
                v[i] = y[i] / sqm[i];
            }
            self.stiffness_apply(about, &v, &mut kv)?;
            for i in 0..n {
                kv[i] /= sqm[i];
            }
            // y is unit: θ = yᵀ A y.
            let theta: f64 = y.iter().zip(&kv).map(|(a, b)| a * b).sum();
            out.omega_sq = theta;
            out.iterations = it;
            let nz = norm(&kv);
            if nz == 0.0 {
                out.converged = true;
                break;
            }
            for i in 0..n {
                y[i] = kv[i] / nz;
            }
            if (theta - theta_old).abs() <= 1e-6 * theta.abs() {
                out.converged = true;
                break;
            }
            theta_old = theta;
        }
        Ok(out)
    }

    /// Critical time step of explicit central difference, Δt_crit = 2/ω_max (time, scene units),
    /// with ω²_max from [`RkpmBar::max_frequency_squared`] linearised about the reference configuration
    /// (tangent at zero strain). Infinite if the bar has no stiffness.
    pub fn stable_dt(&self) -> f64 {
        let zero = vec![0.0; self.len()];
        match self.max_frequency_squared(&zero) {
            Ok(p) if p.omega_sq > 0.0 => 2.0 / p.omega_sq.sqrt(),
            _ => f64::INFINITY,
        }
    }

    /// Displacement u(x_p) = Σ_I N_I(x_p) d_I at the points of `table` (length).
    pub fn displacement_at(&self, table: &ShapeTable, d: &[f64]) -> Result<Vec<f64>, ModelError> {
        self.check("displacement", d)?;
        let mut out = vec![0.0; table.n_points()];
        table
            .interpolate(d, 1, &mut out)
            .ok_or(ModelError::Length {
                what: "shape table particle index",
                expected: self.len(),
                got: d.len(),
            })?;
        Ok(out)
    }

    /// Strain ε(x_p) = Σ_I ∂N_I/∂X(x_p) d_I at the points of `table` (needs gradients; dimensionless).
    pub fn strain_at(&self, table: &ShapeTable, d: &[f64]) -> Result<Vec<f64>, ModelError> {
        self.check("displacement", d)?;
        if table.dim != 1 || table.grad.len() != table.index.len() {
            return Err(ModelError::Length {
                what: "shape table gradients",
                expected: table.index.len(),
                got: table.grad.len(),
            });
        }
        let mut out = vec![0.0; table.n_points()];
        for (p, o) in out.iter_mut().enumerate() {
            for e in table.row(p) {
                let i = table.index[e] as usize;
                *o += table.grad[e]
                    * *d.get(i).ok_or(ModelError::Length {
                        what: "displacement",
                        expected: i + 1,
                        got: d.len(),
                    })?;
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::material::LinearElastic1d;
    use crate::quadrature::GaussQuadrature;
    use crate::testutil::Rng;
    use nalgebra::DMatrix;

    /// Bar on [x_min, x_max], particles every `h`, Gauss cells between particles.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn bar(
        x_min: f64,
        x_max: f64,
        h: f64,
        factor: f64,
        order: usize,
        exclude: &[(f64, f64)],
        refine: usize,
        youngs: f64,
        density: f64,
    ) -> RkpmBar<LinearElastic1d> {
        let p = ParticleSet::uniform_1d(x_min, x_max, h, factor).expect("valid particles");
        // Refine the cells within 2a of every end of the integration domain (see `refine_near`).
        let mut ends = vec![x_min, x_max];
        for &(lo, hi) in exclude {
            ends.extend([lo, hi]);
        }
        let bps = GaussQuadrature::refine_near(&p.x, &ends, 2.0 * factor * h, refine);
        let stiff = GaussQuadrature::cells_1d(&bps, order, exclude).expect("valid quadrature");
        let mass = GaussQuadrature::cells_1d(&p.x, order, &[]).expect("valid quadrature");
        RkpmBar::new(
            p,
            stiff,
            &mass,
            density,
            LinearElastic1d::new(youngs).expect("valid"),
        )
        .expect("valid bar")
    }

    /// (max strain error, |Σ f|, interior max |f|/(Eβ), max |f|/(Eβ) next to the excluded interval).
    fn patch(
        exclude: &[(f64, f64)],
        order: usize,
        factor: f64,
        refine: usize,
    ) -> (f64, f64, f64, f64) {
        let (e, alpha, beta) = (2.5, 0.3, 0.01);
        let b = bar(0.0, 4.0, 0.1, factor, order, exclude, refine, e, 1.0);
        let x = &b.particles().x;
        let d: Vec<f64> = x.iter().map(|x| alpha + beta * x).collect();
        let mut eps = vec![0.0; b.stiffness_quadrature().len()];
        b.quadrature_strains(&d, &mut eps).expect("ok");
        let strain_err = eps.iter().map(|s| (s - beta).abs()).fold(0.0, f64::max);
        let mut f = vec![0.0; b.len()];
        b.internal_force(&d, &mut f).expect("ok");
        let sum: f64 = f.iter().sum();
        // Particles whose support reaches a bar end or an excluded interval's end carry boundary traction.
        let mut ends = vec![0.0, 4.0];
        for &(lo, hi) in exclude {
            ends.extend([lo, hi]);
        }
        let mut interior_max = 0.0f64;
        let mut excluded_end_max = 0.0f64;
        for (i, &xi) in x.iter().enumerate() {
            let a = b.particles().support[i];
            let near = ends.iter().any(|&xe| (xi - xe).abs() < a);
            let inside = exclude.iter().any(|&(lo, hi)| xi > lo && xi < hi);
            if !near && !inside {
                interior_max = interior_max.max(f[i].abs());
            }
            if ends[2..].iter().any(|&xe| (xi - xe).abs() < a) {
                excluded_end_max = excluded_end_max.max(f[i].abs());
            }
        }
        (
            strain_err,
            sum.abs(),
            interior_max / (e * beta),
            excluded_end_max / (e * beta),
        )
    }

    #[test]
    fn linear_patch_test() {
        for (exclude, label) in [
            (&[][..], "no exclusion"),
            (&[(1.5, 2.5)][..], "excluded (1.5, 2.5)"),
        ] {
            for factor in [1.5, 2.0] {
                for order in [2, 4, 8] {
                    for refine in [1, 4] {
                        let (se, sum, interior, _) = patch(exclude, order, factor, refine);
                        println!("patch {label}, support {factor}h, order {order}, end cells split {refine}: strain err {se:.2e}, |Σf| {sum:.2e}, interior |f|/(Eβ) {interior:.2e}");
                    }
                }
            }
            // Without refinement the Gauss error near the ends shows (the test can fail) ...
            assert!(patch(exclude, 4, 2.0, 1).2 > 1e-8);
            // ... with it the patch test passes to round-off.
            let (se, sum, interior, at_excluded_ends) = patch(exclude, 8, 2.0, 4);
            if !exclude.is_empty() {
                // The excluded interval's ends carry traction (MD supplies the force inside).
                println!(
                    "patch {label}: max |f|/(Eβ) next to the excluded ends {at_excluded_ends:.3e}"
                );
                assert!(at_excluded_ends > 0.1, "{at_excluded_ends}");
            }
            assert!(se < 1e-12, "strain {se}");
            assert!(sum < 1e-12, "sum {sum}");
            assert!(interior < 1e-10, "interior {interior}");
        }
    }

    #[test]
    fn lumped_mass_sums_to_rho_l() {
        for (h, factor) in [(0.1, 2.0), (0.05, 1.5), (0.2, 2.7)] {
            let b = bar(-1.0, 3.0, h, factor, 4, &[(1.0, 2.0)], 1, 1.0, 2.5);
            let total: f64 = b.lumped_mass().iter().sum();
            println!(
                "lumped mass h={h} factor={factor}: Σm = {total:.15}, ρL = 10, min m = {:.3e}",
                b.lumped_mass()
                    .iter()
                    .cloned()
                    .fold(f64::INFINITY, f64::min)
            );
            assert!((total - 10.0).abs() < 1e-12, "{total}");
        }
    }

    /// Dense ω²_max of M⁻¹K: eigenvalues of M^{-½} K M^{-½}, K assembled column by column.
    fn dense_omega_sq(b: &RkpmBar<LinearElastic1d>) -> f64 {
        let n = b.len();
        let zero = vec![0.0; n];
        let sqm: Vec<f64> = b.lumped_mass().iter().map(|m| m.sqrt()).collect();
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut e = vec![0.0; n];
        let mut col = vec![0.0; n];
        for j in 0..n {
            e.fill(0.0);
            e[j] = 1.0;
            b.stiffness_apply(&zero, &e, &mut col).expect("ok");
            for i in 0..n {
                a[(i, j)] = col[i] / (sqm[i] * sqm[j]);
            }
        }
        let sym = (&a + a.transpose()) * 0.5;
        sym.symmetric_eigenvalues()
            .iter()
            .cloned()
            .fold(f64::NEG_INFINITY, f64::max)
    }

    #[test]
    fn stable_dt_matches_dense_eigenvalue() {
        for (n_cells, factor) in [(40usize, 2.0), (41, 2.0), (60, 1.5)] {
            let h = 0.1;
            let b = bar(0.0, n_cells as f64 * h, h, factor, 4, &[], 4, 2.0, 1.5);
            let zero = vec![0.0; b.len()];
            let p = b.max_frequency_squared(&zero).expect("ok");
            let dense = dense_omega_sq(&b);
            let rel = (p.omega_sq - dense).abs() / dense;
            println!("stable_dt n={} factor={factor}: power {:.10e} ({} it, converged {}), dense {dense:.10e}, rel {rel:.2e}, dt = {:.6e} (h/c = {:.6e})",
                b.len(), p.omega_sq, p.iterations, p.converged, b.stable_dt(), h / (2.0f64 / 1.5).sqrt());
            assert!(p.converged && rel < 1e-4, "{rel}");
            assert!(p.omega_sq <= dense * (1.0 + 1e-12));
        }
    }

    /// Runs `steps` central-difference steps from a random start; returns max |d| / initial max |d|.
    fn growth(b: &RkpmBar<LinearElastic1d>, dt: f64, steps: usize) -> f64 {
        let mut rng = Rng::new(7);
        let d0: Vec<f64> = (0..b.len()).map(|_| rng.range(-1.0, 1.0)).collect();
        let amp0 = d0.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let n = b.len();
        let mut s =
            crate::integrate::ContinuumState::start(b, d0, &vec![0.0; n], dt, &[]).expect("ok");
        let mut amp = 0.0f64;
        for _ in 0..steps {
            crate::integrate::step(b, &mut s, dt, &[]).expect("ok");
            let m = s.d.iter().map(|v| v.abs()).fold(0.0, f64::max);
            if !m.is_finite() {
                return f64::INFINITY;
            }
            amp = amp.max(m);
        }
        amp / amp0
    }

    #[test]
    fn stable_dt_is_the_empirical_stability_boundary() {
        let b = bar(0.0, 4.0, 0.1, 2.0, 4, &[], 4, 1.0, 1.0);
        let dt = b.stable_dt();
        let below = growth(&b, 0.98 * dt, 2000);
        let above = growth(&b, 1.05 * dt, 2000);
        println!("random start, 2000 steps: growth at 0.98 dt_crit = {below:.3e}, at 1.05 dt_crit = {above:.3e}");
        assert!(below < 20.0, "{below}");
        assert!(above > 1e6, "{above}");
    }

    #[test]
    fn bad_model_inputs_are_typed_errors() {
        let p = ParticleSet::uniform_1d(0.0, 1.0, 0.1, 2.0).expect("valid");
        let q = GaussQuadrature::cells_1d(&p.x, 2, &[]).expect("valid");
        let mat = LinearElastic1d::new(1.0).expect("valid");
        assert!(matches!(
            RkpmBar::new(p.clone(), q.clone(), &q, -1.0, mat),
            Err(ModelError::NonPositive {
                name: "density",
                ..
            })
        ));
        // A mass quadrature that misses part of the bar leaves end particles without mass.
        let half = GaussQuadrature::cells_1d(&[0.5, 1.0], 2, &[]).expect("valid");
        assert!(matches!(
            RkpmBar::new(p.clone(), q.clone(), &half, 1.0, mat),
            Err(ModelError::NonPositiveMass { .. })
        ));
        let b = RkpmBar::new(
            p,
            q,
            &GaussQuadrature::cells_1d(&[0.0, 1.0], 8, &[]).expect("valid"),
            1.0,
            mat,
        )
        .expect("valid");
        let mut f = vec![0.0; 3];
        assert!(matches!(
            b.internal_force(&[0.0; 11], &mut f),
            Err(ModelError::Length { .. })
        ));
        // Deterministic: repeated evaluation is bit-identical.
        let d: Vec<f64> = (0..11).map(|i| ((i * 7) % 5) as f64 * 0.01).collect();
        let (mut f1, mut f2) = (vec![0.0; 11], vec![0.0; 11]);
        b.internal_force(&d, &mut f1).expect("ok");
        b.internal_force(&d, &mut f2).expect("ok");
        assert_eq!(
            f1.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            f2.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }
}
