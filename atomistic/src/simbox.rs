//! The simulation box: orthogonal, periodic or not per dimension (LAMMPS `boundary p/f`).

use serde::{Deserialize, Serialize};

use crate::error::AtomisticError;
use crate::Result;

/// An orthogonal box `[lo, hi)` per dimension (length). Only the first `dim` entries are used.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimBox {
    /// Spatial dimension, 2 or 3 (1 for chains).
    pub dim: usize,
    /// Lower corner (length).
    pub lo: [f64; 3],
    /// Upper corner (length).
    pub hi: [f64; 3],
    /// Periodic per dimension.
    pub periodic: [bool; 3],
}

impl SimBox {
    /// A validated box; errors when `hi ≤ lo` or a bound is not finite.
    pub fn new(dim: usize, lo: [f64; 3], hi: [f64; 3], periodic: [bool; 3]) -> Result<Self> {
        if !(1..=3).contains(&dim) {
            return Err(AtomisticError::InvalidDimension(dim));
        }
        for k in 0..dim {
            if !(lo[k].is_finite() && hi[k].is_finite() && hi[k] > lo[k]) {
                return Err(AtomisticError::InvalidParameter {
                    name: "box",
                    value: hi[k] - lo[k],
                    reason: "every box edge must be finite with hi > lo",
                });
            }
        }
        Ok(SimBox {
            dim,
            lo,
            hi,
            periodic,
        })
    }

    /// Edge lengths `hi − lo` (length); unused dimensions are 1.
    pub fn lengths(&self) -> [f64; 3] {
        let mut l = [1.0; 3];
        for (k, lk) in l.iter_mut().enumerate().take(self.dim) {
            *lk = self.hi[k] - self.lo[k];
        }
        l
    }

    /// Volume (length^dim; the area in 2D).
    pub fn volume(&self) -> f64 {
        self.lengths()[..self.dim].iter().product()
    }

    /// Whether the point lies in the closed box `[lo, hi]` (first `dim` components).
    pub fn contains(&self, x: &[f64]) -> bool {
        (0..self.dim).all(|k| x[k] >= self.lo[k] && x[k] <= self.hi[k])
    }

    /// Wrap a position into `[lo, hi)` along the periodic dimensions, updating its image flags
    /// the way LAMMPS `Domain::remap` does (one box length at a time).
    pub fn wrap(&self, x: &mut [f64], image: &mut [i32]) {
        let l = self.lengths();
        for k in 0..self.dim {
            if !self.periodic[k] {
                continue;
            }
            while x[k] < self.lo[k] {
                x[k] += l[k];
                image[k] -= 1;
            }
            while x[k] >= self.hi[k] {
                x[k] -= l[k];
                x[k] = x[k].max(self.lo[k]);
                image[k] += 1;
            }
        }
    }
}
