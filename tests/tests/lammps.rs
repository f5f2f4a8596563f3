//! The LAMMPS-backed md engine (`md.engine = "lammps"`) against ours: the same scene gives the same
//! `md_out` to 1e-10 relative over the first 100 MD steps and the same summary metrics to 3 significant
//! digits over the whole run; the same comparison catches ghosts one step late (the negative control); a
//! LAMMPS-backed recording replays `identical`; bad input is one line, exit 2, no recording.
//!
//! Needs a LAMMPS library (`apt install liblammps0`, or `ATP_LAMMPS_LIBRARY=…`); without one these tests
//! skip with a message, and fail when `ATP_CI=1`. They pass with the Debian library (LAMMPS 2021, no C++
//! exceptions: an error ends the process) and with the PyPI wheel (LAMMPS 2025, exceptions: an error
//! comes back), `tests/lammps-wheel.sh`; the error tests check each library's own path.

use atp_tests::{assert_replays_identical, atp, md_out_bodies, run_ok, scene, TempDir};
use schemas::MdOut;
use std::path::{Path, PathBuf};

/// Whether LAMMPS loads (after saying why not).
fn lammps(test: &str) -> bool {
    let lib = std::env::var_os("ATP_LAMMPS_LIBRARY").map(PathBuf::from);
    match atomistic::lammps::available(lib.as_deref()) {
        Ok(_) => true,
        Err(why) => {
            assert!(
                std::env::var("ATP_CI").as_deref() != Ok("1"),
                "ATP_CI=1 but no LAMMPS library loads ({why}): install `liblammps0`"
            );
            eprintln!("skipping {test}: no LAMMPS library loads ({why})");
            false
        }
    }
}

/// Largest |a − b| over max |a| (0/0 = 0).
/// Whether the library under test reports errors (built with C++ exceptions) instead of ending the process.
fn has_exceptions() -> bool {
    let lib = std::env::var_os("ATP_LAMMPS_LIBRARY").map(PathBuf::from);
    let log = std::env::temp_dir().join(format!("atp-tests-{}-probe.log", std::process::id()));
    let l = atomistic::lammps::Lammps::open(lib.as_deref(), &log).unwrap_or_else(|e| panic!("{e}"));
    let x = l.has_exceptions();
    drop(l);
    let _ = std::fs::remove_file(&log);
    x
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "arrays of different lengths");
    let d = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    let m = a.iter().map(|x| x.abs()).fold(0.0, f64::max);
    if m == 0.0 {
        d
    } else {
        d / m
    }
}

fn max_abs(a: &[f64]) -> f64 {
    a.iter().map(|x| x.abs()).fold(0.0, f64::max)
}

/// max |a − b| over max(max |a|, `scale`).
fn rel_to(a: &[f64], b: &[f64], scale: f64) -> f64 {
    let d = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    let m = max_abs(a).max(scale);
    if m == 0.0 {
        d
    } else {
        d / m
    }
}

/// The worst relative difference between two runs' `md_out` over the particle steps whose MD steps are
/// ≤ `md_steps`, over u, v, the interior forces, the boundary history and the energies.
///
/// The interior potential energy is the difference of two sums over every pair (the state's and the perfect
/// lattice's, ~3ε per atom each), which the two engines add in different orders: it is compared in
/// absolute terms, |Δ| ≤ 1e-13 ε per atom (≈ 30 ulp of the sums), and reported separately.
fn md_out_difference(
    a: &[(u64, MdOut)],
    b: &[(u64, MdOut)],
    n_sub: u64,
    md_steps: u64,
    dim: usize,
) -> (f64, f64) {
    assert_eq!(a.len(), b.len(), "runs of different lengths");
    let mut worst: f64 = 0.0;
    let mut pe_worst: f64 = 0.0;
    for ((sa, ma), (sb, mb)) in a.iter().zip(b) {
        assert_eq!(sa, sb);
        if (sa + 1) * n_sub > md_steps {
            break;
        }
        let each = [
            rel(&ma.u, &mb.u),
            rel(&ma.v, &mb.v),
            rel(&ma.f_interior, &mb.f_interior),
            // The boundary history against the displacement field's scale in Ω_md: while the packet is
            // far from the faces the boundary atoms move ~1e-9 of it, and the absolute round-off of their
            // positions (unwrapping a periodic coordinate: ~1e-15 Å) would dominate a measure of their own.
            rel_to(&ma.u_boundary, &mb.u_boundary, max_abs(&ma.u)),
            rel(&[ma.energy.kinetic], &[mb.energy.kinetic]),
        ];
        let n_atoms = (ma.u.len() / dim).max(1) as f64;
        let dpe = (ma.energy.potential_interior - mb.energy.potential_interior).abs() / n_atoms;
        if std::env::var_os("ATP_DEBUG_LAMMPS").is_some() {
            eprintln!(
                "step {sa}: u v f_int u_b ke {:?}, |Δpe|/atom {dpe:.1e}",
                each.map(|x| format!("{x:.1e}"))
            );
        }
        worst = each.iter().copied().fold(worst, f64::max);
        pe_worst = pe_worst.max(dpe);
    }
    (worst, pe_worst)
}

fn n_sub(scene_file: &Path) -> u64 {
    let text = std::fs::read_to_string(scene_file).unwrap();
    text.lines()
        .find_map(|l| l.trim().strip_prefix("n_sub = "))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(1)
}

/// Runs `name` with both engines; returns (md_out difference over 100 MD steps: state, potential energy
/// per atom; the two summaries).
fn both(name: &str, extra: &[&str]) -> ((f64, f64), serde_json::Value, serde_json::Value) {
    let (da, dl) = (
        TempDir::new(&format!("lmp-{name}-atp")),
        TempDir::new(&format!("lmp-{name}-lammps")),
    );
    let sc = scene(name);
    let mut ea = vec!["--memory"];
    ea.extend_from_slice(extra);
    let sa = run_ok(&sc, da.path(), &ea);
    let mut el = ea.clone();
    el.extend_from_slice(&["--set", "md.engine=lammps"]);
    let sl = run_ok(&sc, dl.path(), &el);
    let (a, b) = (
        md_out_bodies(&da.path().join("run.mcap")),
        md_out_bodies(&dl.path().join("run.mcap")),
    );
    assert!(!a.is_empty(), "{name}: no md_out recorded");
    let text = std::fs::read_to_string(&sc).unwrap_or_default();
    let dim = if text.contains("\"bcc\"") || text.contains("\"fcc\"") {
        3
    } else {
        2
    };
    (md_out_difference(&a, &b, n_sub(&sc), 100, dim), sa, sl)
}

/// Every numeric summary metric equal to 3 significant digits.
fn assert_metrics_agree(name: &str, a: &serde_json::Value, b: &serde_json::Value) {
    let ma = a["metrics"].as_object().expect("metrics");
    let mb = b["metrics"].as_object().expect("metrics");
    assert_eq!(
        ma.keys().collect::<Vec<_>>(),
        mb.keys().collect::<Vec<_>>(),
        "{name}: different metrics"
    );
    for (k, va) in ma {
        let (Some(x), Some(y)) = (va.as_f64(), mb[k].as_f64()) else {
            continue;
        };
        if x.abs().max(y.abs()) < 1e-12 {
            // Round-off figures (e.g. a cell's momentum change, ~1e-16): both at round-off is agreement.
            eprintln!("{name}: metrics.{k}: atp {x:.1e}, lammps {y:.1e} (both round-off)");
            continue;
        }
        let d = (x - y).abs() / x.abs().max(y.abs());
        assert!(
            d <= 5e-4 || x == y,
            "{name}: metrics.{k} = {x} (atp) vs {y} (lammps): relative {d:.2e} > 5e-4"
        );
        eprintln!("{name}: metrics.{k}: atp {x:.6e}, lammps {y:.6e} (relative {d:.1e})");
    }
}

fn same_physics(name: &str) {
    same_physics_with(name, &[]);
}

fn same_physics_with(name: &str, extra: &[&str]) {
    if !lammps(name) {
        return;
    }
    let ((d, dpe), sa, sl) = both(name, extra);
    let with = if extra.is_empty() {
        String::new()
    } else {
        format!(" ({})", extra.join(" "))
    };
    eprintln!(
        "{name}{with}: md_out over the first 100 MD steps: largest relative difference {d:.2e}, interior potential energy |Δ| {dpe:.1e} per atom"
    );
    assert!(d <= 1e-10, "{name}: md_out differs by {d:.2e} > 1e-10");
    // lj: ε per atom (~3ε of pair energy each); metal: eV per atom, 1e-12 of Fe's cohesive 4.1 eV (the two
    // EAM codes evaluate the same splines in different orders; measured 1.6e-12 and 2.5e-12, constant
    // over the run).
    let metal = std::fs::read_to_string(scene(name))
        .unwrap_or_default()
        .contains("units = \"metal\"");
    let bound = if metal { 5e-12 } else { 1e-13 };
    assert!(
        dpe <= bound,
        "{name}: interior potential energies differ by {dpe:.1e} per atom > {bound:.0e}"
    );
    assert_metrics_agree(name, &sa, &sl);
}

#[test]
fn lattice2d_same_physics_both_engines() {
    same_physics("lattice2d.toml");
}

#[test]
fn lattice2d_patch_same_physics_both_engines() {
    same_physics("lattice2d-patch.toml");
}

#[test]
fn lattice2d_thermal_same_physics_both_engines() {
    same_physics("lattice2d-thermal.toml");
}

/// The metal: bcc Fe EAM (`eam/fs`, LAMMPS's own pair style against ours), the slab across the plate and
/// the closed patch inside it, interior forces of the many-body potential from a second LAMMPS instance
/// holding the real atoms alone (the slab engine's definition).
#[test]
fn fe_strip_same_physics_both_engines() {
    same_physics_with("fe-strip.toml", &["--set", "time.steps=60"]);
}

#[test]
fn fe_patch_same_physics_both_engines() {
    same_physics_with("fe-patch.toml", &["--set", "time.steps=60"]);
}

#[test]
fn lattice2d_all_atom_same_physics_both_engines() {
    same_physics("lattice2d-fullmd.toml");
}

/// LAMMPS's OPENMP styles on 2 threads (`md.lammps.omp_threads = 2`): the same physics to the same
/// bounds (only the order of the force sums changes). Skips with a library without OPENMP (Debian's).
#[test]
fn lattice2d_same_physics_with_lammps_openmp() {
    if !lammps("lattice2d_same_physics_with_lammps_openmp") {
        return;
    }
    let lib = std::env::var_os("ATP_LAMMPS_LIBRARY").map(PathBuf::from);
    let (omp, path) = atomistic::lammps::has_package(lib.as_deref(), "OPENMP").unwrap();
    if !omp {
        eprintln!(
            "skipping lattice2d_same_physics_with_lammps_openmp: {} has no OPENMP package",
            path.display()
        );
        return;
    }
    same_physics_with("lattice2d.toml", &["--set", "md.lammps.omp_threads=2"]);
}

#[test]
fn ghosts_one_step_late_are_caught() {
    if !lammps("ghosts_one_step_late_are_caught") {
        return;
    }
    let ((d, _), _, _) = both("lattice2d.toml", &["--set", "md.lammps.ghost_lag=1"]);
    eprintln!("lattice2d, ghosts one step late: md_out differs by {d:.2e}");
    assert!(
        d > 1e-4,
        "ghosts one step late should differ far above 1e-10, got {d:.2e}"
    );
}

#[test]
fn a_lammps_recording_replays_identical() {
    if !lammps("a_lammps_recording_replays_identical") {
        return;
    }
    let dir = TempDir::new("lmp-replay");
    run_ok(
        &scene("lattice2d.toml"),
        dir.path(),
        &["--set", "md.engine=lammps", "--set", "time.steps=40"],
    );
    assert_replays_identical(&dir.path().join("run.mcap"), &["md", "bridge", "continuum"]);
}

/// The metal patch on LAMMPS through the Zenoh processes: every role's replay `identical`.
#[test]
fn a_lammps_metal_patch_recording_replays_identical() {
    if !lammps("a_lammps_metal_patch_recording_replays_identical") {
        return;
    }
    let dir = TempDir::new("lmp-replay-fe");
    run_ok(
        &scene("fe-patch.toml"),
        dir.path(),
        &["--set", "md.engine=lammps", "--set", "time.steps=20"],
    );
    assert_replays_identical(&dir.path().join("run.mcap"), &["md", "bridge", "continuum"]);
}

/// Resume with snapshots (issue 15): the LAMMPS-backed md keeps none, so its role re-runs every step
/// while the continuum and bridge restore theirs; the resumed run has the uninterrupted bytes.
#[test]
fn a_lammps_run_resumes_md_from_step_0_and_the_others_from_their_snapshots() {
    if !lammps("a_lammps_run_resumes_md_from_step_0_and_the_others_from_their_snapshots") {
        return;
    }
    let dir = TempDir::new("lmp-resume");
    let full = dir.join("full");
    let sets = [
        "--memory",
        "--set",
        "md.engine=lammps",
        "--set",
        "time.steps=100",
        "--set",
        "bus.snapshot_every=30",
    ];
    run_ok(&scene("lattice2d.toml"), &full, &sets);
    let want = atp_tests::data_bodies(&full.join("run.mcap"));
    let b = std::fs::read(full.join("run.mcap")).expect("run.mcap");
    let cut = dir.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    std::fs::write(cut.join("run.mcap"), &b[..b.len() * 9 / 10]).unwrap();
    let o = atp(["run", "--resume", &cut.display().to_string(), "--memory"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("atp md: caught up from step 0 (this role keeps no snapshots)")
            && err.contains("atp continuum: caught up from its snapshot of step")
            && err.contains("atp bridge: caught up from its snapshot of step"),
        "{err}"
    );
    assert!(
        atp_tests::data_bodies(&cut.join("run.mcap")) == want,
        "the resumed LAMMPS run's messages differ"
    );
}

#[test]
fn a_missing_library_is_one_line_exit_2_and_no_recording() {
    let dir = TempDir::new("lmp-missing");
    let out = dir.path().join("out");
    let o = atp([
        "run".as_ref(),
        scene("lattice2d.toml").as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--set".as_ref(),
        "md.engine=lammps".as_ref(),
        "--set".as_ref(),
        "md.lammps.library=/nonexistent/liblammps.so.0".as_ref(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {err}");
    assert!(
        lines[0].contains("/nonexistent/liblammps.so.0") && lines[0].contains("apt install"),
        "{err}"
    );
    assert!(!out.join("run.mcap").exists(), "a recording was written");
}

#[test]
fn the_chain_is_refused_for_lammps_in_one_line() {
    let o = atp([
        "check".as_ref(),
        scene("chain1d.toml").as_os_str(),
        "--set".as_ref(),
        "md.engine=lammps".as_ref(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(
        err.contains("md.engine") && err.lines().count() == 1,
        "{err}"
    );
}

#[test]
fn a_bad_lammps_command_is_one_line_with_lammps_message_exit_2_and_nothing_written() {
    if !lammps("a_bad_lammps_command_is_one_line") {
        return;
    }
    let dir = TempDir::new("lmp-badcmd");
    let out = dir.path().join("out");
    let o = atp([
        "run".as_ref(),
        scene("lattice2d.toml").as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--engine".as_ref(),
        "lammps".as_ref(),
        "--set".as_ref(),
        r#"md.lammps.commands=["fix bad all nve/nosuch"]"#.as_ref(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {err}");
    // The same words from both libraries: the preflight child's exit (no exceptions) or the error the
    // library returned (exceptions), with LAMMPS's own message.
    assert!(
        lines[0].contains("LAMMPS refused the setup: ERROR: Unrecognized fix style 'nve/nosuch'"),
        "LAMMPS's own message expected: {err}"
    );
    if has_exceptions() {
        assert!(
            lines[0].contains("(command `fix bad all nve/nosuch`)"),
            "the refused command expected: {err}"
        );
    }
    assert!(!out.exists(), "the output directory was created");
}

#[test]
fn a_lammps_error_mid_run_names_md_and_shows_the_end_of_its_log() {
    if !lammps("a_lammps_error_mid_run_names_md") {
        return;
    }
    let dir = TempDir::new("lmp-midrun");
    // `fix halt … error hard` stops LAMMPS with an error at MD step 40 (particle step 8 of 120).
    let o = atp([
        "run".as_ref(),
        scene("lattice2d.toml").as_os_str(),
        "--out".as_ref(),
        dir.path().as_os_str(),
        "--engine".as_ref(),
        "lammps".as_ref(),
        "--set".as_ref(),
        r#"md.lammps.commands=["variable t equal step", "fix halt all halt 20 v_t >= 40 error hard"]"#
            .as_ref(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    assert!(err.contains("role `md` failed"), "{err}");
    assert!(
        err.contains("ERROR: Fix halt condition for fix-id halt met on step 40"),
        "{err}"
    );
    if has_exceptions() {
        // The error came back from `run`: the md role names the run and the log, which holds it too.
        assert!(err.contains("on step 40 with value 40 (run 5)"), "{err}");
        let log = err
            .split("(LAMMPS log ")
            .nth(1)
            .and_then(|r| r.split(')').next())
            .unwrap_or_else(|| panic!("no LAMMPS log named: {err}"));
        let text = std::fs::read_to_string(log).unwrap_or_else(|e| panic!("{log}: {e}"));
        assert!(
            text.contains("ERROR: Fix halt condition for fix-id halt met on step 40"),
            "{log} lacks the error"
        );
        let _ = std::fs::remove_file(log);
    } else {
        // LAMMPS ended the md process: the exit report shows the end of the log, through the last command.
        assert!(err.contains("Last command: run 5 pre no post no"), "{err}");
    }
    assert!(!dir.path().join("summary.json").exists());
}
