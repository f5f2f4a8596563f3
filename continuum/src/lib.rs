//! Reproducing-kernel particle method (RKPM) on a total-Lagrangian particle set.
//!
//! Dimension is data (`dim` = 1, 2 or 3); arrays are flat and interleaved (`x[i*dim + k]`).
//!
//! Pipeline (DESIGN §8): [`ParticleSet`] (reference positions and kernel supports) →
//! [`ShapeFunctions::evaluate`] (RK shape functions with a linear basis, tabulated once at the
//! quadrature points in a [`ShapeTable`]) → [`GaussQuadrature`] background cells →
//! [`RkpmBar`] (1D small-strain bar: lumped mass, internal force, energies, stable time step) →
//! [`integrate`] (explicit central difference).
//!
//! No I/O, no global state; every floating-point reduction runs in a fixed order (DESIGN §9).
#![deny(missing_docs)]

pub mod integrate;
pub mod kernel;
pub mod material;
pub mod model;
pub mod particles;
pub mod quadrature;
pub mod shape;
mod table;
#[cfg(test)]
mod testutil;

pub use integrate::{ContinuumState, ExplicitModel};
pub use kernel::RkKernel;
pub use material::{LinearElastic1d, Material1d, MaterialError};
pub use model::{ModelError, PowerIteration, RkpmBar};
pub use particles::{ParticleError, ParticleSet};
pub use quadrature::{GaussQuadrature, Quadrature, QuadratureError};
pub use shape::{ShapeError, ShapeFunctions, ShapeOptions};
pub use table::ShapeTable;
