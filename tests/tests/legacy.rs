//! Issue 10: recordings made by the binary of commit 1d231e2 (before the refactor into the three roles and
//! the new scene language) replay `identical` for every role on this code, and `atp summary` of each gives
//! the old `summary.json` metrics to the last digit; and the scene files as migrated to the one scene
//! language give, run on this code, the old recordings' data bytes.
//!
//! The recordings (75 MB for the seven scenes) are not committed: `tests/legacy/make.sh DIR` makes them
//! with the old build (building it if `ATP_OLD_BIN` is not set) and the tests read them from
//! `ATP_LEGACY_DIR=DIR`. Without it they skip with a message, and fail when `ATP_CI=1`. What is committed
//! is the old summaries, `tests/legacy/summaries/<scene>.json`: a recording directory whose summary.json
//! differs from them was not made by the 1d231e2 build (tests/legacy/README.md).
//!
//! Numbers are compared as written (JSON text), or, when the text differs, as f64 bit patterns; the
//! timings (`wall_s`, `bus_s_per_round`, `bus_rounds_measured`) are not compared: they are not physics.

use atp_tests::{atp_bin, fixture, TempDir};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ROLES: [&str; 3] = ["continuum", "md", "bridge"];

/// The recordings' directory, or None (after saying why) when the tests must skip.
fn legacy_dir(test: &str) -> Option<PathBuf> {
    match std::env::var_os("ATP_LEGACY_DIR") {
        Some(d) => {
            let d = PathBuf::from(d);
            assert!(
                d.is_dir(),
                "ATP_LEGACY_DIR={} is not a directory",
                d.display()
            );
            Some(d)
        }
        None => {
            assert!(
                std::env::var("ATP_CI").as_deref() != Ok("1"),
                "ATP_CI=1 but ATP_LEGACY_DIR is not set: make the recordings with \
                 `tests/legacy/make.sh DIR` and set ATP_LEGACY_DIR=DIR"
            );
            eprintln!(
                "skipping {test}: ATP_LEGACY_DIR not set (make the recordings with \
                 `tests/legacy/make.sh DIR`, then ATP_LEGACY_DIR=DIR)"
            );
            None
        }
    }
}

/// `atp ARGS` run from `cwd` (the 2D bridge writes its kernel cache `out/kernels` relative to it).
fn atp_in(cwd: &Path, args: &[&std::ffi::OsStr]) -> Output {
    let mut c = Command::new(atp_bin());
    c.args(args).current_dir(cwd);
    c.output()
        .unwrap_or_else(|e| panic!("cannot start {c:?}: {e}"))
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// JSON text flattened to (path, raw text of the scalar) pairs, in order; an empty object or array is one
/// pair with raw text `{}` / `[]`. Raw text, so that numbers are compared as written, not through a float
/// parser that may round.
fn flatten(json: &str) -> Vec<(String, String)> {
    serde_json::from_str::<serde_json::Value>(json)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {json}"));
    let b = json.as_bytes();
    let mut i = 0;
    let mut out = Vec::new();
    flatten_value(json, b, &mut i, String::new(), &mut out);
    out
}

fn skip_ws(b: &[u8], i: &mut usize) {
    while b.get(*i).is_some_and(u8::is_ascii_whitespace) {
        *i += 1;
    }
}

/// A string token starting at `b[*i]` (a quote); returns its raw text with the quotes.
fn string_token<'a>(s: &'a str, b: &[u8], i: &mut usize) -> &'a str {
    let start = *i;
    *i += 1;
    while let Some(&c) = b.get(*i) {
        *i += 1;
        match c {
            b'\\' => *i += 1,
            b'"' => return &s[start..*i],
            _ => {}
        }
    }
    panic!("unterminated string in {s}")
}

fn flatten_value(s: &str, b: &[u8], i: &mut usize, path: String, out: &mut Vec<(String, String)>) {
    skip_ws(b, i);
    let close = match b.get(*i) {
        Some(b'{') => b'}',
        Some(b'[') => b']',
        Some(b'"') => {
            let t = string_token(s, b, i);
            out.push((path, t.to_string()));
            return;
        }
        Some(_) => {
            let start = *i;
            while b.get(*i).is_some_and(|c| !b",]} \t\r\n".contains(c)) {
                *i += 1;
            }
            out.push((path, s[start..*i].to_string()));
            return;
        }
        None => panic!("truncated JSON: {s}"),
    };
    let object = close == b'}';
    *i += 1;
    skip_ws(b, i);
    if b.get(*i) == Some(&close) {
        *i += 1;
        out.push((path, if object { "{}" } else { "[]" }.to_string()));
        return;
    }
    let mut n = 0;
    loop {
        skip_ws(b, i);
        let p = if object {
            let k = string_token(s, b, i);
            skip_ws(b, i);
            assert_eq!(b.get(*i), Some(&b':'), "expected ':' in {s}");
            *i += 1;
            let k = &k[1..k.len() - 1];
            if path.is_empty() {
                k.to_string()
            } else {
                format!("{path}.{k}")
            }
        } else {
            format!("{path}[{n}]")
        };
        flatten_value(s, b, i, p, out);
        n += 1;
        skip_ws(b, i);
        match b.get(*i) {
            Some(b',') => *i += 1,
            Some(c) if *c == close => {
                *i += 1;
                return;
            }
            _ => panic!("bad JSON at byte {i} of {s}"),
        }
    }
}

/// Same text, or both numbers with the same f64 bit pattern (`1` and `1.0`).
fn same_scalar(a: &str, b: &str) -> bool {
    a == b
        || matches!(
            (a.parse::<f64>(), b.parse::<f64>()),
            (Ok(x), Ok(y)) if x.to_bits() == y.to_bits()
        )
}

/// The physics of a summary: `steps` and every field under `metrics`, grouped by top-level metric.
fn physics(json: &str) -> Vec<(String, Vec<(String, String)>)> {
    let mut groups: Vec<(String, Vec<(String, String)>)> = Vec::new();
    let mut steps = 0;
    for (path, raw) in flatten(json) {
        let key = if path == "steps" {
            steps += 1;
            "steps".to_string()
        } else if let Some(rest) = path.strip_prefix("metrics.") {
            let end = rest.find(['.', '[']).unwrap_or(rest.len());
            rest[..end].to_string()
        } else {
            continue;
        };
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push((path, raw)),
            None => groups.push((key, vec![(path, raw)])),
        }
    }
    assert_eq!(steps, 1, "summary without `steps`: {json}");
    groups
}

/// How `got` differs from `want` in `steps` or any metric of `want` (each to the last digit); empty when
/// they agree. Metrics only in `got` are listed on stderr, not counted.
fn physics_diff(what: &str, got: &str, want: &str) -> Vec<String> {
    let got_groups = physics(got);
    let want_groups = physics(want);
    let mut bad = Vec::new();
    for (key, w) in &want_groups {
        match got_groups.iter().find(|(k, _)| k == key) {
            None => bad.push(format!("{key}: missing (want {w:?})")),
            Some((_, g)) => {
                let same = g.len() == w.len()
                    && g.iter()
                        .zip(w)
                        .all(|((gp, gv), (wp, wv))| gp == wp && same_scalar(gv, wv));
                if !same {
                    bad.push(format!("{key}: got {g:?}, want {w:?}"));
                }
            }
        }
    }
    for (key, _) in &got_groups {
        if !want_groups.iter().any(|(k, _)| k == key) {
            eprintln!("{what}: new metric {key} (not in the old summary)");
        }
    }
    bad
}

fn assert_same_physics(what: &str, got: &str, want: &str) {
    let bad = physics_diff(what, got, want);
    assert!(
        bad.is_empty(),
        "{what}: summaries differ:\n  {}\n--- got:\n{got}\n--- want:\n{want}",
        bad.join("\n  ")
    );
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The whole check of one scene: its recording replays identical for each of its roles, and `atp summary`
/// of it (with the reference's recording for the coupled scenes that have one) equals the old summary.
fn check(name: &str, reference: Option<&str>, roles: &[&str]) {
    let Some(dir) = legacy_dir(name) else { return };
    let rec = dir.join(name).join("run.mcap");
    assert!(
        rec.is_file(),
        "{} missing: ATP_LEGACY_DIR must hold the output of tests/legacy/make.sh",
        rec.display()
    );

    // The recording is the old build's: its summary.json is the committed one.
    let old = read(&dir.join(name).join("summary.json"));
    let committed = read(&fixture(&format!("legacy/summaries/{name}.json")));
    assert_same_physics(
        &format!("{name}: summary.json of ATP_LEGACY_DIR against tests/legacy/summaries (was the recording made by the 1d231e2 build?)"),
        &old,
        &committed,
    );

    let cwd = TempDir::new(&format!("legacy-{name}"));
    for role in roles {
        let o = atp_in(
            cwd.path(),
            &[
                "replay".as_ref(),
                rec.as_os_str(),
                "--role".as_ref(),
                role.as_ref(),
            ],
        );
        let (out, err) = (text(&o.stdout), text(&o.stderr));
        assert_eq!(
            o.status.code(),
            Some(0),
            "{name}: replay --role {role}: {}\nstdout: {out}\nstderr: {err}",
            o.status
        );
        assert!(
            out.starts_with("identical (") && !out.contains("(0 messages"),
            "{name}: replay --role {role}: expected `identical (N messages ...)`, got: {out}{err}"
        );
        eprintln!("{name} --role {role}: {}", out.trim_end());
    }

    let mut args: Vec<&std::ffi::OsStr> = vec!["summary".as_ref(), rec.as_os_str()];
    let refdir = reference.map(|r| dir.join(r));
    if let Some(r) = &refdir {
        assert!(
            r.join("run.mcap").is_file(),
            "{}/run.mcap missing",
            r.display()
        );
        args.push("--reference".as_ref());
        args.push(r.as_os_str());
    }
    let o = atp_in(cwd.path(), &args);
    assert!(
        o.status.success(),
        "{name}: atp summary: {}\n{}",
        o.status,
        text(&o.stderr)
    );
    assert_same_physics(
        &format!("{name}: atp summary on this code against the old summary.json"),
        &text(&o.stdout),
        &old,
    );
}

#[test]
fn chain1d_fullmd() {
    check("chain1d-fullmd", None, &["md"]);
}

#[test]
fn chain1d() {
    check("chain1d", Some("chain1d-fullmd"), &ROLES);
}

#[test]
fn lattice2d_fullmd() {
    check("lattice2d-fullmd", None, &["md"]);
}

#[test]
fn lattice2d() {
    check("lattice2d", Some("lattice2d-fullmd"), &ROLES);
}

#[test]
fn lattice2d_patch_fullmd() {
    check("lattice2d-patch-fullmd", None, &["md"]);
}

#[test]
fn lattice2d_patch() {
    check("lattice2d-patch", Some("lattice2d-patch-fullmd"), &ROLES);
}

#[test]
fn lattice2d_thermal() {
    check("lattice2d-thermal", None, &ROLES);
}

/// The comparison can fail: replaying an old recording under a changed scene (a what-if) reports
/// `differs`, exit 1, naming the first differing message.
#[test]
fn what_if_replays_of_the_old_recordings_differ() {
    let Some(dir) = legacy_dir("what_if_replays_of_the_old_recordings_differ") else {
        return;
    };
    let cwd = TempDir::new("legacy-what-if");
    let cases = [
        (
            "chain1d",
            "md",
            "packet.amplitude=0.16",
            "topic setup/md, step 0",
        ),
        (
            "lattice2d-patch",
            "bridge",
            "boundary.t_c=4.0",
            "topic md_bc, step ",
        ),
        (
            "lattice2d-patch-fullmd",
            "md",
            "md.n_sub=6",
            "topic setup/md, step 0",
        ),
        (
            "lattice2d-thermal",
            "continuum",
            "time.dt=0.1",
            "topic setup/continuum, step 0",
        ),
    ];
    for (name, role, set, want) in cases {
        let rec = dir.join(name).join("run.mcap");
        let o = atp_in(
            cwd.path(),
            &[
                "replay".as_ref(),
                rec.as_os_str(),
                "--role".as_ref(),
                role.as_ref(),
                "--set".as_ref(),
                set.as_ref(),
            ],
        );
        let err = text(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(1),
            "{name} --role {role} --set {set}: {}\nstdout: {}\nstderr: {err}",
            o.status,
            text(&o.stdout)
        );
        assert!(
            err.contains("differs: ") && err.contains(want) && err.contains("byte offset"),
            "{name} --role {role} --set {set}: expected `differs: {want}...`, got: {err}"
        );
    }
}

/// The comparison of summaries itself: a last-digit change is caught, a timing change is not looked at,
/// `1` equals `1.0`.
#[test]
fn summary_comparison_sees_the_last_digit_and_ignores_timings() {
    let want = r#"{"bus_s_per_round": 1e-4, "metrics": {"a": 0.1, "b": [1, 2], "c": {}}, "steps": 3, "wall_s": {"md": 1.0}}"#;
    let same = r#"{"bus_s_per_round": 2e-4, "metrics": {"a": 0.1, "b": [1.0, 2], "c": {}, "new": 5}, "steps": 3, "wall_s": {"md": 2.0}}"#;
    assert_same_physics("same", same, want);
    for bad in [
        r#"{"metrics": {"a": 0.10000000000000002, "b": [1, 2], "c": {}}, "steps": 3}"#,
        r#"{"metrics": {"a": 0.1, "b": [1, 2, 3], "c": {}}, "steps": 3}"#,
        r#"{"metrics": {"a": 0.1, "b": [1, 2]}, "steps": 3}"#,
        r#"{"metrics": {"a": 0.1, "b": [1, 2], "c": {}}, "steps": 4}"#,
        r#"{"metrics": {"a": -0.1, "b": [1, 2], "c": {}}, "steps": 3}"#,
    ] {
        assert_eq!(
            physics_diff("bad", bad, want).len(),
            1,
            "not caught once: {bad}"
        );
    }
}

/// The scene files as migrated to the one scene language (`scenes/<name>.toml`), run on this code, give
/// the same data bodies (every message of every data topic, envelopes aside: they carry the run id) as the
/// old binary gave on the old files.
#[test]
fn migrated_scenes_on_the_new_code_give_the_old_bytes() {
    let Some(dir) = legacy_dir("migrated_scenes_on_the_new_code_give_the_old_bytes") else {
        return;
    };
    let tmp = TempDir::new("legacy-migrated");
    for name in [
        "chain1d",
        "chain1d-fullmd",
        "lattice2d",
        "lattice2d-fullmd",
        "lattice2d-patch",
        "lattice2d-patch-fullmd",
        "lattice2d-thermal",
    ] {
        let out = tmp.join(name);
        let scene = atp_tests::scene(&format!("{name}.toml"));
        // A fresh working directory: the 2D kernels are computed (into ./out/kernels), not loaded.
        let cwd = tmp.join(&format!("{name}-cwd"));
        std::fs::create_dir_all(&cwd).unwrap();
        let o = atp_in(
            &cwd,
            &[
                "run".as_ref(),
                scene.as_os_str(),
                "--out".as_ref(),
                out.as_os_str(),
                "--memory".as_ref(),
            ],
        );
        assert!(o.status.success(), "{name}: {}", text(&o.stderr));
        let new = atp_tests::data_bodies(&out.join("run.mcap"));
        let old = atp_tests::data_bodies(&dir.join(name).join("run.mcap"));
        assert!(!new.is_empty(), "{name}: no data messages");
        assert_eq!(new.len(), old.len(), "{name}: message counts");
        for (n, o) in new.iter().zip(&old) {
            assert!(
                n == o,
                "{name}: {} step {} differs from 1d231e2's",
                n.0,
                n.1
            );
        }
        println!(
            "{name}: {} data messages byte-identical to 1d231e2's",
            new.len()
        );
    }
}
