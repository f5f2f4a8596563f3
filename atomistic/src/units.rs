//! The unit systems a scene may declare (DESIGN §3) and the two conversion factors MD needs.

use serde::{Deserialize, Serialize};

/// Unit system of a scene, as LAMMPS `units`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Units {
    /// Reduced Lennard-Jones units: length σ, energy ε, mass m, time τ = σ√(m/ε). All
    /// conversion factors are 1.
    #[default]
    Lj,
    /// LAMMPS `metal`: length Å, time ps, energy eV, mass amu (g/mol), force eV/Å,
    /// temperature K.
    Metal,
}

/// LAMMPS `metal` `mvv2e`: 1 amu·Å²/ps² in eV (LAMMPS `update.cpp`).
const METAL_MVV2E: f64 = 1.0364269e-4;

impl Units {
    /// Factor turning force/mass into acceleration: `a = force_to_accel · f / m`.
    ///
    /// `lj`: 1. `metal`: (eV/Å)/amu → Å/ps², 1/1.0364269e-4 ≈ 9648.533 (LAMMPS `ftm2v`).
    pub fn force_to_accel(self) -> f64 {
        match self {
            Units::Lj => 1.0,
            Units::Metal => 1.0 / METAL_MVV2E,
        }
    }

    /// Factor turning mass·velocity² into energy: `E = mvv_to_energy · m v²`.
    ///
    /// `lj`: 1. `metal`: amu·Å²/ps² → eV, 1.0364269e-4 (LAMMPS `mvv2e`).
    pub fn mvv_to_energy(self) -> f64 {
        match self {
            Units::Lj => 1.0,
            Units::Metal => METAL_MVV2E,
        }
    }

    /// Boltzmann constant (energy/temperature): `lj` 1, `metal` 8.617343e-5 eV/K (LAMMPS
    /// `boltz`).
    pub fn boltz(self) -> f64 {
        match self {
            Units::Lj => 1.0,
            Units::Metal => 8.617343e-5,
        }
    }

    /// Factor turning energy/volume into pressure units: `lj` 1, `metal` 1.6021765e6
    /// (eV/Å³ → bar, LAMMPS `nktv2p`).
    pub fn nktv2p(self) -> f64 {
        match self {
            Units::Lj => 1.0,
            Units::Metal => 1.6021765e6,
        }
    }

    /// Whether LAMMPS normalises extensive thermo output (pe, ke, etotal) by the atom count
    /// by default (`thermo_modify norm`): yes for `lj`, no otherwise.
    pub fn thermo_norm(self) -> bool {
        matches!(self, Units::Lj)
    }
}
