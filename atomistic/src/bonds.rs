//! A fixed bond list with one pair potential, and the force evaluation split into what the MD
//! region feels (`all`) and what the continuum receives (`interior`).

use crate::error::AtomisticError;
use crate::potential::PairPotential;
use crate::system::{Group, System};
use crate::Result;

/// Class of a bond, from the groups of its two atoms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BondKind {
    /// Both atoms Real: inside Ω_md.
    Interior,
    /// One Real, one Ghost: crosses the MD boundary.
    Boundary,
    /// Both atoms Ghost: moves ghosts only; contributes to `Forces::all` of the ghosts and to no
    /// energy.
    Ghost,
}

impl BondKind {
    /// The class of a bond between atoms of groups `a` and `b`.
    pub fn of(a: Group, b: Group) -> Self {
        match (a, b) {
            (Group::Real, Group::Real) => BondKind::Interior,
            (Group::Ghost, Group::Ghost) => BondKind::Ghost,
            _ => BondKind::Boundary,
        }
    }
}

/// What a force evaluation computes besides the forces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Evaluate {
    /// Forces only; energies and virial in [`Forces`] are set to NaN ("not computed").
    #[default]
    Forces,
    /// Forces, potential energies and virial.
    ForcesAndEnergy,
}

/// Result of a bonded force evaluation. Vectors are `n_atoms × dim`, interleaved.
#[derive(Debug, Clone, PartialEq)]
pub struct Forces {
    /// Force on every atom (Real and Ghost) from every bond (energy/length).
    pub all: Vec<f64>,
    /// Force on every atom from the Interior (Real–Real) bonds only (energy/length). This is
    /// what the continuum receives (Nᵀf over the overlap) without double-counting the boundary
    /// bonds; it sums to zero (Newton's third law inside Ω_md).
    pub interior: Vec<f64>,
    /// Potential energy of the Interior bonds (energy); NaN unless energy was asked for.
    pub pe_interior: f64,
    /// Potential energy of the Boundary (Real–Ghost) bonds (energy); NaN unless asked for.
    pub pe_boundary: f64,
    /// Pair virial of the Interior bonds, `W = Σ r_ij · f_ij = Σ r·(−φ'(r))` (energy); the
    /// pressure follows as `P V = N k_B T + W / dim`. NaN unless energy was asked for.
    pub virial_interior: f64,
}

impl Forces {
    /// Zeroed buffers for `sys` (energies NaN: nothing computed yet).
    pub fn new(sys: &System) -> Self {
        let nd = sys.n_atoms() * sys.dim;
        Forces {
            all: vec![0.0; nd],
            interior: vec![0.0; nd],
            pe_interior: f64::NAN,
            pe_boundary: f64::NAN,
            virial_interior: f64::NAN,
        }
    }

    /// Potential energy of the MD region: Interior plus Boundary bonds (energy).
    pub fn pe_total(&self) -> f64 {
        self.pe_interior + self.pe_boundary
    }
}

/// A fixed list of bonded pairs `(i, j)` (atom indices), all with the same pair potential.
///
/// Evaluation visits bonds in list order and adds into atoms in that order, so the result is
/// bit-deterministic for a given list.
#[derive(Debug, Clone, PartialEq)]
pub struct BondList<P> {
    pairs: Vec<(usize, usize)>,
    potential: P,
}

impl<P: PairPotential> BondList<P> {
    /// A bond list over the atoms of `sys`. Errors: an index out of range, a self-bond, invalid
    /// potential parameters.
    pub fn new(sys: &System, pairs: Vec<(usize, usize)>, potential: P) -> Result<Self> {
        potential.validate()?;
        let n_atoms = sys.n_atoms();
        for (bond, &(i, j)) in pairs.iter().enumerate() {
            if i >= n_atoms || j >= n_atoms {
                return Err(AtomisticError::BondOutOfRange {
                    bond,
                    i,
                    j,
                    n_atoms,
                });
            }
            if i == j {
                return Err(AtomisticError::SelfBond { bond, i });
            }
        }
        Ok(BondList { pairs, potential })
    }

    /// Nearest-neighbour chain: atom `i` bonded to `i + 1` in array order (for
    /// [`System::chain_1d`], lattice order), except Ghost–Ghost pairs, which would move only
    /// ghosts.
    pub fn nearest_neighbour_chain(sys: &System, potential: P) -> Result<Self> {
        let pairs = (1..sys.n_atoms())
            .map(|j| (j - 1, j))
            .filter(|&(i, j)| BondKind::of(sys.group[i], sys.group[j]) != BondKind::Ghost)
            .collect();
        BondList::new(sys, pairs, potential)
    }

    /// The bonded pairs, in evaluation order.
    pub fn pairs(&self) -> &[(usize, usize)] {
        &self.pairs
    }

    /// The pair potential.
    pub fn potential(&self) -> &P {
        &self.potential
    }

    /// Number of bonds.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Whether there are no bonds.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// Class of bond `b` given the current groups of `sys`.
    pub fn kind(&self, sys: &System, b: usize) -> BondKind {
        let (i, j) = self.pairs[b];
        BondKind::of(sys.group[i], sys.group[j])
    }

    /// Evaluate forces (and, if asked, energies and virial) of all bonds into `out`.
    ///
    /// For a bond `(i, j)` with `d = x_j − x_i`, `r = |d|`: `f_j = −φ'(r) d/r`, `f_i = −f_j`.
    /// Errors: `out` or `sys` arrays of the wrong size (the bond list must have been built for a
    /// system of this size), or two bonded atoms at distance 0.
    pub fn compute(&self, sys: &System, eval: Evaluate, out: &mut Forces) -> Result<()> {
        let dim = sys.dim;
        let nd = sys.n_atoms() * dim;
        for (name, got) in [
            ("x", sys.x.len()),
            ("forces.all", out.all.len()),
            ("forces.interior", out.interior.len()),
        ] {
            if got != nd {
                return Err(AtomisticError::LengthMismatch {
                    name,
                    got,
                    expected: nd,
                });
            }
        }
        let n_atoms = sys.n_atoms();
        out.all.fill(0.0);
        out.interior.fill(0.0);
        let energy = eval == Evaluate::ForcesAndEnergy;
        let (mut pe_int, mut pe_bnd, mut w_int) = (0.0, 0.0, 0.0);
        for (bond, &(i, j)) in self.pairs.iter().enumerate() {
            if i >= n_atoms || j >= n_atoms {
                return Err(AtomisticError::BondOutOfRange {
                    bond,
                    i,
                    j,
                    n_atoms,
                });
            }
            let mut d = [0.0; 3];
            let mut r2 = 0.0;
            for k in 0..dim {
                d[k] = sys.x[j * dim + k] - sys.x[i * dim + k];
                r2 += d[k] * d[k];
            }
            let r = r2.sqrt();
            if r == 0.0 || !r.is_finite() {
                return Err(AtomisticError::CoincidentAtoms { bond, i, j, r });
            }
            let (phi, fneg) = if energy {
                self.potential.energy_force(r)
            } else {
                (0.0, self.potential.force(r))
            };
            let s = fneg / r;
            let kind = BondKind::of(sys.group[i], sys.group[j]);
            for k in 0..dim {
                let fj = s * d[k];
                out.all[i * dim + k] -= fj;
                out.all[j * dim + k] += fj;
            }
            match kind {
                BondKind::Interior => {
                    for k in 0..dim {
                        let fj = s * d[k];
                        out.interior[i * dim + k] -= fj;
                        out.interior[j * dim + k] += fj;
                    }
                    pe_int += phi;
                    w_int += fneg * r;
                }
                BondKind::Boundary => pe_bnd += phi,
                BondKind::Ghost => {}
            }
        }
        if energy {
            out.pe_interior = pe_int;
            out.pe_boundary = pe_bnd;
            out.virial_interior = w_int;
        } else {
            out.pe_interior = f64::NAN;
            out.pe_boundary = f64::NAN;
            out.virial_interior = f64::NAN;
        }
        Ok(())
    }
}
