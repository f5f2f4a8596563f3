//! Issue 5 through the three processes: the 2D hexagonal-lattice scenes (`scenes/lattice2d*.toml`).
//!
//! * Strip: the full static-split kernels (all offsets, t_c = T) leave spurious energy ≤ 1e-3 against the
//!   all-atom reference; ghosts that carry only the coarse field (`boundary.type = "coarse"`) ≥ 0.5; the
//!   default truncation (J = 8, t_c ≈ 40/ω) in between. Over Zenoh processes, with `atp replay` of every
//!   role `identical`.
//! * Ghost-force test: a uniform static strain through the plate leaves the atoms at rest after one
//!   particle step (≤ 1e-8 of a bond's force scale); a plate whose kernels are not cardinal B-splines
//!   (support 2.5 h) does not, so the test can fail.
//! * Thermal ledger: per particle step the kinetic energy the velocity factors put in equals the heat that
//!   crossed Γ_md to 1e-12; every cell's momentum unchanged to 1e-12.
//! * 1 vs 2 threads: identical bytes. Bad input: one line each; a corrupt or foreign kernel cache file is
//!   recomputed, never used, and gives the same bytes.

use atp_tests::{assert_replays_identical, atp, data_bodies, metric, run_ok, scene, TempDir};
use std::path::Path;

fn cache_set(dir: &Path) -> String {
    format!("boundary.cache_dir=\"{}\"", dir.join("kernels").display())
}

fn run(scene_name: &str, out: &Path, sets: &[String], memory: bool) -> serde_json::Value {
    let mut extra: Vec<&str> = vec![];
    for s in sets {
        extra.push("--set");
        extra.push(s);
    }
    if memory {
        extra.push("--memory");
    }
    run_ok(&scene(scene_name), out, &extra)
}

fn replay_identical(recording: &Path) {
    assert_replays_identical(recording, &["continuum", "md", "bridge"]);
}

#[test]
fn strip_full_kernels_absorb_fixed_reflect_and_replay_is_identical() {
    let dir = TempDir::new("lattice2d-strip");
    let cache = cache_set(dir.path());
    let reference = dir.join("ref");
    run("lattice2d-fullmd.toml", &reference, &[], true);
    assert_replays_identical(&reference.join("run.mcap"), &["md"]);
    let r = format!("{}", reference.display());
    let with_ref = |out: &Path, sets: &[&str], memory: bool| {
        let mut extra: Vec<&str> = vec!["--reference", &r];
        let owned: Vec<String> = sets
            .iter()
            .map(|s| s.to_string())
            .chain([cache.clone()])
            .collect();
        for s in &owned {
            extra.push("--set");
            extra.push(s);
        }
        if memory {
            extra.push("--memory");
        }
        run_ok(&scene("lattice2d.toml"), out, &extra)
    };
    // Full kernels over Zenoh processes (the default transport).
    let full = dir.join("full");
    let s = with_ref(
        &full,
        &["boundary.neighbours=\"all\"", "boundary.t_c=16.0"],
        false,
    );
    let e_full = metric(&s, "spurious_energy_fraction");
    println!("full kernels (all offsets, t_c = T): spurious energy fraction {e_full:.3e}");
    assert!(e_full <= 1e-3, "{e_full}");
    replay_identical(&full.join("run.mcap"));
    // Ghosts at the coarse field only reflect the fine waves.
    let s = with_ref(&dir.join("fixed"), &["boundary.type=\"coarse\""], true);
    let e_fixed = metric(&s, "spurious_energy_fraction");
    println!("fixed (coarse-field) ghosts: {e_fixed:.3e}");
    assert!(e_fixed >= 0.5, "{e_fixed}");
    // The scene's default truncation (all offsets, t_c ≈ 80/ω) and a shorter one in real space (J = 8,
    // t_c ≈ 40/ω): in between, in that order.
    let s = with_ref(&dir.join("default"), &[], true);
    let e_def = metric(&s, "spurious_energy_fraction");
    let s = with_ref(
        &dir.join("j8"),
        &["boundary.neighbours=8", "boundary.t_c=5.3"],
        true,
    );
    let e_j8 = metric(&s, "spurious_energy_fraction");
    println!("default (all, t_c = 10.6): {e_def:.3e}; J = 8, t_c = 5.3: {e_j8:.3e}");
    assert!(e_def > e_full && e_def <= 1e-3, "{e_def}");
    assert!(e_j8 > e_def && e_j8 <= 2e-2, "{e_j8}");
}

#[test]
fn uniform_strain_through_the_plate_leaves_the_atoms_at_rest() {
    let dir = TempDir::new("lattice2d-ghost-force");
    let base = [
        "strain.gradient=[0.0, 1e-3, 0.0, -5e-4]".to_string(),
        "packet.amplitude=0.0".into(),
        "time.steps=1".into(),
        cache_set(dir.path()),
    ];
    let s = run("lattice2d.toml", &dir.join("exact"), &base, false);
    let g = metric(&s, "ghost_force_rel_accel");
    println!("ghost-force test: max |a| after one particle step / (k_r a |ε| / m) = {g:.3e}");
    assert!(g <= 1e-8, "{g}");
    // Control: supports of 2.5 spacings are not cardinal B-splines; the Gauss cells are no longer exact
    // and the plate itself is out of balance at Γ_md.
    let mut sets = base.to_vec();
    sets.push("continuum.support_factor=2.5".into());
    let s = run("lattice2d.toml", &dir.join("control"), &sets, true);
    let c = metric(&s, "ghost_force_rel_accel");
    println!("control (support 2.5 h): {c:.3e}");
    assert!(c > 1e-6, "{c}");
}

#[test]
fn thermal_ledger_and_cell_momentum() {
    let dir = TempDir::new("lattice2d-thermal");
    // Through the Zenoh processes; every role replays identical.
    let s = run(
        "lattice2d-thermal.toml",
        &dir.join("t"),
        &[cache_set(dir.path())],
        false,
    );
    replay_identical(&dir.join("t").join("run.mcap"));
    let ledger = metric(&s, "thermal_ledger_rel_error");
    let mom = metric(&s, "cell_momentum_change_max");
    let heat = metric(&s, "thermal_heat_in_total");
    println!(
        "thermal: ledger {ledger:.3e}, cell momentum {mom:.3e}, heat in {heat:.4}, cell temperature rel error {:.3e}",
        metric(&s, "cell_temperature_rel_error")
    );
    assert!(heat > 0.0);
    assert!(ledger <= 1e-12, "{ledger}");
    assert!(mom <= 1e-12, "{mom}");
    // The atoms' cells follow the grid (second half of the run, per cell) within 5 %.
    let cells = metric(&s, "cell_temperature_rel_error");
    assert!(cells <= 0.05, "{cells}");
    // Control: heating one edge only drives a heat flux through Ω_md that the grid carries and the atoms
    // (whose ghost rows do not pass heat) cannot; their cells then miss the grid's gradient.
    let s = run(
        "lattice2d-thermal.toml",
        &dir.join("bottom"),
        &[cache_set(dir.path()), "thermal.hot_edges=\"bottom\"".into()],
        true,
    );
    let c = metric(&s, "cell_temperature_rel_error");
    println!("control (bottom edge heated only): cell temperature rel error {c:.3e}");
    assert!(c > 0.05, "{c}");
    assert!(metric(&s, "thermal_ledger_rel_error") <= 1e-12);
}

/// Issue 10: a combination no scene had — the closed patch with thermal coupling — from a scene file
/// alone (`scenes/lattice2d-patch-thermal.toml`), through Zenoh processes: the ledger at round-off, every
/// cell's momentum unchanged, the atoms heated towards the plate, replay identical, 1 and 2 threads the
/// same bytes.
#[test]
fn patch_with_thermal_coupling_from_the_scene_alone() {
    let dir = TempDir::new("lattice2d-patch-thermal");
    let s = run("lattice2d-patch-thermal.toml", &dir.join("t"), &[], false);
    replay_identical(&dir.join("t").join("run.mcap"));
    let ledger = metric(&s, "thermal_ledger_rel_error");
    let mom = metric(&s, "cell_momentum_change_max");
    let heat = metric(&s, "thermal_heat_in_total");
    let t_md: Vec<f64> = s["metrics"]["cell_temperature_md_mean"]
        .as_array()
        .expect("cell temperatures")
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    println!(
        "patch thermal: ledger {ledger:.3e}, cell momentum {mom:.3e}, heat in {heat:.4}, cell temperatures {t_md:?}, rel error {:.3e}",
        metric(&s, "cell_temperature_rel_error")
    );
    assert!(heat > 0.0);
    assert!(ledger <= 1e-12, "{ledger}");
    assert!(mom <= 1e-12, "{mom}");
    // From T0 = 0.01 towards the edges' 0.1: every cell's atoms at least 5 T0 in the second half.
    assert_eq!(t_md.len(), 4);
    assert!(t_md.iter().all(|&t| t > 0.05), "{t_md:?}");
    let mut bodies = vec![];
    for t in [1, 2] {
        let out = dir.join(&format!("threads{t}"));
        run(
            "lattice2d-patch-thermal.toml",
            &out,
            &[format!("threads={t}"), "time.steps=40".into()],
            true,
        );
        bodies.push(data_bodies(&out.join("run.mcap")));
    }
    assert!(bodies[0] == bodies[1], "1 and 2 threads differ");
}

#[test]
fn one_and_two_threads_give_identical_bytes() {
    let dir = TempDir::new("lattice2d-threads");
    let cache = cache_set(dir.path());
    let mut bodies = vec![];
    for t in [1, 2] {
        let out = dir.join(&format!("t{t}"));
        run(
            "lattice2d.toml",
            &out,
            &[
                format!("threads={t}"),
                "time.steps=30".into(),
                cache.clone(),
            ],
            true,
        );
        bodies.push(data_bodies(&out.join("run.mcap")));
    }
    assert!(!bodies[0].is_empty());
    assert!(bodies[0] == bodies[1], "1 and 2 threads differ");
}

fn fails_with(scene_name: &str, sets: &[&str], want: &str) {
    let dir = TempDir::new("lattice2d-bad");
    let mut args: Vec<String> = vec![
        "run".into(),
        scene(scene_name).display().to_string(),
        "--out".into(),
        dir.join("o").display().to_string(),
        "--memory".into(),
    ];
    for s in sets {
        args.push("--set".into());
        args.push(s.to_string());
    }
    let o = atp(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{sets:?}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{sets:?}: {err}");
    assert!(err.contains(want), "{sets:?}: {err}");
    assert!(
        !dir.join("o").join("run.mcap").exists(),
        "{sets:?} wrote a recording"
    );
}

#[test]
fn bad_input_is_one_line_and_writes_nothing() {
    fails_with(
        "lattice2d.toml",
        &["continuum.below=5.0"],
        "not covered by particles",
    );
    fails_with(
        "lattice2d-thermal.toml",
        &["thermal.cells=[32, 24]"],
        "Ω_md allows at most",
    );
    fails_with(
        "lattice2d-thermal.toml",
        &["thermal.nodes_per_cell=[16, 16]"],
        "finer than the lattice spacing",
    );
    fails_with(
        "lattice2d.toml",
        &["md.potential.cutoff=2.5"],
        "key `md.potential.cutoff`",
    );
    fails_with(
        "lattice2d.toml",
        &["strain.gradient=[1e-3, 0.0, 0.0, 0.0]"],
        "periodic along x",
    );
    fails_with("lattice2d.toml", &["md.colour=1"], "unknown field `colour`");
    fails_with(
        "lattice2d-patch.toml",
        &["continuum.beside=3.0"],
        "not covered by particles",
    );
    fails_with(
        "lattice2d-patch.toml",
        &["boundary.neighbours=\"all\""],
        "a patch needs an integer J",
    );
}

#[test]
fn corrupt_or_foreign_kernel_cache_is_recomputed_not_trusted() {
    let dir = TempDir::new("lattice2d-cache");
    let cache = cache_set(dir.path());
    let sets = ["time.steps=20".to_string(), cache];
    let run_once = |name: &str| {
        let out = dir.join(name);
        let mut args: Vec<String> = vec![
            "run".into(),
            scene("lattice2d.toml").display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--memory".into(),
        ];
        for s in &sets {
            args.push("--set".into());
            args.push(s.clone());
        }
        let o = atp(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (
            String::from_utf8_lossy(&o.stderr).into_owned(),
            data_bodies(&out.join("run.mcap")),
        )
    };
    let (_, fresh) = run_once("a");
    let kdir = dir.join("kernels");
    let mut files: Vec<_> = std::fs::read_dir(&kdir)
        .expect("cache dir")
        .map(|e| e.expect("entry").path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 2, "{files:?}");
    // Flip one byte in the middle of the first file.
    let mut bytes = std::fs::read(&files[0]).expect("read");
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&files[0], &bytes).expect("write");
    let (err, again) = run_once("b");
    println!("corrupt: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("kernel cache")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        again == fresh,
        "a recomputed kernel must give the same bytes"
    );
    // A file from the other side (another kernel) under this name.
    let other = std::fs::read(&files[1]).expect("read");
    std::fs::write(&files[0], &other).expect("write");
    let (err, again) = run_once("c");
    println!("foreign: {err}");
    assert_eq!(
        err.lines().filter(|l| l.contains("kernel cache")).count(),
        1,
        "{err}"
    );
    assert!(again == fresh);
    // Now the cache is whole again: a hit, nothing reported.
    let (err, again) = run_once("d");
    assert!(!err.contains("kernel cache"), "{err}");
    assert!(again == fresh);
}

#[test]
fn a_cut_2d_recording_resumes_to_the_same_bytes() {
    let dir = TempDir::new("lattice2d-resume");
    let full = dir.join("full");
    let sets = [
        "time.steps=40".to_string(),
        "bus.flush_every=5".into(),
        cache_set(dir.path()),
    ];
    run("lattice2d.toml", &full, &sets, true);
    let want = data_bodies(&full.join("run.mcap"));
    let b = std::fs::read(full.join("run.mcap")).expect("read");
    let cut = dir.join("cut");
    std::fs::create_dir_all(&cut).expect("mkdir");
    std::fs::write(cut.join("run.mcap"), &b[..b.len() / 2]).expect("write");
    let o = atp([
        "run".as_ref(),
        "--resume".as_ref(),
        cut.as_os_str(),
        "--memory".as_ref(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("resuming run"), "{err}");
    assert!(
        data_bodies(&cut.join("run.mcap")) == want,
        "resumed 2D run differs"
    );
}

#[test]
fn closed_patch_with_corners_absorbs() {
    let dir = TempDir::new("lattice2d-patch");
    let cache = cache_set(dir.path());
    let reference = dir.join("ref");
    run("lattice2d-patch-fullmd.toml", &reference, &[], true);
    let r = reference.display().to_string();
    let patch = |name: &str, sets: &[&str], memory: bool| {
        let mut extra: Vec<String> = vec!["--reference".into(), r.clone()];
        for s in sets.iter().map(|s| s.to_string()).chain([cache.clone()]) {
            extra.push("--set".into());
            extra.push(s);
        }
        if memory {
            extra.push("--memory".into());
        }
        let extra: Vec<&str> = extra.iter().map(|s| s.as_str()).collect();
        run_ok(&scene("lattice2d-patch.toml"), &dir.join(name), &extra)
    };
    // Through the Zenoh processes; every role replays identical.
    let s = patch("thk", &[], false);
    let e = metric(&s, "spurious_energy_fraction");
    println!("patch, J = 8, t_c = 5.3: spurious energy fraction {e:.3e}");
    assert!(e <= 1e-2, "{e}");
    replay_identical(&dir.join("thk").join("run.mcap"));
    let s = patch("fixed", &["boundary.type=\"coarse\""], true);
    let f = metric(&s, "spurious_energy_fraction");
    println!("patch, fixed (coarse-field) ghosts: {f:.3e}");
    assert!(f >= 0.5, "{f}");
}

/// The finite-temperature boundary's phonon baths (`boundary.random_force`, experimental) are seeded from
/// the scene: a run with them replays `identical` for every role and gives the same bytes on 1 and 2
/// threads; without them the absorbing boundary drains the strip's heat (the figure the baths exist for).
#[test]
fn random_force_is_deterministic_and_without_it_the_thk_drains_the_heat() {
    let dir = TempDir::new("lattice2d-random-force");
    let cache = cache_set(dir.path());
    let base = |rf: bool, threads: u32| {
        vec![
            cache.clone(),
            "boundary.type=thk".to_string(),
            "thermal.hot_temperature=0.01".to_string(),
            format!("boundary.random_force={rf}"),
            format!("threads={threads}"),
            "time.steps=60".to_string(),
        ]
    };
    let (one, two) = (dir.join("rf1"), dir.join("rf2"));
    run("lattice2d-thermal.toml", &one, &base(true, 1), false);
    run("lattice2d-thermal.toml", &two, &base(true, 2), true);
    assert!(
        data_bodies(&one.join("run.mcap")) == data_bodies(&two.join("run.mcap")),
        "random force: 1 and 2 threads (Zenoh and memory) differ"
    );
    replay_identical(&one.join("run.mcap"));
    let off = dir.join("off");
    let s = run("lattice2d-thermal.toml", &off, &base(false, 1), true);
    let on = atp_tests::summary(&one);
    let (e_off, e_on) = (
        metric(&s, "md_energy_left_fraction"),
        metric(&on, "md_energy_left_fraction"),
    );
    eprintln!("energy left after 60 steps: THK alone {e_off:.3}, THK + random force {e_on:.3}");
    assert!(e_off < 0.7 && e_on > e_off + 0.2, "off {e_off}, on {e_on}");
}
