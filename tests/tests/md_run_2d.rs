//! Issue 3, 2D through `atp md-run`: a `lattice = { style = "hex", scale = 0.9 }` scene (units
//! lj, region 12 × 12 cells, periodic) gives LAMMPS's atoms (`dimension 2`, `lattice hex 0.9`,
//! `region box block 0 12 0 12 -0.5 0.5`, `create_atoms 1 box`: same ids, same positions) and
//! the same pe and press of the lattice at rest (LAMMPS `run 0`, relative ≤ 1e-12). Reference:
//! tests/md/ref2d/lj2d.{lattice,lattice_thermo}, made by tests/md/make_reference_2d.sh. And
//! 1 vs 2 threads give identical bytes of the final state of a 2D run.

use std::path::Path;
use std::process::Command;

use atp_tests::{atp_bin, workspace_root, TempDir};

fn md_run(dir: &Path, name: &str, body: &str) -> serde_json::Value {
    let scene = dir.join(format!("{name}.toml"));
    std::fs::write(&scene, body).unwrap();
    let out = dir.join(name);
    let o = Command::new(atp_bin())
        .arg("md-run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run atp");
    assert!(
        o.status.success(),
        "atp md-run failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split_whitespace().map(|w| w.parse().unwrap()).collect())
        .collect()
}

const SCENE: &str = "units = \"lj\"\n[md]\nlattice = { style = \"hex\", scale = 0.9 }\nregion = [0, 12, 0, 12, -0.5, 0.5]\npair = { style = \"lj/cut\", cutoff = 2.5 }\ntimestep = 0.005\n";

#[test]
fn md_run_hex_lattice_matches_lammps() {
    let d = TempDir::new("md-run-2d-lattice");
    let s = md_run(
        d.path(),
        "lat",
        &format!("{SCENE}steps = 0\nwrite_dump = \"final.dump\"\n"),
    );
    let refdir = workspace_root().join("tests/md/ref2d");
    let reference = rows(&refdir.join("lj2d.lattice"));
    let dump = std::fs::read_to_string(d.join("lat/final.dump")).unwrap();
    let ours: Vec<Vec<f64>> = dump
        .lines()
        .skip_while(|l| !l.starts_with("ITEM: ATOMS"))
        .skip(1)
        .map(|l| l.split_whitespace().map(|w| w.parse().unwrap()).collect())
        .collect();
    assert_eq!(ours.len(), reference.len(), "atom count");
    let mut worst: f64 = 0.0;
    for (a, r) in ours.iter().zip(&reference) {
        assert_eq!(a[0], r[0], "ids in creation order");
        worst = worst.max((a[2] - r[1]).abs()).max((a[3] - r[2]).abs());
        assert_eq!(a[4], 0.0, "z = 0 in 2D");
    }
    eprintln!(
        "md-run hex 0.9, 12×12 cells: {} atoms, max |Δx| vs LAMMPS = {worst:.3e}",
        ours.len()
    );
    assert!(worst <= 1e-13, "positions differ by {worst:e}");
    let t0 = &s["thermo"][0];
    let lt = &rows(&refdir.join("lj2d.lattice_thermo"))[0];
    for (key, col) in [("pe", 2), ("press", 5)] {
        let a = t0[key].as_f64().unwrap();
        let b = lt[col];
        let rel = ((a - b) / b).abs();
        eprintln!("md-run lattice at rest {key}: ours {a:.15e} lammps {b:.15e} rel {rel:.2e}");
        assert!(rel <= 1e-12, "{key}: {a} vs {b} (rel {rel:e})");
    }
}

#[test]
fn md_run_hex_one_vs_two_threads_identical_bytes() {
    let d = TempDir::new("md-run-2d-threads");
    let run = |threads: usize| {
        let name = format!("t{threads}");
        md_run(
            d.path(),
            &name,
            &format!("{SCENE}velocity = {{ temperature = 0.5, seed = 7 }}\nsteps = 300\nthermo_every = 100\nthreads = {threads}\nwrite_data = \"final.data\"\n"),
        );
        std::fs::read(d.join(format!("{name}/final.data"))).unwrap()
    };
    let (a, b) = (run(1), run(2));
    eprintln!(
        "md-run hex 2D, 300 steps: final.data {} bytes, 1 vs 2 threads identical: {}",
        a.len(),
        a == b
    );
    assert!(a == b, "1 and 2 threads differ");
}
