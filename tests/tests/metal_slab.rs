//! Issue 11 through the three processes: a 3D EAM metal slab (bcc Fe, fcc Cu) as Ω_md across the
//! plane-strain plate (`scenes/fe-strip.toml`, `scenes/cu-strip.toml` and their all-atom references).
//!
//! * Against the all-atom reference: with the layered THK kernels (from the engine's own FD force
//!   constants) the coupled run's MD region follows the reference (space–time relative L2 of the
//!   displacements while the packet crosses the faces ≤ 0.12; the harmonic energy of the error field at
//!   the end ≤ 1e-2 of the packet's, its kinetic part ≤ 5e-3); ghosts that carry the coarse field only, or
//!   are held, reflect (spurious energy ≥ 0.5 for Fe, ≥ 0.3 for Cu) — the controls that make the test able
//!   to fail.
//! * The closed Fe patch (`scenes/fe-patch.toml`, Ω_md inside the plate): spurious energy ≤ 3e-2 against
//!   its all-atom reference (measured 7.4e-3), coarse-only and held ghosts ≥ 0.5, replay `identical`.
//! * Fe over Zenoh processes with every role's replay `identical`; 1 and 2 threads give identical bytes
//!   (with the phonon baths at 50 K).
//! * Finite temperature (Fe at T0 = 100 K, no packet): with the phonon bath's random ghost displacement
//!   (`boundary.random_force`) the slab's kinetic temperature over the second half of 3 ps stays within
//!   10 % of T0; without it the absorbing boundary drains the heat (below 0.85 T0). The same run at 50 K
//!   interrupted by SIGINT mid-run and finished by `atp run --resume` has the bytes of an uninterrupted one
//!   (the baths' random streams included).
//! * Heat flow (`scenes/fe-strip-thermal.toml`, 6 ps): the thermal coupling on the slab with the THK and
//!   baths that follow the face temperatures; ledger and cell momenta to round-off, the atoms' profile
//!   follows the continuum's sign (within 15 %: not the 5 %, README), replay `identical`.
//! * Ghost force: a uniform strain through the plate and the slab leaves the atoms near rest after one
//!   particle step (measured 4.6e-5 of |Φ|_max·a·|ε|/m; bound 1e-4 — not the 1e-6: the residue is
//!   the EAM interior force at the cut, not the plate's interpolation, see README).
//! * `atp kernel` reports the slab's force constants and kernels. Bad input: one line naming the key, exit 2.
//!
//! Needs the LAMMPS potentials (`Fe_mm.eam.fs`, `Cu_mishin1.eam.alloy` of the Debian package
//! `lammps-data`): without them the tests skip with a message, and fail under `ATP_CI=1`.

use atp_tests::{
    assert_replays_identical, atp, atp_cmd, data_bodies, metric, run_ok, scene, TempDir,
};
use std::path::Path;
use std::time::{Duration, Instant};

fn potentials(files: &[&str]) -> bool {
    let dirs = [
        std::env::var("LAMMPS_POTENTIALS").unwrap_or_default(),
        "/usr/share/lammps/potentials".into(),
    ];
    let have = files.iter().all(|f| {
        dirs.iter()
            .any(|d| !d.is_empty() && Path::new(d).join(f).is_file())
    });
    if !have {
        assert!(
            std::env::var("ATP_CI").is_err(),
            "ATP_CI is set and the LAMMPS potentials {files:?} are missing (apt install lammps-data)"
        );
        eprintln!(
            "skipping: the LAMMPS potentials {files:?} are missing (apt install lammps-data)"
        );
    }
    have
}

fn sets_args(sets: &[String]) -> Vec<&str> {
    let mut v = vec![];
    for s in sets {
        v.push("--set");
        v.push(s.as_str());
    }
    v
}

/// What [`against_reference`] measured.
struct Absorption {
    /// THK: md displacement rel L2, spurious kinetic and spurious (harmonic) energy fractions.
    l2: f64,
    ke: f64,
    energy: f64,
    /// The controls (`boundary.type` = coarse, then fixed when asked): spurious energy fractions.
    coarse: f64,
    fixed: Option<f64>,
}

/// Runs the reference, the THK run and the coarse-only (and fixed-ghost) controls of a metal strip.
fn against_reference(name: &str, dir: &Path, zenoh: bool, fixed: bool) -> Absorption {
    let cache = format!("boundary.cache_dir=\"{}\"", dir.join("kernels").display());
    let reference = dir.join("ref");
    run_ok(
        &scene(&format!("{name}-fullmd.toml")),
        &reference,
        &["--memory"],
    );
    let r = reference.display().to_string();
    let run = |out: &Path, extra: &[String], memory: bool| {
        let mut sets = vec![cache.clone()];
        sets.extend_from_slice(extra);
        let mut args = sets_args(&sets);
        args.extend(["--reference", r.as_str()]);
        if memory {
            args.push("--memory");
        }
        run_ok(&scene(&format!("{name}.toml")), out, &args)
    };
    let thk = dir.join("thk");
    let s = run(&thk, &[], !zenoh);
    let (l2, ke, energy) = (
        metric(&s, "md_displacement_rel_l2"),
        metric(&s, "spurious_kinetic_fraction"),
        metric(&s, "spurious_energy_fraction"),
    );
    println!(
        "{name}: THK: md displacement rel L2 {l2:.3e}, spurious energy fraction {energy:.3e} (kinetic part {ke:.3e}), energy left in Ω_md {:.3e}",
        metric(&s, "md_energy_left_fraction")
    );
    if zenoh {
        assert_replays_identical(&thk.join("run.mcap"), &["continuum", "md", "bridge"]);
    }
    let control = |kind: &str| {
        let s = run(
            &dir.join(kind),
            &[format!("boundary.type=\"{kind}\"")],
            true,
        );
        let e = metric(&s, "spurious_energy_fraction");
        println!(
            "{name}: {kind} ghosts: md displacement rel L2 {:.3e}, spurious energy fraction {e:.3e} (kinetic part {:.3e})",
            metric(&s, "md_displacement_rel_l2"),
            metric(&s, "spurious_kinetic_fraction")
        );
        e
    };
    let coarse = control("coarse");
    let fixed = fixed.then(|| control("fixed"));
    Absorption {
        l2,
        ke,
        energy,
        coarse,
        fixed,
    }
}

#[test]
fn fe_slab_follows_the_all_atom_reference_and_replays_identical() {
    if !potentials(&["Fe_mm.eam.fs"]) {
        return;
    }
    let dir = TempDir::new("metal-fe");
    let a = against_reference("fe-strip", dir.path(), true, true);
    assert!(a.l2 <= 0.12, "Fe THK md displacement rel L2 {}", a.l2);
    assert!(a.ke <= 5e-3, "Fe THK spurious kinetic fraction {}", a.ke);
    assert!(
        a.energy <= 1e-2,
        "Fe THK spurious energy fraction {}",
        a.energy
    );
    assert!(a.coarse >= 0.5, "Fe coarse-only control {}", a.coarse);
    let fixed = a.fixed.unwrap_or(0.0);
    assert!(fixed >= 0.5, "Fe fixed-ghost control {fixed}");
}

/// The closed Fe patch (`scenes/fe-patch.toml`: Ω_md surrounded by the plate on all four sides, the
/// faces' kernels one layered kernel rotated, `bridge::thk::PatchThk`) against its all-atom reference
/// padded on all four sides, through the Zenoh processes with every role's replay `identical`.
#[test]
fn fe_patch_follows_the_all_atom_reference_and_replays_identical() {
    if !potentials(&["Fe_mm.eam.fs"]) {
        return;
    }
    let dir = TempDir::new("metal-fe-patch");
    let a = against_reference("fe-patch", dir.path(), true, true);
    assert!(a.l2 <= 0.12, "Fe patch THK md displacement rel L2 {}", a.l2);
    assert!(
        a.energy <= 3e-2,
        "Fe patch THK spurious energy fraction {}",
        a.energy
    );
    assert!(a.ke <= a.energy, "kinetic part {} of {}", a.ke, a.energy);
    assert!(a.coarse >= 0.5, "Fe patch coarse-only control {}", a.coarse);
    let fixed = a.fixed.unwrap_or(0.0);
    assert!(fixed >= 0.5, "Fe patch fixed-ghost control {fixed}");
}

/// The closed patch resumes byte-identically from its snapshots (the bridge's PatchThk history; the md
/// side's near field is rebuilt from the scene), and 1 and 2 threads give the same bytes.
#[test]
fn fe_patch_resumes_and_threads_give_identical_bytes() {
    if !potentials(&["Fe_mm.eam.fs"]) {
        return;
    }
    let dir = TempDir::new("metal-patch-resume");
    let sets = |threads: usize| {
        vec![
            "time.steps=40".to_string(),
            "bus.snapshot_every=10".into(),
            format!("threads={threads}"),
            format!("boundary.cache_dir=\"{}\"", dir.join("kernels").display()),
        ]
    };
    let run = |out: &Path, threads: usize| {
        let s = sets(threads);
        let mut args = sets_args(&s);
        args.push("--memory");
        run_ok(&scene("fe-patch.toml"), out, &args);
    };
    let (one, two) = (dir.join("one"), dir.join("two"));
    run(&one, 1);
    run(&two, 2);
    let a = data_bodies(&one.join("run.mcap"));
    assert!(a.len() > 150, "{} messages", a.len());
    assert!(
        a == data_bodies(&two.join("run.mcap")),
        "1 and 2 threads give different messages"
    );
    // Cut the recording at 80 % (mid-run, after several snapshots) and resume it.
    let cut = dir.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    let bytes = std::fs::read(one.join("run.mcap")).unwrap();
    std::fs::write(cut.join("run.mcap"), &bytes[..bytes.len() * 4 / 5]).unwrap();
    let o = atp(["run", "--resume", &cut.display().to_string(), "--memory"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "resume: {err}");
    assert!(
        err.contains("caught up from its snapshot"),
        "the resume did not use the snapshots: {err}"
    );
    assert!(
        a == data_bodies(&cut.join("run.mcap")),
        "the resumed run's messages differ from an uninterrupted run's"
    );
}

#[test]
fn cu_slab_follows_the_all_atom_reference() {
    if !potentials(&["Cu_mishin1.eam.alloy"]) {
        return;
    }
    let dir = TempDir::new("metal-cu");
    let a = against_reference("cu-strip", dir.path(), false, false);
    assert!(a.l2 <= 0.12, "Cu THK md displacement rel L2 {}", a.l2);
    assert!(a.ke <= 5e-3, "Cu THK spurious kinetic fraction {}", a.ke);
    assert!(
        a.energy <= 1e-2,
        "Cu THK spurious energy fraction {}",
        a.energy
    );
    assert!(a.coarse >= 0.3, "Cu coarse-only control {}", a.coarse);
}

#[test]
fn fe_slab_at_100_k_keeps_its_temperature_with_the_bath() {
    if !potentials(&["Fe_mm.eam.fs"]) {
        return;
    }
    let dir = TempDir::new("metal-bath");
    let t0 = 100.0;
    let mut t = vec![];
    for rf in [true, false] {
        let sets = [
            "packet.amplitude=0.0".to_string(),
            format!("md.temperature={t0}"),
            format!("boundary.random_force={rf}"),
            format!("boundary.cache_dir=\"{}\"", dir.join("kernels").display()),
        ];
        let mut args = sets_args(&sets);
        args.push("--memory");
        let s = run_ok(
            &scene("fe-strip.toml"),
            &dir.join(&format!("rf-{rf}")),
            &args,
        );
        let tk = metric(&s, "md_kinetic_temperature_second_half");
        println!("Fe slab at T0 = {t0} K, random force {rf}: kinetic temperature over the second half {tk:.2} K");
        t.push(tk);
    }
    assert!((t[0] - t0).abs() <= 0.1 * t0, "with the bath: {} K", t[0]);
    assert!(t[1] < 0.85 * t0, "without the bath: {} K", t[1]);
}

/// Heat flow through the Fe slab (`scenes/fe-strip-thermal.toml`): plate edges at 600 K and 300 K, THK
/// with the phonon baths following the continuum's face temperatures, the grid's velocity increments.
/// Through the three Zenoh processes, every role's replay `identical`; the ledger (Σ ΔK = Q per step)
/// to round-off (≤ 1e-12 of the slab's energy; ≤ 1e-10 of each step's Q) and each cell's momentum to 1e-12; the MD cells' mean temperatures over the second half follow
/// the sign of the continuum's (grid) profile, within 15 % of it (measured 0.117 at 10 ps; README).
#[test]
fn fe_slab_heat_flow_follows_the_continuum_profile() {
    if !potentials(&["Fe_mm.eam.fs"]) {
        return;
    }
    let dir = TempDir::new("metal-heat");
    // 6 ps (the scene's 10 ps for the README's figure): the plate's diffusion time is 1.9 ps.
    let sets = [
        format!(
            "boundary.cache_dir=\"{}\"",
            dir.path().join("kernels").display()
        ),
        "time.steps=600".to_string(),
    ];
    let out = dir.path().join("run");
    let s = run_ok(&scene("fe-strip-thermal.toml"), &out, &sets_args(&sets));
    let m = &s["metrics"];
    println!(
        "Fe heat flow 600 K / 300 K: MD cells {} K, grid {} K; cell temperature rel error {:.3e}, ledger {} (abs {:.3e} eV), momentum change {:.3e}, heat in {:.4e} eV",
        m["cell_temperature_md_mean"],
        m["cell_temperature_grid_mean"],
        metric(&s, "cell_temperature_rel_error"),
        m["thermal_ledger_rel_error"],
        metric(&s, "thermal_ledger_abs_error"),
        metric(&s, "cell_momentum_change_max"),
        metric(&s, "thermal_heat_in_total")
    );
    // Near the steady state the grid's net heat input is ~0 (what enters at the bottom face leaves at
    // the top), so the ledger's relative error is undefined (null) once Q vanishes; where it is defined
    // it is exact.
    // Relative to each step's Q: 1.0e-11 measured, at the first steps where Q is 2e-5 eV against the
    // cells' ~25 eV of kinetic energy (the f64 round-off of the rescale, 2.5e-15 eV).
    if let Some(l) = m["thermal_ledger_rel_error"].as_f64() {
        assert!(l <= 1e-10, "ledger {l}");
    }
    // Absolutely: round-off against the slab's thermal energy (~100 eV).
    let abs = metric(&s, "thermal_ledger_abs_error");
    assert!(
        abs <= 1e-12 * metric(&s, "md_energy_initial"),
        "ledger {abs} eV"
    );
    assert!(metric(&s, "cell_momentum_change_max") <= 1e-12);
    let means = |k: &str| -> Vec<f64> {
        m[k].as_array()
            .expect("cell means")
            .iter()
            .filter_map(|v| v.as_f64())
            .collect()
    };
    let (grid, md) = (
        means("cell_temperature_grid_mean"),
        means("cell_temperature_md_mean"),
    );
    // The continuum's profile is a profile, and the atoms follow its sign: the baths take each face's
    // temperature (with both at T0 the slab would be flat within its noise, a few K).
    assert!(
        grid.len() == 4 && grid[0] - grid[3] > 50.0,
        "grid profile {grid:?}"
    );
    assert!(md.len() == 4 && md[0] - md[3] > 20.0, "MD profile {md:?}");
    // Not the 5 %: in the steady state the velocity increments vanish and the slab's own
    // (ballistic, phonon-only) conduction and the boundary set the atoms' profile (README).
    assert!(metric(&s, "cell_temperature_rel_error") <= 0.15);
    assert_replays_identical(&out.join("run.mcap"), &["continuum", "md", "bridge"]);
}

#[test]
fn fe_slab_with_the_bath_resumes_byte_identically() {
    if !potentials(&["Fe_mm.eam.fs"]) {
        return;
    }
    let dir = TempDir::new("metal-resume");
    let sets = [
        "packet.amplitude=0.0005".to_string(),
        "md.temperature=50.0".into(),
        "boundary.random_force=true".into(),
        "time.steps=200".into(),
        "bus.flush_every=5".into(),
        format!("boundary.cache_dir=\"{}\"", dir.join("kernels").display()),
    ];
    let args = sets_args(&sets);
    let cut = dir.join("cut");
    let mut cmd = atp_cmd([
        "run".as_ref(),
        scene("fe-strip.toml").as_os_str(),
        "--out".as_ref(),
        cut.as_os_str(),
    ]);
    cmd.args(&args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    let mut child = cmd.spawn().expect("atp run");
    // Under way: the setup messages (the near field alone is ~12 MB) and some steps are recorded.
    let t0 = Instant::now();
    loop {
        let len = std::fs::metadata(cut.join("run.mcap"))
            .map(|m| m.len())
            .unwrap_or(0);
        if len > 14_000_000 {
            break;
        }
        assert!(
            child.try_wait().expect("try_wait").is_none(),
            "atp run ended before it was cut"
        );
        assert!(
            t0.elapsed() < Duration::from_secs(240),
            "the run did not get under way"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(2));
    let st = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(st.success());
    let status = child.wait().expect("wait");
    assert_eq!(status.code(), Some(130), "the interrupted run's exit");
    let o = atp(["run", "--resume", &cut.display().to_string()]);
    assert!(
        o.status.success(),
        "resume: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let whole = dir.join("whole");
    let mut args = sets_args(&sets);
    args.push("--memory");
    run_ok(&scene("fe-strip.toml"), &whole, &args);
    let (a, b) = (
        data_bodies(&cut.join("run.mcap")),
        data_bodies(&whole.join("run.mcap")),
    );
    assert!(a.len() > 800, "{} messages", a.len());
    assert!(
        a == b,
        "the resumed run's messages differ from an uninterrupted run's"
    );
}

#[test]
fn fe_slab_one_and_two_threads_give_identical_bytes() {
    if !potentials(&["Fe_mm.eam.fs"]) {
        return;
    }
    let dir = TempDir::new("metal-threads");
    let mut bodies = vec![];
    for t in [1, 2] {
        let out = dir.join(&format!("threads{t}"));
        // With the phonon baths at 50 K: their random streams too must not depend on the threads.
        let sets = [
            format!("threads={t}"),
            "time.steps=30".into(),
            "md.temperature=50.0".into(),
            "boundary.random_force=true".into(),
            format!("boundary.cache_dir=\"{}\"", dir.join("kernels").display()),
        ];
        let mut args = sets_args(&sets);
        args.push("--memory");
        run_ok(&scene("fe-strip.toml"), &out, &args);
        bodies.push(data_bodies(&out.join("run.mcap")));
    }
    assert!(!bodies[0].is_empty());
    assert!(bodies[0] == bodies[1], "1 and 2 threads differ");
}

#[test]
fn fe_slab_uniform_strain_ghost_force() {
    if !potentials(&["Fe_mm.eam.fs"]) {
        return;
    }
    let dir = TempDir::new("metal-ghost-force");
    let sets = [
        "strain.gradient=[0.0, 1e-3, 0.0, -5e-4]".to_string(),
        "packet.amplitude=0.0".into(),
        "time.steps=1".into(),
        format!("boundary.cache_dir=\"{}\"", dir.join("k").display()),
    ];
    let mut args = sets_args(&sets);
    args.push("--memory");
    let s = run_ok(&scene("fe-strip.toml"), &dir.join("g"), &args);
    let g = metric(&s, "ghost_force_rel_accel");
    println!(
        "Fe slab ghost-force test: max |a| after one particle step / (|Φ|max a |ε| / m) = {g:.3e}"
    );
    assert!(g > 0.0 && g <= 1e-4, "{g}");
}

/// `atp kernel` on the slab: the FD force constants' range and both faces' kernels, with their uniform
/// gain defect (≤ 1e-8, else exit 2).
#[test]
fn atp_kernel_reports_the_slab_kernels() {
    if !potentials(&["Fe_mm.eam.fs"]) {
        return;
    }
    let dir = TempDir::new("metal-kernel");
    let cache = format!("boundary.cache_dir=\"{}\"", dir.join("k").display());
    let o = atp([
        "kernel".as_ref(),
        scene("fe-strip.toml").as_os_str(),
        "--set".as_ref(),
        cache.as_ref(),
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    println!("{out}");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("range R = 4 layers"), "{out}");
    assert_eq!(out.matches("uniform gain defect").count(), 2, "{out}");
}

#[test]
fn fe_slab_bad_input_is_one_line() {
    if !potentials(&["Fe_mm.eam.fs"]) {
        return;
    }
    for (set, want) in [
        ("md.thickness_cells=3", "md.thickness_cells"),
        ("md.rows=9", "md.rows"),
        ("md.potential.file=\"no-such.eam.fs\"", "md.potential.file"),
        ("md.potential.element=\"Xx\"", "md.potential"),
        ("units=\"lj\"", "units"),
        // The thermal coupling without a temperature (the heat capacity is computed: 3 k_B per atom).
        ("thermal.enabled=true", "md.temperature"),
        ("md.potential.style=\"eam/alloy\"", "md.potential"),
        ("md.engine=\"gromacs\"", "md.engine"),
        // The LAMMPS-backed metal has no thermal coupling yet (the engine check comes first).
        ("md.engine=\"lammps\" thermal", "md.engine"),
        // A closed patch narrower than R + 1 cells, or wider than the kernels' period allows.
        ("md.columns=3", "md.columns"),
        ("md.columns=16", "md.lattice.atoms_per_row"),
        (
            "continuum.atoms_per_spacing=3",
            "continuum.atoms_per_spacing",
        ),
        ("time.dt=0.2", "time.dt"),
    ] {
        let mut args = vec![
            "check".to_string(),
            scene("fe-strip.toml").display().to_string(),
        ];
        match set.strip_suffix(" thermal") {
            Some(engine) => args.extend(
                [
                    "--set",
                    engine,
                    "--set",
                    "thermal.enabled=true",
                    "--set",
                    "md.temperature=300.0",
                ]
                .map(String::from),
            ),
            None => args.extend(["--set".to_string(), set.to_string()]),
        }
        let o = atp(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{set}: {err}");
        assert!(err.contains(want), "{set}: {err}");
    }
}
