//! MD state: struct-of-arrays, dimension as data. Nothing here computes physics.

use serde::{Deserialize, Serialize};

use crate::error::{positive, AtomisticError};
use crate::lattice::Lattice;
use crate::Result;

/// Role of an atom in the coupled simulation.
///
/// `Real` and `Boundary` atoms are integrated (velocity Verlet) and counted in the kinetic
/// energy and temperature; they differ only in role: `Boundary` marks the atoms next to the
/// ghosts whose fine-scale history the bridge's THK boundary reads. `Ghost` atoms are never
/// integrated: their positions (and velocities) are prescribed by the caller; forces on them
/// are computed but not applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Group {
    /// Integrated by the MD engine.
    Real,
    /// Position prescribed each sub-step by the caller (bridge: coarse field + THK term);
    /// never integrated. Its velocity entry is whatever the caller stores (unused by the
    /// integrator).
    Ghost,
    /// Integrated like `Real`; the atoms of Ω_md next to the ghosts (the THK boundary layer).
    Boundary,
}

impl Group {
    /// Whether the integrator moves atoms of this group (`Real` and `Boundary`).
    #[inline]
    pub fn is_integrated(self) -> bool {
        !matches!(self, Group::Ghost)
    }
}

/// The MD state. Vectors are flat and interleaved: component `k` of atom `i` is `[i * dim + k]`.
///
/// All per-atom arrays have `n_atoms()` entries (times `dim` for vectors); [`System::validate`]
/// checks it. Units are those of the scene ([`crate::Units`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct System {
    /// Spatial dimension, 1, 2 or 3.
    pub dim: usize,
    /// Current positions (length), `n_atoms × dim`.
    pub x: Vec<f64>,
    /// Reference positions (length), `n_atoms × dim`: the lattice sites from which
    /// displacements `u = x − x0` are measured.
    pub x0: Vec<f64>,
    /// Velocities (length/time), `n_atoms × dim`.
    pub v: Vec<f64>,
    /// Total force used by the integrator (energy/length), `n_atoms × dim`: interatomic force
    /// plus `f_ext`. Written by [`crate::VelocityVerlet`].
    pub f: Vec<f64>,
    /// External force (force = energy/length: ε/σ in `lj`, eV/Å in `metal`), `n_atoms × dim`,
    /// added to the interatomic force at each force evaluation, before the kick (coupling hook:
    /// e.g. a boundary or thermostat force). On Ghost atoms it is stored but has no effect (they
    /// are not integrated). Zero by default.
    pub f_ext: Vec<f64>,
    /// Masses (mass), `n_atoms`.
    pub mass: Vec<f64>,
    /// Group of every atom, `n_atoms`.
    pub group: Vec<Group>,
    /// Identity of every atom, `n_atoms`: for lattice-built systems the lattice index (may be
    /// negative), for data-file systems the atom tag.
    pub id: Vec<i64>,
    /// Atom type of every atom, 0-based (LAMMPS type − 1), `n_atoms`.
    #[serde(default)]
    pub types: Vec<u32>,
    /// Periodic image flags, `n_atoms × dim`: the unwrapped position is
    /// `x + image · L` (LAMMPS `ix iy iz`).
    #[serde(default)]
    pub image: Vec<i32>,
}

/// A 1D chain `x = i·a`, `i ∈ [i_min, i_max]` (Real), with Ghost atoms continuing the lattice
/// beyond both ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainSpec {
    /// First lattice index of the Real atoms.
    pub i_min: i64,
    /// Last lattice index of the Real atoms (inclusive).
    pub i_max: i64,
    /// Lattice constant (length), > 0.
    pub a: f64,
    /// Mass of every atom (mass), > 0.
    pub mass: f64,
    /// Number of Ghost atoms at indices `i_min − ghosts_left .. i_min`.
    pub ghosts_left: usize,
    /// Number of Ghost atoms at indices `i_max + 1 ..= i_max + ghosts_right`.
    pub ghosts_right: usize,
}

impl System {
    /// A system at rest at its reference positions `x0`, with zero forces.
    ///
    /// Errors: `dim ∉ {1,2,3}`, inconsistent lengths, non-finite positions, non-positive masses.
    pub fn new(
        dim: usize,
        x0: Vec<f64>,
        mass: Vec<f64>,
        group: Vec<Group>,
        id: Vec<i64>,
    ) -> Result<Self> {
        let n = mass.len();
        let sys = System {
            dim,
            x: x0.clone(),
            v: vec![0.0; x0.len()],
            f: vec![0.0; x0.len()],
            f_ext: vec![0.0; x0.len()],
            x0,
            mass,
            group,
            id,
            types: vec![0; n],
            image: vec![0; n * dim],
        };
        sys.validate()?;
        debug_assert_eq!(sys.n_atoms(), n);
        Ok(sys)
    }

    /// The 1D chain described by `spec`, ordered by lattice index (left ghosts, Real atoms,
    /// right ghosts); ids are the lattice indices.
    pub fn chain_1d(spec: &ChainSpec) -> Result<Self> {
        if spec.i_min > spec.i_max {
            return Err(AtomisticError::EmptyRange {
                i_min: spec.i_min,
                i_max: spec.i_max,
            });
        }
        let mass = positive("chain.mass", spec.mass)?;
        let lattice = Lattice::chain_1d(spec.a)?;
        let lo = spec.i_min - spec.ghosts_left as i64;
        let hi = spec.i_max + spec.ghosts_right as i64;
        let sites = lattice.sites_in_range(lo, hi)?;
        let n = sites.len();
        let mut x0 = Vec::with_capacity(n);
        let mut id = Vec::with_capacity(n);
        let mut group = Vec::with_capacity(n);
        for (i, xi) in sites {
            x0.push(xi);
            id.push(i);
            group.push(if i < spec.i_min || i > spec.i_max {
                Group::Ghost
            } else {
                Group::Real
            });
        }
        System::new(1, x0, vec![mass; n], group, id)
    }

    /// Check the invariants: dimension, array lengths, finite state, positive masses.
    pub fn validate(&self) -> Result<()> {
        if !(1..=3).contains(&self.dim) {
            return Err(AtomisticError::InvalidDimension(self.dim));
        }
        let n = self.mass.len();
        let nd = n * self.dim;
        for (name, len, expected) in [
            ("x", self.x.len(), nd),
            ("x0", self.x0.len(), nd),
            ("v", self.v.len(), nd),
            ("f", self.f.len(), nd),
            ("f_ext", self.f_ext.len(), nd),
            ("group", self.group.len(), n),
            ("id", self.id.len(), n),
            ("types", self.types.len(), n),
            ("image", self.image.len(), nd),
        ] {
            if len != expected {
                return Err(AtomisticError::LengthMismatch {
                    name,
                    got: len,
                    expected,
                });
            }
        }
        for (name, arr) in [
            ("x", &self.x),
            ("x0", &self.x0),
            ("v", &self.v),
            ("f_ext", &self.f_ext),
        ] {
            if let Some(index) = arr.iter().position(|a| !a.is_finite()) {
                return Err(AtomisticError::NonFinite { name, index });
            }
        }
        for &m in &self.mass {
            positive("mass", m)?;
        }
        Ok(())
    }

    /// Number of atoms (all groups).
    pub fn n_atoms(&self) -> usize {
        self.mass.len()
    }

    /// Number of integrated atoms (Real and Boundary).
    pub fn n_real(&self) -> usize {
        self.group.iter().filter(|g| g.is_integrated()).count()
    }

    /// Number of Ghost atoms.
    pub fn n_ghost(&self) -> usize {
        self.group.iter().filter(|&&g| g == Group::Ghost).count()
    }

    /// Whether atom `i` is integrated (Real or Boundary; not Ghost).
    pub fn is_real(&self, i: usize) -> bool {
        self.group[i].is_integrated()
    }

    /// Current position of atom `i` (length), `dim` components.
    pub fn position(&self, i: usize) -> &[f64] {
        &self.x[i * self.dim..(i + 1) * self.dim]
    }

    /// Reference position of atom `i` (length), `dim` components.
    pub fn reference(&self, i: usize) -> &[f64] {
        &self.x0[i * self.dim..(i + 1) * self.dim]
    }

    /// Velocity of atom `i` (length/time), `dim` components.
    pub fn velocity(&self, i: usize) -> &[f64] {
        &self.v[i * self.dim..(i + 1) * self.dim]
    }

    /// Displacement `u = x − x0` of atom `i` (length), `dim` components (at most 3; the unused
    /// trailing components are 0).
    pub fn displacement(&self, i: usize) -> [f64; 3] {
        let mut u = [0.0; 3];
        for (k, uk) in u.iter_mut().enumerate().take(self.dim) {
            *uk = self.x[i * self.dim + k] - self.x0[i * self.dim + k];
        }
        u
    }

    /// Set the current position of atom `i` to `x0 + u` (length); for ghosts, the bridge's
    /// prescribed displacement. Only the first `dim` components of `u` are used.
    pub fn set_displacement(&mut self, i: usize, u: &[f64]) {
        for (k, uk) in u.iter().enumerate().take(self.dim) {
            self.x[i * self.dim + k] = self.x0[i * self.dim + k] + uk;
        }
    }

    /// Indices of the Ghost atoms, in atom order.
    pub fn ghost_indices(&self) -> Vec<usize> {
        (0..self.n_atoms()).filter(|&i| !self.is_real(i)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_layout_ids_and_groups() {
        let s = System::chain_1d(&ChainSpec {
            i_min: -1,
            i_max: 2,
            a: 2.0,
            mass: 3.0,
            ghosts_left: 2,
            ghosts_right: 1,
        })
        .expect("valid");
        assert_eq!(s.id, vec![-3, -2, -1, 0, 1, 2, 3]);
        assert_eq!(s.x0, vec![-6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0]);
        use Group::{Ghost, Real};
        assert_eq!(s.group, vec![Ghost, Ghost, Real, Real, Real, Real, Ghost]);
        assert_eq!(s.n_real(), 4);
        assert_eq!(s.ghost_indices(), vec![0, 1, 6]);
        let mut s = s;
        s.set_displacement(3, &[0.25]);
        assert_eq!(s.displacement(3), [0.25, 0.0, 0.0]);
        assert_eq!(s.position(3), &[0.25]);
    }

    #[test]
    fn bad_input_is_an_error() {
        let spec = ChainSpec {
            i_min: 0,
            i_max: 3,
            a: 1.0,
            mass: 1.0,
            ghosts_left: 0,
            ghosts_right: 0,
        };
        let e = System::chain_1d(&ChainSpec {
            mass: 0.0,
            ..spec.clone()
        })
        .expect_err("mass 0");
        assert!(e.to_string().contains("chain.mass"), "{e}");
        let e = System::chain_1d(&ChainSpec {
            a: f64::INFINITY,
            ..spec.clone()
        })
        .expect_err("a");
        assert!(e.to_string().contains("chain_1d.a"), "{e}");
        assert!(matches!(
            System::chain_1d(&ChainSpec { i_min: 4, ..spec }),
            Err(AtomisticError::EmptyRange { .. })
        ));
        assert_eq!(
            System::new(4, vec![0.0; 4], vec![1.0], vec![Group::Real], vec![0]),
            Err(AtomisticError::InvalidDimension(4))
        );
        assert!(matches!(
            System::new(2, vec![0.0; 3], vec![1.0], vec![Group::Real], vec![0]),
            Err(AtomisticError::LengthMismatch { name: "x", .. })
        ));
        assert!(matches!(
            System::new(1, vec![f64::NAN], vec![1.0], vec![Group::Real], vec![0]),
            Err(AtomisticError::NonFinite {
                name: "x",
                index: 0
            })
        ));
    }
}
