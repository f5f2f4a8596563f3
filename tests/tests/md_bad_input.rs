//! Issue 3: bad input to `atp md-run` — each fixture `tests/md/bad/NAME.toml` must make the
//! command exit 2 with exactly one line on stderr containing `NAME.expected`, no panic and no
//! summary.json. Fixtures: a missing potential file, a truncated potential file, an element
//! not in the file, a data file with overlapping atoms, a data file with an atom outside the
//! box, `time.dt = 0` and `time.dt < 0`.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bad_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("md/bad")
}

fn check(name: &str) {
    let scene = bad_dir().join(format!("{name}.toml"));
    let expected = std::fs::read_to_string(bad_dir().join(format!("{name}.expected"))).unwrap();
    let expected = expected.trim_end_matches('\n');
    let out = std::env::temp_dir().join(format!("atp-md-bad-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(atp_tests::atp_bin())
        .arg("md-run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .env("LAMMPS_POTENTIALS", "/usr/share/lammps/potentials")
        .output()
        .expect("run atp");
    let err = String::from_utf8_lossy(&o.stderr);
    eprintln!(
        "{name}: exit {:?}, stderr: {}",
        o.status.code(),
        err.trim_end()
    );
    assert_eq!(
        o.status.code(),
        Some(2),
        "{name}: exit status; stderr: {err}"
    );
    assert!(!err.contains("panicked"), "{name}: panic: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "{name}: stderr must be one line, got {err:?}"
    );
    assert!(
        lines[0].contains(expected),
        "{name}: stderr {:?} lacks {expected:?}",
        lines[0]
    );
    assert!(
        !out.join("summary.json").exists(),
        "{name}: summary.json written"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn missing_potential_file() {
    check("missing_potential");
}
#[test]
fn truncated_potential_file() {
    check("truncated_potential");
}
#[test]
fn element_not_in_file() {
    check("element_not_in_file");
}
#[test]
fn data_file_overlapping_atoms() {
    check("overlapping_atoms");
}
#[test]
fn data_file_atom_outside_box() {
    check("atom_outside_box");
}
#[test]
fn timestep_zero() {
    check("timestep_zero");
}
#[test]
fn timestep_negative() {
    check("timestep_negative");
}
