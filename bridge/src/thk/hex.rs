//! The 2D hexagonal (triangular) lattice with nearest-neighbour pair forces, linearised, as a layered
//! half-lattice for the numeric THK ([`HalfLattice`]).
//!
//! Geometry: close-packed rows along x (the interface Γ_md), row spacing a√3/2, periodic along x with M atoms
//! per row. Sheared labelling: atom i of row r sits at x = (i + r/2)·a (mod M·a), y = r·a√3/2, so every row
//! has the same bond pattern (alternate rows are shifted by a/2, as the lattice requires, and a shift by a is
//! a relabelling): atom (i, r) bonds to (i ± 1, r), (i, r + 1), (i − 1, r + 1), (i, r − 1), (i + 1, r − 1).
//!
//! Linearised pair force of a bond with unit vector n at the equilibrium length a (pair potential φ):
//! K(n) = φ''(a) n⊗n + (φ'(a)/a)(I − n⊗n) [energy/length²], and f_i = Σ_j K(n_ij)(u_j − u_i). The transverse
//! stiffness φ'(a)/a vanishes at the equilibrium of a pure nearest-neighbour pair potential and is kept for a
//! strained or cut-off lattice.

use serde::{Deserialize, Serialize};

use super::half_lattice::{HalfLattice, LayerCoupling};
use super::kernel::positive;
use crate::BridgeError;

/// Which side of the boundary row the eliminated half-lattice lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Side {
    /// Eliminated rows above (y larger): ghost row r_b + 1; ghost atom j further along the row than the
    /// boundary atom sits at dx = (j + ½)a.
    Top,
    /// Eliminated rows below: ghost row r_b − 1, dx = (j − ½)a.
    Bottom,
}

impl Side {
    /// s = +1 (top) or −1 (bottom): ghost row = boundary row + s.
    pub fn sign(self) -> i64 {
        match self {
            Side::Top => 1,
            Side::Bottom => -1,
        }
    }
}

/// A periodic strip of the hexagonal lattice, harmonic about its reference (nearest-neighbour bonds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HexLattice {
    /// Nearest-neighbour distance a [length].
    pub spacing: f64,
    /// Atomic mass [mass].
    pub mass: f64,
    /// Radial bond stiffness φ''(a) [energy/length²].
    pub k_radial: f64,
    /// Transverse bond stiffness φ'(a)/a [energy/length²] (0 at the equilibrium of a pure NN pair potential).
    pub k_transverse: f64,
    /// Atoms per row M (period along the interface M·a).
    pub atoms_per_row: usize,
}

impl HexLattice {
    /// Harmonic springs of stiffness `k` [energy/length²] and rest length `spacing`: k_r = k, k_t = 0.
    pub fn harmonic(spacing: f64, mass: f64, k: f64, atoms_per_row: usize) -> Self {
        Self {
            spacing,
            mass,
            k_radial: k,
            k_transverse: 0.0,
            atoms_per_row,
        }
    }

    /// Lennard-Jones φ(r) = 4ε[(σ/r)¹² − (σ/r)⁶] linearised at r = `spacing` (nearest neighbours only):
    /// φ'(r) = 4ε(−12σ¹²/r¹³ + 6σ⁶/r⁷), φ''(r) = 4ε(156σ¹²/r¹⁴ − 42σ⁶/r⁸); k_r = φ''(a), k_t = φ'(a)/a.
    /// `epsilon` [energy], `sigma` [length]. At a = 2^{1/6}σ, k_t = 0 and k_r = 72·2^{−1/3} ε/σ² ≈ 57.15 ε/σ².
    pub fn lennard_jones(
        epsilon: f64,
        sigma: f64,
        spacing: f64,
        mass: f64,
        atoms_per_row: usize,
    ) -> Self {
        let (s6, s12) = (sigma.powi(6), sigma.powi(12));
        let r = spacing;
        let d1 = 4.0 * epsilon * (-12.0 * s12 / r.powi(13) + 6.0 * s6 / r.powi(7));
        let d2 = 4.0 * epsilon * (156.0 * s12 / r.powi(14) - 42.0 * s6 / r.powi(8));
        Self {
            spacing,
            mass,
            k_radial: d2,
            k_transverse: d1 / r,
            atoms_per_row,
        }
    }

    /// Row spacing a√3/2 [length].
    pub fn row_spacing(&self) -> f64 {
        self.spacing * 3.0_f64.sqrt() / 2.0
    }

    /// Bond stiffness K(n) = k_r n⊗n + k_t (I − n⊗n), row-major 2×2 [energy/length²].
    pub fn bond_stiffness(&self, n: [f64; 2]) -> [f64; 4] {
        let (kr, kt) = (self.k_radial, self.k_transverse);
        [
            kr * n[0] * n[0] + kt * (1.0 - n[0] * n[0]),
            (kr - kt) * n[0] * n[1],
            (kr - kt) * n[0] * n[1],
            kr * n[1] * n[1] + kt * (1.0 - n[1] * n[1]),
        ]
    }

    /// The six bonds of an atom (i, r): (Δi, Δr, unit vector n) in the sheared labelling (module docs).
    pub fn bonds() -> [(i64, i64, [f64; 2]); 6] {
        let h = 3.0_f64.sqrt() / 2.0;
        [
            (1, 0, [1.0, 0.0]),
            (-1, 0, [-1.0, 0.0]),
            (0, 1, [0.5, h]),
            (-1, 1, [-0.5, h]),
            (0, -1, [-0.5, -h]),
            (1, -1, [0.5, -h]),
        ]
    }

    /// Checks the parameters: a, m, k_r > 0, k_t finite, M ≥ 1.
    pub fn check(&self) -> Result<(), BridgeError> {
        positive("spacing", self.spacing)?;
        positive("mass", self.mass)?;
        positive("k_radial", self.k_radial)?;
        if !self.k_transverse.is_finite() {
            return Err(BridgeError::InvalidParameter {
                name: "k_transverse",
                value: self.k_transverse,
                reason: "must be finite",
            });
        }
        if self.atoms_per_row == 0 {
            return Err(BridgeError::InvalidParameter {
                name: "atoms_per_row",
                value: 0.0,
                reason: "must be ≥ 1",
            });
        }
        Ok(())
    }

    /// The layered half-lattice on `side` (layers = rows counted away from the boundary row; M sites of 2
    /// components per layer, dofs `[site][x, y]`).
    ///
    /// Φ_0 (within a row) = Σ_{6 bonds} K(n) on the diagonal site block, −K(±e_x) to the row neighbours;
    /// Φ_1 (to the next row away from the boundary) = −K(n) for the two bonds into that row. Bonds that
    /// wrap onto the same site (M ≤ 2) add up; for M = 1 the in-row bonds cancel exactly.
    pub fn half_lattice(&self, side: Side) -> Result<HalfLattice, BridgeError> {
        self.check()?;
        let m = self.atoms_per_row;
        let n = 2 * m;
        let mut phi0 = vec![0.0; n * n];
        let mut phi1 = vec![0.0; n * n];
        let wrap = |i: i64| i.rem_euclid(m as i64) as usize;
        for i in 0..m {
            for (di, dr, dir) in Self::bonds() {
                let k = self.bond_stiffness(dir);
                let j = wrap(i as i64 + di);
                for c in 0..2 {
                    for d in 0..2 {
                        phi0[(2 * i + c) * n + 2 * i + d] += k[2 * c + d];
                    }
                }
                let target = if dr == 0 {
                    Some(&mut phi0)
                } else if dr == side.sign() {
                    Some(&mut phi1)
                } else {
                    None
                };
                if let Some(phi) = target {
                    for c in 0..2 {
                        for d in 0..2 {
                            phi[(2 * i + c) * n + 2 * j + d] -= k[2 * c + d];
                        }
                    }
                }
            }
        }
        Ok(HalfLattice {
            dofs_per_layer: n,
            components: 2,
            mass: self.mass,
            couplings: vec![
                LayerCoupling {
                    layer_offset: 0,
                    matrix: phi0,
                },
                LayerCoupling {
                    layer_offset: 1,
                    matrix: phi1,
                },
            ],
        })
    }

    /// Position along the row of ghost atom b + j relative to boundary atom b, in units of a: j + s/2
    /// (s = ±1, [`Side::sign`]).
    pub fn ghost_dx(side: Side, j: i64) -> f64 {
        j as f64 + 0.5 * side.sign() as f64
    }

    /// The in-plane offset representing residue `res` (mod M) nearest the boundary atom: the j ≡ res with
    /// the smallest |j + s/2|, ties (odd M) to the positive side.
    pub fn canonical_offset(&self, side: Side, res: usize) -> i64 {
        let m = self.atoms_per_row as i64;
        let base = res as i64 % m;
        let mut best = base;
        for cand in [base - 2 * m, base - m, base, base + m] {
            let (dc, db) = (Self::ghost_dx(side, cand), Self::ghost_dx(side, best));
            if dc.abs() < db.abs() || (dc.abs() == db.abs() && dc > db) {
                best = cand;
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lj_at_its_minimum_has_no_transverse_stiffness() {
        let a = 2.0_f64.powf(1.0 / 6.0);
        let lat = HexLattice::lennard_jones(1.0, 1.0, a, 1.0, 4);
        assert!(lat.k_transverse.abs() < 1e-12, "{}", lat.k_transverse);
        assert!((lat.k_radial - 72.0 / 2.0_f64.powf(1.0 / 3.0)).abs() < 1e-9);
        // Stretched: φ'(a) > 0 (attractive), k_t > 0. Finite differences of φ.
        let phi = |r: f64| 4.0 * (r.powi(-12) - r.powi(-6));
        let r = 1.2;
        let lat = HexLattice::lennard_jones(1.0, 1.0, r, 1.0, 4);
        let h = 1e-4;
        let d1 = (phi(r + h) - phi(r - h)) / (2.0 * h);
        let d2 = (phi(r + h) - 2.0 * phi(r) + phi(r - h)) / (h * h);
        assert!((lat.k_transverse - d1 / r).abs() < 1e-6);
        assert!((lat.k_radial - d2).abs() < 1e-4);
    }

    #[test]
    fn layer_blocks_give_zero_force_for_rigid_motion() {
        // Σ_o (Φ_o + Φ_oᵀ [o ≥ 1]) applied to a uniform translation vanishes (no force on a translated lattice).
        for m in [1, 2, 3, 6] {
            let lat = HexLattice {
                k_transverse: 0.3,
                ..HexLattice::harmonic(1.0, 1.0, 1.0, m)
            };
            for side in [Side::Top, Side::Bottom] {
                let h = lat.half_lattice(side).expect("lattice");
                let n = h.dofs_per_layer;
                for comp in 0..2 {
                    for p in 0..n {
                        let mut s = 0.0;
                        for q in (comp..n).step_by(2) {
                            s += h.couplings[0].matrix[p * n + q]
                                + h.couplings[1].matrix[p * n + q]
                                + h.couplings[1].matrix[q * n + p];
                        }
                        assert!(s.abs() < 1e-14, "M = {m} {side:?} p = {p}: {s}");
                    }
                }
            }
        }
    }
}
