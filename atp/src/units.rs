//! The one place where quantities computed on the MD side (LAMMPS `metal` units: Å, eV, amu;
//! elastic constants in GPa as `atomistic::elastic` reports them) become the continuum's SI
//! quantities (Pa, kg/m³). The `cauchy_born` plate material of `atp continuum-run` converts
//! through these functions only (the unit tests and tests/tests/cauchy_born_plate.rs convert
//! independently, by hand, to check them); further MD ↔ continuum conversions belong here too.

use atomistic::elastic::AMU_PER_A3_IN_KG_PER_M3;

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
