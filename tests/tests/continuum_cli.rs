//! `atp continuum-run`: simple shear against the closed form, bad input (tests/continuum/bad), hard cases,
//! 1 vs 2 threads identical bytes, VTU output.
//!
//! Needs the release binary (`ATP_BIN`, see tests/lib.rs).

use atp_tests::{atp, atp_cmd, fixture, scene, summary, TempDir};
use std::ffi::OsString;
use std::path::Path;

fn run(scene_path: &Path, out: &Path, threads: usize, extra: &[&str]) -> serde_json::Value {
    let mut args: Vec<OsString> = vec![
        "continuum-run".into(),
        scene_path.into(),
        "--out".into(),
        out.into(),
    ];
    args.extend(extra.iter().map(Into::into));
    args.extend(["--set".into(), format!("threads={threads}").into()]);
    let o = atp_cmd(&args).output().expect("start atp");
    assert!(
        o.status.success(),
        "atp {args:?}: {}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    summary(out)
}

#[test]
fn simple_shear_matches_the_closed_form_within_1e_3() {
    let d = TempDir::new("cont-shear");
    let s = run(&scene("simple_shear.toml"), d.path(), 1, &[]);
    let ss = &s["simple_shear"];
    let f = |k: &str| ss[k].as_f64().unwrap_or(f64::NAN);
    println!(
        "simple shear: peak {:.6e} Pa (closed form {:.6e}, rel {:.2e}), ε_p at peak {:.6} ({:.6}, rel {:.2e}), T at peak {:.1} K",
        f("peak_stress"),
        f("closed_form_peak_stress"),
        f("peak_stress_rel_error"),
        f("strain_at_peak"),
        f("closed_form_strain_at_peak"),
        f("strain_at_peak_rel_error"),
        f("temperature_at_peak")
    );
    assert!(f("peak_stress_rel_error").abs() < 1e-3);
    assert!(f("strain_at_peak_rel_error").abs() < 1e-3);
    assert!(f("temperature_at_peak") > 298.0);
}

#[test]
fn bad_input_is_one_line_and_exit_2() {
    let dir = fixture("continuum/bad");
    let mut cases: Vec<_> = std::fs::read_dir(&dir)
        .expect("tests/continuum/bad")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    cases.sort();
    assert!(cases.len() >= 7);
    for toml in cases {
        let expected = std::fs::read_to_string(toml.with_extension("expected"))
            .expect("expected file")
            .trim()
            .to_string();
        let d = TempDir::new("cont-bad");
        let o = atp([
            OsString::from("continuum-run"),
            toml.clone().into(),
            "--out".into(),
            d.path().into(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        println!("{}: {}", toml.display(), err.trim());
        assert_eq!(o.status.code(), Some(2), "{}: {err}", toml.display());
        assert_eq!(err.trim().lines().count(), 1, "{}: {err}", toml.display());
        assert!(
            err.contains(&expected),
            "{}: `{err}` lacks `{expected}`",
            toml.display()
        );
    }
}

#[test]
fn hard_cases_run_to_the_end_with_finite_fields() {
    for (name, extra) in [
        ("continuum/copper_wall.toml", vec![]),
        ("continuum/copper_wall_mg.toml", vec![]),
        ("continuum/shear_gamma5.toml", vec![]),
        ("continuum/near_melt.toml", vec![]),
        (
            "continuum/plate_dt095.toml",
            vec!["--set", "output.vtu=false"],
        ),
        (
            "continuum/plate_jitter.toml",
            vec!["--set", "output.vtu=false"],
        ),
    ] {
        let d = TempDir::new("cont-hard");
        let s = run(&scene(name), d.path(), 2, &extra);
        if s["kind"] == "plane" {
            assert_eq!(s["finite"], true, "{name}");
            println!(
                "{name}: {} particles, {} steps, dt/dt_stable {:.3}, max ε_p {:.4}, max T {:.1} K, max |u| {:.3e} m",
                s["particles"], s["steps"], s["dt_fraction_of_stable"].as_f64().unwrap_or(0.0),
                s["max_plastic_strain"].as_f64().unwrap_or(0.0), s["max_temperature_k"].as_f64().unwrap_or(0.0),
                s["max_displacement_m"].as_f64().unwrap_or(0.0)
            );
        } else {
            let ss = &s["simple_shear"];
            let t = ss["final_temperature"].as_f64().unwrap_or(f64::NAN);
            assert!(t.is_finite() && ss["final_stress"].as_f64().is_some_and(f64::is_finite));
            println!(
                "{name}: γ {:.2}, ε_p {:.4}, σ_eq {:.4e} Pa, T {t:.1} K (T* = {:.4})",
                ss["final_gamma"].as_f64().unwrap_or(0.0),
                ss["final_plastic_strain"].as_f64().unwrap_or(0.0),
                ss["final_stress"].as_f64().unwrap_or(0.0),
                ss["homologous_temperature_final"].as_f64().unwrap_or(0.0)
            );
        }
    }
}

#[test]
fn one_and_two_threads_give_identical_bytes() {
    // The hat: graded layout + transformation-method fixed / symmetry / ramped-velocity boundaries.
    for (name, t_end) in [
        ("continuum/copper_wall.toml", "time.t_end=2e-6"),
        ("continuum/hat.toml", "time.t_end=1e-6"),
    ] {
        let (a, b) = (TempDir::new("cont-t1"), TempDir::new("cont-t2"));
        let sc = scene(name);
        let extra = ["--set", t_end, "--set", "output.vtu_every=50"];
        let s1 = run(&sc, a.path(), 1, &extra);
        let s2 = run(&sc, b.path(), 2, &extra);
        assert_eq!(s1["state_hash"], s2["state_hash"], "{name}");
        let files = s1["vtu"].as_array().expect("vtu list").clone();
        assert!(!files.is_empty());
        for f in &files {
            let f = f.as_str().expect("name");
            let x = std::fs::read(a.join(f)).expect("vtu 1");
            let y = std::fs::read(b.join(f)).expect("vtu 2");
            assert!(x == y, "{name}: {f} differs between 1 and 2 threads");
        }
        println!(
            "{name}: 1 vs 2 threads: {} VTU files identical, state hash {}",
            files.len(),
            s1["state_hash"]
        );
    }
    let (a, _b) = (TempDir::new("cont-t1"), ());
    let s1 = run(
        &scene("continuum/copper_wall.toml"),
        a.path(),
        1,
        &["--set", "time.t_end=2e-7"],
    );
    let files = s1["vtu"].as_array().expect("vtu list").clone();
    let text = std::fs::read_to_string(a.join(files[0].as_str().unwrap_or(""))).expect("vtu");
    for name in [
        "\"u\"",
        "\"v\"",
        "\"eps_p\"",
        "\"T\"",
        "\"sigma\"",
        "\"flagged\"",
        "\"asb_indicator\"",
    ] {
        assert!(text.contains(name), "VTU lacks {name}");
    }
    assert!(text.starts_with("<?xml") && text.contains("UnstructuredGrid"));
}

/// The hat-shaped specimen (graded layout, transformation BCs, Johnson–Cook): runs to the end with
/// finite fields and reports an ASB onset inside the refined shear ligament, or says there is none.
#[test]
fn hat_specimen_reports_the_asb_onset_in_the_ligament() {
    let d = TempDir::new("cont-hat");
    let t0 = std::time::Instant::now();
    let s = run(
        &scene("continuum/hat.toml"),
        d.path(),
        2,
        &["--set", "output.vtu=false"],
    );
    let wall = t0.elapsed().as_secs_f64();
    assert_eq!(s["finite"], true);
    let a = &s["asb"];
    println!(
        "hat: {} particles, {} steps, max ε_p {:.3}, max T {:.1} K, asb onset {} at {} (reference m), flagged over time {}, {wall:.1} s",
        s["particles"],
        s["steps"],
        s["max_plastic_strain"].as_f64().unwrap_or(0.0),
        s["max_temperature_k"].as_f64().unwrap_or(0.0),
        a["onset_time"],
        a["onset_position"],
        a["flagged_over_time"]
    );
    let onset = a["onset"].as_bool().expect("asb.onset is reported");
    if onset {
        let t = a["onset_time"].as_f64().expect("onset_time");
        assert!(t > 0.0 && t <= s["t_end_s"].as_f64().unwrap_or(0.0));
        let x: Vec<f64> = a["onset_position"]
            .as_array()
            .expect("onset_position")
            .iter()
            .filter_map(|v| v.as_f64())
            .collect();
        // The refined zone around the ligament from (3, 2) mm to (3.2, 1) mm.
        assert!(
            (2.6e-3..=3.6e-3).contains(&x[0]) && (0.6e-3..=2.4e-3).contains(&x[1]),
            "onset outside the shear ligament: {x:?}"
        );
    } else {
        assert!(a["onset_time"].is_null() && a["onset_position"].is_null());
    }
    // The punch must have sheared the ligament hard (the band is what the criterion looks for).
    assert!(s["max_plastic_strain"].as_f64().unwrap_or(0.0) > 0.3);
    // The ASB indicator max(ε_p/ε_c, (T − T₀)/(T_c − T₀)) of md.start/md.placement = "auto": each
    // level first reached no earlier than the one below it, at a point whose indicator reaches it,
    // inside the refined ligament zone; level 1 (either half of the criterion met) no later than the
    // onset (both halves), and the start level (0.5) before it.
    let ind = &a["indicator"];
    println!("hat: indicator {ind}");
    assert_eq!(ind["start_indicator"], 0.5);
    assert_eq!(ind["t0_k"], 298.0);
    let levels = ind["levels"].as_array().expect("indicator levels");
    assert_eq!(levels.len(), 4);
    let mut before = 0.0;
    for l in levels {
        let level = l["level"].as_f64().expect("level");
        let t = l["time"]
            .as_f64()
            .unwrap_or_else(|| panic!("level {level} not reached: {l}"));
        assert!(t >= before && t > 0.0, "{l} before {before}");
        before = t;
        assert!(l["value"].as_f64().unwrap_or(0.0) >= level, "{l}");
        let x: Vec<f64> = l["position"]
            .as_array()
            .expect("position")
            .iter()
            .filter_map(|v| v.as_f64())
            .collect();
        assert!(
            (2.6e-3..=3.6e-3).contains(&x[0]) && (0.6e-3..=2.4e-3).contains(&x[1]),
            "level {level} first reached outside the shear ligament: {x:?}"
        );
    }
    assert_eq!(ind["start_time"], levels[1]["time"]);
    assert_eq!(ind["start_position"], levels[1]["position"]);
    assert!(ind["max_final"].as_f64().unwrap_or(0.0) >= 1.0);
    if onset {
        let t_on = a["onset_time"].as_f64().unwrap_or(0.0);
        assert!(levels[3]["time"].as_f64().unwrap_or(f64::INFINITY) <= t_on);
        assert!(ind["start_time"].as_f64().unwrap_or(f64::INFINITY) < t_on);
    }
    check_reactions(&s, d.path(), 50.0, 1e-6);
    // The pictures: ε_p and T at the onset and at the end, PNG files of the plot module's size.
    let pics: Vec<&str> = s["pictures"]
        .as_array()
        .expect("pictures")
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    let want: &[&str] = if onset {
        &[
            "onset_eps_p.png",
            "onset_temperature.png",
            "final_eps_p.png",
            "final_temperature.png",
        ]
    } else {
        &["final_eps_p.png", "final_temperature.png"]
    };
    assert_eq!(pics, want);
    for p in pics {
        let b = std::fs::read(d.join(p)).expect("picture");
        assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{p}: PNG signature");
        // IHDR: width and height, big-endian, after the signature, length and type.
        let wh = |o: usize| u32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        assert_eq!((wh(16), wh(20)), (960, 640), "{p}");
    }
    // The coefficient method's reactions (m_I Δa on the constrained dofs), on a shorter run.
    let dc = TempDir::new("cont-hat-coef");
    let s = run(
        &scene("continuum/hat.toml"),
        dc.path(),
        2,
        &[
            "--set",
            "output.vtu=false",
            "--set",
            "continuum.boundary_method=\"coefficient\"",
            "--set",
            "time.t_end=2e-6",
        ],
    );
    check_reactions(&s, dc.path(), 50.0, 1e-6);
}

/// The hat's reactions (`summary.json` `reactions`, `reactions.csv`): the momentum ledger (the
/// forces of the essential conditions over time against the particles' momentum change: the
/// internal forces sum to zero), the punch's displacement against ∫ v̄ dt in closed form (ramped
/// speed `v` over `ramp`), one CSV row per step, and the base's force (what the ligament transmits)
/// within a factor 3 of the Johnson–Cook shear yield A/√3 times the ligament's length.
fn check_reactions(s: &serde_json::Value, dir: &std::path::Path, v: f64, ramp: f64) {
    let r = &s["reactions"];
    println!("hat reactions: {r}");
    let err = r["momentum_ledger_rel_error"].as_f64().expect("ledger");
    assert!(err <= 1e-10, "momentum ledger {err:e}");
    let t_end = s["t_end_s"].as_f64().expect("t_end");
    let uy = r["sets"]["punch"]["displacement_m"][1]
        .as_f64()
        .expect("punch u_y");
    let want = -v * (t_end - 0.5 * ramp);
    // The midpoint sum is exact on the ramp and after it; the step across the ramp's end errs by at
    // most (v/ramp)·Δt²/4.
    let dt = s["dt_s"].as_f64().expect("dt");
    assert!(
        (uy - want).abs() <= v / ramp * dt * dt / 4.0 + 1e-12 * want.abs(),
        "punch displacement {uy:e} against {want:e}"
    );
    let csv = std::fs::read_to_string(dir.join("reactions.csv")).expect("reactions.csv");
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert!(
        head.contains(&"punch_fy_n_per_m") && head.contains(&"base_fy_n_per_m"),
        "{head:?}"
    );
    assert_eq!(lines.count() as u64, s["steps"].as_u64().unwrap_or(0));
    let base = r["sets"]["base"]["final_force_n_per_m"][1]
        .as_f64()
        .expect("base f_y");
    let shear = 792e6 / 3f64.sqrt() * (0.2e-3f64.hypot(1.0e-3));
    assert!(
        (shear / 3.0..=3.0 * shear).contains(&base.abs()),
        "base force {base:e} N/m against A/√3 · L = {shear:e}"
    );
}

/// Bad graded layouts and a bad `boundary_method`: one line naming the key, exit 2.
#[test]
fn bad_refine_zone_and_boundary_method_are_one_line_and_exit_2() {
    // `cont`: keys of `[continuum]`; `tables`: tables after `[continuum.particles]`.
    let scene = |cont: &str, tables: &str| {
        format!("units = \"si\"\n[continuum]\nmodel = \"plane\"\n{cont}[continuum.geometry]\nouter = [[0.0, 0.0], [0.01, 0.0], [0.01, 0.01], [0.0, 0.01], [0.0, 0.0]]\n[continuum.particles]\nspacing = 1e-3\n{tables}")
    };
    for (cont, tables, expected) in [
        (
            "",
            "[[continuum.particles.refine]]\nmin = [0.0, 0.0]\nmax = [0.004, 0.004]\nspacing = -5e-4\n",
            "continuum.particles.refine: refine zone 0",
        ),
        (
            "",
            "[[continuum.particles.refine]]\nmin = [0.0, 0.0]\nmax = [0.004, 0.004]\nspacing = 0.0\n",
            "spacing must be positive",
        ),
        (
            "",
            "[[continuum.particles.refine]]\nmin = [0.0, 0.0]\nmax = [0.004, 0.004]\nspacing = 5e-4\n[[continuum.particles.refine]]\nmin = [0.02, 0.0]\nmax = [0.024, 0.004]\nspacing = 5e-4\n",
            "refine zone 1",
        ),
        (
            "",
            "[[continuum.particles.refine]]\nmin = [0.02, 0.0]\nmax = [0.024, 0.004]\nspacing = 5e-4\n",
            "outside the region",
        ),
        (
            "",
            "[[continuum.particles.refine]]\nmin = [0.0, 0.0]\nmax = [0.004, 0.004]\nspacing = 5e-4\ncolour = 1\n",
            "unknown field `colour`",
        ),
        (
            "boundary_method = \"penalty\"\n",
            "",
            "continuum.boundary_method `penalty`",
        ),
        // `[boundary]` is the boundary of the MD region; the particles' conditions are
        // `[[continuum.essential]]`.
        ("", "[boundary]\nkind = \"fixed\"\n", "key `boundary`"),
        ("", "[time]\nt_end = 1e-7\nsteps = 10\n", "both given"),
        (
            "",
            "[asb]\nstart_indicator = 0.0\n",
            "asb.start_indicator must be in (0, 1], got 0",
        ),
        ("", "[asb]\neps_c = -1.0\n", "asb.eps_c must be positive"),
    ] {
        let d = TempDir::new("cont-bad-refine");
        let toml = d.join("scene.toml");
        std::fs::write(&toml, scene(cont, tables)).expect("write scene");
        let o = atp([
            OsString::from("continuum-run"),
            toml.clone().into(),
            "--out".into(),
            d.join("out").into(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        println!("{expected}: {}", err.trim());
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(expected), "`{err}` lacks `{expected}`");
    }
    // A good graded layout runs.
    let d = TempDir::new("cont-graded");
    let toml = d.join("scene.toml");
    std::fs::write(
        &toml,
        scene("", "[[continuum.particles.refine]]\nmin = [0.0, 0.0]\nmax = [0.004, 0.004]\nspacing = 5e-4\n[time]\nt_end = 1e-7\n[output]\nvtu = false\n"),
    )
    .expect("write scene");
    let s = run(&toml, &d.join("out"), 1, &[]);
    // 11×11 base grid − 25 points within ¼ mm of the zone + the zone's 9×9.
    assert_eq!(s["particles"], 121 - 25 + 81);
    // `time.steps` instead of `time.t_end` (a --set of one zeroes the file's other).
    let s = run(&toml, &d.join("out-steps"), 1, &["--set", "time.steps=3"]);
    assert_eq!(s["steps"], 3);
}

/// A scene in the pre-issue-10 layout (top-level `kind`, `[particles]`, `[[boundary]]`, …, no
/// `units`) still loads, with exactly one note on stderr naming the moves, and gives the same bytes
/// as the same scene in the issue-10 layout.
#[test]
fn pre_issue_10_layout_loads_with_one_note_and_the_same_result() {
    let old = "kind = \"plane\"\n[geometry]\nouter = [[0.0, 0.0], [0.02, 0.0], [0.02, 0.01], [0.0, 0.01], [0.0, 0.0]]\n[particles]\nspacing = 5e-4\n[material]\nkind = \"elastic\"\n[time]\nt_end = 2e-6\n[[boundary]]\nname = \"left\"\nfrom = [0.0, 0.0]\nto = [0.0, 0.01]\nkind = \"fixed\"\n[[boundary]]\nname = \"right\"\nfrom = [0.02, 0.0]\nto = [0.02, 0.01]\nkind = \"velocity\"\nvelocity = [1.0, 0.0]\nramp = 5e-7\n[output]\nvtu = false\n";
    let new = "units = \"si\"\n[time]\nt_end = 2e-6\n[continuum]\nmodel = \"plane\"\n[continuum.geometry]\nouter = [[0.0, 0.0], [0.02, 0.0], [0.02, 0.01], [0.0, 0.01], [0.0, 0.0]]\n[continuum.particles]\nspacing = 5e-4\n[continuum.material]\nkind = \"elastic\"\n[[continuum.essential]]\nname = \"left\"\nfrom = [0.0, 0.0]\nto = [0.0, 0.01]\nkind = \"fixed\"\n[[continuum.essential]]\nname = \"right\"\nfrom = [0.02, 0.0]\nto = [0.02, 0.01]\nkind = \"velocity\"\nvelocity = [1.0, 0.0]\nramp = 5e-7\n[output]\nvtu = false\n";
    let d = TempDir::new("cont-old-layout");
    let mut hashes = Vec::new();
    for (name, text) in [("old", old), ("new", new)] {
        let toml = d.join(&format!("{name}.toml"));
        std::fs::write(&toml, text).expect("write scene");
        let o = atp([
            OsString::from("continuum-run"),
            toml.clone().into(),
            "--out".into(),
            d.join(name).into(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{name}: {err}");
        let notes: Vec<&str> = err.lines().filter(|l| l.contains("pre-issue-10")).collect();
        if name == "old" {
            println!("{}", notes.join("\n"));
            assert_eq!(notes.len(), 1, "{err}");
            for moved in [
                "`kind` is now `continuum.model`",
                "`[particles]` is `[continuum.particles]`",
                "`[[boundary]]` is `[[continuum.essential]]`",
                "`units = \"si\"`",
            ] {
                assert!(notes[0].contains(moved), "note lacks {moved}: {}", notes[0]);
            }
        } else {
            assert!(notes.is_empty(), "{err}");
        }
        hashes.push(summary(&d.join(name))["state_hash"].clone());
    }
    assert_eq!(hashes[0], hashes[1]);
}

/// The summary of every shipped continuum-run scene (issue-10 layout) equals, in every field but the
/// wall time, the one the 1d231e2 binary wrote on the pre-issue-10 file (tests/legacy/continuum,
/// made by tests/legacy/make.sh solo).
#[test]
fn shipped_scenes_give_the_1d231e2_summaries() {
    let legacy = atp_tests::workspace_root().join("tests/legacy/continuum");
    let mut names: Vec<String> = std::fs::read_dir(&legacy)
        .expect("tests/legacy/continuum")
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            e.file_name()
                .to_str()?
                .strip_suffix(".json")
                .map(str::to_string)
        })
        .collect();
    names.sort();
    assert!(names.len() >= 9, "{names:?}");
    for name in names {
        let rel = if name == "simple_shear" {
            "simple_shear.toml".to_string()
        } else {
            format!("continuum/{name}.toml")
        };
        let d = TempDir::new("cont-legacy");
        let mut s = run(&scene(&rel), d.path(), 2, &[]);
        let text = std::fs::read_to_string(legacy.join(format!("{name}.json"))).expect("legacy");
        let mut old: serde_json::Value = serde_json::from_str(&text).expect("legacy json");
        for v in [&mut s, &mut old] {
            v.as_object_mut().map(|o| o.remove("wall_s"));
        }
        // Added since 1d231e2 (issue 12): the ASB indicator's levels, the essential conditions'
        // reactions, the pictures; every field of then is equal.
        if let Some(a) = s.get_mut("asb").and_then(|a| a.as_object_mut()) {
            a.remove("indicator");
        }
        s.as_object_mut().map(|o| o.remove("reactions"));
        s.as_object_mut().map(|o| o.remove("pictures"));
        let fields = s.as_object().map_or(0, |o| o.len());
        assert_eq!(s, old, "{rel}: summary differs from 1d231e2's");
        println!("{rel}: {fields} summary fields equal to 1d231e2's");
    }
}
