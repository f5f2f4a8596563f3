//! Linear-elastic **anisotropic** plane-strain material (e.g. a cubic crystal in a chosen
//! orientation, with the stiffness from Cauchy–Born of the MD potential:
//! `atomistic::elastic::Stiffness::plane_strain`).
//!
//! The stiffness is the 3×3 Voigt matrix `c` in the x–y plane, order (xx, yy, xy), with the
//! engineering shear strain γ_xy = 2ε_xy:
//!
//! ```text
//!   (σ_xx, σ_yy, σ_xy) = c · (ε_xx, ε_yy, γ_xy),      σ_zz = zz · (ε_xx, ε_yy, γ_xy)
//! ```
//!
//! (plane strain: ε_zz = γ_xz = γ_yz = 0; `zz` is the σ_zz row of the 3D stiffness, reported
//! only). Two variants, as [`crate::ElasticPlane`]: small strain (ε = sym(F − I), P = σ) and
//! St. Venant–Kirchhoff (S = c : E with E = ½(FᵀF − I), P = F S; objective, hyperelastic).
//!
//! Tensor storage as in [`crate::material2d`]: F and P as `[·_xx, ·_xy, ·_yx, ·_yy]`, the Cauchy
//! stress as `[σ_xx, σ_yy, σ_zz, σ_xy]`. Units are the scene's: `c` and `zz` in stress units
//! (Pa for an SI plate: GPa × 1e9), density in mass per volume, speeds in length per time.

use nalgebra::{Matrix3, SymmetricEigen};
use thiserror::Error;

use crate::material2d::det;

/// An invalid anisotropic stiffness or density.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AnisotropicError {
    /// An entry is NaN or infinite.
    #[error("anisotropic stiffness: `{name}[{row}][{col}]` = {value} is not finite")]
    NotFinite {
        /// `c` or `zz`.
        name: &'static str,
        /// Row (0 xx, 1 yy, 2 xy).
        row: usize,
        /// Column (0 xx, 1 yy, 2 xy).
        col: usize,
        /// The entry (stress).
        value: f64,
    },
    /// c is not symmetric (beyond 1e-12 of its largest entry): no strain energy exists.
    #[error(
        "anisotropic stiffness: not symmetric, c[{row}][{col}] = {a} but c[{col}][{row}] = {b}"
    )]
    NotSymmetric {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
        /// `c[row][col]` (stress).
        a: f64,
        /// `c[col][row]` (stress).
        b: f64,
    },
    /// c is not positive definite: some strain would have zero or negative energy.
    #[error(
        "anisotropic stiffness is not positive definite: smallest eigenvalue {min_eigenvalue:e} \
         (eigenvector {eigenvector:?} in (ε_xx, ε_yy, γ_xy)); eigenvalues {eigenvalues:?}"
    )]
    NotPositiveDefinite {
        /// The smallest eigenvalue (stress; ≤ 0).
        min_eigenvalue: f64,
        /// Its unit eigenvector (ε_xx, ε_yy, γ_xy).
        eigenvector: [f64; 3],
        /// All three eigenvalues, ascending (stress).
        eigenvalues: [f64; 3],
    },
    /// Density not positive and finite.
    #[error("anisotropic material: `density` must be positive and finite, got {0}")]
    Density(f64),
}

/// Linear-elastic anisotropic plane-strain law (module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnisotropicPlane {
    /// Stiffness (stress units), Voigt (xx, yy, xy) with γ_xy: symmetric positive definite.
    pub c: [[f64; 3]; 3],
    /// σ_zz row (stress units): σ_zz = zz · (ε_xx, ε_yy, γ_xy) (S_zz for the finite variant).
    /// Zero unless given with [`AnisotropicPlane::with_zz`]; the in-plane response does not use it.
    pub zz: [f64; 3],
    /// `false`: small strain. `true`: St. Venant–Kirchhoff.
    pub finite: bool,
}

impl AnisotropicPlane {
    /// From the Voigt stiffness `c` (stress units; order (xx, yy, xy), engineering shear).
    /// Errors, naming the problem, unless every entry is finite, c is symmetric (to 1e-12 of
    /// its largest entry; it is then symmetrised exactly) and positive definite.
    pub fn new(c: [[f64; 3]; 3], finite: bool) -> Result<Self, AnisotropicError> {
        for (row, r) in c.iter().enumerate() {
            for (col, &value) in r.iter().enumerate() {
                if !value.is_finite() {
                    return Err(AnisotropicError::NotFinite {
                        name: "c",
                        row,
                        col,
                        value,
                    });
                }
            }
        }
        let big = c.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut s = c;
        for row in 0..3 {
            for col in 0..row {
                let (a, b) = (c[row][col], c[col][row]);
                if (a - b).abs() > 1e-12 * big {
                    return Err(AnisotropicError::NotSymmetric { row, col, a, b });
                }
                let m = 0.5 * (a + b);
                s[row][col] = m;
                s[col][row] = m;
            }
        }
        let m = Matrix3::from_fn(|i, j| s[i][j]);
        let e = SymmetricEigen::new(m);
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
        let eigenvalues = idx.map(|k| e.eigenvalues[k]);
        // Positive definite with a margin for round-off in the eigen-solver.
        if eigenvalues[0].is_nan() || eigenvalues[0] <= 1e-14 * big {
            let v = e.eigenvectors.column(idx[0]);
            return Err(AnisotropicError::NotPositiveDefinite {
                min_eigenvalue: eigenvalues[0],
                eigenvector: [v[0], v[1], v[2]],
                eigenvalues,
            });
        }
        Ok(Self {
            c: s,
            zz: [0.0; 3],
            finite,
        })
    }

    /// The same law with the σ_zz row `zz` (stress units). Errors on a non-finite entry.
    pub fn with_zz(mut self, zz: [f64; 3]) -> Result<Self, AnisotropicError> {
        for (col, &value) in zz.iter().enumerate() {
            if !value.is_finite() {
                return Err(AnisotropicError::NotFinite {
                    name: "zz",
                    row: 0,
                    col,
                    value,
                });
            }
        }
        self.zz = zz;
        Ok(self)
    }

    /// The isotropic law with Lamé λ, μ (stress): c = [[λ+2μ, λ, 0], [λ, λ+2μ, 0], [0, 0, μ]],
    /// zz = [λ, λ, 0] — the same response as [`crate::ElasticPlane`].
    pub fn isotropic(lambda: f64, mu: f64, finite: bool) -> Result<Self, AnisotropicError> {
        Self::new(
            [
                [lambda + 2.0 * mu, lambda, 0.0],
                [lambda, lambda + 2.0 * mu, 0.0],
                [0.0, 0.0, mu],
            ],
            finite,
        )?
        .with_zz([lambda, lambda, 0.0])
    }

    #[inline]
    fn apply(&self, e: [f64; 3]) -> ([f64; 3], f64) {
        let c = &self.c;
        let s = [
            c[0][0] * e[0] + c[0][1] * e[1] + c[0][2] * e[2],
            c[1][0] * e[0] + c[1][1] * e[1] + c[1][2] * e[2],
            c[2][0] * e[0] + c[2][1] * e[1] + c[2][2] * e[2],
        ];
        let zz = self.zz[0] * e[0] + self.zz[1] * e[1] + self.zz[2] * e[2];
        (s, zz)
    }

    /// (P, W, σ): first Piola–Kirchhoff stress `[P_xx, P_xy, P_yx, P_yy]`, energy per reference
    /// volume W, Cauchy stress `[σ_xx, σ_yy, σ_zz, σ_xy]` at F `[F_xx, F_xy, F_yx, F_yy]`
    /// (stress units; the same tuple as [`crate::ElasticPlane::stress`]).
    pub fn stress(&self, f: &[f64; 4]) -> ([f64; 4], f64, [f64; 4]) {
        if !self.finite {
            let e = [f[0] - 1.0, f[3] - 1.0, f[1] + f[2]];
            let (s, szz) = self.apply(e);
            let w = 0.5 * (s[0] * e[0] + s[1] * e[1] + s[2] * e[2]);
            ([s[0], s[2], s[2], s[1]], w, [s[0], s[1], szz, s[2]])
        } else {
            let e = [
                0.5 * (f[0] * f[0] + f[2] * f[2] - 1.0),
                0.5 * (f[1] * f[1] + f[3] * f[3] - 1.0),
                f[0] * f[1] + f[2] * f[3],
            ];
            let ([sxx, syy, sxy], szz) = self.apply(e);
            let p = [
                f[0] * sxx + f[1] * sxy,
                f[0] * sxy + f[1] * syy,
                f[2] * sxx + f[3] * sxy,
                f[2] * sxy + f[3] * syy,
            ];
            let w = 0.5 * (sxx * e[0] + syy * e[1] + sxy * e[2]);
            // σ = P Fᵀ / J; σ_zz = S_zz / J (F_zz = 1).
            let j = det(f);
            let s = [
                (p[0] * f[0] + p[1] * f[1]) / j,
                (p[2] * f[2] + p[3] * f[3]) / j,
                szz / j,
                (p[0] * f[2] + p[1] * f[3]) / j,
            ];
            (p, w, s)
        }
    }

    /// In-plane acoustic tensor Γ_ik = C_ijkl n_j n_l (stress units) for the propagation
    /// direction `n` (normalised here; must be non-zero), i, k ∈ {x, y}.
    pub fn acoustic(&self, n: [f64; 2]) -> [[f64; 2]; 2] {
        let len = (n[0] * n[0] + n[1] * n[1]).sqrt();
        let n = [n[0] / len, n[1] / len];
        // 2D Voigt index of (i, j): xx 0, yy 1, xy 2.
        let v = |i: usize, j: usize| if i == j { i } else { 2 };
        let mut g = [[0.0; 2]; 2];
        for i in 0..2 {
            for k in 0..2 {
                for j in 0..2 {
                    for l in 0..2 {
                        g[i][k] += self.c[v(i, j)][v(k, l)] * n[j] * n[l];
                    }
                }
            }
        }
        g
    }

    /// (quasi-P, quasi-S) plane-wave speeds along the direction `n` for the mass density
    /// `density` (length/time; density in mass per volume): √(λ/ρ) of the two eigenvalues of
    /// [`AnisotropicPlane::acoustic`], the larger first. Along a symmetry axis they are the
    /// longitudinal and the in-plane shear waves (cubic along x = \[100\]: √(C11/ρ), √(C44/ρ)).
    pub fn wave_speeds(&self, density: f64, n: [f64; 2]) -> Result<(f64, f64), AnisotropicError> {
        if !density.is_finite() || density <= 0.0 {
            return Err(AnisotropicError::Density(density));
        }
        let g = self.acoustic(n);
        let m = 0.5 * (g[0][0] + g[1][1]);
        let d = (0.25 * (g[0][0] - g[1][1]).powi(2) + g[0][1] * g[1][0]).sqrt();
        Ok((
            ((m + d) / density).sqrt(),
            ((m - d).max(0.0) / density).sqrt(),
        ))
    }

    /// [`AnisotropicPlane::wave_speeds`] along x and along y: `[(c_P, c_S) along x, along y]`.
    pub fn wave_speeds_xy(&self, density: f64) -> Result<[(f64, f64); 2], AnisotropicError> {
        Ok([
            self.wave_speeds(density, [1.0, 0.0])?,
            self.wave_speeds(density, [0.0, 1.0])?,
        ])
    }

    /// The largest in-plane wave speed over all directions (length/time), for the stable time
    /// step: the quasi-P speed maximised over θ ∈ [0, π) (720 samples, then golden-section
    /// refinement around the best one; relative accuracy ~1e-12).
    pub fn max_wave_speed(&self, density: f64) -> Result<f64, AnisotropicError> {
        let speed = |t: f64| {
            self.wave_speeds(density, [t.cos(), t.sin()])
                .map(|(p, _)| p)
        };
        let n = 720;
        let h = std::f64::consts::PI / n as f64;
        let mut best = (0.0, speed(0.0)?);
        for k in 1..n {
            let t = k as f64 * h;
            let s = speed(t)?;
            if s > best.1 {
                best = (t, s);
            }
        }
        let (mut a, mut b) = (best.0 - h, best.0 + h);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..80 {
            let c = b - g * (b - a);
            let d = a + g * (b - a);
            if speed(c)? > speed(d)? {
                b = d;
            } else {
                a = c;
            }
        }
        Ok(best.1.max(speed(0.5 * (a + b))?))
    }
}
