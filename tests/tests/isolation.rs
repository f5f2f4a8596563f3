//! Two Zenoh runs at the same time on one host do not see each other's messages: every message carries
//! its own run's id, and the physics equals that of an in-memory run bit for bit.

use atp_tests::{atp_cmd, metric, recording, run_ok, scene, summary, TempDir};
use std::process::Stdio;

#[test]
fn concurrent_zenoh_runs_stay_apart_and_match_a_memory_run() {
    let dirs = [TempDir::new("iso-a"), TempDir::new("iso-b")];
    let steps = "time.steps=150";
    let children: Vec<_> = dirs
        .iter()
        .map(|d| {
            let mut c = atp_cmd([
                "run".as_ref(),
                scene("chain1d.toml").as_os_str(),
                "--out".as_ref(),
                d.path().as_os_str(),
            ]);
            c.args(["--set", steps])
                .stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped());
            c.spawn().expect("start atp run")
        })
        .collect();
    let outputs: Vec<_> = children
        .into_iter()
        .map(|c| c.wait_with_output().expect("wait atp run"))
        .collect();
    for (o, d) in outputs.iter().zip(&dirs) {
        assert!(
            o.status.success(),
            "concurrent run into {} failed ({}): {}",
            d.path().display(),
            o.status,
            String::from_utf8_lossy(&o.stderr)
        );
    }

    let mut ids = Vec::new();
    for d in &dirs {
        let rec = recording(&d.join("run.mcap"));
        let id = rec.run_id().expect("run id in metadata").to_string();
        assert!(
            rec.messages.len() > 150 * 4,
            "{}: only {} messages",
            d.path().display(),
            rec.messages.len()
        );
        for m in &rec.messages {
            let e = schemas::peek_envelope(m.topic, &m.bytes).expect("envelope");
            assert_eq!(
                e.run_id,
                id,
                "{}: a {} message (step {}) of run {} in run {id}",
                d.path().display(),
                m.topic,
                e.step,
                e.run_id
            );
        }
        assert_eq!(
            summary(d.path())["run_id"].as_str(),
            Some(id.as_str()),
            "summary.json names another run"
        );
        ids.push(id);
    }
    assert_ne!(
        ids[0], ids[1],
        "the two concurrent runs got the same run id"
    );

    let mem = TempDir::new("iso-memory");
    let want = metric(
        &run_ok(
            &scene("chain1d.toml"),
            mem.path(),
            &["--memory", "--set", steps],
        ),
        "reflected_energy_fraction",
    );
    for d in &dirs {
        let got = metric(&summary(d.path()), "reflected_energy_fraction");
        assert_eq!(
            got.to_bits(),
            want.to_bits(),
            "{}: reflected energy fraction {got:e} != memory run {want:e}",
            d.path().display()
        );
    }
}
