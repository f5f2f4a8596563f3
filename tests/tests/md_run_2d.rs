//! Issue 3, 2D through `atp md-run`: an `md.lattice = { style = "hex", scale = 0.9 }` scene (units
//! lj, region 12 × 12 cells, periodic) gives LAMMPS's atoms (`dimension 2`, `lattice hex 0.9`,
//! `region box block 0 12 0 12 -0.5 0.5`, `create_atoms 1 box`: same ids, same positions) and
//! the same pe and press of the lattice at rest (LAMMPS `run 0`, relative ≤ 1e-12). Reference:
//! tests/md/ref2d/lj2d.{lattice,lattice_thermo}, made by tests/md/make_reference_2d.sh. From
//! LAMMPS's 2D state (`data_file`, `dimension = 2`, `periodic = "p p p"` and `"p f p"`): forces
//! at step 0 (≤ 1e-10) and thermo at step 100 (≤ 1e-8) as tests/tests/md_parity.rs does in
//! 3D. 1 vs 2 threads give identical bytes of the final state of a 2D run. Bad `dimension` /
//! `periodic`: exit 2, one line.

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

/// The hex-lattice scene: `top` (top-level keys, dotted: `time.steps = 0`) before `[md]`, `md` (keys of
/// `[md]`) after it.
fn hex_scene(top: &str, md: &str) -> String {
    format!("units = \"lj\"\ntime.dt = 0.005\n{top}[md]\nregion = [0, 12, 0, 12, -0.5, 0.5]\n{md}lattice = {{ style = \"hex\", scale = 0.9 }}\npotential = {{ style = \"lj\", cutoff = 2.5 }}\n")
}

#[test]
fn md_run_hex_lattice_matches_lammps() {
    let d = TempDir::new("md-run-2d-lattice");
    let s = md_run(
        d.path(),
        "lat",
        &hex_scene("time.steps = 0\noutput.write_dump = \"final.dump\"\n", ""),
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
            &hex_scene(
                &format!("threads = {threads}\ntime.steps = 300\noutput.thermo_every = 100\noutput.write_data = \"final.data\"\n"),
                "temperature = 0.5\nseed = 7\n",
            ),
        );
        std::fs::read(d.join(&format!("{name}/final.data"))).unwrap()
    };
    let (a, b) = (run(1), run(2));
    eprintln!(
        "md-run hex 2D, 300 steps: final.data {} bytes, 1 vs 2 threads identical: {}",
        a.len(),
        a == b
    );
    assert!(a == b, "1 and 2 threads differ");
}

/// `atp md-run` from LAMMPS's 2D state (`dimension = 2`, `periodic`): forces at step 0 and
/// thermo at step 100 against the committed references (as tests/tests/md_parity.rs in 3D).
fn parity_via_cli(case: &str, boundary: &str) {
    let d = TempDir::new(&format!("md-run-2d-{case}"));
    let refdir = workspace_root().join("tests/md/ref2d");
    let scene = |steps: u64| {
        format!(
            "units = \"lj\"\nthreads = 2\n[time]\ndt = 0.005\nsteps = {steps}\n[output]\nthermo_every = 100\nwrite_dump = \"final.dump\"\n[md]\ndata_file = \"{}\"\ndimension = 2\nperiodic = \"{boundary}\"\npotential = {{ style = \"lj\", cutoff = 2.5 }}\n",
            refdir.join(format!("{case}.data")).display()
        )
    };
    md_run(d.path(), "f0", &scene(0));
    let dump = std::fs::read_to_string(d.join("f0/final.dump")).unwrap();
    let ours: std::collections::HashMap<i64, [f64; 2]> = dump
        .lines()
        .skip_while(|l| !l.starts_with("ITEM: ATOMS"))
        .skip(1)
        .map(|l| {
            let w: Vec<f64> = l.split_whitespace().map(|s| s.parse().unwrap()).collect();
            (w[0] as i64, [w[8], w[9]])
        })
        .collect();
    let reference = rows(&refdir.join(format!("{case}.forces")));
    assert_eq!(reference.len(), ours.len(), "{case}: atom count");
    let mut worst: f64 = 0.0;
    for r in &reference {
        let f = ours[&(r[0] as i64)];
        let e = ((f[0] - r[1]).powi(2) + (f[1] - r[2]).powi(2)).sqrt();
        worst = worst.max(e / (r[1] * r[1] + r[2] * r[2]).sqrt());
    }
    eprintln!(
        "md-run {case} (boundary {boundary}): forces at step 0: max_i |Δf_i|/|f_i| = {worst:.3e}"
    );
    assert!(worst <= 1e-10, "{case}: force error {worst:e}");
    let s = md_run(d.path(), "t100", &scene(100));
    let last = s["thermo"].as_array().unwrap().last().unwrap().clone();
    let th = rows(&refdir.join(format!("{case}.thermo")));
    let row = th.iter().find(|r| r[0] == 100.0).expect("step 100");
    for (k, key) in ["temp", "pe", "ke", "etotal", "press"].iter().enumerate() {
        let a = last[key].as_f64().unwrap();
        let rel = ((a - row[k + 1]) / row[k + 1]).abs();
        eprintln!("md-run {case}: step 100 {key}: rel {rel:.2e}");
        assert!(
            rel <= 1e-8,
            "{case}: {key} {a} vs {} (rel {rel:e})",
            row[k + 1]
        );
    }
}

#[test]
fn md_run_2d_data_file_parity_periodic() {
    parity_via_cli("lj2d", "p p p");
}

#[test]
fn md_run_2d_data_file_parity_free_surfaces() {
    parity_via_cli("lj2d_pfp", "p f p");
}

#[test]
fn md_run_2d_bad_dimension_or_boundary_is_one_line() {
    let d = TempDir::new("md-run-2d-bad");
    for (name, extra, needle) in [
        ("letters", "periodic = \"p x p\"\n", "md.periodic"),
        ("z", "periodic = \"p p f\"\n", "z boundary must be p in 2D"),
        ("dim", "dimension = 3\n", "md.dimension = 3"),
    ] {
        let scene = d.join(&format!("{name}.toml"));
        std::fs::write(&scene, hex_scene("time.steps = 1\n", extra)).unwrap();
        let o = Command::new(atp_bin())
            .arg("md-run")
            .arg(&scene)
            .arg("--out")
            .arg(d.join(name))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        eprintln!("{name}: exit {:?}: {}", o.status.code(), err.trim());
        assert_eq!(o.status.code(), Some(2), "{name}: exit code");
        assert_eq!(err.trim().lines().count(), 1, "{name}: one line");
        assert!(err.contains(needle), "{name}: {err}");
    }
}

/// A scene in the pre-issue-10 layout (`md.pair`, `md.timestep`, `md.steps`, `md.velocity`,
/// `md.boundary`, `md.write_data`) still runs, with exactly one note on stderr naming the moves,
/// and gives the same bytes as the issue-10 scene.
#[test]
fn md_run_pre_issue_10_layout_loads_with_one_note_and_the_same_result() {
    let d = TempDir::new("md-run-old-layout");
    let old = "units = \"lj\"\n[md]\nlattice = { style = \"hex\", scale = 0.9 }\nregion = [0, 12, 0, 12, -0.5, 0.5]\nboundary = \"p p p\"\nvelocity = { temperature = 0.5, seed = 7 }\npair = { style = \"lj/cut\", cutoff = 2.5 }\ntimestep = 0.005\nsteps = 50\nwrite_data = \"final.data\"\n";
    let new = hex_scene(
        "time.steps = 50\noutput.write_data = \"final.data\"\n",
        "periodic = \"p p p\"\ntemperature = 0.5\nseed = 7\n",
    );
    let mut finals = Vec::new();
    for (name, text) in [("old", old.to_string()), ("new", new)] {
        let scene = d.join(&format!("{name}.toml"));
        std::fs::write(&scene, text).unwrap();
        let o = Command::new(atp_bin())
            .arg("md-run")
            .arg(&scene)
            .arg("--out")
            .arg(d.join(name))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{name}: {err}");
        let notes: Vec<&str> = err.lines().filter(|l| l.contains("pre-issue-10")).collect();
        if name == "old" {
            eprintln!("{}", notes.join("\n"));
            assert_eq!(notes.len(), 1, "{err}");
            for moved in [
                "`md.pair` is now `[md.potential]`",
                "`md.boundary` is `md.periodic`",
            ] {
                assert!(notes[0].contains(moved), "note lacks {moved}: {}", notes[0]);
            }
        } else {
            assert!(notes.is_empty(), "{err}");
        }
        finals.push(std::fs::read(d.join(&format!("{name}/final.data"))).unwrap());
    }
    assert!(finals[0] == finals[1], "old and new layouts differ");
}
