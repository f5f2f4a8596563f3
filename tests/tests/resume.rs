//! `atp run --resume DIR` continues an interrupted run from its recording and gives the bytes of an
//! uninterrupted run (DESIGN §6.4, §9): recordings cut short as a killed recorder leaves them, resumed over
//! the in-memory transport and over Zenoh processes; and the refusals (nothing to resume, bad arguments).
//! The resume after a SIGKILLed `md` process is in kill.rs.

use atp_tests::{atp, data_bodies, recording, run_ok, scene, summary, TempDir};

const SETS: [&str; 4] = ["--set", "time.steps=300", "--set", "bus.flush_every=5"];

/// Copies the first `num/den` of `from`'s run.mcap into `to/run.mcap` (a recorder killed mid-write).
fn cut(from: &std::path::Path, to: &std::path::Path, num: usize, den: usize) {
    let b = std::fs::read(from.join("run.mcap")).expect("read run.mcap");
    std::fs::create_dir_all(to).expect("mkdir");
    std::fs::write(to.join("run.mcap"), &b[..b.len() * num / den]).expect("write cut");
}

/// [`cut`], and the trajectory `atoms.xyz` beside it cut at the same fraction (what an interrupted run
/// leaves: its frames up to about where its recording stops, the last one perhaps cut short).
fn cut_with_atoms(from: &std::path::Path, to: &std::path::Path, num: usize, den: usize) {
    cut(from, to, num, den);
    if let Ok(b) = std::fs::read(from.join("atoms.xyz")) {
        std::fs::write(to.join("atoms.xyz"), &b[..b.len() * num / den]).expect("write cut atoms");
    }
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

/// The `atp <role>: caught up …` lines of a resume (stderr of `--memory`, the roles' logs over Zenoh):
/// per role, the snapshot step it restored (None: from step 0) and the steps it recomputed.
fn caught_up(text: &str) -> Vec<(String, Option<u64>, u64)> {
    text.lines()
        .filter_map(|l| {
            let rest = l.strip_prefix("atp ")?;
            let (role, rest) = rest.split_once(": caught up ")?;
            let snap = rest
                .strip_prefix("from its snapshot of step ")
                .and_then(|r| r.split(':').next())
                .and_then(|s| s.parse().ok());
            let n = rest
                .split("recomputed ")
                .nth(1)?
                .split(' ')
                .next()?
                .parse()
                .ok()?;
            Some((role.to_string(), snap, n))
        })
        .collect()
}

/// Resume without recomputation (issue 15): runs with `bus.snapshot_every` cut at 90 % resume from each
/// role's last snapshot — every role reports the snapshot it restored and recomputes fewer steps than the
/// cut (at most `snapshot_every` + 1) — and give the data messages, metrics and trajectory file of the
/// uninterrupted run. The scenes cover every role state: the chain (bond engine, 1D THK rings), the hex
/// strip (`atomistic::Md` with its neighbour list, 2D row kernels), the patch (sparse histories), the
/// thermal coupling (grid, rescaling, conduction in the plate), the Fe slab with the phonon baths at
/// 100 K (two `Md` engines, layered kernels, the baths' random streams) and with the thermal coupling
/// (baths at the plate's face temperatures). The control: the same cut with `--no-snapshots` recomputes
/// every step and gives the same bytes (on the lattices).
#[test]
fn a_resume_restores_the_last_snapshot_and_recomputes_only_the_steps_after_it() {
    let dir = TempDir::new("resume-snap");
    // (scene, sets, over Zenoh processes rather than in memory)
    let cases: [(&str, &[&str], bool); 7] = [
        (
            "chain1d.toml",
            &[
                "time.steps=300",
                "bus.snapshot_every=100",
                "output.atoms_every=25",
            ],
            true,
        ),
        (
            "lattice2d.toml",
            &[
                "time.steps=300",
                "bus.snapshot_every=100",
                "output.atoms_every=50",
            ],
            false,
        ),
        (
            "lattice2d-patch.toml",
            &["time.steps=100", "bus.snapshot_every=30"],
            false,
        ),
        (
            "lattice2d-thermal.toml",
            &["time.steps=200", "bus.snapshot_every=60"],
            false,
        ),
        // t_c = 0.25 ps keeps the baths' reservoirs (and their construction, ≈ 8 s) small.
        (
            "fe-strip.toml",
            &[
                "time.steps=20",
                "bus.snapshot_every=6",
                "packet.amplitude=0.0",
                "md.temperature=100.0",
                "boundary.random_force=true",
                "boundary.t_c=0.25",
            ],
            false,
        ),
        // The slab with the thermal coupling: the baths follow the plate's face temperatures
        // (`PhononBath::set_kt`), the grid and rescaling cells over x–y.
        (
            "fe-strip-thermal.toml",
            &["time.steps=20", "bus.snapshot_every=6", "boundary.t_c=0.25"],
            false,
        ),
        (
            "chain1d.toml",
            &["time.steps=300", "bus.snapshot_every=100"],
            false,
        ),
    ];
    for (k, (name, sets, zenoh)) in cases.into_iter().enumerate() {
        let every: u64 = sets
            .iter()
            .find_map(|s| s.strip_prefix("bus.snapshot_every="))
            .unwrap()
            .parse()
            .unwrap();
        let mut extra: Vec<&str> = sets.iter().flat_map(|s| ["--set", s]).collect();
        if !zenoh {
            extra.push("--memory");
        }
        let full = dir.join(&format!("{k}-full"));
        let s_full = run_ok(&scene(name), &full, &extra);
        let want = data_bodies(&full.join("run.mcap"));
        let snaps = recording(&full.join("run.mcap"))
            .messages
            .iter()
            .filter(|m| matches!(m.topic, schemas::Topic::Snapshot(_)))
            .count();
        assert!(snaps >= 3, "{name}: {snaps} snapshots recorded");
        // The control (`--no-snapshots`) on the lattices; the slabs' takes as long as their whole run.
        let controls: &[bool] = if name.starts_with("fe-") {
            &[false]
        } else {
            &[false, true]
        };
        for &no_snap in controls {
            let d = dir.join(&format!("{k}-cut-{no_snap}"));
            cut_with_atoms(&full, &d, 9, 10);
            let mut args = vec![];
            if !zenoh {
                args.push("--memory");
            }
            if no_snap {
                args.push("--no-snapshots");
            }
            let err = resume_ok(&d, &args);
            let at: u64 = err
                .split("after step ")
                .nth(1)
                .and_then(|r| r.split(' ').next())
                .and_then(|s| s.parse().ok())
                .unwrap_or_else(|| panic!("{name}: no resume step in {err}"));
            let mut text = err.clone();
            if zenoh {
                for r in ["continuum", "md", "bridge"] {
                    text +=
                        &std::fs::read_to_string(d.join(format!("{r}.log"))).unwrap_or_default();
                }
            }
            let lines = caught_up(&text);
            assert_eq!(lines.len(), 3, "{name}: {text}");
            for (role, snap, n) in &lines {
                if no_snap {
                    assert!(
                        snap.is_none() && *n > at,
                        "{name} {role} --no-snapshots: {text}"
                    );
                } else {
                    let s = snap
                        .unwrap_or_else(|| panic!("{name} {role}: no snapshot restored: {text}"));
                    assert!(
                        s < at && *n < at && *n <= every + 1,
                        "{name} {role}: snapshot {s}, recomputed {n}, cut at {at}: {text}"
                    );
                }
            }
            let got = data_bodies(&d.join("run.mcap"));
            assert!(
                got == want,
                "{name} (no_snapshots {no_snap}): the resumed run's messages differ"
            );
            assert_eq!(summary(&d)["metrics"], s_full["metrics"], "{name}: metrics");
            if sets.iter().any(|s| s.starts_with("output.atoms_every")) {
                let a = std::fs::read(full.join("atoms.xyz")).expect("atoms.xyz");
                let b = std::fs::read(d.join("atoms.xyz")).expect("resumed atoms.xyz");
                assert!(a == b, "{name}: the resumed trajectory file differs");
                assert!(
                    no_snap || d.join("atoms.interrupted.xyz").exists(),
                    "{name}: the interrupted trajectory is not kept"
                );
            }
        }
        // The md role's snapshot skips frames whose `pe` column no recording holds: with the recording
        // alone (no interrupted atoms.xyz beside it) md recomputes from step 0, the others restore.
        if sets.iter().any(|s| s.starts_with("output.atoms_every")) {
            let d = dir.join(&format!("{k}-cut-noatoms"));
            cut(&full, &d, 9, 10);
            let mut args = vec![];
            if !zenoh {
                args.push("--memory");
            }
            let mut text = resume_ok(&d, &args);
            if zenoh {
                text += &std::fs::read_to_string(d.join("md.log")).unwrap_or_default();
            }
            assert!(
                text.contains(
                    "atp md: caught up from step 0 (its snapshots skip trajectory frames"
                ),
                "{name}: {text}"
            );
            assert!(
                data_bodies(&d.join("run.mcap")) == want,
                "{name} (no atoms.xyz): the resumed run's messages differ"
            );
            let a = std::fs::read(full.join("atoms.xyz")).expect("atoms.xyz");
            let b = std::fs::read(d.join("atoms.xyz")).expect("resumed atoms.xyz");
            assert!(
                a == b,
                "{name} (no atoms.xyz): the resumed trajectory file differs"
            );
        }
    }
}

/// A recording whose snapshots are damaged (every `snapshot/md` cut short by 7 bytes, written back as an
/// interrupted recording: no `ctl/done`): the resume is refused in one line naming the role and the
/// snapshot, exit 1, no panic; `--no-snapshots` then recomputes the run, with the uninterrupted bytes.
#[test]
fn a_damaged_snapshot_is_refused_in_one_line_and_no_snapshots_recomputes() {
    let dir = TempDir::new("resume-badsnap");
    let full = dir.join("full");
    run_ok(
        &scene("chain1d.toml"),
        &full,
        &[
            "--memory",
            "--set",
            "time.steps=300",
            "--set",
            "bus.snapshot_every=100",
        ],
    );
    let want = data_bodies(&full.join("run.mcap"));
    let rec = recording(&full.join("run.mcap"));
    let d = dir.join("bad");
    std::fs::create_dir_all(&d).unwrap();
    let mut messages: Vec<bus::recorder::RecordedMessage> = rec
        .messages
        .iter()
        .filter(|m| m.topic != schemas::Topic::CtlDone)
        .cloned()
        .collect();
    let mut damaged = 0;
    for m in messages.iter_mut() {
        if m.topic == schemas::Topic::Snapshot(schemas::Role::Md) {
            let n = m.bytes.len();
            m.bytes.truncate(n - 7);
            damaged += 1;
        }
    }
    assert_eq!(damaged, 3);
    {
        let mut w = bus::recorder::Recorder::create(bus::recorder::RecorderConfig {
            path: d.join("run.mcap"),
            run_id: rec.run_id().unwrap().into(),
            roles: vec![
                schemas::Role::Continuum,
                schemas::Role::Md,
                schemas::Role::Bridge,
            ],
            scene: rec.scene().unwrap(),
            clock: schemas::Topic::Coarse,
            flush_every: 10,
            metadata: Default::default(),
            viz_every: 0,
            kb: 0.0,
        })
        .unwrap();
        w.prefill(&messages).unwrap();
    }
    let p = d.display().to_string();
    let o = atp(["run", "--resume", &p, "--memory"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let last = err.trim_end().lines().last().unwrap_or("");
    assert!(
        last.contains("cannot resume: md: bad snapshot")
            && last.contains("--no-snapshots")
            && !err.contains("panicked"),
        "{err}"
    );
    let err = resume_ok(&d, &["--memory", "--no-snapshots"]);
    assert_eq!(caught_up(&err).len(), 3, "{err}");
    assert!(
        data_bodies(&d.join("run.mcap")) == want,
        "the recomputed resume's messages differ"
    );
}
