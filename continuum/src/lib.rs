//! Reproducing-kernel particle method (RKPM) on a total-Lagrangian particle set.
//!
//! Dimension is data (`dim` = 1, 2 or 3); arrays are flat and interleaved (`x[i*dim + k]`).
#![deny(missing_docs)]

/// Shape-function values (and optionally gradients) of every particle that covers each evaluation point,
/// stored row-compressed: the entries of point `p` are `offsets[p]..offsets[p+1]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ShapeTable {
    /// Spatial dimension of the points and particles.
    pub dim: usize,
    /// Row offsets, length = number of points + 1.
    pub offsets: Vec<usize>,
    /// Particle index of each entry.
    pub index: Vec<u32>,
    /// Shape-function value N_I(x_p) of each entry.
    pub value: Vec<f64>,
    /// Gradient ∂N_I/∂X_k(x_p), `dim` numbers per entry (empty when gradients were not asked for).
    pub grad: Vec<f64>,
}
