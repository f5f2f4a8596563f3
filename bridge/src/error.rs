//! Typed errors of the bridge crate.

/// Every failure the bridge reports. Display is one line and names the offending quantity.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BridgeError {
    /// A displacement-form THK kernel whose static gain differs from 1: the boundary would drift.
    #[error(
        "THK displacement kernel truncated at t_c = {t_c} has static gain {gain} (must be 1 within 1e-3): \
         unstable boundary, use the velocity form (KernelForm::Velocity) or a longer t_c"
    )]
    UnstableKernel {
        /// Truncation time of the kernel [scene time unit].
        t_c: f64,
        /// Worst static gain found (1 for a stable kernel) [dimensionless].
        gain: f64,
    },
    /// A scalar parameter outside its valid range.
    #[error("invalid parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name as in the API.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// A flat array with the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    LengthMismatch {
        /// Which array.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A shape table refers to a particle index outside the coefficient arrays.
    #[error(
        "shape table refers to particle {particle}, but only {n_particles} particles were given"
    )]
    ParticleOutOfRange {
        /// Particle index found in the table.
        particle: u32,
        /// Number of particles.
        n_particles: usize,
    },
    /// The projection mass matrix is not positive definite: the particle is not determined by the atoms.
    #[error(
        "projection mass matrix not positive definite at particle {particle} (pivot {pivot:e}): \
         its support holds too few atoms — drop it from the projected set"
    )]
    NotPositiveDefinite {
        /// Particle index (in the full particle numbering) where the Cholesky pivot failed.
        particle: u32,
        /// Value of the failed pivot [mass].
        pivot: f64,
    },
    /// Inconsistent kernel or lattice description.
    #[error("invalid {what}: {reason}")]
    Invalid {
        /// Which object.
        what: &'static str,
        /// Why.
        reason: String,
    },
    /// A thermal cell asked to lose more kinetic energy than its peculiar kinetic energy holds.
    #[error(
        "thermal cell {cell}: kinetic energy change {dk:e} is below −K_peculiar = {neg_k:e}: rescaling cannot \
         cool it that much (Δt too long or grid too fine)"
    )]
    CellEnergyDeficit {
        /// Cell index (row-major, x fastest).
        cell: usize,
        /// Requested change ΔK_c [energy].
        dk: f64,
        /// −K_c^peculiar [energy].
        neg_k: f64,
    },
    /// A thermal cell with a nonzero energy target but no peculiar kinetic energy to scale.
    #[error(
        "thermal cell {cell} holds {atoms} atom(s) and no peculiar kinetic energy: cannot take ΔK = {dk:e} by \
         velocity rescaling (thermal grid finer than the lattice allows?)"
    )]
    CellCannotAbsorb {
        /// Cell index (row-major, x fastest).
        cell: usize,
        /// Atoms in the cell.
        atoms: usize,
        /// Requested change ΔK_c [energy].
        dk: f64,
    },
    /// An atom or grid node outside the thermal grid's domain Ω_md.
    #[error("atom {atom} at ({x}, {y}) lies outside the thermal grid domain")]
    OutsideGrid {
        /// Atom index.
        atom: usize,
        /// x [length].
        x: f64,
        /// y [length] (0 in 1D).
        y: f64,
    },
}
