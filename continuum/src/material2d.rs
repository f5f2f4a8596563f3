//! Plane-strain constitutive laws at an integration point: linear elastic (small strain or
//! St. Venant–Kirchhoff) and J2 plasticity with Johnson–Cook flow stress, adiabatic heating and an
//! objective (Hughes–Winget / Jaumann) stress update.
//!
//! Tensor storage: F as `[F_xx, F_xy, F_yx, F_yy]` (F_ab = ∂x_a/∂X_b), the first Piola–Kirchhoff
//! stress P in the same order, the Cauchy stress as `[σ_xx, σ_yy, σ_zz, σ_xy]` (plane strain keeps σ_zz).

use thiserror::Error;

/// Invalid material parameter.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Material2dError {
    /// A parameter outside its range.
    #[error("material: `{name}` {why}, got {value}")]
    Range {
        /// Scene key.
        name: &'static str,
        /// The allowed range.
        why: &'static str,
        /// Value given.
        value: f64,
    },
    /// Melting temperature not above the reference temperature.
    #[error("material: `t_melt` ({t_melt} K) must be above `t_room` ({t_room} K)")]
    Melt {
        /// T_m (K).
        t_melt: f64,
        /// T_r (K).
        t_room: f64,
    },
}

fn positive(name: &'static str, v: f64) -> Result<f64, Material2dError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Material2dError::Range {
            name,
            why: "must be positive and finite",
            value: v,
        })
    }
}

fn non_negative(name: &'static str, v: f64) -> Result<f64, Material2dError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(Material2dError::Range {
            name,
            why: "must be non-negative and finite",
            value: v,
        })
    }
}

/// State of one integration point (per reference volume).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PointState {
    /// Deformation gradient at the last update `[F_xx, F_xy, F_yx, F_yy]` (dimensionless).
    pub f: [f64; 4],
    /// Cauchy stress `[σ_xx, σ_yy, σ_zz, σ_xy]` (stress, scene units), without bulk viscosity.
    pub sigma: [f64; 4],
    /// Equivalent plastic strain ε_p (dimensionless).
    pub eps_p: f64,
    /// Equivalent plastic strain rate of the last step (1/time).
    pub eps_p_rate: f64,
    /// Temperature T (K).
    pub temperature: f64,
    /// Stress work per reference volume ∫ P : dF (energy per volume): the strain energy for elastic
    /// laws, elastic + dissipated work for plastic ones.
    pub work: f64,
    /// Bulk-viscosity pressure q of the last step (stress; 0 when off or expanding).
    pub q_visc: f64,
}

impl PointState {
    /// Undeformed, stress free, at temperature `t0` (K).
    pub fn reference(t0: f64) -> Self {
        Self {
            f: [1.0, 0.0, 0.0, 1.0],
            sigma: [0.0; 4],
            eps_p: 0.0,
            eps_p_rate: 0.0,
            temperature: t0,
            work: 0.0,
            q_visc: 0.0,
        }
    }

    /// von Mises equivalent stress √(3/2 s:s) of the Cauchy stress (stress).
    pub fn mises(&self) -> f64 {
        mises(&self.sigma)
    }
}

/// √(3/2 s:s) with s the deviator of `[σ_xx, σ_yy, σ_zz, σ_xy]`.
pub fn mises(s: &[f64; 4]) -> f64 {
    let p = (s[0] + s[1] + s[2]) / 3.0;
    let (a, b, c) = (s[0] - p, s[1] - p, s[2] - p);
    (1.5 * (a * a + b * b + c * c + 2.0 * s[3] * s[3])).sqrt()
}

/// det F of the in-plane part.
#[inline]
pub fn det(f: &[f64; 4]) -> f64 {
    f[0] * f[3] - f[1] * f[2]
}

/// P = J σ F⁻ᵀ (in-plane components) for Cauchy `s` and F `f`; `extra_p` adds −p_extra I to σ.
#[inline]
pub fn piola_from_cauchy(s: &[f64; 4], f: &[f64; 4], extra_p: f64) -> [f64; 4] {
    // J F⁻ᵀ = [[F_yy, −F_yx], [−F_xy, F_xx]]
    let (c00, c01, c10, c11) = (f[3], -f[2], -f[1], f[0]);
    let (sxx, syy, sxy) = (s[0] - extra_p, s[1] - extra_p, s[3]);
    [
        sxx * c00 + sxy * c10,
        sxx * c01 + sxy * c11,
        sxy * c00 + syy * c10,
        sxy * c01 + syy * c11,
    ]
}

/// Linear elasticity in plane strain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElasticPlane {
    /// Lamé λ (stress).
    pub lambda: f64,
    /// Shear modulus μ (stress).
    pub mu: f64,
    /// `false`: small strain, P = σ = λ tr ε I + 2μ ε with ε = sym(F − I). `true`: St. Venant–Kirchhoff,
    /// S = λ tr E I + 2μ E, E = ½(FᵀF − I), P = F S (objective, hyperelastic).
    pub finite: bool,
}

impl ElasticPlane {
    /// From Young's modulus E (stress) and Poisson's ratio ν (in [0, 0.5)).
    pub fn new(youngs: f64, poisson: f64, finite: bool) -> Result<Self, Material2dError> {
        positive("youngs", youngs)?;
        if !(poisson.is_finite() && (-1.0..0.5).contains(&poisson)) {
            return Err(Material2dError::Range {
                name: "poisson",
                why: "must be in (-1, 0.5)",
                value: poisson,
            });
        }
        Ok(Self {
            lambda: youngs * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson)),
            mu: youngs / (2.0 * (1.0 + poisson)),
            finite,
        })
    }

    /// (P, W, σ): first Piola–Kirchhoff stress, energy density, Cauchy stress at F.
    pub fn stress(&self, f: &[f64; 4]) -> ([f64; 4], f64, [f64; 4]) {
        let (l, m) = (self.lambda, self.mu);
        if !self.finite {
            let (exx, eyy, exy) = (f[0] - 1.0, f[3] - 1.0, 0.5 * (f[1] + f[2]));
            let tr = exx + eyy;
            let s = [
                l * tr + 2.0 * m * exx,
                l * tr + 2.0 * m * eyy,
                l * tr,
                2.0 * m * exy,
            ];
            let w = 0.5 * (s[0] * exx + s[1] * eyy + 2.0 * s[3] * exy);
            ([s[0], s[3], s[3], s[1]], w, s)
        } else {
            let exx = 0.5 * (f[0] * f[0] + f[2] * f[2] - 1.0);
            let eyy = 0.5 * (f[1] * f[1] + f[3] * f[3] - 1.0);
            let exy = 0.5 * (f[0] * f[1] + f[2] * f[3]);
            let tr = exx + eyy;
            let (sxx, syy, sxy) = (
                l * tr + 2.0 * m * exx,
                l * tr + 2.0 * m * eyy,
                2.0 * m * exy,
            );
            let p = [
                f[0] * sxx + f[1] * sxy,
                f[0] * sxy + f[1] * syy,
                f[2] * sxx + f[3] * sxy,
                f[2] * sxy + f[3] * syy,
            ];
            let w = 0.5 * l * tr * tr + m * (exx * exx + eyy * eyy + 2.0 * exy * exy);
            // σ = P Fᵀ / J; σ_zz = λ tr E / J (S_zz = λ tr E, F_zz = 1).
            let j = det(f);
            let s = [
                (p[0] * f[0] + p[1] * f[1]) / j,
                (p[2] * f[2] + p[3] * f[3]) / j,
                l * tr / j,
                (p[0] * f[2] + p[1] * f[3]) / j,
            ];
            (p, w, s)
        }
    }
}

/// Johnson–Cook flow stress and its thermal parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JohnsonCook {
    /// A: initial yield stress (stress).
    pub a: f64,
    /// B: hardening modulus (stress).
    pub b: f64,
    /// n: hardening exponent.
    pub n: f64,
    /// C: strain-rate coefficient.
    pub c: f64,
    /// ε̇₀: reference strain rate (1/time).
    pub eps0_rate: f64,
    /// m: thermal-softening exponent.
    pub m: f64,
    /// T_m: melting temperature (K).
    pub t_melt: f64,
    /// T_r: reference (room) temperature (K).
    pub t_room: f64,
}

impl JohnsonCook {
    /// Validates: A > 0, B ≥ 0, n > 0, C ≥ 0, ε̇₀ > 0, m > 0, T_m > T_r > 0.
    pub fn validated(self) -> Result<Self, Material2dError> {
        positive("a", self.a)?;
        non_negative("b", self.b)?;
        positive("n", self.n)?;
        non_negative("c", self.c)?;
        positive("eps0_rate", self.eps0_rate)?;
        positive("m", self.m)?;
        positive("t_room", self.t_room)?;
        if !(self.t_melt.is_finite() && self.t_melt > self.t_room) {
            return Err(Material2dError::Melt {
                t_melt: self.t_melt,
                t_room: self.t_room,
            });
        }
        Ok(self)
    }

    /// Homologous temperature T* = (T − T_r)/(T_m − T_r), clamped to [0, 1].
    pub fn homologous(&self, t: f64) -> f64 {
        ((t - self.t_room) / (self.t_melt - self.t_room)).clamp(0.0, 1.0)
    }

    /// σ_y = (A + B ε_pⁿ)(1 + C ln ε̇*)(1 − T*ᵐ), ε̇* = max(ε̇_p/ε̇₀, 1) (Johnson & Cook 1983); stress.
    pub fn flow_stress(&self, eps_p: f64, rate: f64, t: f64) -> f64 {
        let h = self.a + self.b * eps_p.max(0.0).powf(self.n);
        let r = 1.0 + self.c * (rate / self.eps0_rate).max(1.0).ln();
        h * r * (1.0 - self.homologous(t).powf(self.m))
    }

    /// ∂σ_y/∂ε_p at fixed rate and T (the hardening slope; stress).
    fn d_flow_d_eps(&self, eps_p: f64, rate: f64, t: f64) -> f64 {
        let e = eps_p.max(1e-300);
        let r = 1.0 + self.c * (rate / self.eps0_rate).max(1.0).ln();
        self.b * self.n * e.powf(self.n - 1.0) * r * (1.0 - self.homologous(t).powf(self.m))
    }
}

/// Mie–Grüneisen equation of state (shock-Hugoniot reference, LS-DYNA / Steinberg form).
///
/// With μ = ρ/ρ₀ − 1 = 1/J − 1 and e the internal energy per reference volume (energy per volume):
/// ```text
///   μ > 0:  p = ρ₀C₀²μ [1 + (1 − Γ₀/2)μ − (a/2)μ²] / [1 − (S₁−1)μ − S₂ μ²/(μ+1) − S₃ μ³/(μ+1)²]² + (Γ₀ + aμ) e
///   μ ≤ 0:  p = ρ₀C₀²μ + Γ₀ e
/// ```
/// At small μ, p → ρ₀C₀² μ: the bulk modulus is K = ρ₀C₀².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MieGruneisen {
    /// Reference density ρ₀ (mass per volume).
    pub rho0: f64,
    /// Bulk sound speed C₀ (length/time): intercept of the U_s–u_p Hugoniot.
    pub c0: f64,
    /// S₁ (dimensionless): linear Hugoniot slope.
    pub s1: f64,
    /// S₂ (dimensionless).
    pub s2: f64,
    /// S₃ (dimensionless).
    pub s3: f64,
    /// Grüneisen Γ₀ (dimensionless).
    pub gamma0: f64,
    /// First-order volume correction a to Γ₀ (dimensionless).
    pub a: f64,
}

impl MieGruneisen {
    /// Validates ρ₀ > 0, C₀ > 0, finite S₁, S₂, S₃, Γ₀ ≥ 0, a.
    pub fn validated(self) -> Result<Self, Material2dError> {
        positive("density", self.rho0)?;
        positive("eos_c0", self.c0)?;
        non_negative("eos_gamma0", self.gamma0)?;
        for (name, v) in [
            ("eos_s1", self.s1),
            ("eos_s2", self.s2),
            ("eos_s3", self.s3),
            ("eos_a", self.a),
        ] {
            if !v.is_finite() {
                return Err(Material2dError::Range {
                    name,
                    why: "must be finite",
                    value: v,
                });
            }
        }
        Ok(self)
    }

    /// Bulk modulus at the reference state K = ρ₀C₀² (stress).
    pub fn bulk_modulus(&self) -> f64 {
        self.rho0 * self.c0 * self.c0
    }

    /// Pressure (stress, positive in compression) at compression μ = ρ/ρ₀ − 1 and internal energy
    /// `e` per reference volume.
    pub fn pressure(&self, mu: f64, e: f64) -> f64 {
        let k = self.bulk_modulus();
        if mu > 0.0 {
            let num = k * mu * (1.0 + (1.0 - 0.5 * self.gamma0) * mu - 0.5 * self.a * mu * mu);
            let den = 1.0
                - (self.s1 - 1.0) * mu
                - self.s2 * mu * mu / (mu + 1.0)
                - self.s3 * mu * mu * mu / ((mu + 1.0) * (mu + 1.0));
            num / (den * den) + (self.gamma0 + self.a * mu) * e
        } else {
            k * mu + self.gamma0 * e
        }
    }
}

/// Pressure law of [`JohnsonCookPlane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Eos {
    /// Hypoelastic: the mean stress follows K tr(Δε), K = λ + 2μ/3 (the default).
    Linear,
    /// Mie–Grüneisen: the mean stress is −p(μ, e), e the stress work per reference volume.
    MieGruneisen(MieGruneisen),
}

/// J2 plasticity, Johnson–Cook hardening, adiabatic heating, hypoelastic objective update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JohnsonCookPlane {
    /// Elastic part (Lamé λ, μ; `finite` ignored).
    pub elastic: ElasticPlane,
    /// Flow stress.
    pub jc: JohnsonCook,
    /// Taylor–Quinney β: fraction of plastic work turned into heat (dimensionless, [0, 1]).
    pub beta: f64,
    /// Reference density ρ₀ (mass per volume).
    pub density: f64,
    /// Specific heat c (energy per mass per K).
    pub heat_capacity: f64,
    /// Pressure law ([`Eos::Linear`] from [`JohnsonCookPlane::new`]; see [`JohnsonCookPlane::with_eos`]).
    pub eos: Eos,
}

impl JohnsonCookPlane {
    /// Validates every parameter.
    pub fn new(
        elastic: ElasticPlane,
        jc: JohnsonCook,
        beta: f64,
        density: f64,
        heat_capacity: f64,
    ) -> Result<Self, Material2dError> {
        let jc = jc.validated()?;
        if !(beta.is_finite() && (0.0..=1.0).contains(&beta)) {
            return Err(Material2dError::Range {
                name: "taylor_quinney",
                why: "must be in [0, 1]",
                value: beta,
            });
        }
        positive("density", density)?;
        positive("heat_capacity", heat_capacity)?;
        Ok(Self {
            elastic,
            jc,
            beta,
            density,
            heat_capacity,
            eos: Eos::Linear,
        })
    }

    /// The same material with pressure law `eos` (validated).
    pub fn with_eos(mut self, eos: Eos) -> Result<Self, Material2dError> {
        if let Eos::MieGruneisen(m) = eos {
            m.validated()?;
        }
        self.eos = eos;
        Ok(self)
    }

    /// Lamé (λ, μ) of the small-strain tangent: with Mie–Grüneisen, λ = ρ₀C₀² − 2μ/3 so the bulk
    /// modulus (and the stable step) follow the EOS.
    pub fn lame(&self) -> (f64, f64) {
        let mu = self.elastic.mu;
        match self.eos {
            Eos::Linear => (self.elastic.lambda, mu),
            Eos::MieGruneisen(m) => (m.bulk_modulus() - 2.0 * mu / 3.0, mu),
        }
    }

    /// One constitutive step from `s.f` to `f_new` over `dt` (time); updates σ, ε_p, ε̇_p, T in place.
    ///
    /// 1. Kinematics: L Δt = ΔF F_{n+½}⁻¹, Δε = sym(LΔt), Δω = skew(LΔt).
    /// 2. Objective rotation (Hughes & Winget 1980): σ ← R σ Rᵀ, R = (I − ½Δω)⁻¹(I + ½Δω) — a
    ///    second-order accurate integration of the Jaumann rate.
    /// 3. Elastic predictor σ^tr = σ + λ tr(Δε) I + 2μ Δε (plane strain, Δε_zz = 0).
    /// 4. Radial return (Simo & Hughes 1998, box 3.2) on q^tr = √(3/2 s^tr:s^tr): solve
    ///    q^tr − 3μ Δε_p = σ_y(ε_p + Δε_p, Δε_p/Δt, T_n) for Δε_p by safeguarded Newton; s = s^tr(1 − 3μΔε_p/q^tr).
    /// 5. Adiabatic heating T ← T + β σ_y Δε_p / (ρ₀ c) (Taylor–Quinney; the flow stress uses T_n,
    ///    a staggered split first order in Δt).
    pub fn update(&self, s: &mut PointState, f_new: &[f64; 4], dt: f64) {
        let f0 = s.f;
        let fm = [
            0.5 * (f0[0] + f_new[0]),
            0.5 * (f0[1] + f_new[1]),
            0.5 * (f0[2] + f_new[2]),
            0.5 * (f0[3] + f_new[3]),
        ];
        let jm = det(&fm);
        let inv = [fm[3] / jm, -fm[1] / jm, -fm[2] / jm, fm[0] / jm];
        let df = [
            f_new[0] - f0[0],
            f_new[1] - f0[1],
            f_new[2] - f0[2],
            f_new[3] - f0[3],
        ];
        // L Δt = ΔF F⁻¹
        let l = [
            df[0] * inv[0] + df[1] * inv[2],
            df[0] * inv[1] + df[1] * inv[3],
            df[2] * inv[0] + df[3] * inv[2],
            df[2] * inv[1] + df[3] * inv[3],
        ];
        let (dxx, dyy, dxy) = (l[0], l[3], 0.5 * (l[1] + l[2]));
        let w = 0.5 * (l[1] - l[2]);
        // R = (I − ½Ω)⁻¹(I + ½Ω), Ω = [[0, w], [−w, 0]].
        let den = 1.0 + 0.25 * w * w;
        let (rc, rs) = ((1.0 - 0.25 * w * w) / den, w / den);
        let r = [rc, rs, -rs, rc];
        let sg = &s.sigma;
        // σ' = R σ Rᵀ (in-plane).
        let t00 = r[0] * sg[0] + r[1] * sg[3];
        let t01 = r[0] * sg[3] + r[1] * sg[1];
        let t10 = r[2] * sg[0] + r[3] * sg[3];
        let t11 = r[2] * sg[3] + r[3] * sg[1];
        let rxx = t00 * r[0] + t01 * r[1];
        let rxy = t00 * r[2] + t01 * r[3];
        let ryy = t10 * r[2] + t11 * r[3];
        let (lam, mu) = (self.elastic.lambda, self.elastic.mu);
        let tr = dxx + dyy;
        let trial = [
            rxx + lam * tr + 2.0 * mu * dxx,
            ryy + lam * tr + 2.0 * mu * dyy,
            sg[2] + lam * tr,
            rxy + 2.0 * mu * dxy,
        ];
        let p = (trial[0] + trial[1] + trial[2]) / 3.0;
        let q = mises(&trial);
        let t_n = s.temperature;
        let y0 = self.jc.flow_stress(s.eps_p, 0.0, t_n);
        let mut new = trial;
        let mut dep = 0.0;
        if q > y0 && dt > 0.0 {
            // g(Δ) = q − 3μΔ − σ_y(ε_p + Δ, Δ/Δt, T), decreasing; g(0) > 0, g(q/3μ) ≤ 0.
            let g = |d: f64| q - 3.0 * mu * d - self.jc.flow_stress(s.eps_p + d, d / dt, t_n);
            let (mut lo, mut hi) = (0.0, q / (3.0 * mu));
            let mut d = (q - y0) / (3.0 * mu);
            for _ in 0..100 {
                let gv = g(d);
                if gv > 0.0 {
                    lo = d;
                } else {
                    hi = d;
                }
                // g' = −3μ − H − ∂σ_y/∂ε̇ /Δt
                let rate = d / dt;
                let dr = if rate > self.jc.eps0_rate {
                    let h = self.jc.a + self.jc.b * (s.eps_p + d).powf(self.jc.n);
                    h * self.jc.c / rate * (1.0 - self.jc.homologous(t_n).powf(self.jc.m)) / dt
                } else {
                    0.0
                };
                let dg = -3.0 * mu - self.jc.d_flow_d_eps(s.eps_p + d, rate, t_n) - dr;
                let mut next = d - gv / dg;
                if !(next > lo && next < hi) {
                    next = 0.5 * (lo + hi);
                }
                if (next - d).abs() <= 1e-15 * (s.eps_p + next).max(1e-300) || hi - lo <= 0.0 {
                    d = next;
                    break;
                }
                d = next;
            }
            dep = d;
            let k = 1.0 - 3.0 * mu * dep / q;
            new = [
                p + k * (trial[0] - p),
                p + k * (trial[1] - p),
                p + k * (trial[2] - p),
                k * trial[3],
            ];
            let sy = q - 3.0 * mu * dep;
            s.temperature += self.beta * sy * dep / (self.density * self.heat_capacity);
        }
        if let Eos::MieGruneisen(m) = self.eos {
            // Mean stress from the EOS at the new volume, energy term explicit (e = stress work per
            // reference volume up to step n, the internal energy of an adiabatic point).
            let pm = m.pressure(1.0 / det(f_new) - 1.0, s.work);
            let shift = -pm - (new[0] + new[1] + new[2]) / 3.0;
            new[0] += shift;
            new[1] += shift;
            new[2] += shift;
        }
        s.eps_p += dep;
        s.eps_p_rate = if dt > 0.0 { dep / dt } else { 0.0 };
        // Stress work, trapezoid in P : ΔF.
        let p_old = piola_from_cauchy(&s.sigma, &f0, 0.0);
        let p_new = piola_from_cauchy(&new, f_new, 0.0);
        s.work += 0.5 * (0..4).map(|k| (p_old[k] + p_new[k]) * df[k]).sum::<f64>();
        s.sigma = new;
        s.f = *f_new;
    }
}

/// A plane-strain material law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlaneMaterial {
    /// Linear elastic.
    Elastic(ElasticPlane),
    /// J2 + Johnson–Cook + adiabatic heating.
    JohnsonCook(JohnsonCookPlane),
    /// Cauchy–Born hexagonal lattice (hyperelastic; stress per unit thickness, density m/A₀).
    CauchyBorn(crate::cauchy_born::CauchyBornHex),
    /// Linear-elastic anisotropic plane strain ([`crate::anisotropic::AnisotropicPlane`]: a 3×3
    /// Voigt stiffness in stress units, small strain or St. Venant–Kirchhoff), e.g. a cubic
    /// crystal's Cauchy–Born constants in a chosen orientation. Purely elastic: no plasticity, no
    /// heating — the point's temperature is carried along unchanged (ε_p = 0, `work` = strain
    /// energy).
    Anisotropic(crate::anisotropic::AnisotropicPlane),
}

impl PlaneMaterial {
    /// Lamé constants (λ, μ) of the elastic part (stress). For [`PlaneMaterial::Anisotropic`] an
    /// isotropic stand-in with the same largest longitudinal modulus: μ = c_xy,xy (the in-plane
    /// shear stiffness `c[2][2]`), λ = [`PlaneMaterial::longitudinal_modulus`] − 2μ (may be
    /// negative); the model's stiffness operator uses the full tangent instead
    /// ([`PlaneMaterial::tangent`]).
    pub fn lame(&self) -> (f64, f64) {
        match self {
            Self::Elastic(e) => (e.lambda, e.mu),
            Self::JohnsonCook(j) => j.lame(),
            Self::CauchyBorn(c) => c.lame(),
            Self::Anisotropic(a) => {
                let mu = a.c[2][2];
                (self.longitudinal_modulus() - 2.0 * mu, mu)
            }
        }
    }

    /// The largest longitudinal (quasi-P) modulus ρ c²_max over all in-plane directions (stress):
    /// λ + 2μ of [`PlaneMaterial::lame`] for the isotropic laws, the largest eigenvalue of the
    /// acoustic tensor over the directions for [`PlaneMaterial::Anisotropic`]
    /// ([`crate::anisotropic::AnisotropicPlane::max_wave_speed`] at unit density, squared). The
    /// bulk viscosity's sound speed is √(this / ρ₀).
    pub fn longitudinal_modulus(&self) -> f64 {
        match self {
            Self::Anisotropic(a) => a.max_wave_speed(1.0).map_or(f64::NAN, |c| c * c),
            _ => {
                let (l, m) = self.lame();
                l + 2.0 * m
            }
        }
    }

    /// The small-strain tangent at F = I as a Voigt 3×3 (stress), order (xx, yy, xy) with the
    /// engineering shear γ_xy: `(σ_xx, σ_yy, σ_xy) = tangent · (ε_xx, ε_yy, γ_xy)`. Isotropic
    /// laws: [[λ+2μ, λ, 0], [λ, λ+2μ, 0], [0, 0, μ]] from [`PlaneMaterial::lame`];
    /// [`PlaneMaterial::Anisotropic`]: its `c`.
    pub fn tangent(&self) -> [[f64; 3]; 3] {
        match self {
            Self::Anisotropic(a) => a.c,
            _ => {
                let (l, m) = self.lame();
                [[l + 2.0 * m, l, 0.0], [l, l + 2.0 * m, 0.0], [0.0, 0.0, m]]
            }
        }
    }

    /// Updates the point to `f_new` (path dependent for plasticity) and returns P (without viscosity).
    #[inline]
    pub fn update(&self, s: &mut PointState, f_new: &[f64; 4], dt: f64) -> [f64; 4] {
        match self {
            Self::Elastic(e) => {
                let (p, w, sig) = e.stress(f_new);
                s.f = *f_new;
                s.sigma = sig;
                s.work = w;
                p
            }
            Self::JohnsonCook(j) => {
                j.update(s, f_new, dt);
                piola_from_cauchy(&s.sigma, f_new, 0.0)
            }
            Self::CauchyBorn(c) => {
                let (p, w, sig) = c.stress(f_new);
                s.f = *f_new;
                s.sigma = sig;
                s.work = w;
                p
            }
            Self::Anisotropic(a) => {
                let (p, w, sig) = a.stress(f_new);
                s.f = *f_new;
                s.sigma = sig;
                s.work = w;
                p
            }
        }
    }
}

/// Drives one material point through homogeneous adiabatic simple shear F = I + γ(t) e_x⊗e_y at
/// constant shear rate γ̇ = √3 ε̇ (so the equivalent strain rate √(2/3 D:D) is ε̇), `steps` steps to
/// γ_end. Returns per step (γ, ε_p, σ_eq, T). The same [`JohnsonCookPlane::update`] the particle solver
/// calls at every integration point.
pub fn simple_shear(
    m: &JohnsonCookPlane,
    rate: f64,
    gamma_end: f64,
    steps: usize,
    t0: f64,
) -> Vec<[f64; 4]> {
    let gdot = 3f64.sqrt() * rate;
    let dt = gamma_end / gdot / steps as f64;
    let mut s = PointState::reference(t0);
    let mut out = Vec::with_capacity(steps);
    for k in 1..=steps {
        let g = gdot * dt * k as f64;
        m.update(&mut s, &[1.0, g, 0.0, 1.0], dt);
        out.push([g, s.eps_p, s.mises(), s.temperature]);
    }
    out
}

/// Closed-form adiabatic rigid-plastic JC (m = 1) at constant equivalent plastic rate:
/// σ(ε) = (A + Bεⁿ) S exp[−k S (Aε + B ε^{n+1}/(n+1))], S = 1 + C ln ε̇*, k = β/(ρ c (T_m − T_r)).
pub fn adiabatic_jc_closed_form(m: &JohnsonCookPlane, rate: f64, eps: f64) -> f64 {
    let jc = &m.jc;
    let s = 1.0 + jc.c * (rate / jc.eps0_rate).max(1.0).ln();
    let k = m.beta / (m.density * m.heat_capacity * (jc.t_melt - jc.t_room));
    (jc.a + jc.b * eps.powf(jc.n))
        * s
        * (-k * s * (jc.a * eps + jc.b * eps.powf(jc.n + 1.0) / (jc.n + 1.0))).exp()
}

/// Peak of [`adiabatic_jc_closed_form`] over ε: (ε_peak, σ_peak), by golden-section search on [1e-6, 10].
pub fn adiabatic_jc_peak(m: &JohnsonCookPlane, rate: f64) -> (f64, f64) {
    let f = |e: f64| adiabatic_jc_closed_form(m, rate, e);
    // Coarse scan, then golden section around the best sample.
    let mut best = (1e-6, f(1e-6));
    let n = 10_000;
    for i in 1..=n {
        let e = 10.0 * i as f64 / n as f64;
        let v = f(e);
        if v > best.1 {
            best = (e, v);
        }
    }
    let (mut a, mut b) = ((best.0 - 1e-3).max(1e-9), best.0 + 1e-3);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if f(c) > f(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let e = 0.5 * (a + b);
    (e, f(e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn aisi4340() -> JohnsonCookPlane {
        JohnsonCookPlane::new(
            ElasticPlane::new(208e9, 0.3, false).expect("ok"),
            JohnsonCook {
                a: 792e6,
                b: 510e6,
                n: 0.26,
                c: 0.014,
                eps0_rate: 1.0,
                m: 1.0,
                t_melt: 1793.0,
                t_room: 298.0,
            },
            0.9,
            7830.0,
            477.0,
        )
        .expect("valid")
    }

    #[test]
    fn elastic_stress_is_the_derivative_of_energy() {
        for finite in [false, true] {
            let e = ElasticPlane::new(2.0, 0.3, finite).expect("ok");
            let f = [1.02, 0.03, -0.01, 0.97];
            let (p, _, _) = e.stress(&f);
            for k in 0..4 {
                let h = 1e-6;
                let (mut fp, mut fm) = (f, f);
                fp[k] += h;
                fm[k] -= h;
                let fd = (e.stress(&fp).1 - e.stress(&fm).1) / (2.0 * h);
                assert!(
                    (fd - p[k]).abs() < 1e-8,
                    "finite {finite} k {k}: {fd} {}",
                    p[k]
                );
            }
        }
    }

    #[test]
    fn radial_return_stays_on_the_yield_surface_and_rotation_is_objective() {
        let m = aisi4340();
        let h = simple_shear(&m, 1e4, 0.5, 5000, 298.0);
        let last = h[h.len() - 1];
        let sy = m.jc.flow_stress(last[1], 1e4, last[3]);
        // Rate of the last step differs slightly from the key; compare with the yield stress at it.
        assert!((last[2] - sy).abs() / sy < 2e-3, "{last:?} {sy}");
        // A rigid rotation leaves the stress invariants unchanged.
        let mut s = PointState::reference(298.0);
        m.update(&mut s, &[1.001, 0.0, 0.0, 1.0], 1e-6);
        let q0 = s.mises();
        let th: f64 = 0.3;
        let (c, sn) = (th.cos(), th.sin());
        let f1 = [c * 1.001, -sn, sn * 1.001, c];
        let mut steps = s;
        // Rotate in 300 small steps.
        for k in 1..=300 {
            let t = th * k as f64 / 300.0;
            let (c, sn) = (t.cos(), t.sin());
            m.update(&mut steps, &[c * 1.001, -sn, sn * 1.001, c], 1e-6);
        }
        assert_eq!(steps.f, f1);
        assert!(
            (steps.mises() - q0).abs() / q0 < 1e-9,
            "{} {q0}",
            steps.mises()
        );
    }

    fn copper_mg() -> MieGruneisen {
        // OFHC copper (Steinberg 1996): ρ₀ 8930, C₀ 3940 m/s, S₁ 1.49, Γ₀ 2.02, a 0.47.
        MieGruneisen {
            rho0: 8930.0,
            c0: 3940.0,
            s1: 1.49,
            s2: 0.0,
            s3: 0.0,
            gamma0: 2.02,
            a: 0.47,
        }
    }

    #[test]
    fn mie_gruneisen_matches_a_hand_computed_value_and_the_linear_limit() {
        let m = copper_mg().validated().expect("valid");
        // μ = 0.1, e = 1e8 J/m³, by hand:
        //   K = 8930 · 3940² = 1.38625748e11
        //   num = K · 0.1 · (1 + (1 − 1.01)·0.1 − 0.235·0.01) = K · 0.1 · 0.99665 = 1.381613517e10
        //   den = 1 − 0.49·0.1 = 0.951, den² = 0.904401
        //   p_H = 1.381613517e10 / 0.904401 = 1.527655893e10
        //   energy term (2.02 + 0.047)·1e8 = 2.067e8;  p = 1.548325893e10 Pa
        let k = 8930.0 * 3940.0f64 * 3940.0;
        assert!((m.bulk_modulus() - k).abs() / k < 1e-15);
        let hand = 1.548325893e10;
        let p = m.pressure(0.1, 1e8);
        assert!((p - hand).abs() / hand < 1e-9, "{p} vs {hand}");
        // Tension: p = Kμ + Γ₀e.
        let pt = m.pressure(-0.02, 1e7);
        assert!((pt - (k * -0.02 + 2.02e7)).abs() < 1e-3);
        // Small μ: p/μ → K (the linear bulk response), error O(μ).
        for mu in [1e-4, 1e-6, -1e-6] {
            let rel = (m.pressure(mu, 0.0) / mu - k) / k;
            assert!(rel.abs() < 3.0 * mu.abs(), "μ {mu}: rel {rel}");
        }
        // Through the material: a small uniaxial compression gives mean stress −K·(1/J − 1),
        // and the tangent bulk modulus seen by the stable step is K.
        let base = aisi4340();
        let mg = base.with_eos(Eos::MieGruneisen(m)).expect("eos");
        let (lam, mu) = mg.lame();
        assert!((lam + 2.0 * mu / 3.0 - k).abs() / k < 1e-12);
        let mut s = PointState::reference(298.0);
        let f = [1.0 - 1e-5, 0.0, 0.0, 1.0];
        mg.update(&mut s, &f, 1e-9);
        let mean = (s.sigma[0] + s.sigma[1] + s.sigma[2]) / 3.0;
        let expect = -m.pressure(1.0 / det(&f) - 1.0, 0.0);
        assert!(
            (mean - expect).abs() / expect.abs() < 1e-12,
            "{mean} {expect}"
        );
        let mut bad = m;
        bad.c0 = -1.0;
        assert!(base.with_eos(Eos::MieGruneisen(bad)).is_err());
    }

    #[test]
    fn bad_parameters_are_errors() {
        let mut jc = aisi4340().jc;
        jc.t_melt = 298.0;
        assert!(matches!(jc.validated(), Err(Material2dError::Melt { .. })));
        assert!(ElasticPlane::new(-1.0, 0.3, false).is_err());
    }
}

#[cfg(test)]
mod shear_tests {
    use super::*;

    /// Peak of the simulated σ_eq(ε_p), refined by a parabola through the three samples around the max.
    pub(crate) fn peak(h: &[[f64; 4]]) -> (f64, f64, f64) {
        let k = (1..h.len() - 1)
            .max_by(|&a, &b| h[a][2].total_cmp(&h[b][2]))
            .unwrap_or(1);
        let (x0, x1, x2) = (h[k - 1][1], h[k][1], h[k + 1][1]);
        let (y0, y1, y2) = (h[k - 1][2], h[k][2], h[k + 1][2]);
        let d = (x0 - x1) * (x0 - x2) * (x1 - x2);
        let a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / d;
        let b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / d;
        let c =
            (x1 * x2 * (x1 - x2) * y0 + x2 * x0 * (x2 - x0) * y1 + x0 * x1 * (x0 - x1) * y2) / d;
        let xv = -b / (2.0 * a);
        (xv, c - b * b / (4.0 * a), h[k][3])
    }

    #[test]
    fn adiabatic_simple_shear_matches_the_closed_form_peak() {
        let m = JohnsonCookPlane::new(
            ElasticPlane::new(208e9, 0.3, false).expect("ok"),
            JohnsonCook {
                a: 792e6,
                b: 510e6,
                n: 0.26,
                c: 0.014,
                eps0_rate: 1.0,
                m: 1.0,
                t_melt: 1793.0,
                t_room: 298.0,
            },
            0.9,
            7830.0,
            477.0,
        )
        .expect("valid");
        let (e_cf, s_cf) = adiabatic_jc_peak(&m, 1e4);
        for steps in [2000usize, 20000] {
            let h = simple_shear(&m, 1e4, 2.0, steps, 298.0);
            let (e, s, t) = peak(&h);
            println!("simple shear {steps} steps: peak σ {s:.6e} (closed form {s_cf:.6e}, rel {:.2e}), ε_p at peak {e:.6} ({e_cf:.6}, rel {:.2e}), T {t:.1} K",
                (s - s_cf) / s_cf, (e - e_cf) / e_cf);
            if steps == 20000 {
                assert!(((s - s_cf) / s_cf).abs() < 1e-3);
                assert!(((e - e_cf) / e_cf).abs() < 1e-3);
            }
        }
    }

    /// `PlaneMaterial::Anisotropic`: the isotropic stiffness behaves exactly as `Elastic` (stress,
    /// energy, Lamé, longitudinal modulus, tangent); a cubic crystal (Fe-like, C11 244, C12 145,
    /// C44 116 GPa along [100]) has its largest longitudinal modulus along ⟨110⟩,
    /// (C11 + C12 + 2 C44)/2, not C11; the update carries the temperature and leaves ε_p = 0.
    #[test]
    fn anisotropic_variant_matches_elastic_and_takes_the_directional_maximum() {
        use crate::anisotropic::AnisotropicPlane;
        let el = ElasticPlane::new(208e9, 0.3, false).expect("elastic");
        let iso = AnisotropicPlane::isotropic(el.lambda, el.mu, false).expect("iso");
        let (a, b) = (PlaneMaterial::Elastic(el), PlaneMaterial::Anisotropic(iso));
        let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1.0);
        assert!(rel(a.longitudinal_modulus(), b.longitudinal_modulus()) < 1e-12);
        assert!(rel(a.lame().0, b.lame().0) < 1e-12 && rel(a.lame().1, b.lame().1) < 1e-12);
        for (ra, rb) in a.tangent().iter().zip(b.tangent()) {
            for (x, y) in ra.iter().zip(rb) {
                assert!((x - y).abs() <= 1e-12 * 208e9, "{x} {y}");
            }
        }
        let f = [1.0 + 1e-3, 4e-4, -2e-4, 1.0 - 5e-4];
        let (mut sa, mut sb) = (PointState::reference(300.0), PointState::reference(300.0));
        let pa = a.update(&mut sa, &f, 1e-9);
        let pb = b.update(&mut sb, &f, 1e-9);
        for k in 0..4 {
            assert!((pa[k] - pb[k]).abs() <= 1e-12 * 208e9 * 1e-3, "P[{k}]");
            assert!(
                (sa.sigma[k] - sb.sigma[k]).abs() <= 1e-12 * 208e9 * 1e-3,
                "σ[{k}]"
            );
        }
        assert!(rel(sa.work, sb.work) < 1e-10);
        assert_eq!((sb.temperature, sb.eps_p), (300.0, 0.0));
        let (c11, c12, c44) = (244e9, 145e9, 116e9);
        let cubic = PlaneMaterial::Anisotropic(
            AnisotropicPlane::new([[c11, c12, 0.0], [c12, c11, 0.0], [0.0, 0.0, c44]], false)
                .expect("cubic"),
        );
        let m110 = 0.5 * (c11 + c12 + 2.0 * c44);
        assert!(
            rel(cubic.longitudinal_modulus(), m110) < 1e-10,
            "{}",
            cubic.longitudinal_modulus()
        );
        let (l, m) = cubic.lame();
        assert!(rel(l + 2.0 * m, m110) < 1e-10 && m == c44);
        assert_eq!(cubic.tangent()[0], [c11, c12, 0.0]);
    }
}
