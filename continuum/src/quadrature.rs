//! Background-cell Gauss quadrature.

use thiserror::Error;

/// Invalid quadrature input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum QuadratureError {
    /// Gauss–Legendre order outside the supported range.
    #[error("Gauss quadrature: order {0} not supported (1..=8)")]
    Order(usize),
    /// Fewer than two breakpoints, or not strictly increasing / not finite.
    #[error("Gauss quadrature: breakpoints must be finite, strictly increasing and at least two (problem at index {index})")]
    Breakpoints {
        /// Index of the first offending breakpoint.
        index: usize,
    },
    /// An excluded interval is empty, reversed or not finite.
    #[error("Gauss quadrature: excluded interval {index} ({lo}, {hi}) is not a finite interval with lo < hi")]
    Exclusion {
        /// Index into `exclude`.
        index: usize,
        /// Lower end (length).
        lo: f64,
        /// Upper end (length).
        hi: f64,
    },
    /// A cell straddles an end of an excluded interval: put a breakpoint at that end.
    #[error("Gauss quadrature: cell [{cell_lo}, {cell_hi}] straddles an end of excluded interval ({lo}, {hi}); add a breakpoint there")]
    Straddle {
        /// Cell lower end (length).
        cell_lo: f64,
        /// Cell upper end (length).
        cell_hi: f64,
        /// Excluded interval lower end (length).
        lo: f64,
        /// Excluded interval upper end (length).
        hi: f64,
    },
}

/// Quadrature points and weights: ∫_Ω f dΩ ≈ Σ_q w_q f(x_q).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Quadrature {
    /// Spatial dimension.
    pub dim: usize,
    /// Point coordinates, interleaved `points[q*dim + k]` (length, scene units).
    pub points: Vec<f64>,
    /// Weights (length^dim, scene units: the measure of the region each point represents).
    pub weights: Vec<f64>,
}

impl Quadrature {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Σ_q w_q: the measure of the integrated region (length^dim).
    pub fn total_weight(&self) -> f64 {
        self.weights.iter().sum()
    }
}

/// Gauss–Legendre rules on background cells.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GaussQuadrature;

impl GaussQuadrature {
    /// Gauss–Legendre nodes and weights on [−1, 1] with `order` points (1..=8); exact for polynomials
    /// of degree 2·order − 1. Nodes are the roots of P_n found by Newton's method from
    /// cos(π(i − ¼)/(n + ½)); w_i = 2 / ((1 − ξ_i²) P_n'(ξ_i)²). Ascending order.
    pub fn legendre(order: usize) -> Result<(Vec<f64>, Vec<f64>), QuadratureError> {
        if !(1..=8).contains(&order) {
            return Err(QuadratureError::Order(order));
        }
        let n = order;
        let mut nodes = vec![0.0; n];
        let mut weights = vec![0.0; n];
        for i in 0..n.div_ceil(2) {
            let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                // Recurrence: (j+1) P_{j+1} = (2j+1) z P_j − j P_{j−1}.
                let (mut p0, mut p1) = (1.0, z);
                for j in 1..n {
                    let p2 = ((2 * j + 1) as f64 * z * p1 - j as f64 * p0) / (j + 1) as f64;
                    p0 = p1;
                    p1 = p2;
                }
                // P_n' = n (z P_n − P_{n−1}) / (z² − 1)
                dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
                let dz = p1 / dp;
                z -= dz;
                if dz.abs() < 1e-16 {
                    break;
                }
            }
            let w = 2.0 / ((1.0 - z * z) * dp * dp);
            nodes[i] = -z;
            nodes[n - 1 - i] = z;
            weights[i] = w;
            weights[n - 1 - i] = w;
        }
        if n % 2 == 1 {
            nodes[n / 2] = 0.0;
        }
        Ok((nodes, weights))
    }

    /// Refines breakpoints near given locations: every cell [b_j, b_{j+1}] that comes closer than
    /// `radius` (length) to one of `near` is split into `parts` equal sub-cells.
    ///
    /// RK shape functions are rational near the ends of the integration domain (where the moment matrix
    /// varies), so Gauss cells there integrate ∂N_I/∂X only approximately and the linear patch test
    /// fails by the quadrature error (integration-consistency error). Refining the cells within 2a of
    /// the bar ends and of excluded-interval ends (a = support radius) restores it to round-off.
    pub fn refine_near(breakpoints: &[f64], near: &[f64], radius: f64, parts: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(breakpoints.len());
        if let Some(&first) = breakpoints.first() {
            out.push(first);
        }
        for w in breakpoints.windows(2) {
            let (a, b) = (w[0], w[1]);
            let close = near.iter().any(|&x| x > a - radius && x < b + radius);
            let k = if close { parts.max(1) } else { 1 };
            for j in 1..k {
                out.push(a + (b - a) * j as f64 / k as f64);
            }
            out.push(b);
        }
        out
    }

    /// 1D Gauss–Legendre quadrature with `order` points on each cell [b_j, b_{j+1}] of `breakpoints`.
    ///
    /// Cells lying inside an excluded interval (lo, hi) are dropped (the overlap region where MD supplies
    /// the internal force). A cell that overlaps an excluded interval without lying inside it is an error:
    /// cells must not straddle an interval's ends. Ends are compared with a tolerance of
    /// 1e-12 × (b_last − b_0).
    pub fn cells_1d(
        breakpoints: &[f64],
        order: usize,
        exclude: &[(f64, f64)],
    ) -> Result<Quadrature, QuadratureError> {
        let (xi, wi) = Self::legendre(order)?;
        if breakpoints.len() < 2 {
            return Err(QuadratureError::Breakpoints {
                index: breakpoints.len(),
            });
        }
        for (index, w) in breakpoints.windows(2).enumerate() {
            if !(w[0].is_finite() && w[1].is_finite() && w[1] > w[0]) {
                return Err(QuadratureError::Breakpoints { index: index + 1 });
            }
        }
        for (index, &(lo, hi)) in exclude.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(QuadratureError::Exclusion { index, lo, hi });
            }
        }
        let tol = 1e-12 * (breakpoints[breakpoints.len() - 1] - breakpoints[0]);
        let mut q = Quadrature {
            dim: 1,
            ..Quadrature::default()
        };
        'cells: for w in breakpoints.windows(2) {
            let (a, b) = (w[0], w[1]);
            for &(lo, hi) in exclude {
                let inside = a >= lo - tol && b <= hi + tol;
                let overlaps = b > lo + tol && a < hi - tol;
                if inside {
                    continue 'cells;
                }
                if overlaps {
                    return Err(QuadratureError::Straddle {
                        cell_lo: a,
                        cell_hi: b,
                        lo,
                        hi,
                    });
                }
            }
            let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
            for (x, wt) in xi.iter().zip(&wi) {
                q.points.push(mid + half * x);
                q.weights.push(half * wt);
            }
        }
        Ok(q)
    }
}

impl GaussQuadrature {
    /// 2D background-cell Gauss quadrature: square cells of side `cell` (length) anchored at the
    /// region's bounding-box minimum, an `order` × `order` tensor Gauss–Legendre rule in each, keeping the
    /// points inside the region (points within 1e-12·cell of the boundary count as inside).
    ///
    /// Exact area for regions whose edges lie on cell lines; otherwise cells cut by the boundary are
    /// integrated by point exclusion (first-order accurate area).
    pub fn cells_2d(
        region: &crate::geometry::Region,
        cell: f64,
        order: usize,
    ) -> Result<Quadrature, QuadratureError> {
        let (xi, wi) = Self::legendre(order)?;
        if !(cell.is_finite() && cell > 0.0) {
            return Err(QuadratureError::Breakpoints { index: 0 });
        }
        let (lo, hi) = region.bbox();
        let nx = ((hi[0] - lo[0]) / cell - 1e-9).ceil().max(1.0) as usize;
        let ny = ((hi[1] - lo[1]) / cell - 1e-9).ceil().max(1.0) as usize;
        let half = 0.5 * cell;
        let mut q = Quadrature {
            dim: 2,
            ..Quadrature::default()
        };
        for j in 0..ny {
            for i in 0..nx {
                let c = [
                    lo[0] + (i as f64 + 0.5) * cell,
                    lo[1] + (j as f64 + 0.5) * cell,
                ];
                for (b, wb) in xi.iter().zip(&wi) {
                    for (a, wa) in xi.iter().zip(&wi) {
                        let p = [c[0] + half * a, c[1] + half * b];
                        if region.contains(p, 1e-12 * cell) {
                            q.points.extend_from_slice(&p);
                            q.weights.push(half * half * wa * wb);
                        }
                    }
                }
            }
        }
        Ok(q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_integrates_degree_2n_minus_1_exactly_and_not_2n() {
        let (a, b) = (-0.7, 1.9);
        let bps = [a, 0.1, 0.4, b];
        for n in 1..=8 {
            let q = GaussQuadrature::cells_1d(&bps, n, &[]).expect("valid");
            let mut worst: f64 = 0.0;
            for k in 0..=(2 * n - 1) {
                let exact = (b.powi(k as i32 + 1) - a.powi(k as i32 + 1)) / (k + 1) as f64;
                let num: f64 = q
                    .points
                    .iter()
                    .zip(&q.weights)
                    .map(|(x, w)| w * x.powi(k as i32))
                    .sum();
                worst = worst.max((num - exact).abs() / exact.abs().max(1.0));
            }
            assert!(worst < 1e-13, "order {n}: {worst}");
            // Degree 2n is not exact on a single cell [−1, 1] (the test can fail).
            let q1 = GaussQuadrature::cells_1d(&[-1.0, 1.0], n, &[]).expect("valid");
            let k = 2 * n as i32;
            let num: f64 = q1
                .points
                .iter()
                .zip(&q1.weights)
                .map(|(x, w)| w * x.powi(k))
                .sum();
            assert!(
                (num - 2.0 / (k + 1) as f64).abs() > 1e-6,
                "order {n} too exact"
            );
        }
        assert!(matches!(
            GaussQuadrature::legendre(0),
            Err(QuadratureError::Order(0))
        ));
        assert!(matches!(
            GaussQuadrature::legendre(9),
            Err(QuadratureError::Order(9))
        ));
    }

    #[test]
    fn excluded_cells_are_dropped_and_straddling_is_an_error() {
        let bps: Vec<f64> = (0..=10).map(|i| i as f64 * 0.1).collect();
        let q = GaussQuadrature::cells_1d(&bps, 2, &[(0.3, 0.6)]).expect("valid");
        assert_eq!(q.len(), 2 * 7);
        assert!((q.total_weight() - 0.7).abs() < 1e-14);
        assert!(q.points.iter().all(|&x| !(0.3..=0.6).contains(&x)));
        assert!(matches!(
            GaussQuadrature::cells_1d(&bps, 2, &[(0.35, 0.6)]),
            Err(QuadratureError::Straddle { .. })
        ));
        assert!(GaussQuadrature::cells_1d(&[0.0, 0.0], 2, &[]).is_err());
        assert!(GaussQuadrature::cells_1d(&bps, 2, &[(0.5, 0.4)]).is_err());
    }
}
