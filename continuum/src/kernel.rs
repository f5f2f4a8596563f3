//! The reproducing-kernel window: a cubic B-spline, tensor product over the dimensions.

/// Cubic B-spline kernel φ_a, tensor product over dimensions (Chen et al. 1996; Xu, Yu & Chen 2013).
///
/// With `z_k = |r_k| / a_k` (r = x − x_I, a_k the support radius of particle I along axis k):
///
/// ```text
///            ⎧ 2/3 − 4 z² + 4 z³               0 ≤ z ≤ ½
///   φ(z)  =  ⎨ 4/3 − 4 z + 4 z² − (4/3) z³      ½ < z ≤ 1
///            ⎩ 0                               z > 1
///   φ_a(r) = Π_k φ(|r_k| / a_k)
/// ```
///
/// φ is C² and vanishes with its first two derivatives at z = 1. Its knots are at z = 0, ±½, ±1, so a
/// support radius that is an integer multiple of twice the spacing puts the knots on particles. The
/// normalisation is irrelevant: the RK correction removes it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RkKernel;

impl RkKernel {
    /// One-dimensional profile: (φ(z), dφ/dz) for z ≥ 0 (dimensionless).
    #[inline]
    pub fn profile(z: f64) -> (f64, f64) {
        if z <= 0.5 {
            (
                2.0 / 3.0 - 4.0 * z * z + 4.0 * z * z * z,
                -8.0 * z + 12.0 * z * z,
            )
        } else if z < 1.0 {
            let w = 1.0 - z;
            // 4/3 (1 − z)³ expanded is the same polynomial as above, evaluated stably.
            (4.0 / 3.0 * w * w * w, -4.0 * w * w)
        } else {
            (0.0, 0.0)
        }
    }

    /// Kernel value φ_a(r) for offset `r = x − x_I` (length, scene units) and support radii `a`
    /// (length, scene units), both of length `dim`.
    #[inline]
    pub fn value(&self, r: &[f64], a: &[f64]) -> f64 {
        let mut v = 1.0;
        for (rk, ak) in r.iter().zip(a) {
            v *= Self::profile(rk.abs() / ak).0;
            if v == 0.0 {
                return 0.0;
            }
        }
        v
    }

    /// Kernel value and gradient with respect to x: `∂φ_a/∂x_k = φ'(z_k) sgn(r_k)/a_k Π_{j≠k} φ(z_j)`
    /// (per length). `grad` must have length `dim`; returns φ_a(r).
    #[inline]
    pub fn value_grad(&self, r: &[f64], a: &[f64], grad: &mut [f64]) -> f64 {
        let dim = r.len();
        let mut f = [0.0; 3];
        let mut df = [0.0; 3];
        let mut total = 1.0;
        for k in 0..dim {
            let (v, d) = Self::profile(r[k].abs() / a[k]);
            f[k] = v;
            df[k] = d * r[k].signum() / a[k];
            total *= v;
        }
        for k in 0..dim {
            let mut g = df[k];
            for (j, fj) in f.iter().enumerate().take(dim) {
                if j != k {
                    g *= fj;
                }
            }
            grad[k] = g;
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_is_c2_at_the_knots_and_zero_outside() {
        let left = |z: f64| 2.0 / 3.0 - 4.0 * z * z + 4.0 * z * z * z;
        let (v, d) = RkKernel::profile(0.5 + 1e-12);
        assert!((v - left(0.5)).abs() < 1e-10 && (d - (-4.0 + 3.0)).abs() < 1e-9);
        assert_eq!(RkKernel::profile(1.0), (0.0, 0.0));
        assert_eq!(RkKernel::profile(1.5), (0.0, 0.0));
        // Integral over z ∈ [−1, 1] is ½ (so Σ over a unit-spaced grid with a = 2 is 1).
        let n = 200_000;
        let s: f64 = (0..n)
            .map(|i| RkKernel::profile((i as f64 + 0.5) / n as f64).0)
            .sum::<f64>()
            / n as f64;
        assert!((2.0 * s - 0.5).abs() < 1e-9, "{s}");
    }

    #[test]
    fn gradient_matches_finite_difference_2d() {
        let k = RkKernel;
        let a = [1.3, 0.7];
        for r in [[0.2, -0.3], [-0.9, 0.1], [0.5, 0.35], [0.01, -0.6]] {
            let mut g = [0.0; 2];
            k.value_grad(&r, &a, &mut g);
            for d in 0..2 {
                let h = 1e-6;
                let (mut rp, mut rm) = (r, r);
                rp[d] += h;
                rm[d] -= h;
                let fd = (k.value(&rp, &a) - k.value(&rm, &a)) / (2.0 * h);
                assert!((fd - g[d]).abs() < 1e-8, "{r:?} {d}: {fd} vs {}", g[d]);
            }
        }
    }
}
