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
//! 2D plane strain: [`Region`] (polygon with holes) → [`ParticleSet::on_region`] (or
//! [`ParticleSet::on_region_refined`] with [`RefineZone`]s: graded spacing, support × local spacing) →
//! [`scni::scni`] or [`scni::gauss`] on [`GaussQuadrature::cells_2d`] → [`PlaneModel`] with a
//! [`PlaneMaterial`] (linear elastic or J2/Johnson–Cook with adiabatic heating, [`material2d`]) →
//! essential boundary conditions by the mixed transformation method ([`Essential`], [`essential`]:
//! prescribed values hold at the boundary particles although the basis does not interpolate).
//!
//! x-periodic plates (the 2D coupled strip): [`ParticleSet::grid_2d`] → [`periodic::gauss_periodic_x`]
//! (shape functions of the periodic set folded onto the primary particles) → [`PlaneModel`];
//! [`PlaneModel::exclude_stiffness`] switches off the integration points inside the MD region.
//!
//! No I/O, no global state; every floating-point reduction runs in a fixed order (DESIGN §9).
#![deny(missing_docs)]

pub mod anisotropic;
pub mod cauchy_born;
pub mod essential;
pub mod geometry;
pub mod integrate;
pub mod kernel;
pub mod material;
pub mod material2d;
pub mod model;
pub mod particles;
pub mod periodic;
pub mod plane;
pub mod quadrature;
pub mod scni;
pub mod shape;
mod table;
#[cfg(test)]
mod testutil;

pub use cauchy_born::{CauchyBornHex, PairLaw};
pub use essential::{Essential, EssentialError, EssentialMethod};
pub use geometry::{GeometryError, Layout, RefineZone, Region};
pub use integrate::{ContinuumState, ExplicitModel};
pub use kernel::RkKernel;
pub use material::{LinearElastic1d, Material1d, MaterialError};
pub use material2d::{
    ElasticPlane, Eos, JohnsonCook, JohnsonCookPlane, Material2dError, MieGruneisen, PlaneMaterial,
    PointState,
};
pub use model::{ModelError, PowerIteration, RkpmBar};
pub use particles::{ParticleError, ParticleSet};
pub use periodic::{gauss_periodic_x, shape_table_periodic_x, PeriodicError};
pub use plane::{BulkViscosity, Constraint, PlaneError, PlaneModel, PlaneState};
pub use quadrature::{GaussQuadrature, Quadrature, QuadratureError};
pub use scni::{Integration, ScniError};
pub use shape::{ShapeError, ShapeEvaluator, ShapeFunctions, ShapeOptions};
pub use table::ShapeTable;

/// Runs `f` on a dedicated rayon pool of `threads` threads (results are the same for any count; this is
/// for measuring speed). Errors if the pool cannot be built.
pub fn with_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> Result<R, String> {
    Threads::new(threads).map(|p| p.install(f))
}

/// A dedicated pool of worker threads, built once and reused (e.g. by a process that steps the model
/// many times); results do not depend on the count.
#[derive(Debug)]
pub struct Threads(rayon::ThreadPool);

impl Threads {
    /// A pool of `threads` threads. Errors if it cannot be built.
    pub fn new(threads: usize) -> Result<Threads, String> {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map(Threads)
            .map_err(|e| e.to_string())
    }

    /// Runs `f` on the pool.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        self.0.install(f)
    }
}
