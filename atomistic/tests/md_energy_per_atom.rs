//! Issue 16: per-atom potential energy (`Md::energy_per_atom`, LAMMPS `compute pe/atom`) for every
//! potential of the periodic engine, on a perturbed periodic crystal:
//! - the per-atom energies add up to the engine's total `Md::pe` (relative 1e-12);
//! - in the perfect one-type crystal every atom has the same energy, pe/N;
//! - they are local: moving one atom changes the energy of that atom and of the atoms within the
//!   cutoff of it only (pair ½φ and, for EAM, F(ρ) of its neighbours), and of some of those.

use std::path::Path;

use atomistic::{Eam, EamStyle, Group, Lattice, LjCut, ManyBody, Md, System, Units};

const POT: &str = "/usr/share/lammps/potentials";

/// SplitMix64 in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A `style` crystal of `cells³` cells, every coordinate displaced by up to ±`jitter`·a; `types` picks
/// the type of each atom from a uniform number in [0, 1).
fn crystal(
    style: &str,
    a: f64,
    cells: f64,
    jitter: f64,
    types: impl Fn(f64) -> u32,
) -> (System, atomistic::SimBox) {
    let lat = Lattice::from_lammps(style, a, Units::Metal).unwrap();
    let (sb, mut x) = lat
        .fill_block([0.0, cells, 0.0, cells, 0.0, cells])
        .unwrap();
    let n = x.len() / 3;
    let mut rng = Rng(20261222);
    for v in x.iter_mut() {
        *v += jitter * a * (2.0 * rng.next() - 1.0);
    }
    let mut sys = System::new(
        3,
        x,
        vec![1.0; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    for t in sys.types.iter_mut() {
        *t = types(rng.next());
    }
    (sys, sb)
}

fn md(sys: System, sb: atomistic::SimBox, units: Units, pot: ManyBody) -> Md {
    let mut md = Md::new(sys, sb, units, pot, 0.3, 0.001, 1).unwrap();
    md.forces(true);
    md
}

/// Σ e_i = pe, and locality under a move of one atom.
fn check(name: &str, sys: System, sb: atomistic::SimBox, units: Units, pot: ManyBody) {
    let cut = pot.cutoff();
    let mut md = md(sys, sb.clone(), units, pot);
    let e = md.energy_per_atom();
    let sum: f64 = e.iter().sum();
    let rel = (sum - md.pe).abs() / md.pe.abs();
    eprintln!(
        "{name}: {} atoms, Σ e_i = {sum:.12e}, pe = {:.12e}, relative {rel:.1e}",
        e.len(),
        md.pe
    );
    assert!(rel < 1e-12, "{name}: Σ e_i differs from pe by {rel:e}");
    // Move atom 0 by 0.02 length units along x: only atoms within the cutoff (+ the move) of it change.
    let d = md.sys.dim;
    md.sys.x[0] += 0.02;
    md.forces(true);
    let e2 = md.energy_per_atom();
    let sum2: f64 = e2.iter().sum();
    assert!(
        (sum2 - md.pe).abs() / md.pe.abs() < 1e-12,
        "{name}: after the move"
    );
    let l = [
        sb.hi[0] - sb.lo[0],
        sb.hi[1] - sb.lo[1],
        sb.hi[2] - sb.lo[2],
    ];
    let (mut near, mut changed) = (0, 0);
    for i in 0..e.len() {
        let mut r2 = 0.0;
        for k in 0..d {
            let mut dx = md.sys.x[i * d + k] - md.sys.x[k];
            dx -= l[k] * (dx / l[k]).round();
            r2 += dx * dx;
        }
        let moved = (e2[i] - e[i]).abs() > 1e-12 * e[i].abs().max(1e-300);
        if r2.sqrt() > cut + 0.03 {
            assert!(
                !moved,
                "{name}: atom {i} at {:.3} beyond the cutoff {cut} changed its energy",
                r2.sqrt()
            );
        } else {
            near += 1;
            changed += usize::from(moved);
        }
    }
    assert!(
        e2[0] != e[0],
        "{name}: the moved atom's energy did not change"
    );
    assert!(
        changed > near / 2,
        "{name}: only {changed} of {near} atoms within the cutoff changed their energy"
    );
}

/// In the perfect crystal of one type every atom's energy is pe/N.
fn perfect(name: &str, sys: System, sb: atomistic::SimBox, units: Units, pot: ManyBody) -> f64 {
    let md = md(sys, sb, units, pot);
    let e = md.energy_per_atom();
    let mean = md.pe / e.len() as f64;
    let spread = e.iter().fold(0.0f64, |m, v| m.max((v - mean).abs()));
    eprintln!("{name} perfect: e_i = {mean:.10} (spread {spread:.1e})");
    assert!(spread < 1e-11 * mean.abs(), "{name}: spread {spread:e}");
    mean
}

fn lj(shift: bool) {
    let a = (4.0f64 / 0.8442).powf(1.0 / 3.0);
    let pot = || ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, 2.5, shift).unwrap());
    let name = if shift { "lj/cut shift yes" } else { "lj/cut" };
    let (sys, sb) = crystal("fcc", a, 4.0, 0.05, |_| 0);
    check(name, sys, sb, Units::Lj, pot());
    let (sys, sb) = crystal("fcc", a, 4.0, 0.0, |_| 0);
    perfect(name, sys, sb, Units::Lj, pot());
}

#[test]
fn energy_per_atom_lj_cut() {
    lj(false);
}

#[test]
fn energy_per_atom_lj_cut_shift() {
    lj(true);
}

#[test]
fn energy_per_atom_eam_funcfl_cu_u3() {
    let pot = || ManyBody::Eam(Eam::funcfl(&[Path::new(POT).join("Cu_u3.eam").as_path()]).unwrap());
    let (sys, sb) = crystal("fcc", 3.615, 3.0, 0.05, |_| 0);
    check("eam Cu_u3.eam", sys, sb, Units::Metal, pot());
    let (sys, sb) = crystal("fcc", 3.615, 3.0, 0.0, |_| 0);
    let e = perfect("eam Cu_u3.eam", sys, sb, Units::Metal, pot());
    // Cu_u3's cohesive energy at a = 3.615 Å is 3.54 eV (Foiles, Baskes & Daw 1986: 3.54).
    assert!((e + 3.54).abs() < 0.01, "Cu_u3 cohesive energy {e}");
}

#[test]
fn energy_per_atom_eam_alloy_cuni() {
    let eam = Eam::setfl(
        &Path::new(POT).join("CuNi.eam.alloy"),
        EamStyle::Alloy,
        &["Cu".to_string(), "Ni".to_string()],
    )
    .unwrap();
    let cells = (2.0 * (eam.cutoff + 0.3) / 3.56).ceil().max(3.0);
    let (sys, sb) = crystal("fcc", 3.56, cells, 0.05, |u| u32::from(u < 0.5));
    check(
        "eam/alloy CuNi.eam.alloy",
        sys,
        sb,
        Units::Metal,
        ManyBody::Eam(eam),
    );
}

#[test]
fn energy_per_atom_eam_fs_alfe() {
    let eam = Eam::setfl(
        &Path::new(POT).join("AlFe_mm.eam.fs"),
        EamStyle::Fs,
        &["Fe".to_string(), "Al".to_string()],
    )
    .unwrap();
    let cells = (2.0 * (eam.cutoff + 0.3) / 2.855).ceil().max(3.0);
    let (sys, sb) = crystal("bcc", 2.855, cells, 0.05, |u| u32::from(u < 0.2));
    check(
        "eam/fs AlFe_mm.eam.fs",
        sys,
        sb,
        Units::Metal,
        ManyBody::Eam(eam),
    );
}
