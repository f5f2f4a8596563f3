//! Periodicity along x: shape functions and Gauss integration of a particle set that repeats with a
//! period L along x (the 2D coupled strip: a hexagonal atom strip periodic along x lying across the
//! particle plate).
//!
//! The particles given are the primary cell (their x coordinates span less than one period; a
//! periodic grid does not repeat its first column at x₀ + L). Shape functions of the periodic set are
//! those of the infinite set {X_I + k L ê_x}: a site is wrapped into the primary cell
//! [x₀, x₀ + L) (x₀ = the smallest particle x), the images of every particle whose support reaches the
//! primary cell are added, the ordinary RK shape functions ([`ShapeFunctions::evaluate`]) are evaluated
//! on that extended set, and each image's entry is folded back onto its primary particle (entries of
//! the same particle in one row summed — possible only when a support exceeds half the period — rows
//! in ascending particle index). Because every particle that can cover a site is present, the result is
//! exactly the RK function of the infinite periodic set.
//!
//! On a uniform aligned grid with support radius 2h per axis the RK functions (linear basis) are the
//! tensor cubic B-splines: they already form a partition of unity and reproduce linears, so the RK
//! correction is the identity. Gauss cells whose lines are the particle grid lines then integrate their
//! gradients exactly (piecewise polynomials of degree ≤ 3 per axis, 2×2 Gauss): a uniform strain is in
//! exact force balance at every particle whose support stays a spacing away from the y-edges.

use crate::particles::ParticleSet;
use crate::quadrature::{GaussQuadrature, Quadrature};
use crate::scni::Integration;
use crate::shape::{ShapeError, ShapeFunctions};
use crate::table::ShapeTable;
use thiserror::Error;

/// Why a periodic shape table or integration could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PeriodicError {
    /// Invalid input; the message names it (one line).
    #[error("periodic: {0}")]
    Input(String),
    /// The shape functions failed at a site (point index as given, position wrapped).
    #[error("periodic: {0}")]
    Shape(#[from] ShapeError),
}

fn input(msg: String) -> PeriodicError {
    PeriodicError::Input(msg)
}

/// Smallest particle x (the left end of the primary cell) after validating the particle set and the
/// period against each other.
fn primary_origin(particles: &ParticleSet, period: f64) -> Result<f64, PeriodicError> {
    if particles.dim != 2 {
        return Err(input(format!(
            "particle set has dimension {}, expected 2",
            particles.dim
        )));
    }
    if particles.is_empty() {
        return Err(input("empty particle set".into()));
    }
    if !(period.is_finite() && period > 0.0) {
        return Err(input(format!(
            "period must be positive and finite, got {period}"
        )));
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..particles.len() {
        lo = lo.min(particles.x[2 * i]);
        hi = hi.max(particles.x[2 * i]);
    }
    if hi - lo >= period * (1.0 - 1e-12) {
        return Err(input(format!(
            "particles span {} along x, not less than the period {period} (a periodic grid must not repeat its first column)",
            hi - lo
        )));
    }
    Ok(lo)
}

/// Wraps `x` into [x0, x0 + period).
#[inline]
pub fn wrap_x(x: f64, x0: f64, period: f64) -> f64 {
    let w = x0 + (x - x0).rem_euclid(period);
    if w >= x0 + period {
        x0
    } else {
        w
    }
}

/// The primary particles followed by every image X_I + k L ê_x (k ≠ 0, k ascending, then I ascending)
/// whose support reaches [x0, x0 + L); and the primary index of every particle of the extended set.
fn extended_set(
    particles: &ParticleSet,
    x0: f64,
    period: f64,
) -> Result<(ParticleSet, Vec<u32>), PeriodicError> {
    let n = particles.len();
    let amax = (0..n)
        .map(|i| particles.support[2 * i])
        .fold(0.0f64, f64::max);
    let kmax = (amax / period).ceil() as i64 + 1;
    let mut x = particles.x.clone();
    let mut support = particles.support.clone();
    let mut map: Vec<u32> = (0..n as u32).collect();
    for k in -kmax..=kmax {
        if k == 0 {
            continue;
        }
        for i in 0..n {
            let xi = particles.x[2 * i] + k as f64 * period;
            let a = particles.support[2 * i];
            if xi - a < x0 + period && xi + a > x0 {
                x.push(xi);
                x.push(particles.x[2 * i + 1]);
                support.push(a);
                support.push(particles.support[2 * i + 1]);
                map.push(i as u32);
            }
        }
    }
    let ext = ParticleSet::new(2, x, support)
        .map_err(|e| input(format!("extended particle set: {e}")))?;
    Ok((ext, map))
}

/// Shape functions N_I (and ∇N_I, per length, when `gradients`) of the x-periodic particle set at
/// `sites` (flat `[x0, y0, x1, y1, …]`, length in scene units; any x, wrapped into the primary cell),
/// with period `period` (length) along x. Row `p` of the table holds the primary particle indices that
/// cover site `p`, ascending, with images folded onto them (see the module documentation). Errors on a
/// non-2D or empty particle set, a non-positive period, particles spanning a period or more along x, an
/// odd-length `sites`, or a site the particles do not cover well enough ([`ShapeError`]).
pub fn shape_table_periodic_x(
    particles: &ParticleSet,
    sites: &[f64],
    period: f64,
    gradients: bool,
) -> Result<ShapeTable, PeriodicError> {
    let x0 = primary_origin(particles, period)?;
    if sites.len() % 2 != 0 {
        return Err(input(format!(
            "sites has odd length {} (expected [x, y] pairs)",
            sites.len()
        )));
    }
    if let Some(k) = sites.iter().position(|v| !v.is_finite()) {
        return Err(input(format!("site {} has a non-finite coordinate", k / 2)));
    }
    let wrapped: Vec<f64> = sites
        .chunks_exact(2)
        .flat_map(|s| [wrap_x(s[0], x0, period), s[1]])
        .collect();
    let (ext, map) = extended_set(particles, x0, period)?;
    let t = ShapeFunctions::evaluate(&ext, &wrapped, gradients)?;
    Ok(fold(&t, &map, gradients))
}

/// Folds an extended-set table onto primary indices: per row, entries sorted by primary index (stable:
/// equal indices keep the extended order), equal indices summed in that order.
fn fold(t: &ShapeTable, map: &[u32], gradients: bool) -> ShapeTable {
    let mut out = ShapeTable {
        dim: 2,
        offsets: Vec::with_capacity(t.offsets.len()),
        index: Vec::with_capacity(t.index.len()),
        value: Vec::with_capacity(t.value.len()),
        grad: Vec::with_capacity(t.grad.len()),
    };
    out.offsets.push(0);
    let mut row: Vec<(u32, usize)> = Vec::new();
    for p in 0..t.n_points() {
        row.clear();
        row.extend(t.row(p).map(|e| (map[t.index[e] as usize], e)));
        row.sort_by_key(|r| r.0);
        let mut k = 0;
        while k < row.len() {
            let i = row[k].0;
            let (mut v, mut gx, mut gy) = (0.0, 0.0, 0.0);
            while k < row.len() && row[k].0 == i {
                let e = row[k].1;
                v += t.value[e];
                if gradients {
                    gx += t.grad[2 * e];
                    gy += t.grad[2 * e + 1];
                }
                k += 1;
            }
            out.index.push(i);
            out.value.push(v);
            if gradients {
                out.grad.push(gx);
                out.grad.push(gy);
            }
        }
        out.offsets.push(out.index.len());
    }
    out
}

fn check_breaks(name: &str, b: &[f64]) -> Result<(), PeriodicError> {
    if b.len() < 2 {
        return Err(input(format!(
            "{name} needs at least two breakpoints, got {}",
            b.len()
        )));
    }
    if let Some(k) = b.iter().position(|v| !v.is_finite()) {
        return Err(input(format!("{name}[{k}] is not finite")));
    }
    if let Some(k) = (1..b.len()).find(|&k| b[k] <= b[k - 1]) {
        return Err(input(format!(
            "{name} must be strictly increasing: {name}[{k}] = {} ≤ {name}[{}] = {}",
            b[k],
            k - 1,
            b[k - 1]
        )));
    }
    Ok(())
}

/// Tensor Gauss–Legendre integration (`order` × `order` points per cell, 1..=8) on the cells
/// `[x_breaks[i], x_breaks[i+1]] × [y_breaks[j], y_breaks[j+1]]` (length), with the shape table of the
/// x-periodic particle set ([`shape_table_periodic_x`], period `period`, length). `x_breaks` must span
/// exactly one period (within 1e-12 relative); breaks strictly increasing and finite. Points are stored
/// at their positions as given (not wrapped), cell by cell (j outer, i inner), within a cell y-Gauss
/// index outer; weights in length². The result goes to [`crate::PlaneModel::new`] like any
/// [`crate::scni::gauss`] integration: lumped mass, internal force and conduction all use the folded
/// table.
pub fn gauss_periodic_x(
    particles: &ParticleSet,
    x_breaks: &[f64],
    y_breaks: &[f64],
    order: usize,
    period: f64,
) -> Result<Integration, PeriodicError> {
    check_breaks("x_breaks", x_breaks)?;
    check_breaks("y_breaks", y_breaks)?;
    if !(period.is_finite() && period > 0.0) {
        return Err(input(format!(
            "period must be positive and finite, got {period}"
        )));
    }
    let span = x_breaks[x_breaks.len() - 1] - x_breaks[0];
    if (span - period).abs() > 1e-12 * period {
        return Err(input(format!(
            "x_breaks span {span}, not one period {period} (relative difference {:.3e} > 1e-12)",
            (span - period).abs() / period
        )));
    }
    if order < 1 {
        return Err(input(format!(
            "Gauss order must be at least 1, got {order}"
        )));
    }
    let (xi, wi) = GaussQuadrature::legendre(order).map_err(|e| input(e.to_string()))?;
    let mut q = Quadrature {
        dim: 2,
        ..Quadrature::default()
    };
    for yc in y_breaks.windows(2) {
        let (cy, hy) = (0.5 * (yc[0] + yc[1]), 0.5 * (yc[1] - yc[0]));
        for xc in x_breaks.windows(2) {
            let (cx, hx) = (0.5 * (xc[0] + xc[1]), 0.5 * (xc[1] - xc[0]));
            for (b, wb) in xi.iter().zip(&wi) {
                for (a, wa) in xi.iter().zip(&wi) {
                    q.points.push(cx + hx * a);
                    q.points.push(cy + hy * b);
                    q.weights.push(hx * hy * wa * wb);
                }
            }
        }
    }
    let table = shape_table_periodic_x(particles, &q.points, period, true)?;
    Ok(Integration {
        quadrature: q,
        table,
        nodal: false,
        boundary: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_is_into_the_primary_cell() {
        assert_eq!(wrap_x(1.5, 0.0, 1.0), 0.5);
        assert_eq!(wrap_x(-0.25, 0.0, 1.0), 0.75);
        assert_eq!(wrap_x(-1e-18, 0.0, 1.0), 0.0);
        assert!((wrap_x(7.3, 2.0, 2.5) - 2.3).abs() < 1e-14);
    }

    #[test]
    fn inputs_are_validated_with_one_line_errors() {
        let p = ParticleSet::grid_2d([0.0, 0.0], [8, 6], [0.5, 0.5], 2.0).expect("grid");
        let xb: Vec<f64> = (0..=8).map(|i| i as f64 * 0.5).collect();
        let yb: Vec<f64> = (0..=5).map(|j| j as f64 * 0.5).collect();
        let cases = [
            gauss_periodic_x(&p, &xb, &yb, 2, 4.0 * (1.0 + 1e-9)),
            gauss_periodic_x(&p, &xb, &[0.0, 0.5, 0.5, 1.0], 2, 4.0),
            gauss_periodic_x(&p, &xb, &yb, 0, 4.0),
            gauss_periodic_x(&p, &xb, &yb, 2, -4.0),
            gauss_periodic_x(&p, &xb[..8], &yb, 2, 3.5), // particles span 3.5 = period
        ];
        for c in cases {
            let e = c.expect_err("must fail").to_string();
            println!("{e}");
            assert!(!e.contains('\n') && e.starts_with("periodic: "));
        }
        assert!(gauss_periodic_x(&p, &xb, &yb, 2, 4.0).is_ok());
        assert!(shape_table_periodic_x(&p, &[0.1, 0.2, 0.3], 4.0, false).is_err());
    }
}
