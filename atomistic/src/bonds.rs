//! A fixed bond list with one pair potential, and the force evaluation split into what the MD
//! region feels (`all`) and what the continuum receives (`interior`).

use crate::error::AtomisticError;
use crate::potential::PairPotential;
use crate::system::{Group, System};
use crate::Result;

/// Class of a bond, from the groups of its two atoms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BondKind {
    /// Both atoms integrated (Real or Boundary): inside Ω_md.
    Interior,
    /// One integrated atom, one Ghost: crosses the MD boundary.
    Boundary,
    /// Both atoms Ghost: moves ghosts only; contributes to `Forces::all` of the ghosts and to no
    /// energy.
    Ghost,
}

impl BondKind {
    /// The class of a bond between atoms of groups `a` and `b`.
    pub fn of(a: Group, b: Group) -> Self {
        match (a.is_integrated(), b.is_integrated()) {
            (true, true) => BondKind::Interior,
            (false, false) => BondKind::Ghost,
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
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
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

    /// Potential energy of every atom of `sys` (energy): half of each of its bonds' φ(r), so that the
    /// sum over all atoms (ghosts included) is the bonds' total, `pe_interior + pe_boundary` of
    /// [`BondList::compute`]. For output frames; `sys` must be the system the list was built for.
    pub fn energy_per_atom(&self, sys: &System) -> Vec<f64> {
        let dim = sys.dim;
        let mut e = vec![0.0; sys.n_atoms()];
        for &(i, j) in &self.pairs {
            let r2: f64 = (0..dim)
                .map(|k| (sys.x[j * dim + k] - sys.x[i * dim + k]).powi(2))
                .sum();
            let phi = self.potential.energy_force(r2.sqrt()).0;
            e[i] += 0.5 * phi;
            e[j] += 0.5 * phi;
        }
        e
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
            for (k, dk) in d.iter_mut().enumerate().take(dim) {
                *dk = sys.x[j * dim + k] - sys.x[i * dim + k];
                r2 += *dk * *dk;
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
            for (k, dk) in d.iter().enumerate().take(dim) {
                let fj = s * dk;
                out.all[i * dim + k] -= fj;
                out.all[j * dim + k] += fj;
            }
            match kind {
                BondKind::Interior => {
                    for (k, dk) in d.iter().enumerate().take(dim) {
                        let fj = s * dk;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::potential::{Harmonic, LennardJones, Morse, PairStyle};
    use crate::system::ChainSpec;

    /// splitmix64 → uniform in [−1, 1); deterministic test noise.
    struct Noise(u64);
    impl Noise {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    const A: f64 = 1.1;

    fn styles() -> Vec<PairStyle> {
        vec![
            PairStyle::Harmonic(Harmonic::new(1.3, A).expect("valid")),
            PairStyle::LennardJones(
                LennardJones::new(0.9, A / 2f64.powf(1.0 / 6.0)).expect("valid"),
            ),
            PairStyle::Morse(Morse::new(0.8, 1.9 / A, A).expect("valid")),
        ]
    }

    /// A chain with one left ghost and two right ghosts (one Ghost–Ghost neighbour pair),
    /// embedded in `dim` dimensions along x, every coordinate perturbed by up to `amp · a`.
    fn perturbed_chain(dim: usize, amp: f64, seed: u64) -> System {
        let c = System::chain_1d(&ChainSpec {
            i_min: -3,
            i_max: 4,
            a: A,
            mass: 1.0,
            ghosts_left: 1,
            ghosts_right: 2,
        })
        .expect("valid chain");
        let n = c.n_atoms();
        let mut x0 = vec![0.0; n * dim];
        for i in 0..n {
            x0[i * dim] = c.x0[i];
        }
        let mut sys = System::new(dim, x0, c.mass, c.group, c.id).expect("valid system");
        let mut noise = Noise(seed);
        for xk in sys.x.iter_mut() {
            *xk += amp * A * noise.next();
        }
        sys
    }

    fn energy<P: PairPotential>(bonds: &BondList<P>, sys: &System) -> f64 {
        let mut f = Forces::new(sys);
        bonds
            .compute(sys, Evaluate::ForcesAndEnergy, &mut f)
            .expect("valid");
        f.pe_total()
    }

    /// `forces.all` = −∂E/∂x by central differences of the total energy, for every potential,
    /// in 1, 2 and 3 dimensions, on every atom including the ghosts.
    #[test]
    fn forces_match_finite_difference_of_energy() {
        for p in styles() {
            for dim in 1..=3 {
                let mut sys = perturbed_chain(dim, 0.05, 7 + dim as u64);
                let bonds = BondList::nearest_neighbour_chain(&sys, p).expect("valid");
                let mut f = Forces::new(&sys);
                bonds
                    .compute(&sys, Evaluate::ForcesAndEnergy, &mut f)
                    .expect("valid");
                let fmax = f.all.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let h = 1e-6 * A;
                let mut worst = 0.0f64;
                for k in 0..sys.x.len() {
                    let x = sys.x[k];
                    sys.x[k] = x + h;
                    let ep = energy(&bonds, &sys);
                    sys.x[k] = x - h;
                    let em = energy(&bonds, &sys);
                    sys.x[k] = x;
                    let fd = -(ep - em) / (2.0 * h);
                    worst = worst.max((fd - f.all[k]).abs() / fmax);
                }
                eprintln!("fd force check {p:?} dim {dim}: worst relative error {worst:e}");
                assert!(worst <= 1e-7, "{p:?} dim {dim}: relative error {worst:e}");
            }
        }
    }

    /// `interior` = `all` − (boundary-bond forces, computed directly from the potential), the
    /// ghosts feel no interior force, Σ interior = 0, and the energies split by bond kind.
    #[test]
    fn interior_is_all_minus_boundary_bonds() {
        for p in styles() {
            let sys = perturbed_chain(1, 0.05, 3);
            let bonds = BondList::nearest_neighbour_chain(&sys, p).expect("valid");
            let mut f = Forces::new(&sys);
            bonds
                .compute(&sys, Evaluate::ForcesAndEnergy, &mut f)
                .expect("valid");
            let mut expect = f.all.clone();
            let (mut pe_b, mut pe_i) = (0.0, 0.0);
            let mut n_boundary = 0;
            for (b, &(i, j)) in bonds.pairs().iter().enumerate() {
                let d = sys.x[j] - sys.x[i];
                let (phi, fneg) = p.energy_force(d.abs());
                match bonds.kind(&sys, b) {
                    BondKind::Boundary => {
                        n_boundary += 1;
                        pe_b += phi;
                        let fj = fneg * d.signum();
                        expect[j] -= fj;
                        expect[i] += fj;
                    }
                    BondKind::Interior => pe_i += phi,
                    BondKind::Ghost => panic!("nearest_neighbour_chain skips ghost–ghost bonds"),
                }
            }
            assert_eq!(n_boundary, 2);
            let scale = f.all.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (k, (&fi, &e)) in f.interior.iter().zip(&expect).enumerate() {
                assert!(
                    (fi - e).abs() <= 1e-14 * scale,
                    "{p:?} atom {k}: {fi} vs {e}"
                );
                if !sys.is_real(k) {
                    assert_eq!(fi, 0.0, "ghost {k} has interior force");
                }
            }
            let sum: f64 = f.interior.iter().sum();
            assert!(sum.abs() <= 1e-14 * scale, "{p:?}: Σ interior = {sum:e}");
            assert!((f.pe_interior - pe_i).abs() <= 1e-14 * pe_i.abs().max(1.0));
            assert!((f.pe_boundary - pe_b).abs() <= 1e-14 * pe_b.abs().max(1.0));
            // the boundary bonds do push on the real atoms: `all` ≠ `interior` there
            assert!(f.all.iter().zip(&f.interior).any(|(a, b)| a != b));
        }
    }

    /// Asking for energy must not change the forces (same bits), or trajectories would depend
    /// on the output cadence.
    #[test]
    fn energy_request_does_not_change_forces() {
        for p in styles() {
            let sys = perturbed_chain(2, 0.05, 11);
            let bonds = BondList::nearest_neighbour_chain(&sys, p).expect("valid");
            let mut a = Forces::new(&sys);
            let mut b = Forces::new(&sys);
            bonds.compute(&sys, Evaluate::Forces, &mut a).expect("ok");
            bonds
                .compute(&sys, Evaluate::ForcesAndEnergy, &mut b)
                .expect("ok");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.all), bits(&b.all));
            assert_eq!(bits(&a.interior), bits(&b.interior));
            assert!(a.pe_interior.is_nan() && b.pe_interior.is_finite());
        }
    }

    #[test]
    fn bad_bonds_are_errors() {
        let sys = perturbed_chain(1, 0.0, 1);
        let p = Harmonic::new(1.0, A).expect("valid");
        let n = sys.n_atoms();
        assert!(matches!(
            BondList::new(&sys, vec![(0, n)], p),
            Err(AtomisticError::BondOutOfRange { bond: 0, .. })
        ));
        assert!(matches!(
            BondList::new(&sys, vec![(0, 1), (2, 2)], p),
            Err(AtomisticError::SelfBond { bond: 1, i: 2 })
        ));
        let mut s2 = sys.clone();
        s2.x[1] = s2.x[0];
        let bonds = BondList::new(&s2, vec![(0, 1)], p).expect("valid");
        let mut f = Forces::new(&s2);
        assert!(matches!(
            bonds.compute(&s2, Evaluate::Forces, &mut f),
            Err(AtomisticError::CoincidentAtoms { bond: 0, .. })
        ));
        let mut short = Forces::new(&s2);
        short.all.pop();
        assert!(matches!(
            bonds.compute(&s2, Evaluate::Forces, &mut short),
            Err(AtomisticError::LengthMismatch { .. })
        ));
    }

    /// Half of each bond to each of its atoms: the sum is the bonds' total, and an atom between two
    /// bonds gets ½(φ(r_left) + φ(r_right)).
    #[test]
    fn energy_per_atom_is_half_of_each_bond() {
        for p in styles() {
            let sys = perturbed_chain(1, 0.05, 3);
            let bonds = BondList::nearest_neighbour_chain(&sys, p).expect("valid");
            let mut f = Forces::new(&sys);
            bonds
                .compute(&sys, Evaluate::ForcesAndEnergy, &mut f)
                .expect("valid");
            let e = bonds.energy_per_atom(&sys);
            let total = f.pe_interior + f.pe_boundary;
            let sum: f64 = e.iter().sum();
            assert!(
                (sum - total).abs() <= 1e-13 * total.abs().max(1.0),
                "{p:?}: {sum} vs {total}"
            );
            let i = sys.n_atoms() / 2;
            let phi = |a: usize, b: usize| p.energy_force((sys.x[b] - sys.x[a]).abs()).0;
            let want = 0.5 * (phi(i - 1, i) + phi(i, i + 1));
            assert!(
                (e[i] - want).abs() <= 1e-15 * want.abs().max(1.0),
                "{p:?}: {} vs {want}",
                e[i]
            );
        }
    }
}
