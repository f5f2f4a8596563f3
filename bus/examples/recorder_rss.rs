//! The recorder alone, in this process (no Zenoh): ROUNDS rounds of four 40-number messages (coarse,
//! md_bc, md_out, correction) written to /tmp/atp-recorder-rss.mcap with `flush_every` = 1000, and the
//! process's resident memory after 10 000 rounds, at 50 % and at the end — to tell the recorder's own
//! memory growth (issue 15's soak) from the transport's:
//! `cargo run --release -p bus --example recorder_rss -- [ROUNDS]` (default 300 000).

use bus::recorder::{Recorder, RecorderConfig};
use bus::Participant;
use schemas::{encode, Envelope, Role, Topic};

fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.split_whitespace().next()?.parse().ok())
        })
        .unwrap_or(0)
}

fn main() {
    let rounds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(300_000)
        .max(20_000);
    let path = std::env::temp_dir().join("atp-recorder-rss.mcap");
    let mut rec = Recorder::create(RecorderConfig {
        path: path.clone(),
        run_id: "rss".into(),
        roles: vec![Role::Continuum, Role::Md, Role::Bridge],
        scene: String::new(),
        clock: Topic::Coarse,
        flush_every: 1000,
        metadata: Default::default(),
    })
    .expect("recorder");
    let body = vec![0.5f64; 40];
    for n in 0..rounds {
        for t in [Topic::Coarse, Topic::MdBc, Topic::MdOut, Topic::Correction] {
            let env = Envelope::new(t, "rss", Role::Bridge, n, n as f64);
            let bytes = encode(t, &env, &body).expect("encode");
            rec.handle(t, &bytes).expect("record");
        }
        if [10_000, rounds / 2, rounds - 1].contains(&n) {
            println!("round {n}: RSS {} KiB", rss_kib());
        }
    }
    rec.finish().expect("finish");
    let _ = std::fs::remove_file(path);
}
