//! Issue 15, fuzzing on the stable toolchain: a seeded mutation fuzzer (bit flips, byte sets, cuts,
//! insertions, splices of other messages; xorshift64*) drives every message decoder from the messages of a
//! real recording (`tests/fixtures/chain1d-30steps.mcap`), and the MCAP reader with the resume point from
//! mutated copies of that file. Each execution must return (Ok, or an error whose text is one line)
//! without panicking or aborting. `ATP_FUZZ_EXECS` sets the executions per target (default 20 000 per
//! decoder, 300 for the MCAP reader, which writes a file each time);
//! `cargo test --release -p atp-tests --test fuzz -- --nocapture` prints executions per second. A failing
//! input is written to `$TMPDIR/atp-fuzz-<target>.bin` and named in the failure.

use atp_tests::fixture;
use schemas::{Role, Topic};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

/// xorshift64* (deterministic: the same seed, the same inputs).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One mutation of `seed` (1–4 edits), with `other` as a splice source.
fn mutate(rng: &mut Rng, seed: &[u8], other: &[u8]) -> Vec<u8> {
    let mut v = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        match rng.below(7) {
            0 if !v.is_empty() => {
                let i = rng.below(v.len());
                v[i] ^= 1 << rng.below(8);
            }
            1 if !v.is_empty() => {
                let i = rng.below(v.len());
                v[i] = [0, 1, 0x7f, 0x80, 0xfb, 0xfc, 0xfd, 0xfe, 0xff][rng.below(9)];
            }
            2 if !v.is_empty() => {
                let n = rng.below(v.len());
                v.truncate(n);
            }
            3 => {
                let i = rng.below(v.len() + 1);
                let n = 1 + rng.below(16);
                let bytes: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
                v.splice(i..i, bytes);
            }
            4 if !v.is_empty() && !other.is_empty() => {
                let i = rng.below(v.len());
                let j = rng.below(other.len());
                let n = rng.below(64).min(v.len() - i).min(other.len() - j);
                v[i..i + n].copy_from_slice(&other[j..j + n]);
            }
            5 if v.len() > 1 => {
                // A range duplicated (lengths that disagree with contents).
                let i = rng.below(v.len());
                let n = rng.below(32).min(v.len() - i);
                let chunk = v[i..i + n].to_vec();
                let k = rng.below(v.len());
                v.splice(k..k, chunk);
            }
            _ => {
                let n = rng.below(64);
                v = (0..n).map(|_| rng.next() as u8).collect();
            }
        }
    }
    v
}

fn execs(default: usize) -> usize {
    std::env::var("ATP_FUZZ_EXECS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Runs `target` on `n` mutations of the seeds; panics (naming the saved input) on a panic of the target
/// or an error of more than one line.
fn fuzz(name: &str, seeds: &[Vec<u8>], n: usize, target: &dyn Fn(&[u8]) -> Result<(), String>) {
    assert!(!seeds.is_empty(), "{name}: no seeds");
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ name.len() as u64);
    let (mut ok, mut refused) = (0usize, 0usize);
    let t0 = Instant::now();
    for k in 0..n {
        let s = &seeds[k % seeds.len()];
        let o = &seeds[rng.below(seeds.len())];
        let input = if k < seeds.len() {
            s.clone()
        } else {
            mutate(&mut rng, s, o)
        };
        match catch_unwind(AssertUnwindSafe(|| target(&input))) {
            Ok(Ok(())) => ok += 1,
            Ok(Err(e)) => {
                if e.lines().count() != 1 {
                    let p = save(name, &input);
                    panic!(
                        "{name}: a refusal of more than one line for {}: {e:?}",
                        p.display()
                    );
                }
                refused += 1;
            }
            Err(_) => {
                let p = save(name, &input);
                panic!("{name}: panicked on the input saved at {}", p.display());
            }
        }
    }
    let s = t0.elapsed().as_secs_f64();
    println!(
        "fuzz {name}: {n} executions in {s:.2} s ({:.0}/s): {ok} accepted, {refused} refused in one line, 0 panics",
        n as f64 / s
    );
}

fn save(name: &str, input: &[u8]) -> std::path::PathBuf {
    let p = std::env::temp_dir().join(format!("atp-fuzz-{}.bin", name.replace('/', "_")));
    let _ = std::fs::write(&p, input);
    p
}

/// The fixture recording's messages: (topic, bytes), and its run id.
fn seeds() -> (String, Vec<(Topic, Vec<u8>)>) {
    let rec =
        bus::recorder::read_recording(&fixture("fixtures/chain1d-30steps.mcap")).expect("fixture");
    let run = rec.run_id().expect("run id").to_string();
    (
        run,
        rec.messages
            .into_iter()
            .map(|m| (m.topic, m.bytes))
            .collect(),
    )
}

macro_rules! decoder {
    ($test:ident, $topic:expr, $ty:ty) => {
        #[test]
        fn $test() {
            let (run, msgs) = seeds();
            let topic: Topic = $topic;
            let mine: Vec<Vec<u8>> = msgs
                .iter()
                .filter(|m| m.0 == topic)
                .map(|m| m.1.clone())
                .take(64)
                .collect();
            fuzz(&format!("decode/{topic}"), &mine, execs(20_000), &|b| {
                // The envelope peek (what the loop reads first) and the full decode.
                let _ = schemas::peek_envelope(topic, b);
                schemas::decode::<$ty>(topic, &run, b)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            });
        }
    };
}

decoder!(
    decode_setup_continuum,
    Topic::SetupContinuum,
    schemas::SetupContinuum
);
decoder!(decode_setup_md, Topic::SetupMd, schemas::SetupMd);
decoder!(
    decode_setup_bridge,
    Topic::SetupBridge,
    schemas::SetupBridge
);
decoder!(decode_coarse, Topic::Coarse, schemas::Coarse);
decoder!(decode_md_bc, Topic::MdBc, schemas::MdBc);
decoder!(decode_md_out, Topic::MdOut, schemas::MdOut);
decoder!(decode_correction, Topic::Correction, schemas::Correction);
decoder!(decode_diag, Topic::Diag(Role::Md), schemas::Diag);
decoder!(decode_done, Topic::CtlDone, schemas::Done);

/// The `snapshot/<role>` message decoder (envelope + `Snapshot` body; the roles' state decoders inside
/// it are fuzzed in the atp unit tests, `roles::snapshot_tests`), seeded from the snapshots of a short
/// chain run recorded here with `bus.snapshot_every = 5`.
#[test]
fn decode_snapshot() {
    let dir = atp_tests::TempDir::new("fuzz-snap");
    let out = dir.join("run");
    atp_tests::run_ok(
        &atp_tests::scene("chain1d.toml"),
        &out,
        &[
            "--memory",
            "--set",
            "time.steps=30",
            "--set",
            "bus.snapshot_every=5",
        ],
    );
    let rec = atp_tests::recording(&out.join("run.mcap"));
    let run = rec.run_id().expect("run id").to_string();
    for role in [Role::Continuum, Role::Md, Role::Bridge] {
        let topic = Topic::Snapshot(role);
        let mine: Vec<Vec<u8>> = rec
            .messages
            .iter()
            .filter(|m| m.topic == topic)
            .map(|m| m.bytes.clone())
            .collect();
        assert!(
            mine.len() >= 5,
            "{topic}: {} snapshots recorded",
            mine.len()
        );
        fuzz(&format!("decode/{topic}"), &mine, execs(20_000), &|b| {
            let _ = schemas::peek_envelope(topic, b);
            schemas::decode::<schemas::Snapshot>(topic, &run, b)
                .map(|_| ())
                .map_err(|e| e.to_string())
        });
    }
}

/// The MCAP reader (what `atp replay`, `atp summary` and `atp run --resume` read first) on mutated
/// copies of the fixture recording, and the resume point it leads to. Found (`tests/fixtures/fuzz/`): a
/// damaged record inside a compressed chunk made `mcap::read::ChunkReader` reserve 3.8e18 bytes and abort
/// the process; a damaged zstd frame made `mcap`'s decompression loop spin forever. `read_recording` now
/// decompresses each chunk itself in one bounded call and checks its size and CRC before its records.
#[test]
fn mcap_reader() {
    let file = std::fs::read(fixture("fixtures/chain1d-30steps.mcap")).expect("fixture");
    let dir = atp_tests::TempDir::new("fuzz-mcap");
    let path = dir.join("f.mcap");
    let (_, msgs) = seeds();
    let other: Vec<u8> = msgs.iter().take(4).flat_map(|m| m.1.clone()).collect();
    let seeds = vec![file, other];
    fuzz(
        "mcap/read_recording",
        &seeds,
        execs(300).min(20_000),
        &|b| {
            std::fs::write(&path, b).map_err(|e| e.to_string())?;
            let rec = bus::recorder::read_recording(&path)?;
            let topics = Topic::DATA;
            let roles = [Role::Continuum, Role::Md, Role::Bridge];
            bus::resume::resume_step(&rec.messages, &topics, &roles).map(|_| ())
        },
    );
}

/// The inputs the MCAP fuzzer found are refused in one line: one aborted the process on an impossible
/// allocation, the other made `mcap`'s zstd loop spin forever (also on the 1d231e2 build).
#[test]
fn the_found_mcap_inputs_are_refused_in_one_line() {
    for (f, want) in [
        ("mcap-chunk-record-length-abort.mcap", "chunk CRC failed"),
        ("mcap-zstd-frame-hang.mcap", "decompresses to"),
    ] {
        let p = fixture(&format!("fixtures/fuzz/{f}"));
        let e = bus::recorder::read_recording(&p).expect_err("a damaged chunk is refused");
        assert!(e.contains(want) && e.lines().count() == 1, "{f}: {e}");
        let o = atp_tests::atp(["summary".as_ref(), p.as_os_str()]);
        assert_eq!(o.status.code(), Some(2), "{f}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{f}: {err}");
    }
}
