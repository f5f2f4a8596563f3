//! Progress of `atp run` (issue 16): on a terminal an `indicatif` bar with steps, rate, ETA and each
//! role's wait share; piped, the milestone lines CI logs have always had (one per 10 %), no bar, no
//! escape codes. The terminal is a pseudo-terminal from `script` (util-linux); without it the terminal
//! half skips with a message, and fails when `ATP_CI=1`.

use atp_tests::{atp, atp_bin, scene, workspace_root, TempDir};
use std::process::Command;

const SETS: [&str; 4] = ["--set", "time.steps=1000", "--set", "boundary.t_c=10"];

#[test]
fn piped_atp_run_prints_milestone_lines_only() {
    let dir = TempDir::new("progress-pipe");
    let mut args = vec![
        "run".to_string(),
        scene("lattice2d.toml").display().to_string(),
        "--out".into(),
        dir.join("out").display().to_string(),
    ];
    args.extend(SETS.iter().map(|s| s.to_string()));
    let o = atp(&args);
    assert!(o.status.success(), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.contains(" steps (")).collect();
    // One line per 10 % mark the observer saw (it may join after the first marks of a short run).
    let pcts: Vec<u32> = lines
        .iter()
        .filter_map(|l| l.split('(').nth(1)?.split(' ').next()?.parse().ok())
        .collect();
    assert!(pcts.len() >= 3, "{err}");
    assert!(pcts.windows(2).all(|w| w[0] < w[1]), "{err}");
    assert!(pcts.iter().all(|p| p % 10 == 0), "{err}");
    assert!(
        lines
            .last()
            .is_some_and(|l| l.starts_with("atp run: 1000/1000 steps (100 %)")),
        "{err}"
    );
    assert!(
        !err.contains('\r') && !err.contains('\x1b') && !err.contains("steps/s"),
        "{err:?}"
    );
}

#[test]
fn atp_run_on_a_terminal_shows_the_bar() {
    if Command::new("script").arg("--version").output().is_err() {
        assert!(
            std::env::var("ATP_CI").as_deref() != Ok("1"),
            "ATP_CI=1 but `script` (util-linux) is missing"
        );
        eprintln!("SKIP: no `script` to make a pseudo-terminal");
        return;
    }
    let dir = TempDir::new("progress-tty");
    let cmd = format!(
        "{} run {} --out {} {}",
        atp_bin().display(),
        scene("lattice2d.toml").display(),
        dir.join("out").display(),
        SETS.join(" ")
    );
    let o = Command::new("script")
        .args(["-qec", &cmd, "/dev/null"])
        .current_dir(workspace_root())
        .env("COLUMNS", "160")
        .output()
        .expect("script");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("1000/1000 steps"), "{text}");
    assert!(text.contains("steps/s") && text.contains("ETA"), "{text}");
    assert!(
        text.contains("waiting: continuum") && text.contains("md ") && text.contains("bridge "),
        "{text}"
    );
    assert!(
        !text.contains("steps (10 %)"),
        "milestone lines on a terminal: {text}"
    );
    assert!(text.contains("atp run: 1000 steps in"), "{text}");
}
