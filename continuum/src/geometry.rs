//! Plane geometry: polygons with holes, particle layouts on them, named boundary sets.

use crate::particles::ParticleSet;
use thiserror::Error;

/// Invalid geometry input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GeometryError {
    /// A polygon's last vertex does not repeat its first.
    #[error("polygon `{name}` is not closed: first vertex {first:?} differs from last vertex {last:?} (repeat the first vertex at the end)")]
    Unclosed {
        /// Which polygon (`outer` or `hole N`).
        name: String,
        /// First vertex (length).
        first: [f64; 2],
        /// Last vertex (length).
        last: [f64; 2],
    },
    /// Fewer than three distinct vertices, a non-finite vertex or zero area.
    #[error("polygon `{name}` is degenerate ({why})")]
    Degenerate {
        /// Which polygon.
        name: String,
        /// What is wrong.
        why: &'static str,
    },
    /// A named boundary set selects no particle.
    #[error("boundary `{name}` from {from:?} to {to:?} has no particles within {tol:e} of it (the particle layout leaves it empty)")]
    EmptyBoundary {
        /// Boundary name.
        name: String,
        /// Segment start (length).
        from: [f64; 2],
        /// Segment end (length).
        to: [f64; 2],
        /// Distance tolerance (length).
        tol: f64,
    },
    /// A refined zone is invalid.
    #[error("refine zone {zone} (min {min:?}, max {max:?}, spacing {spacing}): {why}")]
    Refine {
        /// Zone index (0-based, in the order given).
        zone: usize,
        /// Lower corner (length).
        min: [f64; 2],
        /// Upper corner (length).
        max: [f64; 2],
        /// Its spacing (length).
        spacing: f64,
        /// What is wrong.
        why: String,
    },
    /// A layout parameter is out of range.
    #[error("particle layout: `{name}` {why}, got {value}")]
    Layout {
        /// Parameter.
        name: &'static str,
        /// Allowed range.
        why: &'static str,
        /// Value given.
        value: f64,
    },
}

/// A closed polygon region with holes (even–odd rule), vertices in length units.
///
/// Each ring is stored closed (last vertex = first). Points on an edge count as inside.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// Outer ring, closed.
    pub outer: Vec<[f64; 2]>,
    /// Hole rings, closed.
    pub holes: Vec<Vec<[f64; 2]>>,
}

fn check_ring(name: String, ring: &[[f64; 2]]) -> Result<(), GeometryError> {
    if ring.iter().flatten().any(|v| !v.is_finite()) {
        return Err(GeometryError::Degenerate {
            name,
            why: "non-finite vertex",
        });
    }
    if ring.len() < 4 {
        return Err(GeometryError::Degenerate {
            name,
            why: "fewer than three distinct vertices",
        });
    }
    let (first, last) = (ring[0], ring[ring.len() - 1]);
    if first != last {
        return Err(GeometryError::Unclosed { name, first, last });
    }
    if signed_area(ring).abs() <= 0.0 {
        return Err(GeometryError::Degenerate {
            name,
            why: "zero area",
        });
    }
    Ok(())
}

/// Shoelace area of a closed ring (positive counter-clockwise).
fn signed_area(ring: &[[f64; 2]]) -> f64 {
    0.5 * ring
        .windows(2)
        .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
        .sum::<f64>()
}

/// Distance from `p` to segment `a`–`b`.
pub fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (ex, ey) = (p[0] - a[0] - t * dx, p[1] - a[1] - t * dy);
    (ex * ex + ey * ey).sqrt()
}

/// Even–odd crossing test of one closed ring.
fn ring_crosses(ring: &[[f64; 2]], p: [f64; 2]) -> bool {
    let mut inside = false;
    for w in ring.windows(2) {
        let (a, b) = (w[0], w[1]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

impl Region {
    /// Validates the rings: each closed (last = first), ≥ 3 distinct vertices, finite, non-zero area.
    pub fn new(outer: Vec<[f64; 2]>, holes: Vec<Vec<[f64; 2]>>) -> Result<Self, GeometryError> {
        check_ring("outer".into(), &outer)?;
        for (i, h) in holes.iter().enumerate() {
            check_ring(format!("hole {i}"), h)?;
        }
        Ok(Self { outer, holes })
    }

    /// The rectangle [min, max] as a region.
    pub fn rectangle(min: [f64; 2], max: [f64; 2]) -> Result<Self, GeometryError> {
        Self::new(
            vec![min, [max[0], min[1]], max, [min[0], max[1]], min],
            vec![],
        )
    }

    /// Area (length²): |outer| − Σ |holes|.
    pub fn area(&self) -> f64 {
        signed_area(&self.outer).abs()
            - self.holes.iter().map(|h| signed_area(h).abs()).sum::<f64>()
    }

    /// Bounding box (min, max) of the outer ring.
    pub fn bbox(&self) -> ([f64; 2], [f64; 2]) {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for v in &self.outer {
            for k in 0..2 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        (lo, hi)
    }

    /// Distance from `p` to the nearest edge of any ring (length).
    pub fn boundary_distance(&self, p: [f64; 2]) -> f64 {
        std::iter::once(&self.outer)
            .chain(&self.holes)
            .flat_map(|r| r.windows(2).map(move |w| segment_distance(p, w[0], w[1])))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether `p` is strictly inside by the even–odd rule (outer minus holes).
    pub fn contains_strict(&self, p: [f64; 2]) -> bool {
        ring_crosses(&self.outer, p) && !self.holes.iter().any(|h| ring_crosses(h, p))
    }

    /// Whether `p` is inside or within `tol` (length) of the boundary.
    pub fn contains(&self, p: [f64; 2], tol: f64) -> bool {
        self.contains_strict(p) || self.boundary_distance(p) <= tol
    }
}

/// How particles are laid out on a region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// Grid spacing h (length).
    pub spacing: f64,
    /// Support radius a = support_factor × h (dimensionless).
    pub support_factor: f64,
    /// Random displacement of interior particles, uniform in ±jitter·h per axis (dimensionless, < 0.5).
    pub jitter: f64,
    /// Seed of the jitter (SplitMix64).
    pub seed: u64,
}

/// A refined zone of a graded layout: the axis-aligned rectangle [min, max] filled with its own grid of
/// spacing `spacing` (length), anchored at `min`; particles there get support = support_factor ×
/// `spacing`. Zones listed later take precedence where they overlap earlier ones (nest a finer zone
/// after the zone it sits in).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineZone {
    /// Lower corner (length).
    pub min: [f64; 2],
    /// Upper corner (length).
    pub max: [f64; 2],
    /// Particle spacing inside the zone (length).
    pub spacing: f64,
}

/// One grid level of a graded layout: (lower corner, upper corner, spacing, intervals per axis).
type Level = ([f64; 2], [f64; 2], f64, [usize; 2]);

/// Distance from `p` to the closed rectangle [min, max] (0 inside).
fn rect_distance(p: [f64; 2], min: [f64; 2], max: [f64; 2]) -> f64 {
    let dx = (min[0] - p[0]).max(0.0).max(p[0] - max[0]);
    let dy = (min[1] - p[1]).max(0.0).max(p[1] - max[1]);
    (dx * dx + dy * dy).sqrt()
}

/// SplitMix64 uniform in [0, 1).
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

impl ParticleSet {
    /// Particles on a square grid of spacing h anchored at the region's bounding-box minimum, kept when
    /// inside or within 1e-9 h of the boundary. Particles within 1e-9 h of the boundary stay put; the
    /// others move by ±jitter·h per axis (a move that would leave the region, or come closer than
    /// 0.05 h to the boundary, is not made). Uniform: [`ParticleSet::on_region_refined`] with no zone.
    pub fn on_region(region: &Region, layout: &Layout) -> Result<Self, GeometryError> {
        Self::on_region_refined(region, layout, &[])
    }

    /// A graded layout: the uniform grid of `layout.spacing` outside the refined `zones`, and inside
    /// each zone its own grid of the zone's spacing h_z, anchored at the zone's `min` (the zone's extent
    /// must be a whole number of h_z on both axes, so its edges carry particles). Support =
    /// support_factor × the particle's own (local) spacing. A grid point of one level (the base grid,
    /// or zone k) is dropped when it lies within ½ h_j of a later zone j (later zones take
    /// precedence), so particles of different levels stay ≥ ½ h_j apart. Jitter is ±jitter × the local
    /// spacing. Each zone must lie inside the region's bounding box and contain at least one particle.
    pub fn on_region_refined(
        region: &Region,
        layout: &Layout,
        zones: &[RefineZone],
    ) -> Result<Self, GeometryError> {
        let h = layout.spacing;
        if !(h.is_finite() && h > 0.0) {
            return Err(GeometryError::Layout {
                name: "spacing",
                why: "must be positive",
                value: h,
            });
        }
        if !(layout.jitter.is_finite() && (0.0..0.5).contains(&layout.jitter)) {
            return Err(GeometryError::Layout {
                name: "jitter",
                why: "must be in [0, 0.5)",
                value: layout.jitter,
            });
        }
        if !(layout.support_factor.is_finite() && layout.support_factor > 0.0) {
            return Err(GeometryError::Layout {
                name: "support_factor",
                why: "must be positive",
                value: layout.support_factor,
            });
        }
        let (lo, hi) = region.bbox();
        let zerr = |k: usize, z: &RefineZone, why: String| GeometryError::Refine {
            zone: k,
            min: z.min,
            max: z.max,
            spacing: z.spacing,
            why,
        };
        // Levels: (lower corner, upper corner, spacing, counts per axis); level 0 = base grid.
        let mut levels: Vec<Level> = vec![(
            lo,
            hi,
            h,
            [
                ((hi[0] - lo[0]) / h + 1e-9).floor() as usize,
                ((hi[1] - lo[1]) / h + 1e-9).floor() as usize,
            ],
        )];
        for (k, z) in zones.iter().enumerate() {
            let hz = z.spacing;
            if !(hz.is_finite() && hz > 0.0) {
                return Err(zerr(k, z, "spacing must be positive and finite".into()));
            }
            if z.min.iter().chain(&z.max).any(|v| !v.is_finite())
                || !(z.min[0] < z.max[0] && z.min[1] < z.max[1])
            {
                return Err(zerr(
                    k,
                    z,
                    "needs finite corners with min < max on both axes".into(),
                ));
            }
            let tol = 1e-9 * h.max(hz);
            if z.min[0] < lo[0] - tol
                || z.min[1] < lo[1] - tol
                || z.max[0] > hi[0] + tol
                || z.max[1] > hi[1] + tol
            {
                return Err(zerr(
                    k,
                    z,
                    format!("lies outside the region (bounding box {lo:?} to {hi:?})"),
                ));
            }
            let mut n = [0usize; 2];
            for a in 0..2 {
                let r = (z.max[a] - z.min[a]) / hz;
                if (r - r.round()).abs() > 1e-9 * r.max(1.0) {
                    return Err(zerr(
                        k,
                        z,
                        format!(
                            "extent {} along axis {a} is not a whole number of spacings ({r})",
                            z.max[a] - z.min[a]
                        ),
                    ));
                }
                n[a] = r.round() as usize;
            }
            levels.push((z.min, z.max, hz, n));
        }
        let mut rng = layout.seed ^ 0x5DEE_CE66_D1CE_4E5B;
        let mut x = Vec::new();
        let mut support = Vec::new();
        for (l, &(min, _, s, n)) in levels.iter().enumerate() {
            let tol = 1e-9 * s;
            let before = x.len();
            for j in 0..=n[1] {
                for i in 0..=n[0] {
                    let p = [min[0] + i as f64 * s, min[1] + j as f64 * s];
                    if !region.contains(p, tol) {
                        continue;
                    }
                    if levels[l + 1..]
                        .iter()
                        .any(|&(zmin, zmax, hz, _)| rect_distance(p, zmin, zmax) < 0.5 * hz)
                    {
                        continue;
                    }
                    let (u, v) = (splitmix(&mut rng), splitmix(&mut rng));
                    let mut q = p;
                    if layout.jitter > 0.0 && region.boundary_distance(p) > tol {
                        let cand = [
                            p[0] + layout.jitter * s * (2.0 * u - 1.0),
                            p[1] + layout.jitter * s * (2.0 * v - 1.0),
                        ];
                        if region.contains_strict(cand) && region.boundary_distance(cand) > 0.05 * s
                        {
                            q = cand;
                        }
                    }
                    x.extend_from_slice(&q);
                    support.extend_from_slice(&[layout.support_factor * s; 2]);
                }
            }
            if l > 0 && x.len() == before {
                let z = &zones[l - 1];
                return Err(zerr(
                    l - 1,
                    z,
                    "holds no particle (outside the region, or covered by later zones)".into(),
                ));
            }
        }
        ParticleSet::new(2, x, support).map_err(|_| GeometryError::Layout {
            name: "spacing",
            why: "gives no particle inside the region",
            value: h,
        })
    }

    /// Indices of the particles within `tol` (length) of segment `from`–`to`, ascending; an empty
    /// selection is an error naming the boundary.
    pub fn boundary_set(
        &self,
        name: &str,
        from: [f64; 2],
        to: [f64; 2],
        tol: f64,
    ) -> Result<Vec<usize>, GeometryError> {
        let sel: Vec<usize> = (0..self.len())
            .filter(|&i| {
                let p = self.position(i);
                segment_distance([p[0], p[1]], from, to) <= tol
            })
            .collect();
        if sel.is_empty() {
            return Err(GeometryError::EmptyBoundary {
                name: name.to_string(),
                from,
                to,
                tol,
            });
        }
        Ok(sel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_with_hole_contains_and_area() {
        let outer = vec![[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [0.0, 0.0]];
        let hole = vec![[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0], [1.0, 1.0]];
        let r = Region::new(outer, vec![hole]).expect("valid");
        assert!((r.area() - 15.0).abs() < 1e-14);
        assert!(r.contains([0.5, 0.5], 0.0));
        assert!(!r.contains([1.5, 1.5], 0.0));
        assert!(r.contains([1.0, 1.5], 1e-12)); // on the hole's edge
        assert!(!r.contains([4.5, 1.0], 0.0));
        let p = ParticleSet::on_region(
            &r,
            &Layout {
                spacing: 0.5,
                support_factor: 2.0,
                jitter: 0.0,
                seed: 1,
            },
        )
        .expect("valid");
        assert_eq!(p.len(), 81 - 1); // the hole's centre (1.5, 1.5) is the only grid point dropped
    }

    #[test]
    fn graded_layout_has_local_supports_and_bad_zones_are_errors() {
        let r = Region::rectangle([0.0, 0.0], [1.0, 1.0]).expect("valid");
        let lay = Layout {
            spacing: 0.25,
            support_factor: 2.0,
            jitter: 0.0,
            seed: 1,
        };
        let zone = RefineZone {
            min: [0.5, 0.5],
            max: [1.0, 1.0],
            spacing: 0.125,
        };
        let p = ParticleSet::on_region_refined(&r, &lay, &[zone]).expect("graded");
        // Base 5×5 minus the 9 points within ½·0.125 of the zone, plus the zone's 5×5.
        assert_eq!(p.len(), 25 - 9 + 25);
        for i in 0..p.len() {
            let x = p.position(i);
            let inside = x[0] >= 0.5 - 1e-12 && x[1] >= 0.5 - 1e-12;
            let want = if inside { 0.25 } else { 0.5 };
            assert_eq!(p.support_of(i), &[want, want], "particle {i} at {x:?}");
        }
        for (bad, what) in [
            (
                RefineZone {
                    spacing: 0.0,
                    ..zone
                },
                "spacing must be positive",
            ),
            (
                RefineZone {
                    spacing: -0.1,
                    ..zone
                },
                "spacing must be positive",
            ),
            (
                RefineZone {
                    min: [1.5, 0.0],
                    max: [2.0, 0.5],
                    ..zone
                },
                "outside the region",
            ),
            (
                RefineZone {
                    min: [0.5, 0.5],
                    max: [1.0, 1.0],
                    spacing: 0.3,
                },
                "whole number of spacings",
            ),
            (
                RefineZone {
                    min: [0.5, 0.5],
                    max: [0.5, 1.0],
                    ..zone
                },
                "min < max",
            ),
        ] {
            let e = ParticleSet::on_region_refined(&r, &lay, &[zone, bad]).expect_err("bad zone");
            let msg = e.to_string();
            assert!(
                matches!(e, GeometryError::Refine { zone: 1, .. }) && msg.contains(what),
                "{msg}"
            );
            assert!(!msg.contains('\n'));
        }
        // A zone in a hole of the region holds no particle.
        let holed = Region::new(
            r.outer.clone(),
            vec![vec![
                [0.2, 0.2],
                [0.8, 0.2],
                [0.8, 0.8],
                [0.2, 0.8],
                [0.2, 0.2],
            ]],
        )
        .expect("valid");
        let e = ParticleSet::on_region_refined(
            &holed,
            &lay,
            &[RefineZone {
                min: [0.3, 0.3],
                max: [0.7, 0.7],
                spacing: 0.1,
            }],
        )
        .expect_err("zone in the hole");
        assert!(e.to_string().contains("holds no particle"), "{e}");
    }

    #[test]
    fn unclosed_polygon_and_empty_boundary_are_errors() {
        let e = Region::new(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], vec![])
            .expect_err("unclosed");
        assert!(matches!(e, GeometryError::Unclosed { .. }), "{e}");
        let r = Region::rectangle([0.0, 0.0], [1.0, 1.0]).expect("valid");
        let p = ParticleSet::on_region(
            &r,
            &Layout {
                spacing: 0.25,
                support_factor: 2.0,
                jitter: 0.0,
                seed: 1,
            },
        )
        .expect("valid");
        assert_eq!(
            p.boundary_set("left", [0.0, 0.0], [0.0, 1.0], 1e-9)
                .expect("ok")
                .len(),
            5
        );
        assert!(p.boundary_set("far", [2.0, 0.0], [2.0, 1.0], 1e-9).is_err());
    }
}
