//! The one place where quantities computed on the MD side (LAMMPS `metal` units: Å, eV, amu;
//! elastic constants in GPa as `atomistic::elastic` reports them) become the continuum's SI
//! quantities (Pa, kg/m³). The `cauchy_born` plate material of `atp continuum-run` converts
//! through these functions only (the unit tests and tests/tests/cauchy_born_plate.rs convert
//! independently, by hand, to check them); further MD ↔ continuum conversions belong here too.
//!
//! The coupled metal scenes (a bcc/fcc slab across the plate, issue 11) run the plate in the MD's own
//! units so that nothing on the wire is converted: lengths Å, times ps, forces eV/Å, stresses eV/Å³,
//! and masses in eV·ps²/Å² (the inertia that makes m·a = f hold with a in Å/ps² and f in eV/Å:
//! [`amu_to_metal_inertia`]); stiffnesses GPa → eV/Å³ by [`GPA_PER_EV_PER_A3`].

use atomistic::elastic::{AMU_PER_A3_IN_KG_PER_M3, EV_PER_A3_IN_GPA};
use atomistic::Units;

/// GPa per eV/Å³ (160.21766208).
pub const GPA_PER_EV_PER_A3: f64 = EV_PER_A3_IN_GPA;

/// A mass (or mass density per Å³) in amu → the metal-unit inertia eV·ps²/Å² (× 1.0364269e-4, LAMMPS
/// `mvv2e`): m·a = f with a in Å/ps² and f in eV/Å.
pub fn amu_to_metal_inertia(m: f64) -> f64 {
    m * Units::Metal.mvv_to_energy()
}

/// 1 GPa in Pa.
pub const PA_PER_GPA: f64 = 1e9;

/// A stress or elastic constant: GPa → Pa.
pub fn gpa_to_pa(gpa: f64) -> f64 {
    gpa * PA_PER_GPA
}

/// A Voigt 3×3 stiffness (or any matrix of stresses): GPa → Pa, entry by entry.
pub fn gpa_to_pa_3x3(c: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    c.map(|row| row.map(gpa_to_pa))
}

/// A mass density: amu/Å³ → kg/m³ (× 1660.5390666, `atomistic::elastic::AMU_PER_A3_IN_KG_PER_M3`).
pub fn amu_per_a3_to_kg_per_m3(rho: f64) -> f64 {
    rho * AMU_PER_A3_IN_KG_PER_M3
}
