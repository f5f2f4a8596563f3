//! Bad input is refused before anything runs: exit 2, one line naming the key, no output files.
//! Cases: tests/bad/ (see its README.md).

use atp_tests::{atp, fixture, scene, TempDir};
use std::ffi::OsString;

fn check(case: &str) {
    let bad = fixture("bad");
    let expected = std::fs::read_to_string(bad.join(format!("{case}.expected")))
        .unwrap_or_else(|e| panic!("tests/bad/{case}.expected: {e}"));
    let expected = expected.trim();
    assert!(!expected.is_empty(), "tests/bad/{case}.expected is empty");
    let toml = bad.join(format!("{case}.toml"));
    let scene_path = if toml.is_file() {
        toml
    } else {
        scene("chain1d.toml")
    };
    let extra: Vec<String> = match std::fs::read_to_string(bad.join(format!("{case}.args"))) {
        Ok(t) => t
            .lines()
            .filter(|l| !l.is_empty())
            .map(String::from)
            .collect(),
        Err(_) => vec![],
    };
    let dir = TempDir::new(&format!("bad-{case}"));
    let out = dir.join("out");
    let mut args: Vec<OsString> = vec![
        "run".into(),
        scene_path.into(),
        "--out".into(),
        out.clone().into(),
        "--memory".into(),
    ];
    args.extend(extra.iter().map(OsString::from));
    let o = atp(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{case}: expected exit 2 (bad input), got {}; stderr: {err}",
        o.status
    );
    assert!(!err.contains("panicked"), "{case}: atp panicked: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "{case}: expected exactly one line on stderr, got {}: {err}",
        lines.len()
    );
    assert!(
        lines[0].contains(expected),
        "{case}: stderr should contain {expected:?}: {err}"
    );
    assert!(
        o.stdout.is_empty(),
        "{case}: nothing on stdout expected: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    for f in ["summary.json", "run.mcap"] {
        assert!(
            !out.join(f).exists(),
            "{case}: a refused run must not write {f}"
        );
    }
}

#[test]
fn unknown_key_in_scene_is_refused_naming_it() {
    check("unknown-key");
}

#[test]
fn negative_mass_is_refused_naming_md_mass() {
    check("negative-mass");
}

#[test]
fn time_step_above_bar_stable_limit_is_refused_naming_time_dt() {
    check("dt-above-stable-limit");
}

#[test]
fn md_substep_above_verlet_limit_is_refused_naming_md_n_sub() {
    check("md-substep-above-verlet-limit");
}

#[test]
fn set_without_equals_is_refused() {
    check("set-without-equals");
}

#[test]
fn set_of_unknown_key_is_refused_naming_it() {
    check("set-unknown-key");
}

/// Every case in tests/bad/ has a test above (a new fixture without one would never run).
#[test]
fn every_bad_fixture_is_checked() {
    let known = [
        "unknown-key",
        "negative-mass",
        "dt-above-stable-limit",
        "md-substep-above-verlet-limit",
        "set-without-equals",
        "set-unknown-key",
    ];
    let mut found: Vec<String> = std::fs::read_dir(fixture("bad"))
        .expect("tests/bad")
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            e.file_name()
                .to_str()
                .and_then(|n| n.strip_suffix(".expected"))
                .map(String::from)
        })
        .collect();
    found.sort();
    let mut known: Vec<String> = known.iter().map(|s| s.to_string()).collect();
    known.sort();
    assert_eq!(
        found, known,
        "tests/bad/*.expected and the tests in bad_input.rs disagree"
    );
}

/// `atp bench coupled` refuses what it cannot bench in one line, exit 2, before running anything.
#[test]
fn bench_coupled_refuses_bad_arguments_in_one_line() {
    for (args, want) in [
        (vec!["fraction=2"], "fraction=2"),
        (vec!["runs=0"], "runs=0"),
        (vec!["speed=3"], "speed=3"),
        (
            vec![scene("lattice2d-fullmd.toml").to_str().expect("path")],
            "not a coupled strip",
        ),
        (
            vec![scene("lattice2d-patch.toml").to_str().expect("path")],
            "closed patch",
        ),
    ] {
        let mut a: Vec<&str> = vec!["bench", "coupled"];
        a.extend(&args);
        let o = atp(a.iter().map(std::ffi::OsStr::new));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
}
