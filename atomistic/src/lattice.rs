//! Lattice descriptions (parameters only) and their sites.

use serde::{Deserialize, Serialize};

use crate::error::{positive, AtomisticError};
use crate::Result;

/// A Bravais lattice description. Only the 1D chain exists yet; `Hex2d`, `Fcc`, … will be added
/// as variants (the enum is `non_exhaustive` so callers already match with a wildcard).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
#[non_exhaustive]
pub enum Lattice {
    /// 1D chain with sites `x_i = i·a`.
    Chain1d {
        /// Lattice constant (length), > 0.
        a: f64,
    },
}

impl Lattice {
    /// A validated 1D chain with lattice constant `a` (length).
    pub fn chain_1d(a: f64) -> Result<Self> {
        let lattice = Lattice::Chain1d { a };
        lattice.validate()?;
        Ok(lattice)
    }

    /// Check the parameters (e.g. `a > 0`).
    pub fn validate(&self) -> Result<()> {
        match *self {
            Lattice::Chain1d { a } => positive("chain_1d.a", a).map(|_| ()),
        }
    }

    /// Spatial dimension of the lattice.
    pub fn dim(&self) -> usize {
        match self {
            Lattice::Chain1d { .. } => 1,
        }
    }

    /// Name of the lattice as in a scene file.
    pub fn name(&self) -> &'static str {
        match self {
            Lattice::Chain1d { .. } => "chain_1d",
        }
    }

    /// The sites `(i, x_i = i·a)` for `i ∈ [i_min, i_max]` of a 1D lattice, ascending.
    ///
    /// Errors: an empty range. (Only 1D lattices exist yet; 2D/3D lattices will get their own
    /// site enumeration.)
    pub fn sites_in_range(&self, i_min: i64, i_max: i64) -> Result<Vec<(i64, f64)>> {
        if i_min > i_max {
            return Err(AtomisticError::EmptyRange { i_min, i_max });
        }
        match *self {
            Lattice::Chain1d { a } => Ok((i_min..=i_max).map(|i| (i, i as f64 * a)).collect()),
        }
    }

    /// Nearest-neighbour distance (length).
    pub fn nearest_neighbour_distance(&self) -> f64 {
        match *self {
            Lattice::Chain1d { a } => a,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_sites_are_i_times_a() {
        let l = Lattice::chain_1d(1.5).expect("valid");
        let s = l.sites_in_range(-2, 1).expect("non-empty");
        assert_eq!(s, vec![(-2, -3.0), (-1, -1.5), (0, 0.0), (1, 1.5)]);
        assert_eq!(l.dim(), 1);
    }

    #[test]
    fn bad_lattice_constant_is_named() {
        let e = Lattice::chain_1d(-1.0).expect_err("a < 0 is invalid");
        assert!(e.to_string().contains("chain_1d.a"), "{e}");
        let e = Lattice::chain_1d(1.0).expect("valid").sites_in_range(3, 2);
        assert!(matches!(e, Err(AtomisticError::EmptyRange { .. })));
    }
}
