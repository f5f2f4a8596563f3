//! Particle sets: reference positions and per-particle kernel supports.

use thiserror::Error;

/// Invalid particle-set input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParticleError {
    /// A parameter that must be positive and finite is not.
    #[error("particle set: `{name}` must be positive and finite, got {value}")]
    NonPositive {
        /// Parameter name.
        name: &'static str,
        /// Offending value.
        value: f64,
    },
    /// The interval is not an integer number of spacings.
    #[error("particle set: extent {extent} along axis {axis} is not an integer multiple of spacing {spacing} (ratio {ratio})")]
    NotInteger {
        /// Axis (0-based).
        axis: usize,
        /// x_max − x_min (length).
        extent: f64,
        /// Spacing (length).
        spacing: f64,
        /// extent / spacing.
        ratio: f64,
    },
    /// Array lengths disagree with the dimension or with each other.
    #[error("particle set: {what} has length {got}, expected {expected}")]
    Length {
        /// Which array.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// Dimension outside 1..=3.
    #[error("particle set: dimension {0} not supported (1, 2 or 3)")]
    Dimension(usize),
    /// A coordinate is NaN or infinite.
    #[error("particle set: coordinate {index} is not finite")]
    NonFinite {
        /// Flat index into `x`.
        index: usize,
    },
    /// More particles than a `u32` index can address.
    #[error("particle set: {0} particles exceed the u32 index range")]
    TooMany(usize),
}

/// Particles in the reference configuration (total Lagrangian: never moved).
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleSet {
    /// Spatial dimension (1, 2 or 3).
    pub dim: usize,
    /// Reference positions X_I, interleaved `x[I*dim + k]` (length, scene units).
    pub x: Vec<f64>,
    /// Kernel support radius a_I along each axis, interleaved `support[I*dim + k]` (length, scene units);
    /// `a_I = support_factor × spacing`.
    pub support: Vec<f64>,
}

fn positive(name: &'static str, value: f64) -> Result<f64, ParticleError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ParticleError::NonPositive { name, value })
    }
}

/// Number of spacings in `[lo, hi]`, checked to be an integer within 1e-9.
fn intervals(axis: usize, lo: f64, hi: f64, spacing: f64) -> Result<usize, ParticleError> {
    let extent = hi - lo;
    positive("x_max - x_min", extent)?;
    let ratio = extent / spacing;
    let n = ratio.round();
    if (ratio - n).abs() > 1e-9 || n < 1.0 {
        return Err(ParticleError::NotInteger {
            axis,
            extent,
            spacing,
            ratio,
        });
    }
    Ok(n as usize)
}

impl ParticleSet {
    /// A particle set from explicit positions and supports (both `n × dim`, interleaved).
    pub fn new(dim: usize, x: Vec<f64>, support: Vec<f64>) -> Result<Self, ParticleError> {
        if !(1..=3).contains(&dim) {
            return Err(ParticleError::Dimension(dim));
        }
        if x.len() % dim != 0 {
            return Err(ParticleError::Length {
                what: "x",
                expected: x.len() / dim * dim,
                got: x.len(),
            });
        }
        if support.len() != x.len() {
            return Err(ParticleError::Length {
                what: "support",
                expected: x.len(),
                got: support.len(),
            });
        }
        if x.len() / dim > u32::MAX as usize {
            return Err(ParticleError::TooMany(x.len() / dim));
        }
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return Err(ParticleError::NonFinite { index });
        }
        for &a in &support {
            positive("support", a)?;
        }
        Ok(Self { dim, x, support })
    }

    /// Uniform 1D row: particles at `x_min + j·spacing`, j = 0..=n with `n = (x_max − x_min)/spacing`
    /// (must be an integer within 1e-9), support `a = support_factor × spacing`.
    pub fn uniform_1d(
        x_min: f64,
        x_max: f64,
        spacing: f64,
        support_factor: f64,
    ) -> Result<Self, ParticleError> {
        positive("spacing", spacing)?;
        positive("support_factor", support_factor)?;
        if !x_min.is_finite() {
            return Err(ParticleError::NonFinite { index: 0 });
        }
        let n = intervals(0, x_min, x_max, spacing)?;
        let x: Vec<f64> = (0..=n).map(|j| x_min + j as f64 * spacing).collect();
        let support = vec![support_factor * spacing; x.len()];
        Self::new(1, x, support)
    }

    /// Uniform 2D grid over `[min[0], max[0]] × [min[1], max[1]]`, same spacing on both axes, both ends
    /// included; x varies fastest (`I = j_x + (n_x + 1) j_y`). Support `a = support_factor × spacing` on
    /// both axes.
    pub fn uniform_2d(
        min: [f64; 2],
        max: [f64; 2],
        spacing: f64,
        support_factor: f64,
    ) -> Result<Self, ParticleError> {
        positive("spacing", spacing)?;
        positive("support_factor", support_factor)?;
        if let Some(index) = min.iter().position(|v| !v.is_finite()) {
            return Err(ParticleError::NonFinite { index });
        }
        let nx = intervals(0, min[0], max[0], spacing)?;
        let ny = intervals(1, min[1], max[1], spacing)?;
        let mut x = Vec::with_capacity(2 * (nx + 1) * (ny + 1));
        for j in 0..=ny {
            for i in 0..=nx {
                x.push(min[0] + i as f64 * spacing);
                x.push(min[1] + j as f64 * spacing);
            }
        }
        let support = vec![support_factor * spacing; x.len()];
        Self::new(2, x, support)
    }

    /// Uniform 2D grid with per-axis spacing: particles at `origin + (i·h_x, j·h_y)` for
    /// `i = 0..counts[0]`, `j = 0..counts[1]` (ends exclusive, so a grid meant to be periodic along x with
    /// period `L = counts[0]·h_x` does not repeat its first column), i fastest (index `j·counts[0] + i`).
    /// Support radius per axis `a_k = support_factor × h_k` (length, scene units; `origin`, `spacing` in
    /// length). Errors on a zero count, a non-positive spacing or factor, or a non-finite origin.
    pub fn grid_2d(
        origin: [f64; 2],
        counts: [usize; 2],
        spacing: [f64; 2],
        support_factor: f64,
    ) -> Result<Self, ParticleError> {
        positive("spacing[0]", spacing[0])?;
        positive("spacing[1]", spacing[1])?;
        positive("support_factor", support_factor)?;
        positive("counts[0]", counts[0] as f64)?;
        positive("counts[1]", counts[1] as f64)?;
        if let Some(index) = origin.iter().position(|v| !v.is_finite()) {
            return Err(ParticleError::NonFinite { index });
        }
        let n = counts[0]
            .checked_mul(counts[1])
            .filter(|&n| n <= u32::MAX as usize)
            .ok_or(ParticleError::TooMany(usize::MAX))?;
        let mut x = Vec::with_capacity(2 * n);
        let mut support = Vec::with_capacity(2 * n);
        for j in 0..counts[1] {
            for i in 0..counts[0] {
                x.push(origin[0] + i as f64 * spacing[0]);
                x.push(origin[1] + j as f64 * spacing[1]);
                support.push(support_factor * spacing[0]);
                support.push(support_factor * spacing[1]);
            }
        }
        Self::new(2, x, support)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x.len() / self.dim.max(1)
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Reference position of particle `i` (`dim` numbers).
    pub fn position(&self, i: usize) -> &[f64] {
        &self.x[i * self.dim..(i + 1) * self.dim]
    }

    /// Support radii of particle `i` (`dim` numbers).
    pub fn support_of(&self, i: usize) -> &[f64] {
        &self.support[i * self.dim..(i + 1) * self.dim]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_1d_includes_both_ends() {
        let p = ParticleSet::uniform_1d(-1.0, 1.0, 0.1, 2.0).expect("valid");
        assert_eq!(p.len(), 21);
        assert_eq!(p.x[0], -1.0);
        assert!((p.x[20] - 1.0).abs() < 1e-14);
        assert!((p.support[3] - 0.2).abs() < 1e-15);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        assert!(matches!(
            ParticleSet::uniform_1d(0.0, 1.0, 0.3, 2.0),
            Err(ParticleError::NotInteger { .. })
        ));
        assert!(matches!(
            ParticleSet::uniform_1d(0.0, 1.0, -0.1, 2.0),
            Err(ParticleError::NonPositive { .. })
        ));
        assert!(matches!(
            ParticleSet::uniform_1d(0.0, 1.0, 0.1, 0.0),
            Err(ParticleError::NonPositive { .. })
        ));
        assert!(matches!(
            ParticleSet::uniform_1d(1.0, 0.0, 0.1, 2.0),
            Err(ParticleError::NonPositive { .. })
        ));
        assert!(ParticleSet::new(2, vec![0.0; 3], vec![1.0; 3]).is_err());
    }

    #[test]
    fn grid_2d_anisotropic_layout_and_supports() {
        let p = ParticleSet::grid_2d([1.0, -2.0], [4, 3], [0.5, 0.25], 2.0).expect("valid");
        assert_eq!(p.len(), 12);
        assert_eq!(p.position(0), &[1.0, -2.0]);
        assert_eq!(p.position(1), &[1.5, -2.0]);
        assert_eq!(p.position(4 + 3), &[2.5, -1.75]);
        assert_eq!(p.support_of(5), &[1.0, 0.5]);
        assert!(ParticleSet::grid_2d([0.0, 0.0], [0, 3], [0.5, 0.25], 2.0).is_err());
        assert!(ParticleSet::grid_2d([0.0, 0.0], [2, 3], [0.5, -0.25], 2.0).is_err());
        assert!(ParticleSet::grid_2d([f64::NAN, 0.0], [2, 3], [0.5, 0.25], 2.0).is_err());
    }

    #[test]
    fn uniform_2d_grid_layout() {
        let p = ParticleSet::uniform_2d([0.0, 0.0], [1.0, 0.5], 0.25, 1.5).expect("valid");
        assert_eq!(p.len(), 5 * 3);
        assert_eq!(p.position(6), &[0.25, 0.25]);
    }
}
