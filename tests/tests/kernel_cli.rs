//! `atp kernel SCENE`: the 2D THK kernels of `scenes/lattice2d.toml` are computed and cached, found in the
//! cache on a second run, recomputed (not trusted) when the cache file is corrupt, and scenes that give an
//! unusable kernel or a bad key exit 2 with one line.

use atp_tests::{atp, scene, TempDir};

fn kernel(cache: &std::path::Path, extra: &[&str]) -> (Option<i32>, String, String) {
    let mut args = vec![
        "kernel".to_string(),
        scene("lattice2d.toml").display().to_string(),
        "--set".into(),
        format!("boundary.cache_dir=\"{}\"", cache.display()),
        "--set".into(),
        "boundary.probe_steps=600".into(),
    ];
    for e in extra {
        args.push("--set".into());
        args.push(e.to_string());
    }
    let o = atp(&args);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The side lines without wall times and cache outcome: what must not depend on the cache.
fn numbers(report: &str) -> Vec<String> {
    report
        .lines()
        .filter(|l| l.trim_start().starts_with("Bottom:") || l.trim_start().starts_with("Top:"))
        .map(|l| l.split("; accepted").next().unwrap_or(l).to_string())
        .collect()
}

#[test]
fn kernels_are_cached_and_a_corrupt_cache_is_recomputed() {
    let dir = TempDir::new("kernel-cli");
    let cache = dir.join("kernels");
    let (code, first, err) = kernel(&cache, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(numbers(&first).len(), 2, "{first}");
    assert_eq!(
        first.matches("missing: computed and stored").count(),
        2,
        "{first}"
    );
    assert!(
        first.contains("|gain − I| = ") && first.contains("no growth"),
        "{first}"
    );
    let (code, second, err) = kernel(&cache, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(second.matches(": hit").count(), 2, "{second}");
    assert_eq!(numbers(&second), numbers(&first));

    // Flip one byte in the middle of every cache file.
    let mut files = 0;
    for e in std::fs::read_dir(&cache).unwrap().flatten() {
        let mut b = std::fs::read(e.path()).unwrap();
        let i = b.len() / 2;
        b[i] ^= 0x40;
        std::fs::write(e.path(), b).unwrap();
        files += 1;
    }
    assert_eq!(files, 2);
    let (code, third, err) = kernel(&cache, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(
        third.matches("recomputed, not trusted").count(),
        2,
        "{third}"
    );
    assert_eq!(numbers(&third), numbers(&first));
    let (_, fourth, _) = kernel(&cache, &[]);
    assert_eq!(
        fourth.matches(": hit").count(),
        2,
        "the recomputed kernels were not stored: {fourth}"
    );
}

#[test]
fn unusable_kernels_and_bad_keys_exit_2_with_one_line() {
    let dir = TempDir::new("kernel-cli-bad");
    let cache = dir.join("kernels");
    for (sets, want) in [
        // The plain velocity form truncated in 2D pumps energy in (bridge::thk, stability probe).
        (
            vec!["boundary.kernel=velocity", "boundary.probe_steps=1500"],
            "pump energy in",
        ),
        (
            vec!["boundary.neighbours=\"al\""],
            "key `boundary.neighbours`",
        ),
        (vec!["boundary.colour=1"], "unknown field `colour`"),
        (vec!["md.n_sub=0"], "key `md.n_sub`"),
        (vec!["time.dt=-0.1"], "key `time.dt`"),
        (
            vec!["md.lattice.atoms_per_row=7"],
            "key `md.lattice.atoms_per_row`",
        ),
        (
            vec!["boundary.taper=bartlett", "boundary.kernel=displacement"],
            "a taper needs",
        ),
    ] {
        let (code, _, err) = kernel(&cache, &sets);
        assert_eq!(code, Some(2), "{sets:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{sets:?}: {err}");
        assert!(err.contains(want), "{sets:?}: {err}");
    }
}
