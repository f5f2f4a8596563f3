//! The recorder alone, in this process (no Zenoh): ROUNDS rounds of four 40-number messages (coarse,
//! md_bc, md_out, correction) written to /tmp/atp-recorder-rss.mcap with `flush_every` = FLUSH_EVERY
//! (default 1000), and the process's resident memory and live heap (every allocation through Rust's
//! allocator, counted) after 10 000 rounds, at 50 % and at the end, then the chunks written and the heap
//! grown per chunk — to tell the recorder's own memory growth (issue 15's soak) from the transport's:
//! `cargo run --release -p bus --example recorder_rss -- [ROUNDS [FLUSH_EVERY]]` (default 300 000).
//!
//! Measured (300 000 rounds, flush_every 1000: 301 chunks): RSS 5.4 MB after 10 000 rounds, one step to
//! 7.6 MB between 15 000 and 20 000 (the allocator settling where the reused zstd context lives), then
//! flat to the end; the heap grows by the MCAP writer's chunk indexes only, 0.3–0.5 kB a chunk (with the
//! index vector's spare capacity).
#![allow(unsafe_code)] // the counting allocator below: a measurement tool, not part of the recorder

use bus::recorder::{Recorder, RecorderConfig};
use bus::Participant;
use schemas::{encode, Envelope, Role, Topic};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicI64, Ordering};

/// The system allocator, counting the bytes live.
struct Counting;
static LIVE: AtomicI64 = AtomicI64::new(0);
// SAFETY: every call is forwarded unchanged to the system allocator; only a counter is added.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LIVE.fetch_add(l.size() as i64, Ordering::Relaxed);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size() as i64, Ordering::Relaxed);
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        LIVE.fetch_add(n as i64 - l.size() as i64, Ordering::Relaxed);
        System.realloc(p, l, n)
    }
}
#[global_allocator]
static ALLOCATOR: Counting = Counting;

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
    let arg = |i: usize, d: u64| {
        std::env::args()
            .nth(i)
            .and_then(|s| s.parse().ok())
            .unwrap_or(d)
    };
    let rounds = arg(1, 300_000).max(20_000);
    let flush_every = arg(2, 1000).max(1);
    let path = std::env::temp_dir().join("atp-recorder-rss.mcap");
    let mut rec = Recorder::create(RecorderConfig {
        path: path.clone(),
        run_id: "rss".into(),
        roles: vec![Role::Continuum, Role::Md, Role::Bridge],
        scene: String::new(),
        clock: Topic::Coarse,
        flush_every,
        metadata: Default::default(),
        viz_every: 0,
        kb: 1.0,
    })
    .expect("recorder");
    let body = vec![0.5f64; 40];
    let mut base = (0, 0);
    for n in 0..rounds {
        for t in [Topic::Coarse, Topic::MdBc, Topic::MdOut, Topic::Correction] {
            let env = Envelope::new(t, "rss", Role::Bridge, n, n as f64);
            let bytes = encode(t, &env, &body).expect("encode");
            rec.handle(t, &bytes).expect("record");
        }
        if [10_000, rounds / 2, rounds - 1].contains(&n) {
            let live = LIVE.load(Ordering::Relaxed);
            println!(
                "round {n}: RSS {} KiB, live heap {:.1} KiB",
                rss_kib(),
                live as f64 / 1024.0
            );
            if n == 10_000 {
                base = (live, n / flush_every);
            }
        }
    }
    let live = LIVE.load(Ordering::Relaxed);
    rec.finish().expect("finish");
    let bytes = std::fs::read(&path).expect("read back");
    let chunks = mcap::read::Summary::read(&bytes)
        .expect("summary")
        .map_or(0, |s| s.chunk_indexes.len());
    // Chunks written after the 10 000-round sample, at the same rate.
    let later = chunks as f64 * (rounds - 10_000) as f64 / rounds as f64;
    println!(
        "{chunks} chunks ({} MB); live heap after round 10 000: +{:.0} bytes per chunk",
        bytes.len() / 1_000_000,
        (live - base.0) as f64 / later
    );
    let _ = std::fs::remove_file(path);
}
