//! Stabilised conforming nodal integration (SCNI) on smoothing cells from a background grid.

use crate::geometry::Region;
use crate::particles::ParticleSet;
use crate::quadrature::Quadrature;
use crate::shape::{ShapeError, ShapeEvaluator, ShapeOptions};
use crate::table::ShapeTable;
use rayon::prelude::*;
use thiserror::Error;

/// Why SCNI cells could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScniError {
    /// A particle owns no background sub-cell (two particles too close for the sub-cell size).
    #[error("SCNI: particle {particle} at {position:?} owns no smoothing sub-cell (use more `scni_subcells`)")]
    NoCell {
        /// Particle index.
        particle: usize,
        /// Its reference position (length).
        position: [f64; 2],
    },
    /// `subcells` must be even and ≥ 2 (an odd count puts sub-cell centres half-way between grid particles).
    #[error("SCNI: `scni_subcells` must be even and at least 2, got {0}")]
    Subcells(usize),
    /// The particles are not 2D.
    #[error("SCNI: particle set has dimension {0}, expected 2")]
    Dimension(usize),
    /// Shape functions failed on a cell boundary.
    #[error("SCNI: {0}")]
    Shape(#[from] ShapeError),
}

/// Integration points with their gradient table: Gauss points or SCNI nodal points.
#[derive(Debug, Clone, PartialEq)]
pub struct Integration {
    /// Points and weights (for SCNI: the particles and their smoothing-cell areas, length²).
    pub quadrature: Quadrature,
    /// Gradients ∂N_I/∂X at each point (SCNI: the smoothed gradients b̃_I(x_L)). Values N_I(x_q) are
    /// stored for Gauss points; for SCNI the value slots are 0.
    pub table: ShapeTable,
    /// Whether these are SCNI points (point q = particle q).
    pub nodal: bool,
    /// SCNI only: points on the domain boundary used by the smoothing, with outward normal × edge
    /// length (length), interleaved `[x, y, n_x ℓ, n_y ℓ]` — the boundary rule consistent with the
    /// smoothed gradients (for tractions and the patch test).
    pub boundary: Vec<[f64; 4]>,
}

/// Builds SCNI (Chen, Wu, Yoon & You 2001) with nodal smoothing cells made of background sub-cells.
///
/// The bounding box is cut into square sub-cells of side h_s = spacing / `subcells` (for a graded layout
/// pass the finest spacing); a sub-cell whose
/// centre is inside the region belongs to the nearest particle (ties: the lower index). The smoothing cell
/// Ω_L of particle L is the union of its sub-cells — the cells partition the (staircase) domain and are
/// conforming — and the smoothed gradient is the boundary integral
///
/// ```text
///   b̃_I(x_L) = (1/A_L) ∮_{∂Ω_L} N_I(x) n(x) dΓ,     A_L = |Ω_L|
/// ```
///
/// with the midpoint rule on every sub-cell edge of ∂Ω_L. Because the cells conform, Σ_L A_L b̃_I(x_L)
/// = ∮_{∂Ω} N_I n dΓ (the interior edges cancel) and, since Σ_I N_I x_I = x pointwise,
/// Σ_I b̃_I(x_L) ⊗ x_I = (1/A_L)∮ x ⊗ n = I exactly for any edge rule exact on linears: the linear
/// patch test passes to round-off on any particle layout. No Voronoi diagram is needed.
pub fn scni(
    particles: &ParticleSet,
    region: &Region,
    spacing: f64,
    subcells: usize,
    options: &ShapeOptions,
) -> Result<Integration, ScniError> {
    if particles.dim != 2 {
        return Err(ScniError::Dimension(particles.dim));
    }
    if subcells < 2 || subcells % 2 != 0 {
        return Err(ScniError::Subcells(subcells));
    }
    let hs = spacing / subcells as f64;
    let (lo, hi) = region.bbox();
    let nx = ((hi[0] - lo[0]) / hs - 1e-9).ceil().max(1.0) as usize;
    let ny = ((hi[1] - lo[1]) / hs - 1e-9).ceil().max(1.0) as usize;
    let n = particles.len();
    // Particle buckets of side `spacing`.
    let bx = ((hi[0] - lo[0]) / spacing).floor() as usize + 1;
    let by = ((hi[1] - lo[1]) / spacing).floor() as usize + 1;
    let bucket_of = |p: &[f64]| -> (usize, usize) {
        let i = (((p[0] - lo[0]) / spacing).floor().max(0.0) as usize).min(bx - 1);
        let j = (((p[1] - lo[1]) / spacing).floor().max(0.0) as usize).min(by - 1);
        (i, j)
    };
    let mut bstart = vec![0usize; bx * by + 1];
    for i in 0..n {
        let (a, b) = bucket_of(particles.position(i));
        bstart[a + bx * b + 1] += 1;
    }
    for c in 0..bx * by {
        bstart[c + 1] += bstart[c];
    }
    let mut fill = bstart.clone();
    let mut bitems = vec![0u32; n];
    for i in 0..n {
        let (a, b) = bucket_of(particles.position(i));
        bitems[fill[a + bx * b]] = i as u32;
        fill[a + bx * b] += 1;
    }
    // Owner of every sub-cell (u32::MAX = outside the region).
    const NONE: u32 = u32::MAX;
    let rows: Vec<Vec<u32>> = (0..ny)
        .into_par_iter()
        .map(|j| {
            (0..nx)
                .map(|i| {
                    let c = [lo[0] + (i as f64 + 0.5) * hs, lo[1] + (j as f64 + 0.5) * hs];
                    if !region.contains(c, 1e-12 * hs) {
                        return NONE;
                    }
                    let (a, b) = bucket_of(&c);
                    let (a, b) = (a as isize, b as isize);
                    let mut best = (f64::INFINITY, NONE);
                    // Rings of buckets around the centre's bucket, outwards (graded layouts can have
                    // their nearest particle several buckets away); ring r + 1 is at least r buckets
                    // away, so stop once the best distance is below that.
                    let rmax = bx.max(by) as isize;
                    let mut r = 0isize;
                    loop {
                        for bj in (b - r).max(0)..=(b + r).min(by as isize - 1) {
                            for bi in (a - r).max(0)..=(a + r).min(bx as isize - 1) {
                                if (bi - a).abs().max((bj - b).abs()) != r {
                                    continue;
                                }
                                let k = bi as usize + bx * bj as usize;
                                for &p in &bitems[bstart[k]..bstart[k + 1]] {
                                    let x = particles.position(p as usize);
                                    let d2 = (x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2);
                                    if d2 < best.0 || (d2 == best.0 && p < best.1) {
                                        best = (d2, p);
                                    }
                                }
                            }
                        }
                        let reach = r as f64 * spacing;
                        if (best.1 != NONE && best.0 < reach * reach) || r >= rmax {
                            break;
                        }
                        r += 1;
                    }
                    best.1
                })
                .collect()
        })
        .collect();
    let owner: Vec<u32> = rows.into_iter().flatten().collect();
    // Sub-cells per particle (CSR, ascending cell index).
    let mut cstart = vec![0usize; n + 1];
    for &o in &owner {
        if o != NONE {
            cstart[o as usize + 1] += 1;
        }
    }
    for i in 0..n {
        cstart[i + 1] += cstart[i];
    }
    if let Some(p) = (0..n).find(|&i| cstart[i + 1] == cstart[i]) {
        let x = particles.position(p);
        return Err(ScniError::NoCell {
            particle: p,
            position: [x[0], x[1]],
        });
    }
    let mut cfill = cstart.clone();
    let mut cells = vec![0u32; owner.len()];
    for (c, &o) in owner.iter().enumerate() {
        if o != NONE {
            cells[cfill[o as usize]] = c as u32;
            cfill[o as usize] += 1;
        }
    }
    let eval = ShapeEvaluator::new(particles);
    let owner_at = |i: isize, j: isize| -> u32 {
        if i < 0 || j < 0 || i >= nx as isize || j >= ny as isize {
            NONE
        } else {
            owner[i as usize + nx * j as usize]
        }
    };
    const CHUNK: usize = 256;
    type Part = (ShapeTable, Vec<f64>, Vec<[f64; 4]>);
    let parts: Vec<Result<Part, ScniError>> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|ch| {
            let (p0, p1) = (ch * CHUNK, ((ch + 1) * CHUNK).min(n));
            // Edge points of every particle of the chunk: (particle, point, n ℓ, on domain boundary).
            let mut pts = Vec::new();
            let mut nl = Vec::new();
            let mut estart = vec![0usize];
            let mut boundary = Vec::new();
            for l in p0..p1 {
                for &c in &cells[cstart[l]..cstart[l + 1]] {
                    let (i, j) = ((c as usize % nx) as isize, (c as usize / nx) as isize);
                    let x0 = lo[0] + i as f64 * hs;
                    let y0 = lo[1] + j as f64 * hs;
                    let x1 = lo[0] + (i + 1) as f64 * hs;
                    let y1 = lo[1] + (j + 1) as f64 * hs;
                    let xm = lo[0] + (i as f64 + 0.5) * hs;
                    let ym = lo[1] + (j as f64 + 0.5) * hs;
                    for (nb, p, v) in [
                        (owner_at(i - 1, j), [x0, ym], [-hs, 0.0]),
                        (owner_at(i + 1, j), [x1, ym], [hs, 0.0]),
                        (owner_at(i, j - 1), [xm, y0], [0.0, -hs]),
                        (owner_at(i, j + 1), [xm, y1], [0.0, hs]),
                    ] {
                        if nb != l as u32 {
                            pts.extend_from_slice(&p);
                            nl.push(v);
                            if nb == NONE {
                                boundary.push([p[0], p[1], v[0], v[1]]);
                            }
                        }
                    }
                }
                estart.push(nl.len());
            }
            let t = eval.evaluate(&pts, 0, false, options)?;
            let mut out = ShapeTable {
                dim: 2,
                offsets: vec![0],
                ..ShapeTable::default()
            };
            let mut areas = Vec::with_capacity(p1 - p0);
            let mut acc: Vec<(u32, f64, f64)> = Vec::new();
            for (k, l) in (p0..p1).enumerate() {
                let area = (cstart[l + 1] - cstart[l]) as f64 * hs * hs;
                acc.clear();
                for e in estart[k]..estart[k + 1] {
                    for r in t.row(e) {
                        let v = t.value[r];
                        acc.push((t.index[r], v * nl[e][0], v * nl[e][1]));
                    }
                }
                acc.sort_by_key(|a| a.0);
                let mut it = acc.iter().peekable();
                while let Some(&(i, mut gx, mut gy)) = it.next() {
                    while let Some(&&(j, hx, hy)) = it.peek() {
                        if j != i {
                            break;
                        }
                        gx += hx;
                        gy += hy;
                        it.next();
                    }
                    out.index.push(i);
                    out.value.push(0.0);
                    out.grad.push(gx / area);
                    out.grad.push(gy / area);
                }
                out.offsets.push(out.index.len());
                areas.push(area);
            }
            Ok((out, areas, boundary))
        })
        .collect();
    let mut table = ShapeTable {
        dim: 2,
        offsets: vec![0],
        ..ShapeTable::default()
    };
    let mut quadrature = Quadrature {
        dim: 2,
        points: particles.x.clone(),
        weights: Vec::with_capacity(n),
    };
    let mut boundary = Vec::new();
    for part in parts {
        let (t, a, b) = part?;
        let base = table.index.len();
        table
            .offsets
            .extend(t.offsets[1..].iter().map(|o| o + base));
        table.index.extend_from_slice(&t.index);
        table.value.extend_from_slice(&t.value);
        table.grad.extend_from_slice(&t.grad);
        quadrature.weights.extend_from_slice(&a);
        boundary.extend_from_slice(&b);
    }
    Ok(Integration {
        quadrature,
        table,
        nodal: true,
        boundary,
    })
}

/// Background-cell Gauss integration (n × n points per cell): gradients and values at the points.
pub fn gauss(
    particles: &ParticleSet,
    quadrature: Quadrature,
    options: &ShapeOptions,
) -> Result<Integration, ShapeError> {
    let table =
        crate::shape::ShapeFunctions::evaluate_with(particles, &quadrature.points, true, options)?;
    Ok(Integration {
        quadrature,
        table,
        nodal: false,
        boundary: Vec::new(),
    })
}
