//! Issue 3, 2D: the `Md` engine against LAMMPS (`lmp`, Debian package `lammps`) on a 2D
//! hexagonal LJ lattice (`dimension 2`, `lattice hex 0.9`, `lj/cut 2.5`), periodic
//! (`boundary p p p`) and with one non-periodic dimension (`boundary p f p`, free surfaces).
//!
//! * The lattice: our [`Lattice::fill_region`] against the atoms LAMMPS's `create_atoms` made
//!   (same count, same order = same ids, positions to round-off), and pe, press of that
//!   perfect lattice at rest (LAMMPS `run 0`, relative ≤ 1e-12; with free surfaces in `p f p`).
//! * The dynamics: both engines start from the state LAMMPS wrote after 50 steps
//!   (`write_data`, with velocities); per-atom forces at step 0 (max over atoms of
//!   |Δf_i| / |f_i| ≤ 1e-10) and temp, pe, ke, etotal, press at step 100 (relative, ≤ 1e-8).
//!
//! `committed_*` use the 12×12-cell references in tests/md/ref2d (made by
//! tests/md/make_reference_2d.sh); `live_*` run that script with 40×40 cells (3200 / 3240
//! atoms) inside the test, skip with a message when `lmp` is missing, and fail when `ATP_CI=1`.

use std::path::{Path, PathBuf};
use std::process::Command;

use atomistic::{read_data, Group, Lattice, LjCut, ManyBody, Md, System, Units};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// `(periodic, box region, atom region)` of a case with `n` cells, as the script makes it.
fn geometry(case: &str, n: f64) -> ([bool; 3], [f64; 6], Option<[f64; 6]>) {
    match case {
        "lj2d" => ([true, true, true], [0.0, n, 0.0, n, -0.5, 0.5], None),
        "lj2d_pfp" => (
            [true, false, true],
            [0.0, n, -2.0, n + 2.0, -0.5, 0.5],
            Some([0.0, n, 0.0, n, -0.5, 0.5]),
        ),
        _ => unreachable!("unknown case {case}"),
    }
}

fn rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            l.split_whitespace()
                .map(|w| w.parse().expect("number"))
                .collect()
        })
        .collect()
}

fn compare_lattice(case: &str, n: f64, dir: &Path) {
    let (periodic, boxr, atoms) = geometry(case, n);
    let lat = Lattice::from_lammps("hex", 0.9, Units::Lj).unwrap();
    let (sb, x) = lat.fill_region(boxr, atoms, periodic).unwrap();
    let reference = rows(&dir.join(format!("{case}.lattice")));
    assert_eq!(x.len() / 2, reference.len(), "{case}: atom count");
    let mut worst: f64 = 0.0;
    for (a, r) in reference.iter().enumerate() {
        assert_eq!(r[0] as usize, a + 1, "{case}: ids are the creation order");
        for k in 0..2 {
            worst = worst.max((x[2 * a + k] - r[1 + k]).abs());
        }
    }
    let l = sb.lengths();
    eprintln!(
        "{case}: {} sites, max |Δx| vs LAMMPS create_atoms = {worst:.3e} (box {:.6} × {:.6})",
        reference.len(),
        l[0],
        l[1]
    );
    assert!(
        worst <= 1e-15 * l[0].max(l[1]),
        "{case}: site error {worst:e}"
    );
    // the perfect lattice at rest (`run 0` before `velocity`): pe and press
    let n = x.len() / 2;
    let sys = System::new(
        2,
        x,
        vec![1.0; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    let pot = ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, 2.5, false).unwrap());
    let md = Md::new(sys, sb, Units::Lj, pot, 0.3, 0.005, 1).unwrap();
    let t = md.thermo();
    let r = &rows(&dir.join(format!("{case}.lattice_thermo")))[0];
    for (key, a, b) in [("pe", t.pe, r[2]), ("press", t.press, r[5])] {
        let rel = ((a - b) / b).abs();
        eprintln!("{case}: lattice at rest {key}: ours {a:.15e} lammps {b:.15e} rel {rel:.2e}");
        assert!(rel <= 1e-12, "{case}: lattice {key} {a} vs {b}");
    }
}

fn compare_dynamics(case: &str, n: f64, dir: &Path) {
    let (periodic, _, _) = geometry(case, n);
    let mut d = read_data(&dir.join(format!("{case}.data")), 2).unwrap();
    assert!(d.has_velocities, "{case}: the data file has velocities");
    d.simbox.periodic = periodic;
    let pot = ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, 2.5, false).unwrap());
    let mut md = Md::new(d.system, d.simbox, Units::Lj, pot, 0.3, 0.005, 2).unwrap();
    // forces at step 0
    let ids: Vec<i64> = md.index_by_id().iter().map(|&i| md.sys.id[i]).collect();
    let f = md.forces_by_id();
    let reference = rows(&dir.join(format!("{case}.forces")));
    assert_eq!(reference.len(), ids.len(), "{case}: atom count");
    let mut worst: f64 = 0.0;
    for (a, r) in reference.iter().enumerate() {
        assert_eq!(r[0] as i64, ids[a], "{case}: forces sorted by id");
        let (fx, fy) = (f[2 * a], f[2 * a + 1]);
        let d = ((fx - r[1]).powi(2) + (fy - r[2]).powi(2)).sqrt();
        let m = (r[1] * r[1] + r[2] * r[2]).sqrt();
        worst = worst.max(d / m);
    }
    eprintln!(
        "{case}: {} atoms, forces at step 0: max_i |Δf_i|/|f_i| = {worst:.3e}",
        ids.len()
    );
    assert!(worst <= 1e-10, "{case}: force error {worst:e}");
    // thermo at steps 0 and 100
    let mut thermo = Vec::new();
    md.run(100, 100, |t| thermo.push(*t)).unwrap();
    let th = rows(&dir.join(format!("{case}.thermo")));
    for (ours, row) in thermo.iter().zip(&th) {
        assert_eq!(ours.step, row[0] as u64);
        for (k, (key, a)) in [
            ("temp", ours.temp),
            ("pe", ours.pe),
            ("ke", ours.ke),
            ("etotal", ours.etotal),
            ("press", ours.press),
        ]
        .into_iter()
        .enumerate()
        {
            let b = row[k + 1];
            let rel = ((a - b) / b).abs();
            eprintln!(
                "{case}: step {} {key}: ours {a:.15e} lammps {b:.15e} rel {rel:.2e}",
                ours.step
            );
            assert!(
                rel <= 1e-8,
                "{case}: {key} at step {}: {a} vs {b} (rel {rel:e})",
                ours.step
            );
        }
    }
    assert_eq!(thermo.len(), 2, "{case}: thermo at steps 0 and 100");
    assert_eq!(th.len(), 2, "{case}: reference thermo at steps 0 and 100");
}

#[test]
fn committed_lj2d_lattice() {
    compare_lattice("lj2d", 12.0, &root().join("tests/md/ref2d"));
}

#[test]
fn committed_lj2d_pfp_lattice() {
    compare_lattice("lj2d_pfp", 12.0, &root().join("tests/md/ref2d"));
}

#[test]
fn committed_lj2d() {
    compare_dynamics("lj2d", 12.0, &root().join("tests/md/ref2d"));
}

#[test]
fn committed_lj2d_pfp() {
    compare_dynamics("lj2d_pfp", 12.0, &root().join("tests/md/ref2d"));
}

fn have_lmp() -> bool {
    let ok = Command::new("lmp")
        .arg("-h")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var("ATP_CI").as_deref() != Ok("1"),
            "lmp (Debian package lammps) is missing in CI"
        );
        eprintln!(
            "SKIP: lmp not found (install lammps); the live 2D LAMMPS comparison did not run"
        );
    }
    ok
}

fn live(case: &str) {
    if !have_lmp() {
        return;
    }
    let d = std::env::temp_dir().join(format!("atp-md2d-live-{case}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let st = Command::new(root().join("tests/md/make_reference_2d.sh"))
        .arg(&d)
        .arg(case)
        .arg("40")
        .status()
        .expect("run make_reference_2d.sh");
    assert!(st.success(), "make_reference_2d.sh {case} failed");
    compare_lattice(case, 40.0, &d);
    compare_dynamics(case, 40.0, &d);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn live_lj2d_40x40() {
    live("lj2d");
}

#[test]
fn live_lj2d_pfp_40x40() {
    live("lj2d_pfp");
}
