//! Issue 3: finite-difference force check for every potential of the periodic engine.
//!
//! A small periodic crystal, every atom displaced uniformly at random by up to ±0.05 a per
//! component; the force of every coordinate is compared with the central difference of the
//! total energy, `−(E(x + h) − E(x − h)) / 2h`, and the error is reported as
//! `max |F_fd − F| / max |F|` over all 3N components. Step `h = 1e-5` (length units of the
//! scene); the error bound is 1e-7. The neighbour list is built once: the skin covers the
//! displacements of the difference quotients.

use std::path::Path;

use atomistic::{Eam, EamStyle, Group, Lattice, LjCut, ManyBody, Md, System, Units};

const H: f64 = 1e-5;
const TOL: f64 = 1e-7;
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

/// A perturbed `style` crystal of `cells³` cells with lattice constant `a`; `types` picks the
/// type of each atom from a uniform number in [0, 1).
fn crystal(
    style: &str,
    a: f64,
    cells: f64,
    types: impl Fn(f64) -> u32,
) -> (System, atomistic::SimBox) {
    let lat = Lattice::from_lammps(style, a, Units::Metal).unwrap();
    let (sb, mut x) = lat
        .fill_block([0.0, cells, 0.0, cells, 0.0, cells])
        .unwrap();
    let n = x.len() / 3;
    let mut rng = Rng(20240917);
    for v in x.iter_mut() {
        *v += 0.05 * a * (2.0 * rng.next() - 1.0);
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

fn energy(md: &mut Md) -> f64 {
    md.forces(true);
    md.pe
}

/// Returns `max |F_fd − F| / max |F|`.
fn check(name: &str, sys: System, sb: atomistic::SimBox, units: Units, pot: ManyBody) -> f64 {
    let mut md = Md::new(sys, sb, units, pot, 0.3, 0.001, 1).unwrap();
    md.forces(true);
    let f = md.sys.f.clone();
    let fmax = f.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut err: f64 = 0.0;
    for c in 0..md.sys.x.len() {
        let x0 = md.sys.x[c];
        md.sys.x[c] = x0 + H;
        let ep = energy(&mut md);
        md.sys.x[c] = x0 - H;
        let em = energy(&mut md);
        md.sys.x[c] = x0;
        let fd = -(ep - em) / (2.0 * H);
        err = err.max((fd - f[c]).abs());
    }
    let rel = err / fmax;
    eprintln!(
        "{name}: {} atoms, h = {H:e}: max|F_fd − F| = {err:.3e}, max|F| = {fmax:.3e}, relative {rel:.3e}",
        md.sys.n_atoms()
    );
    assert!(rel <= TOL, "{name}: relative force error {rel:e} > {TOL:e}");
    rel
}

fn lj(shift: bool) {
    // fcc 0.8442 (lj): a = (4/0.8442)^(1/3) = 1.6796; 4³ cells (256 atoms) so that the box
    // edge 6.72 exceeds 2 (r_c + skin) = 5.6.
    let a = (4.0f64 / 0.8442).powf(1.0 / 3.0);
    let (sys, sb) = crystal("fcc", a, 4.0, |_| 0);
    let pot = ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, 2.5, shift).unwrap());
    check(
        if shift { "lj/cut shift yes" } else { "lj/cut" },
        sys,
        sb,
        Units::Lj,
        pot,
    );
}

#[test]
fn fd_lj_cut() {
    lj(false);
}

#[test]
fn fd_lj_cut_shift() {
    lj(true);
}

#[test]
fn fd_eam_funcfl_cu_u3() {
    // Cu fcc 3.615, cutoff 4.95: 3³ cells (108 atoms), edge 10.845 > 2 (4.95 + 0.3).
    let eam = Eam::funcfl(&[Path::new(POT).join("Cu_u3.eam").as_path()]).unwrap();
    let (sys, sb) = crystal("fcc", 3.615, 3.0, |_| 0);
    check("eam Cu_u3.eam", sys, sb, Units::Metal, ManyBody::Eam(eam));
}

#[test]
fn fd_eam_alloy_cuni() {
    let eam = Eam::setfl(
        &Path::new(POT).join("CuNi.eam.alloy"),
        EamStyle::Alloy,
        &["Cu".to_string(), "Ni".to_string()],
    )
    .unwrap();
    let cells = (2.0 * (eam.cutoff + 0.3) / 3.56).ceil().max(3.0);
    let (sys, sb) = crystal("fcc", 3.56, cells, |u| u32::from(u < 0.5));
    check(
        "eam/alloy CuNi.eam.alloy",
        sys,
        sb,
        Units::Metal,
        ManyBody::Eam(eam),
    );
}

#[test]
fn fd_eam_fs_alfe() {
    let eam = Eam::setfl(
        &Path::new(POT).join("AlFe_mm.eam.fs"),
        EamStyle::Fs,
        &["Fe".to_string(), "Al".to_string()],
    )
    .unwrap();
    let cells = (2.0 * (eam.cutoff + 0.3) / 2.855).ceil().max(3.0);
    let (sys, sb) = crystal("bcc", 2.855, cells, |u| u32::from(u < 0.2));
    check(
        "eam/fs AlFe_mm.eam.fs",
        sys,
        sb,
        Units::Metal,
        ManyBody::Eam(eam),
    );
}
