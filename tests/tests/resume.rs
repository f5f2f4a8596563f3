//! `atp run --resume DIR` continues an interrupted run from its recording and gives the bytes of an
//! uninterrupted run (DESIGN §6.4, §9): recordings cut short as a killed recorder leaves them, resumed over
//! the in-memory transport and over Zenoh processes; and the refusals (nothing to resume, bad arguments).
//! The resume after a SIGKILLed `md` process is in kill.rs.

use atp_tests::{atp, data_bodies, run_ok, scene, summary, TempDir};

const SETS: [&str; 4] = ["--set", "time.steps=300", "--set", "bus.flush_every=5"];

/// Copies the first `num/den` of `from`'s run.mcap into `to/run.mcap` (a recorder killed mid-write).
fn cut(from: &std::path::Path, to: &std::path::Path, num: usize, den: usize) {
    let b = std::fs::read(from.join("run.mcap")).expect("read run.mcap");
    std::fs::create_dir_all(to).expect("mkdir");
    std::fs::write(to.join("run.mcap"), &b[..b.len() * num / den]).expect("write cut");
}

fn resume_ok(dir: &std::path::Path, extra: &[&str]) -> String {
    let mut args = vec![
        "run".to_string(),
        "--resume".into(),
        dir.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let o = atp(&args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "atp {args:?} failed: {err}");
    err
}

#[test]
fn resumed_runs_give_the_bytes_of_an_uninterrupted_run() {
    let dir = TempDir::new("resume");
    let full = dir.join("full");
    let mut extra = SETS.to_vec();
    extra.push("--memory");
    let s_full = run_ok(&scene("chain1d.toml"), &full, &extra);
    let want = data_bodies(&full.join("run.mcap"));
    for (name, num, den, memory) in [
        ("half", 1, 2, true),
        ("third", 1, 3, false),
        ("late", 9, 10, true),
    ] {
        let d = dir.join(name);
        cut(&full, &d, num, den);
        let err = resume_ok(&d, if memory { &["--memory"] } else { &[] });
        assert!(err.contains("resuming run"), "{name}: {err}");
        assert!(
            d.join("run.interrupted.mcap").is_file(),
            "{name}: interrupted recording not kept"
        );
        let got = data_bodies(&d.join("run.mcap"));
        assert_eq!(got.len(), want.len(), "{name}: message count");
        assert!(
            got == want,
            "{name}: the resumed run's messages differ from the uninterrupted run's"
        );
        assert_eq!(summary(&d)["metrics"], s_full["metrics"], "{name}: metrics");
        // The finished run is not resumed again, and nothing is overwritten.
        let o = atp(["run", "--resume", &d.display().to_string()]);
        assert_eq!(o.status.code(), Some(2), "{name}: resuming a finished run");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains("nothing to resume") && e.lines().count() == 1,
            "{e}"
        );
        assert!(
            data_bodies(&d.join("run.mcap")) == want,
            "{name}: finished run.mcap changed"
        );
    }
}

#[test]
fn resume_refusals_are_one_line_with_exit_2() {
    let dir = TempDir::new("resume-bad");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let header_only = dir.join("header");
    let full = dir.join("full");
    let mut extra = SETS.to_vec();
    extra.push("--memory");
    run_ok(&scene("chain1d.toml"), &full, &extra);
    cut(&full, &header_only, 1, 200);
    let e = empty.display().to_string();
    let h = header_only.display().to_string();
    let sc = scene("chain1d.toml").display().to_string();
    for (args, want) in [
        (vec!["run", "--resume", e.as_str()], "no run.mcap there"),
        (vec!["run", "--resume", h.as_str()], "nothing to resume"),
        (
            vec!["run", "--resume", h.as_str(), sc.as_str()],
            "give no SCENE",
        ),
        (
            vec!["run", "--resume", h.as_str(), "--set", "time.steps=3"],
            "give no SCENE, --set",
        ),
    ] {
        let o = atp(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    assert!(
        header_only.join("run.mcap").is_file(),
        "a refused resume must leave the recording alone"
    );
}
