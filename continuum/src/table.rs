//! The row-compressed table of shape-function values and gradients shared with other crates.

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

impl ShapeTable {
    /// Number of evaluation points (rows).
    pub fn n_points(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Entry range of point `p` (indices into `index`, `value`, and `grad / dim`).
    pub fn row(&self, p: usize) -> std::ops::Range<usize> {
        self.offsets[p]..self.offsets[p + 1]
    }

    /// Whether gradients are stored.
    pub fn has_gradients(&self) -> bool {
        !self.grad.is_empty() || self.index.is_empty()
    }

    /// Interpolates particle coefficients: `out[p*c + j] = Σ_I N_I(x_p) d[I*c + j]`, `c = components`.
    ///
    /// Returns `None` if `out` is not `n_points × components` long or `d` is too short for an index.
    pub fn interpolate(&self, d: &[f64], components: usize, out: &mut [f64]) -> Option<()> {
        if out.len() != self.n_points() * components {
            return None;
        }
        for p in 0..self.n_points() {
            for j in 0..components {
                let mut s = 0.0;
                for e in self.row(p) {
                    s += self.value[e] * *d.get(self.index[e] as usize * components + j)?;
                }
                out[p * components + j] = s;
            }
        }
        Some(())
    }
}
