//! Replay and determinism: a recording replays bit-identically per role, the comparison can fail, and the
//! transport and the run id do not change a single byte of any data message body.

use atp_tests::{
    assert_replays_identical, atp, data_bodies, fixture, md_out_bodies, run_ok, scene, TempDir,
};
use std::path::Path;

fn replay(recording: &Path, role: &str) -> (Option<i32>, String, String) {
    let o = atp([
        "replay".as_ref(),
        recording.as_os_str(),
        "--role".as_ref(),
        role.as_ref(),
    ]);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn committed_zenoh_recording_replays_identical_for_every_role() {
    let f = fixture("fixtures/chain1d-30steps.mcap");
    assert!(f.is_file(), "missing fixture {}", f.display());
    let len = std::fs::metadata(&f).expect("fixture metadata").len();
    assert!(
        len < 1_000_000,
        "fixture is {len} bytes; keep it under 1 MB"
    );
    assert_replays_identical(&f, &["continuum", "md", "bridge"]);
}

#[test]
fn fresh_zenoh_recording_replays_identical_for_every_role() {
    let dir = TempDir::new("replay-fresh-zenoh");
    run_ok(
        &scene("chain1d.toml"),
        dir.path(),
        &["--set", "time.steps=30"],
    );
    assert_replays_identical(&dir.join("run.mcap"), &["continuum", "md", "bridge"]);
}

#[test]
fn replay_of_unknown_role_is_bad_input() {
    let (code, _, err) = replay(&fixture("fixtures/chain1d-30steps.mcap"), "record");
    assert_eq!(
        code,
        Some(2),
        "replay --role record: expected exit 2, stderr: {err}"
    );
}

#[test]
fn two_memory_runs_give_identical_data_bodies_and_different_run_ids() {
    let a = TempDir::new("replay-det-a");
    let b = TempDir::new("replay-det-b");
    run_ok(
        &scene("chain1d.toml"),
        a.path(),
        &["--memory", "--set", "time.steps=60"],
    );
    run_ok(
        &scene("chain1d.toml"),
        b.path(),
        &["--memory", "--set", "time.steps=60"],
    );
    let ra = atp_tests::recording(&a.join("run.mcap"));
    let rb = atp_tests::recording(&b.join("run.mcap"));
    assert_ne!(
        ra.run_id(),
        rb.run_id(),
        "two runs must get different run ids"
    );
    let (da, db) = (
        data_bodies(&a.join("run.mcap")),
        data_bodies(&b.join("run.mcap")),
    );
    assert!(
        da.len() > 60 * 3,
        "expected coarse, md_bc, md_out, correction per step; got {} data messages",
        da.len()
    );
    assert_eq!(
        da.len(),
        db.len(),
        "the two runs recorded different numbers of data messages"
    );
    for (x, y) in da.iter().zip(&db) {
        assert_eq!((x.0, x.1), (y.0, y.1), "data messages differ in topic/step");
        assert!(
            x.2 == y.2,
            "topic {} step {}: message bodies differ between two identical runs",
            x.0,
            x.1
        );
    }
    assert_eq!(
        md_out_bodies(&a.join("run.mcap")),
        md_out_bodies(&b.join("run.mcap"))
    );
}

#[test]
fn md_out_differs_when_the_packet_amplitude_differs() {
    let a = TempDir::new("replay-amp-a");
    let b = TempDir::new("replay-amp-b");
    run_ok(
        &scene("chain1d.toml"),
        a.path(),
        &[
            "--memory",
            "--set",
            "time.steps=20",
            "--set",
            "packet.amplitude=0.15",
        ],
    );
    run_ok(
        &scene("chain1d.toml"),
        b.path(),
        &[
            "--memory",
            "--set",
            "time.steps=20",
            "--set",
            "packet.amplitude=0.16",
        ],
    );
    let (ma, mb) = (
        md_out_bodies(&a.join("run.mcap")),
        md_out_bodies(&b.join("run.mcap")),
    );
    assert_eq!(ma.len(), 20);
    assert_eq!(ma.len(), mb.len());
    assert!(
        ma.iter().zip(&mb).all(|(x, y)| x.0 == y.0 && x.1 != y.1),
        "every md_out must differ when the amplitude does"
    );
    let (da, db) = (
        data_bodies(&a.join("run.mcap")),
        data_bodies(&b.join("run.mcap")),
    );
    assert_ne!(
        da, db,
        "the body comparison used by the determinism tests cannot tell the runs apart"
    );
}

#[test]
fn zenoh_and_memory_runs_give_identical_md_out_and_data_bodies() {
    let z = TempDir::new("replay-zenoh");
    let m = TempDir::new("replay-memory");
    run_ok(
        &scene("chain1d.toml"),
        z.path(),
        &["--set", "time.steps=60"],
    );
    run_ok(
        &scene("chain1d.toml"),
        m.path(),
        &["--memory", "--set", "time.steps=60"],
    );
    let (mz, mm) = (
        md_out_bodies(&z.join("run.mcap")),
        md_out_bodies(&m.join("run.mcap")),
    );
    assert_eq!(mz.len(), 60, "zenoh run: expected 60 md_out messages");
    assert_eq!(mz.len(), mm.len());
    for ((sz, bz), (sm, bm)) in mz.iter().zip(&mm) {
        assert_eq!(sz, sm);
        assert!(
            bz == bm,
            "step {sz}: md_out differs between the zenoh and the memory transport"
        );
    }
    assert!(
        data_bodies(&z.join("run.mcap")) == data_bodies(&m.join("run.mcap")),
        "data bodies differ between transports"
    );
}

/// Replay must be able to say `differs`: replaying a role under a changed scene (`--set`) names the first
/// differing message's topic, step and byte offset, exit 1.
#[test]
fn replay_under_a_changed_scene_reports_the_first_difference() {
    let rec = fixture("fixtures/chain1d-30steps.mcap");
    let cases = [
        ("md", "packet.amplitude=0.16", "topic setup/md, step 0"),
        ("continuum", "continuum.gauss=4", "topic coarse, step 0"),
        ("bridge", "boundary.t_c=10", "topic md_bc, step "),
    ];
    for (role, set, want) in cases {
        let o = atp([
            "replay".as_ref(),
            rec.as_os_str(),
            "--role".as_ref(),
            role.as_ref(),
            "--set".as_ref(),
            set.as_ref(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{role} --set {set}: {err}");
        assert!(
            err.contains("differs: ") && err.contains(want) && err.contains("byte offset"),
            "{role} --set {set}: {err}"
        );
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
}

/// A recording cut short (a recorder killed mid-write) still replays: the messages before the cut are
/// compared, with a warning that names the cut.
#[test]
fn a_recording_cut_short_replays_what_precedes_the_cut() {
    let full = std::fs::read(fixture("fixtures/chain1d-30steps.mcap")).expect("fixture");
    let dir = TempDir::new("cut-recording");
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() * 2 / 3]).expect("write");
    for role in ["continuum", "md", "bridge"] {
        let o = atp([
            "replay".as_ref(),
            cut.as_os_str(),
            "--role".as_ref(),
            role.as_ref(),
        ]);
        let (out, err) = (
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr),
        );
        assert_eq!(o.status.code(), Some(0), "{role}: {out}{err}");
        assert!(
            out.starts_with("identical (") && !out.contains("(0 messages"),
            "{role}: {out}"
        );
        assert!(err.contains("cut short"), "{role}: {err}");
    }
}
