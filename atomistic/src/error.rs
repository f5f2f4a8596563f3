//! Typed errors of the MD engine. Every variant names what was wrong (parameter, array, bond).

use thiserror::Error;

/// Errors returned by this crate; none of its public functions panic on user input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AtomisticError {
    /// A model parameter is out of its domain (`name` is the scene-style key, e.g.
    /// `lennard_jones.sigma`).
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Name of the parameter, e.g. `harmonic.k`.
        name: &'static str,
        /// The offending value (unit of the parameter).
        value: f64,
        /// What the parameter must satisfy.
        reason: &'static str,
    },
    /// The spatial dimension is not 1, 2 or 3.
    #[error("dimension {0} is not supported (must be 1, 2 or 3)")]
    InvalidDimension(usize),
    /// A per-atom array has the wrong length.
    #[error("array `{name}` has length {got}, expected {expected}")]
    LengthMismatch {
        /// Name of the array, e.g. `x` or `mass`.
        name: &'static str,
        /// Length given.
        got: usize,
        /// Length required.
        expected: usize,
    },
    /// An index range is empty.
    #[error("empty range: i_min = {i_min} > i_max = {i_max}")]
    EmptyRange {
        /// First lattice index.
        i_min: i64,
        /// Last lattice index.
        i_max: i64,
    },
    /// A bond refers to an atom that does not exist.
    #[error("bond {bond} = ({i}, {j}) refers to an atom outside 0..{n_atoms}")]
    BondOutOfRange {
        /// Position of the bond in the list.
        bond: usize,
        /// First atom index.
        i: usize,
        /// Second atom index.
        j: usize,
        /// Number of atoms in the system.
        n_atoms: usize,
    },
    /// A bond joins an atom to itself.
    #[error("bond {bond} joins atom {i} to itself")]
    SelfBond {
        /// Position of the bond in the list.
        bond: usize,
        /// The atom index.
        i: usize,
    },
    /// Two bonded atoms sit at the same point, so the bond direction is undefined.
    #[error("bond {bond}: atoms {i} and {j} coincide (distance {r})")]
    CoincidentAtoms {
        /// Position of the bond in the list.
        bond: usize,
        /// First atom index.
        i: usize,
        /// Second atom index.
        j: usize,
        /// Their distance (length).
        r: f64,
    },
    /// A non-finite value (NaN or ±∞) appeared in a state array.
    #[error("non-finite value in `{name}` at index {index}")]
    NonFinite {
        /// Name of the array.
        name: &'static str,
        /// Flat index of the first non-finite entry.
        index: usize,
    },
    /// A LAMMPS data file or potential file could not be read or is malformed.
    #[error("{file}: {reason}")]
    BadFile {
        /// The file (path as given).
        file: String,
        /// What is wrong, with the line number where known.
        reason: String,
    },
    /// An element asked for is not in the potential file.
    #[error("{file}: element `{element}` is not in the file (it has {available})")]
    UnknownElement {
        /// The potential file.
        file: String,
        /// The element asked for.
        element: String,
        /// The elements the file has, comma-separated.
        available: String,
    },
    /// An atom lies outside the simulation box.
    #[error("atom {id} at ({x}, {y}, {z}) is outside the box")]
    AtomOutsideBox {
        /// Atom id (tag).
        id: i64,
        /// x (length).
        x: f64,
        /// y (length).
        y: f64,
        /// z (length).
        z: f64,
    },
    /// An atom crossed a non-periodic face of the box during a run (LAMMPS: "Lost atoms").
    #[error("lost atom {id}: it left the box through a non-periodic face (at ({x}, {y}, {z})); the run is unstable or the box too tight")]
    LostAtom {
        /// Atom id (tag).
        id: i64,
        /// x (length).
        x: f64,
        /// y (length).
        y: f64,
        /// z (length).
        z: f64,
    },
    /// Two atoms sit (almost) on the same point.
    #[error("atoms {id1} and {id2} overlap (distance {r:e} < {min:e})")]
    OverlappingAtoms {
        /// First atom id.
        id1: i64,
        /// Second atom id.
        id2: i64,
        /// Their distance (length).
        r: f64,
        /// Smallest allowed distance (length).
        min: f64,
    },
    /// A configuration the engine does not support (named).
    #[error("unsupported: {0}")]
    Unsupported(String),
}

/// Check that `value` is finite and strictly positive; the error names `name`.
pub(crate) fn positive(name: &'static str, value: f64) -> crate::Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(AtomisticError::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

/// Check that `value` is finite and ≥ 0; the error names `name`.
pub(crate) fn non_negative(name: &'static str, value: f64) -> crate::Result<f64> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(AtomisticError::InvalidParameter {
            name,
            value,
            reason: "must be finite and >= 0",
        })
    }
}

/// Check that `value` is finite; the error names `name`.
pub(crate) fn finite(name: &'static str, value: f64) -> crate::Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(AtomisticError::InvalidParameter {
            name,
            value,
            reason: "must be finite",
        })
    }
}
