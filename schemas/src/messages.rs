//! Message bodies, one type per topic (DESIGN §5). Every quantity is in the scene's unit system
//! ([`Units`]); "length", "time", "mass", "energy", "force" below mean the units of that system.

use serde::{Deserialize, Serialize};

/// The unit system of a run, declared by the scene and carried in every setup message (DESIGN §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Units {
    /// Reduced units: length σ (or the lattice spacing), mass m, energy ε, time σ√(m/ε).
    Lj,
    /// LAMMPS `units metal`: Å, ps, eV, amu, K; stress in eV/Å³.
    Metal,
}

/// Kernel function of the reproducing-kernel shape functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum KernelKind {
    /// Cubic B-spline, tensor product over dimensions.
    CubicBSpline,
}

/// Boundary condition that the ghost atoms impose on Ω_md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum BoundaryKind {
    /// Coarse field from the particles plus the time-history-kernel fine-scale term (absorbing).
    Thk,
    /// Ghost atoms held at their reference positions (reflecting).
    Fixed,
    /// No ghost atoms (free surface).
    Free,
}

/// Form of a time-history kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum KernelForm {
    /// u_g^m = u_b^m − Σ_k B_k (u_b^{m−k} − u_b^{m−k−1}).
    Velocity,
    /// u_g^m = Σ_k Θ_k u_b^{m−k}.
    Displacement,
}

/// `setup/continuum`: the particle set, sent once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetupContinuum {
    /// Unit system.
    pub units: Units,
    /// Spatial dimension (1, 2 or 3).
    pub dim: u8,
    /// Reference positions of every particle, `[particle][dim]`, length.
    pub x: Vec<f64>,
    /// Kernel support radius of every particle, `[particle][dim]`, length.
    pub support: Vec<f64>,
    /// Kernel function.
    pub kernel: KernelKind,
    /// Particle time step Δt, time.
    pub dt: f64,
    /// Number of particle steps in the run.
    pub steps: u64,
}

/// Energies of the real atoms of Ω_md; potential energies are measured from the perfect lattice at rest.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MdEnergy {
    /// Kinetic energy of the real atoms, energy.
    pub kinetic: f64,
    /// Potential energy of interactions among real atoms, energy.
    pub potential_interior: f64,
    /// Potential energy of interactions between real and ghost atoms, energy.
    pub potential_boundary: f64,
}

impl MdEnergy {
    /// Kinetic + interior + boundary potential energy.
    pub fn total(&self) -> f64 {
        self.kinetic + self.potential_interior + self.potential_boundary
    }
}

/// `setup/md`: the atoms of Ω_md, sent once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetupMd {
    /// Unit system.
    pub units: Units,
    /// Spatial dimension.
    pub dim: u8,
    /// Nearest-neighbour distance of the reference lattice, length.
    pub lattice_constant: f64,
    /// Lattice id of every real atom.
    pub atom_id: Vec<i64>,
    /// Reference positions of the real atoms, `[atom][dim]`, length.
    pub x0: Vec<f64>,
    /// Mass of every real atom, mass.
    pub mass: Vec<f64>,
    /// Indices (into the real atoms) of the boundary atoms next to the ghosts, in ghost order.
    pub boundary: Vec<u32>,
    /// Reference positions of the ghost atoms, `[ghost][dim]`, length.
    pub ghost_x0: Vec<f64>,
    /// MD time step δt, time.
    pub dt: f64,
    /// MD steps per particle step.
    pub n_sub: u32,
    /// Linearised nearest-neighbour force constant φ''(a), energy/length².
    pub linear_k: f64,
    /// Energies of the initial state.
    pub energy0: MdEnergy,
    /// Initial displacement of every real atom, `[atom][dim]`, length.
    pub u0: Vec<f64>,
    /// Initial velocity of every real atom, length/time.
    pub v0: Vec<f64>,
    /// Initial force on every real atom from interactions among real atoms, force.
    pub f0_interior: Vec<f64>,
    /// Length of the periodic box per direction, `[dim]`, length; 0 = not periodic along it (2D strip:
    /// `[M·a, 0]`).
    pub period: Vec<f64>,
}

/// Near-field part of a time-history kernel: the lags inside one particle step, applied by the MD process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NearField {
    /// Kernel form.
    pub form: KernelForm,
    /// Number of ghost sites.
    pub n_ghost: u32,
    /// Number of boundary sites.
    pub n_boundary: u32,
    /// Coefficients per lag k = 0..n_sub−1, each `[ghost][boundary]` (dimensionless).
    pub coeffs: Vec<f64>,
}

/// `setup/bridge`: the coupling layout, sent once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetupBridge {
    /// Particles whose coefficients the continuum sends each step.
    pub coarse_set: Vec<u32>,
    /// Particles whose coefficients are overwritten by the projection of the atoms.
    pub projected_set: Vec<u32>,
    /// Particles that receive the atomistic internal force.
    pub force_set: Vec<u32>,
    /// Boundary condition on Γ_md.
    pub boundary: BoundaryKind,
    /// THK near field (empty coefficients unless `boundary` is THK).
    pub near_field: NearField,
    /// Rescaling cells of the thermal coupling, `[x0, y0, lx, ly, nx, ny]`: the rectangle with lower-left
    /// corner (x0, y0) and extent (lx, ly), length, cut into nx × ny cells (x fastest; 1D: `[x0, lx, nx]`).
    /// Empty when the scene has no thermal coupling.
    pub thermal_grid: Vec<f64>,
}

/// `coarse`: continuum state at the start t_n of particle step n (envelope step n, time t_n).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Coarse {
    /// Coefficients d_I(t_n) of the coarse set, `[particle][dim]`, length.
    pub d: Vec<f64>,
    /// Velocities v_I(t_n), length/time.
    pub v: Vec<f64>,
    /// Accelerations a_I(t_n), length/time² (constant over the step: the ghost predictor).
    pub a: Vec<f64>,
    /// Temperature of the coarse set's particles at t_n, in coarse-set order (empty without thermal
    /// coupling), K (metal) or ε/k_B (lj).
    pub temperature: Vec<f64>,
    /// Heat flux through Γ_md (empty without thermal coupling), energy/(length^(dim−1)·time).
    pub heat_flux: Vec<f64>,
    /// Kinetic energy of the particles at t_n, energy.
    pub kinetic: f64,
    /// Strain energy of the particle field at t_n (outside Ω_md), energy.
    pub strain: f64,
}

/// `md_bc`: the boundary condition of the MD over particle step n.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MdBc {
    /// Coarse displacement at the ghost sites at sub-steps s = 1..=n_sub, `[s][ghost][dim]`, length.
    pub ghost_coarse: Vec<f64>,
    /// Coarse displacement at the boundary atoms at sub-steps s = 1..=n_sub, `[s][boundary][dim]`, length.
    pub boundary_coarse: Vec<f64>,
    /// THK history term (lags before this particle step) at sub-steps s = 1..=n_sub, `[s][ghost][dim]`.
    pub thk_history: Vec<f64>,
    /// Velocity scale increments μ_c = λ_c − 1 per thermal cell: v ← v + μ_c (v − v_cm), the peculiar
    /// velocities (about each cell's centre-of-mass velocity) scaled by λ_c at the start of the step, before
    /// the first MD step; sent as λ − 1 so that small heat inputs keep their precision (empty without
    /// thermal coupling; dimensionless).
    pub lambda: Vec<f64>,
    /// Heat Q that crossed Γ_md into the thermal grid over the previous particle step, which the λ_c put
    /// into the atoms' kinetic energy, energy (0 without thermal coupling).
    pub heat_in: f64,
    /// Temperature of the thermal grid averaged over each rescaling cell after that step (empty without
    /// thermal coupling), K (metal) or ε/k_B (lj).
    pub grid_cell_temperature: Vec<f64>,
}

/// `md_out`: the atomic state at the end t_{n+1} of particle step n.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MdOut {
    /// Total displacement of the boundary atoms at sub-steps s = 1..=n_sub, `[s][boundary][dim]`, length.
    pub u_boundary: Vec<f64>,
    /// Displacement of every real atom at t_{n+1}, `[atom][dim]`, length.
    pub u: Vec<f64>,
    /// Velocity of every real atom at t_{n+1}, length/time.
    pub v: Vec<f64>,
    /// Force on every real atom from interactions among real atoms only, force.
    pub f_interior: Vec<f64>,
    /// Energies at t_{n+1}.
    pub energy: MdEnergy,
    /// Cell temperatures from the peculiar kinetic energy of each rescaling cell at t_{n+1} (empty without
    /// thermal coupling), K (metal) or ε/k_B (lj).
    pub cell_temperature: Vec<f64>,
    /// Largest |a| over the real atoms at t_{n+1}, every interaction counted (ghosts included),
    /// length/time².
    pub accel_max: f64,
    /// Kinetic energy the λ_c of `md_bc(n)` added, ½Σm|v'|² − ½Σm|v|² at the rescale, energy (0 without
    /// thermal coupling).
    pub rescale_kinetic: f64,
    /// Largest change of a cell's momentum at the rescale over that cell's Σm|v|, dimensionless (0 without
    /// thermal coupling).
    pub rescale_momentum_change: f64,
}

/// `correction`: what the atoms say about the particles at t_{n+1}.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Correction {
    /// Projected coefficients of the projected set, `[particle][dim]`, length.
    pub d: Vec<f64>,
    /// Projected velocities of the projected set, length/time.
    pub v: Vec<f64>,
    /// Atomistic internal force on the force set, force.
    pub force: Vec<f64>,
}

/// `diag/<role>`: timing of one handled message (not compared by replay: wall-clock values).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diag {
    /// Particle step the handled message belonged to.
    pub step: u64,
    /// Wall time spent computing (decode, numerics, encode), seconds.
    pub compute_s: f64,
    /// Wall time spent waiting for this message in the bus, seconds.
    pub wait_s: f64,
}

/// `ctl/done`: the sender has published everything it will publish.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Done {
    /// Particle steps completed.
    pub steps: u64,
    /// Wall time from start barrier to done, seconds.
    pub wall_s: f64,
    /// Of which computing, seconds.
    pub compute_s: f64,
}

/// `snapshot/<role>`: a solver role's dynamic state after it handled one input message, so that a
/// resumed run restores it and re-runs only the inputs after that message (`atp run --resume`). The
/// envelope's step and `after` name that input: the message of that step on the topic of lock-step rank
/// `after` ([`crate::Topic::lockstep_rank`]). `state` is the role's own encoding (bincode of a struct of
/// that role's build: the static tables and kernels are rebuilt from the scene, only what changes from
/// step to step is here); a build that does not reproduce the recording from it is refused by the resume's
/// byte-for-byte check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Lock-step rank of the input message after which the state was taken.
    pub after: u8,
    /// The role's state, its own encoding.
    pub state: Vec<u8>,
}

/// `ctl/finish`: the recorder has every message; sessions may close.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Finish {}
