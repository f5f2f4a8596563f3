//! Issue 3: MD parity with LAMMPS (`lmp`, Debian package `lammps`).
//!
//! Both engines start from the same state written by LAMMPS (`write_data`, with velocities,
//! after 50 steps of the bench case so forces are not the zero of a perfect lattice). We
//! compare the per-atom forces at step 0 (max over atoms of |Δf_i| / |f_i|, ≤ 1e-10) and pe,
//! ke, etotal, press at step 100 (relative, ≤ 1e-8).
//!
//! * `committed_*`: 6×6×6-cell references in tests/md/ref (made by tests/md/make_reference.sh).
//! * `live_*`: the 32 000-atom bench cases (20×20×20 cells), LAMMPS run inside the test; they
//!   skip with a message when `lmp` is missing, and fail when `ATP_CI=1`.

use std::path::{Path, PathBuf};
use std::process::Command;

use atp_tests::atp_bin as atp;

use atp_tests::workspace_root as root;

struct Case {
    units: &'static str,
    pair: &'static str,
    dt: f64,
}

fn case(name: &str) -> Case {
    match name {
        "lj" => Case {
            units: "lj",
            pair: r#"{ style = "lj", cutoff = 2.5 }"#,
            dt: 0.005,
        },
        "eam" => Case {
            units: "metal",
            pair: r#"{ style = "eam", file = "Cu_u3.eam" }"#,
            dt: 0.005,
        },
        "alloy" => Case {
            units: "metal",
            pair: r#"{ style = "eam/alloy", file = "CuNi.eam.alloy", elements = ["Cu", "Ni"] }"#,
            dt: 0.002,
        },
        "fs" => Case {
            units: "metal",
            pair: r#"{ style = "eam/fs", file = "AlFe_mm.eam.fs", elements = ["Fe", "Al"] }"#,
            dt: 0.002,
        },
        _ => unreachable!(),
    }
}

/// Run `atp md-run` on `data` for `steps` steps; returns (summary.json, dump text).
fn run_ours(dir: &Path, name: &str, data: &Path, steps: u64) -> (serde_json::Value, String) {
    let c = case(name);
    let out = dir.join(format!("out-{name}-{steps}"));
    let scene = dir.join(format!("{name}-{steps}.toml"));
    std::fs::write(
        &scene,
        format!(
            "units = \"{}\"\nthreads = 2\n[time]\ndt = {}\nsteps = {steps}\n[output]\nthermo_every = 100\nwrite_dump = \"final.dump\"\n[md]\ndata_file = \"{}\"\npotential = {}\n",
            c.units,
            c.dt,
            data.display(),
            c.pair
        ),
    )
    .unwrap();
    let o = Command::new(atp())
        .arg("md-run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .env("LAMMPS_POTENTIALS", "/usr/share/lammps/potentials")
        .output()
        .expect("run atp");
    assert!(
        o.status.success(),
        "atp md-run failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    (s, std::fs::read_to_string(out.join("final.dump")).unwrap())
}

fn compare(dir: &Path, name: &str, refdir: &Path) {
    let data = refdir.join(format!("{name}.data"));
    // forces at step 0
    let (_, dump) = run_ours(dir, name, &data, 0);
    let ours: std::collections::HashMap<i64, [f64; 3]> = dump
        .lines()
        .skip_while(|l| !l.starts_with("ITEM: ATOMS"))
        .skip(1)
        .map(|l| {
            let w: Vec<f64> = l.split_whitespace().map(|s| s.parse().unwrap()).collect();
            (w[0] as i64, [w[8], w[9], w[10]])
        })
        .collect();
    let reference = std::fs::read_to_string(refdir.join(format!("{name}.forces"))).unwrap();
    let mut worst: f64 = 0.0;
    let mut n = 0;
    for l in reference.lines() {
        let w: Vec<f64> = l.split_whitespace().map(|s| s.parse().unwrap()).collect();
        let f = ours[&(w[0] as i64)];
        let d = ((f[0] - w[1]).powi(2) + (f[1] - w[2]).powi(2) + (f[2] - w[3]).powi(2)).sqrt();
        let m = (w[1] * w[1] + w[2] * w[2] + w[3] * w[3]).sqrt();
        worst = worst.max(d / m);
        n += 1;
    }
    assert_eq!(n, ours.len(), "{name}: atom count");
    eprintln!("{name}: {n} atoms, forces at step 0: max_i |Δf_i|/|f_i| = {worst:.3e}");
    assert!(worst <= 1e-10, "{name}: force error {worst:e}");
    // thermo at step 100
    let (s, _) = run_ours(dir, name, &data, 100);
    let last = s["thermo"].as_array().unwrap().last().unwrap().clone();
    let th = std::fs::read_to_string(refdir.join(format!("{name}.thermo"))).unwrap();
    let row: Vec<f64> = th
        .lines()
        .find(|l| l.split_whitespace().next() == Some("100"))
        .expect("step 100 in the reference")
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    for (k, key) in ["temp", "pe", "ke", "etotal", "press"].iter().enumerate() {
        let a = last[key].as_f64().unwrap();
        let b = row[k + 1];
        let rel = ((a - b) / b).abs();
        eprintln!("{name}: step 100 {key}: ours {a:.15e} lammps {b:.15e} rel {rel:.2e}");
        assert!(
            rel <= 1e-8,
            "{name}: {key} at step 100: {a} vs {b} (rel {rel:e})"
        );
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atp-md-parity-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn committed_lj() {
    compare(&tmp("c-lj"), "lj", &root().join("tests/md/ref"));
}
#[test]
fn committed_eam() {
    compare(&tmp("c-eam"), "eam", &root().join("tests/md/ref"));
}
#[test]
fn committed_eam_alloy() {
    compare(&tmp("c-alloy"), "alloy", &root().join("tests/md/ref"));
}
#[test]
fn committed_eam_fs() {
    compare(&tmp("c-fs"), "fs", &root().join("tests/md/ref"));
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
        eprintln!("SKIP: lmp not found (install lammps lammps-data); the live LAMMPS comparison did not run");
    }
    ok
}

fn live(name: &str) {
    if !have_lmp() {
        return;
    }
    let d = tmp(&format!("live-{name}"));
    let st = Command::new(root().join("tests/md/make_reference.sh"))
        .arg(&d)
        .arg(name)
        .arg("20")
        .status()
        .expect("run make_reference.sh");
    assert!(st.success(), "make_reference.sh {name} failed");
    compare(&d, name, &d);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn live_lj_32000() {
    live("lj");
}
#[test]
fn live_eam_32000() {
    live("eam");
}
#[test]
fn live_eam_alloy_32000() {
    live("alloy");
}
#[test]
fn live_eam_fs_32000() {
    live("fs");
}
