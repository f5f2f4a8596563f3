//! Reproducing-kernel shape functions with a linear basis, tabulated at given points.

use crate::kernel::RkKernel;
use crate::particles::ParticleSet;
use crate::table::ShapeTable;
use nalgebra::DMatrix;
use rayon::prelude::*;
use thiserror::Error;

/// Why shape functions could not be evaluated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ShapeError {
    /// The moment matrix at an evaluation point is singular or ill-conditioned: too few particles cover it.
    #[error("RK moment matrix ill-conditioned at point {point}, position {position:?}: rcond {rcond:.3e} (support too small?)")]
    IllConditioned {
        /// Index of the evaluation point.
        point: usize,
        /// Its coordinates (length, scene units).
        position: Vec<f64>,
        /// Reciprocal condition number λ_min/λ_max of the support-scaled moment matrix (0 when no particle covers the point).
        rcond: f64,
    },
    /// The flat point array is not a multiple of the dimension.
    #[error("shape functions: point array of length {len} is not a multiple of dim {dim}")]
    PointsLength {
        /// Length of the point array.
        len: usize,
        /// Particle dimension.
        dim: usize,
    },
    /// An evaluation point has a NaN or infinite coordinate.
    #[error("shape functions: point {point} has a non-finite coordinate")]
    NonFinitePoint {
        /// Index of the evaluation point.
        point: usize,
    },
    /// The particle set is empty.
    #[error("shape functions: empty particle set")]
    NoParticles,
}

/// Tunables of the shape-function evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeOptions {
    /// Smallest accepted reciprocal condition number λ_min/λ_max of the support-scaled moment matrix
    /// (dimensionless). Default 1e-6.
    pub rcond_min: f64,
}

impl Default for ShapeOptions {
    fn default() -> Self {
        Self { rcond_min: 1e-6 }
    }
}

/// Reproducing-kernel shape functions with a linear basis (Liu, Jun & Zhang 1995; Chen et al. 1996).
///
/// ```text
///   H(y)   = [1, y_1/s_1, …, y_d/s_d]ᵀ            (linear basis, scaled by the mean support s)
///   M(x)   = Σ_I H(x − x_I) H(x − x_I)ᵀ φ_a(x − x_I)
///   N_I(x) = H(0)ᵀ M⁻¹(x) H(x − x_I) φ_a(x − x_I)
/// ```
///
/// so that Σ_I N_I(x) = 1 and Σ_I N_I(x) x_I = x (linear reproduction). Gradients by the direct
/// derivative, with b = M⁻¹H(0) and ∂M⁻¹ = −M⁻¹ ∂M M⁻¹:
///
/// ```text
///   ∂_k b     = −M⁻¹ (∂_k M) b
///   ∂_k N_I   = φ_I (∂_k bᵀ H_I + bᵀ ∂_k H_I) + ∂_k φ_I bᵀ H_I,    ∂_k H_I = e_{k+1}/s_k
/// ```
///
/// The scaling s cancels exactly in N_I; it only makes M dimensionless so its reciprocal condition
/// number λ_min/λ_max is meaningful. The functions are not interpolating: N_I(x_J) ≠ δ_IJ.
/// Neighbours are found with a bucket grid (cell size = the largest support radius per axis).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ShapeFunctions;

/// Uniform bucket grid over the particles' bounding box; cell side ≥ largest support per axis.
struct CellGrid {
    dim: usize,
    lo: [f64; 3],
    h: [f64; 3],
    n: [usize; 3],
    start: Vec<usize>,
    items: Vec<u32>,
}

impl CellGrid {
    fn new(p: &ParticleSet) -> Self {
        let dim = p.dim;
        let mut lo = [0.0; 3];
        let mut hi = [0.0; 3];
        let mut h = [1.0; 3];
        let mut n = [1usize; 3];
        for k in 0..dim {
            lo[k] = f64::INFINITY;
            hi[k] = f64::NEG_INFINITY;
            let mut amax: f64 = 0.0;
            for i in 0..p.len() {
                lo[k] = lo[k].min(p.x[i * dim + k]);
                hi[k] = hi[k].max(p.x[i * dim + k]);
                amax = amax.max(p.support[i * dim + k]);
            }
            h[k] = amax;
            // Cap the cell count so an enormous extent cannot exhaust memory; cells only get bigger.
            let cells = ((hi[k] - lo[k]) / amax).floor() + 1.0;
            n[k] = cells.clamp(1.0, 1.0e6) as usize;
            h[k] = h[k].max((hi[k] - lo[k]) / n[k] as f64 * (1.0 + 1e-12));
        }
        let total: usize = n[..dim].iter().product();
        let mut count = vec![0usize; total + 1];
        let cell_of = |i: usize| -> usize {
            let mut c = 0;
            for k in (0..dim).rev() {
                let ck = (((p.x[i * dim + k] - lo[k]) / h[k]).floor() as usize).min(n[k] - 1);
                c = c * n[k] + ck;
            }
            c
        };
        for i in 0..p.len() {
            count[cell_of(i) + 1] += 1;
        }
        for c in 0..total {
            count[c + 1] += count[c];
        }
        let start = count.clone();
        let mut fill = count;
        let mut items = vec![0u32; p.len()];
        for i in 0..p.len() {
            let c = cell_of(i);
            items[fill[c]] = i as u32;
            fill[c] += 1;
        }
        Self {
            dim,
            lo,
            h,
            n,
            start,
            items,
        }
    }

    /// Appends every particle in the 3^dim cells around `x` to `out` (unsorted).
    fn candidates(&self, x: &[f64], out: &mut Vec<u32>) {
        let mut range = [(0usize, 0usize); 3];
        for k in 0..self.dim {
            let c = ((x[k] - self.lo[k]) / self.h[k]).floor();
            let first = (c - 1.0).max(0.0);
            let last = (c + 1.0).min(self.n[k] as f64 - 1.0);
            if first > last {
                return;
            }
            range[k] = (first as usize, last as usize);
        }
        let (r0, r1, r2) = (range[0], range[1], range[2]);
        let (n0, n1) = (self.n[0], self.n[1]);
        for c2 in r2.0..=r2.1 {
            for c1 in r1.0..=r1.1 {
                for c0 in r0.0..=r0.1 {
                    let c = c0 + n0 * (c1 + n1 * c2);
                    out.extend_from_slice(&self.items[self.start[c]..self.start[c + 1]]);
                }
            }
        }
    }
}

impl ShapeFunctions {
    /// Evaluates N_I (and ∇N_I when `gradients`) of `particles` at `points` (`n_points × dim`,
    /// interleaved, length in scene units) with default [`ShapeOptions`]. Entries of each row are sorted
    /// by particle index.
    pub fn evaluate(
        particles: &ParticleSet,
        points: &[f64],
        gradients: bool,
    ) -> Result<ShapeTable, ShapeError> {
        Self::evaluate_with(particles, points, gradients, &ShapeOptions::default())
    }

    /// As [`ShapeFunctions::evaluate`], with explicit options.
    pub fn evaluate_with(
        particles: &ParticleSet,
        points: &[f64],
        gradients: bool,
        options: &ShapeOptions,
    ) -> Result<ShapeTable, ShapeError> {
        let dim = particles.dim;
        if particles.is_empty() {
            return Err(ShapeError::NoParticles);
        }
        if points.len() % dim != 0 {
            return Err(ShapeError::PointsLength {
                len: points.len(),
                dim,
            });
        }
        let n_points = points.len() / dim;
        let grid = CellGrid::new(particles);
        // Fixed chunks of points, evaluated in parallel and concatenated in order: the table (and the
        // first error, by point index) does not depend on the thread count.
        let chunks: Vec<usize> = (0..n_points.div_ceil(CHUNK)).collect();
        let parts: Vec<Result<ShapeTable, ShapeError>> = chunks
            .par_iter()
            .map(|&c| {
                let lo = c * CHUNK;
                let hi = ((c + 1) * CHUNK).min(n_points);
                evaluate_chunk(
                    &grid,
                    particles,
                    &points[lo * dim..hi * dim],
                    lo,
                    gradients,
                    options,
                )
            })
            .collect();
        let mut table = ShapeTable {
            dim,
            offsets: Vec::with_capacity(n_points + 1),
            ..ShapeTable::default()
        };
        table.offsets.push(0);
        for part in parts {
            let part = part?;
            let base = table.value.len();
            table
                .offsets
                .extend(part.offsets[1..].iter().map(|o| o + base));
            table.index.extend_from_slice(&part.index);
            table.value.extend_from_slice(&part.value);
            table.grad.extend_from_slice(&part.grad);
        }
        Ok(table)
    }
}

/// A reusable serial evaluator: the particles' bucket grid built once, for many small batches of points
/// (e.g. SCNI cell edges evaluated chunk by chunk inside a parallel loop).
pub struct ShapeEvaluator<'a> {
    particles: &'a ParticleSet,
    grid: CellGrid,
}

impl<'a> ShapeEvaluator<'a> {
    /// Builds the bucket grid of `particles`.
    pub fn new(particles: &'a ParticleSet) -> Self {
        Self {
            particles,
            grid: CellGrid::new(particles),
        }
    }

    /// As [`ShapeFunctions::evaluate_with`] on one thread; `first` is the global index of the first
    /// point (used in errors).
    pub fn evaluate(
        &self,
        points: &[f64],
        first: usize,
        gradients: bool,
        options: &ShapeOptions,
    ) -> Result<ShapeTable, ShapeError> {
        if points.len() % self.particles.dim != 0 {
            return Err(ShapeError::PointsLength {
                len: points.len(),
                dim: self.particles.dim,
            });
        }
        evaluate_chunk(
            &self.grid,
            self.particles,
            points,
            first,
            gradients,
            options,
        )
    }
}

/// Points per parallel chunk of [`ShapeFunctions::evaluate_with`] (fixed: results do not depend on threads).
const CHUNK: usize = 1024;

/// Shape functions at `points` (a contiguous run starting at global point index `first`).
fn evaluate_chunk(
    grid: &CellGrid,
    particles: &ParticleSet,
    points: &[f64],
    first: usize,
    gradients: bool,
    options: &ShapeOptions,
) -> Result<ShapeTable, ShapeError> {
    let dim = particles.dim;
    let n_points = points.len() / dim;
    {
        let kernel = RkKernel;
        let m = dim + 1;

        let mut table = ShapeTable {
            dim,
            offsets: Vec::with_capacity(n_points + 1),
            ..ShapeTable::default()
        };
        table.offsets.push(0);
        let mut cand = Vec::new();
        // Per-neighbour scratch: index, φ, ∇φ, scaled basis H.
        let mut nb: Vec<u32> = Vec::new();
        let mut phi: Vec<f64> = Vec::new();
        let mut dphi: Vec<f64> = Vec::new();
        let mut basis: Vec<f64> = Vec::new();
        let mut r = [0.0; 3];
        let mut g = [0.0; 3];

        for p in 0..n_points {
            let x = &points[p * dim..(p + 1) * dim];
            if x.iter().any(|v| !v.is_finite()) {
                return Err(ShapeError::NonFinitePoint { point: first + p });
            }
            cand.clear();
            grid.candidates(x, &mut cand);
            cand.sort_unstable();
            nb.clear();
            phi.clear();
            dphi.clear();
            let mut scale = [0.0; 3];
            for &i in &cand {
                let iu = i as usize;
                for k in 0..dim {
                    r[k] = x[k] - particles.x[iu * dim + k];
                }
                let a = particles.support_of(iu);
                let f = kernel.value_grad(&r[..dim], a, &mut g[..dim]);
                if f > 0.0 {
                    nb.push(i);
                    phi.push(f);
                    dphi.extend_from_slice(&g[..dim]);
                    for k in 0..dim {
                        scale[k] += a[k];
                    }
                }
            }
            let ill = |rcond: f64| ShapeError::IllConditioned {
                point: first + p,
                position: x.to_vec(),
                rcond,
            };
            if nb.is_empty() {
                return Err(ill(0.0));
            }
            for s in scale.iter_mut().take(dim) {
                *s /= nb.len() as f64;
            }
            // Scaled basis H_I = [1, (x − x_I)/s].
            basis.clear();
            for &i in &nb {
                basis.push(1.0);
                for k in 0..dim {
                    basis.push((x[k] - particles.x[i as usize * dim + k]) / scale[k]);
                }
            }
            let mut mm = DMatrix::<f64>::zeros(m, m);
            for (e, &f) in phi.iter().enumerate() {
                let h = &basis[e * m..(e + 1) * m];
                for a in 0..m {
                    for b in 0..m {
                        mm[(a, b)] += f * h[a] * h[b];
                    }
                }
            }
            let eig = mm.clone().symmetric_eigenvalues();
            let (lmin, lmax) = eig.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &l| {
                (lo.min(l), hi.max(l))
            });
            let rcond = if lmax > 0.0 {
                (lmin / lmax).max(0.0)
            } else {
                0.0
            };
            if rcond.is_nan() || rcond < options.rcond_min {
                return Err(ill(rcond));
            }
            let minv = match mm.clone().cholesky() {
                Some(c) => c.inverse(),
                None => return Err(ill(rcond)),
            };
            // b = M⁻¹ H(0) = first column of M⁻¹.
            let b: Vec<f64> = (0..m).map(|a| minv[(a, 0)]).collect();
            let hb: Vec<f64> = (0..nb.len())
                .map(|e| dot(&basis[e * m..(e + 1) * m], &b))
                .collect();
            let start = table.value.len();
            for (e, &i) in nb.iter().enumerate() {
                table.index.push(i);
                table.value.push(phi[e] * hb[e]);
            }
            if gradients {
                table.grad.resize(table.grad.len() + nb.len() * dim, 0.0);
                let mut db = vec![0.0; m];
                let mut dm = DMatrix::<f64>::zeros(m, m);
                for k in 0..dim {
                    dm.fill(0.0);
                    for (e, &f) in phi.iter().enumerate() {
                        let h = &basis[e * m..(e + 1) * m];
                        let df = dphi[e * dim + k];
                        for a in 0..m {
                            for c in 0..m {
                                let mut v = df * h[a] * h[c];
                                if a == k + 1 {
                                    v += f * h[c] / scale[k];
                                }
                                if c == k + 1 {
                                    v += f * h[a] / scale[k];
                                }
                                dm[(a, c)] += v;
                            }
                        }
                    }
                    // ∂_k b = −M⁻¹ (∂_k M) b
                    let dmb: Vec<f64> = (0..m)
                        .map(|a| (0..m).map(|c| dm[(a, c)] * b[c]).sum())
                        .collect();
                    for (a, dba) in db.iter_mut().enumerate() {
                        *dba = -(0..m).map(|c| minv[(a, c)] * dmb[c]).sum::<f64>();
                    }
                    for e in 0..nb.len() {
                        let h = &basis[e * m..(e + 1) * m];
                        let v = phi[e] * (dot(h, &db) + b[k + 1] / scale[k])
                            + dphi[e * dim + k] * hb[e];
                        table.grad[(start + e) * dim + k] = v;
                    }
                }
            }
            table.offsets.push(table.value.len());
        }
        Ok(table)
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::Rng;

    /// Max over points of |Σ N_I − 1| and |Σ N_I x_I − x|, and of |Σ ∇N_I| and |Σ ∇N_I ⊗ x_I − 1|.
    #[allow(clippy::needless_range_loop)]
    fn reproduction_errors(p: &ParticleSet, pts: &[f64], t: &ShapeTable) -> (f64, f64) {
        let dim = p.dim;
        let (mut e0, mut e1) = (0.0f64, 0.0f64);
        for q in 0..t.n_points() {
            let mut s = 0.0;
            let mut sx = [0.0; 3];
            let mut g = [0.0; 3];
            let mut gx = [[0.0; 3]; 3];
            for e in t.row(q) {
                let i = t.index[e] as usize;
                s += t.value[e];
                for k in 0..dim {
                    sx[k] += t.value[e] * p.x[i * dim + k];
                    g[k] += t.grad[e * dim + k];
                    for l in 0..dim {
                        gx[k][l] += t.grad[e * dim + k] * p.x[i * dim + l];
                    }
                }
            }
            e0 = e0.max((s - 1.0).abs());
            for k in 0..dim {
                e0 = e0.max((sx[k] - pts[q * dim + k]).abs());
                e1 = e1.max(g[k].abs());
                for l in 0..dim {
                    e1 = e1.max((gx[k][l] - if k == l { 1.0 } else { 0.0 }).abs());
                }
            }
            // Rows sorted by particle index.
            let r = t.row(q);
            assert!(t.index[r].windows(2).all(|w| w[0] < w[1]));
        }
        (e0, e1)
    }

    fn random_points(rng: &mut Rng, lo: &[f64], hi: &[f64], n: usize) -> Vec<f64> {
        let mut v = Vec::new();
        for _ in 0..n {
            for k in 0..lo.len() {
                v.push(rng.range(lo[k], hi[k]));
            }
        }
        v
    }

    #[test]
    fn partition_of_unity_and_linear_reproduction_1d() {
        let mut rng = Rng::new(1);
        for factor in [1.5, 2.0, 2.7] {
            let p = ParticleSet::uniform_1d(-1.0, 2.0, 0.1, factor).expect("valid");
            let pts = random_points(&mut rng, &[-1.0], &[2.0], 500);
            let t = ShapeFunctions::evaluate(&p, &pts, true).expect("well conditioned");
            let (e0, e1) = reproduction_errors(&p, &pts, &t);
            println!("1D factor {factor}: value err {e0:.2e}, gradient err {e1:.2e}");
            assert!(e0 < 1e-12 && e1 < 1e-9, "{e0} {e1}");
        }
    }

    fn jittered_grid(n: usize, h: f64, jitter: f64, factor: f64, rng: &mut Rng) -> ParticleSet {
        let mut p = ParticleSet::uniform_2d([0.0, 0.0], [n as f64 * h, n as f64 * h], h, factor)
            .expect("valid");
        for v in p.x.iter_mut() {
            *v += jitter * h * rng.range(-1.0, 1.0);
        }
        p
    }

    #[test]
    fn partition_of_unity_and_linear_reproduction_2d_regular_and_jittered() {
        let mut rng = Rng::new(2);
        for jitter in [0.0, 0.2] {
            let p = jittered_grid(12, 0.5, jitter, 2.0, &mut rng);
            let pts = random_points(&mut rng, &[0.0, 0.0], &[6.0, 6.0], 400);
            let t = ShapeFunctions::evaluate(&p, &pts, true).expect("well conditioned");
            let (e0, e1) = reproduction_errors(&p, &pts, &t);
            println!("2D jitter {jitter}: value err {e0:.2e}, gradient err {e1:.2e}");
            assert!(e0 < 1e-12 && e1 < 1e-9, "{e0} {e1}");
        }
    }

    /// Dense row of values at one point (zeros for uncovered particles).
    fn dense_row(t: &ShapeTable, q: usize, n: usize) -> Vec<f64> {
        let mut v = vec![0.0; n];
        for e in t.row(q) {
            v[t.index[e] as usize] = t.value[e];
        }
        v
    }

    fn check_gradients_fd(p: &ParticleSet, pts: &[f64]) -> f64 {
        let dim = p.dim;
        let n = p.len();
        let t = ShapeFunctions::evaluate(p, pts, true).expect("well conditioned");
        let step = 1e-5 * p.support[0];
        let mut worst = 0.0f64;
        for q in 0..t.n_points() {
            let mut g = vec![0.0; n * dim];
            let mut gmax = 0.0f64;
            for e in t.row(q) {
                for k in 0..dim {
                    g[t.index[e] as usize * dim + k] = t.grad[e * dim + k];
                    gmax = gmax.max(t.grad[e * dim + k].abs());
                }
            }
            for k in 0..dim {
                let mut xp = pts[q * dim..(q + 1) * dim].to_vec();
                let mut xm = xp.clone();
                xp[k] += step;
                xm[k] -= step;
                let tp = ShapeFunctions::evaluate(p, &xp, false).expect("ok");
                let tm = ShapeFunctions::evaluate(p, &xm, false).expect("ok");
                let (vp, vm) = (dense_row(&tp, 0, n), dense_row(&tm, 0, n));
                for i in 0..n {
                    let fd = (vp[i] - vm[i]) / (2.0 * step);
                    worst = worst.max((fd - g[i * dim + k]).abs() / gmax);
                }
            }
        }
        worst
    }

    #[test]
    fn gradients_match_central_differences() {
        let mut rng = Rng::new(3);
        let p1 = ParticleSet::uniform_1d(0.0, 1.0, 0.05, 1.7).expect("valid");
        let pts1 = random_points(&mut rng, &[0.0], &[1.0], 100);
        let e1 = check_gradients_fd(&p1, &pts1);
        let p2 = jittered_grid(8, 0.25, 0.2, 1.8, &mut rng);
        let pts2 = random_points(&mut rng, &[0.0, 0.0], &[2.0, 2.0], 60);
        let e2 = check_gradients_fd(&p2, &pts2);
        println!("gradient vs FD, max relative error: 1D {e1:.2e}, 2D jittered {e2:.2e}");
        assert!(e1 < 1e-6 && e2 < 1e-6, "{e1} {e2}");
    }

    #[test]
    fn small_support_is_ill_conditioned_and_names_the_point() {
        let p = ParticleSet::uniform_1d(0.0, 1.0, 0.1, 0.4).expect("valid");
        // Point 0 sits on a particle (covered by one particle only), point 1 is between particles.
        let err = ShapeFunctions::evaluate(&p, &[0.3, 0.35], false).expect_err("must fail");
        let ShapeError::IllConditioned {
            point,
            ref position,
            rcond,
        } = err
        else {
            panic!("wrong error {err:?}")
        };
        assert_eq!(point, 0);
        assert_eq!(position, &vec![0.3]);
        assert!(rcond < 1e-6);
        let msg = err.to_string();
        println!("{msg}");
        assert!(
            msg.contains("point 0") && msg.contains("0.3") && msg.contains("support too small?")
        );
        assert!(!msg.contains('\n'));
        // 2D as well.
        let p2 = ParticleSet::uniform_2d([0.0, 0.0], [1.0, 1.0], 0.25, 0.4).expect("valid");
        assert!(matches!(
            ShapeFunctions::evaluate(&p2, &[0.5, 0.5, 0.1, 0.6], false),
            Err(ShapeError::IllConditioned { point: 0, .. })
        ));
    }

    #[test]
    fn bit_identical_on_repeat() {
        let p = ParticleSet::uniform_1d(0.0, 1.0, 0.1, 2.0).expect("valid");
        let pts: Vec<f64> = (0..37).map(|i| i as f64 / 36.0).collect();
        let a = ShapeFunctions::evaluate(&p, &pts, true).expect("ok");
        let b = ShapeFunctions::evaluate(&p, &pts, true).expect("ok");
        assert_eq!(a, b);
    }
}
