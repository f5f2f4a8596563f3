//! `atomistic` — the AtP molecular-dynamics engine (DESIGN §2, §8 "MD").
//!
//! A pure numerical library: no transport, no I/O. State is struct-of-arrays with the spatial
//! dimension as data (`dim` ∈ {1, 2, 3}; vectors are flat and interleaved, component `k` of atom
//! `i` at `[i * dim + k]`).
//!
//! * [`system`] — the state ([`System`], [`Group`]); nothing but data and accessors.
//! * [`lattice`] — lattice descriptions ([`Lattice`]) and their sites.
//! * [`potential`] — pair potentials behind the [`PairPotential`] trait ([`Harmonic`],
//!   [`LennardJones`], [`Morse`]).
//! * [`bonds`] — a fixed bond list ([`BondList`]) and its force evaluation into [`Forces`],
//!   split into the interior (Real–Real) and boundary (Real–Ghost) parts.
//! * [`integrate`] — [`VelocityVerlet`] and [`kinetic_energy`].
//! * [`linear`] — linearisation helpers: spring constants, dispersion, stable time step.
//! * [`simbox`], [`neighbor`], [`lj_cut`], [`eam`], [`md`] — the periodic many-body engine:
//!   cell + Verlet lists, `lj/cut` and EAM as LAMMPS computes them, velocity Verlet NVE and
//!   LAMMPS thermo ([`Md`]), atom groups (Real, Boundary, Ghost: ghosts prescribed per step
//!   through [`Md::step_with`]) and per-atom external forces; [`data_file`] reads/writes
//!   LAMMPS data files, XYZ and dumps.
//! * [`force_constants`] — harmonic force constants of a perfect crystal from the engine's own
//!   forces (central differences), in the layered form of a THK half-lattice.
//!
//! # Units
//!
//! One unit system per scene (DESIGN §3), given here as [`Units`]: `lj` (reduced: σ, ε, m,
//! τ = σ√(m/ε)) or `metal` (length Å, time ps, energy eV, mass amu, force eV/Å). Every field
//! documents its unit as "length", "energy", … in the scene's system. The integrator and the
//! kinetic energy apply the `metal` conversion factors exactly as LAMMPS does
//! ([`Units::force_to_accel`], [`Units::mvv_to_energy`]).
//!
//! # Determinism
//!
//! Every reduction runs in a fixed order (bond order, then atom order), so the same inputs give
//! the same bytes (DESIGN §9).
#![deny(missing_docs)]

pub mod bonds;
pub mod data_file;
pub mod eam;
pub mod elastic;
pub mod error;
pub mod force_constants;
pub mod integrate;
pub mod lammps;
pub mod lattice;
pub mod linear;
pub mod lj_cut;
pub mod md;
pub mod neighbor;
pub mod par;
pub mod potential;
pub mod simbox;
pub mod stress;
pub mod system;
pub mod thermo_cells;
pub mod units;

pub use bonds::{BondKind, BondList, Evaluate, Forces};
pub use data_file::{read_data, DataFile};
pub use eam::{Eam, EamStyle};
pub use error::AtomisticError;
pub use force_constants::{layered_force_constants, LayerSpec, LayeredForceConstants, Stencil};
pub use integrate::{kinetic_energy, VelocityVerlet};
pub use lattice::Lattice;
pub use linear::{
    cauchy_born_modulus_1d, chain_frequency, linear_spring_constant, stable_dt, verlet_frequency,
};
pub use lj_cut::LjCut;
pub use md::{create_velocities, ManyBody, Md, MdState, Thermo, Timings};
pub use neighbor::NeighborList;
pub use potential::{Harmonic, LennardJones, Morse, PairPotential, PairStyle};
pub use simbox::SimBox;
pub use system::{ChainSpec, Group, System};
pub use units::Units;

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, AtomisticError>;
