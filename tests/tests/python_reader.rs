//! The Python package `python/atp_mcap` (issue 16) against the Rust side, on a fresh recording of every
//! coupled scene: `tests/atp_mcap_check.py` decodes every message of every channel with the package
//! (from the working copy: `PYTHONPATH=python`), checks steps and times and that `atp_mcap.summary`
//! equals `atp summary` value for value, and dumps every bincode message with each f64 as its bit
//! pattern; this test decodes the same recording with `schemas` and compares every message, field for
//! field, bit for bit. The README's Python example (`python/examples/lattice2d_energy.py`) runs on the
//! lattice2d recording.
//!
//! Needs python3 with `mcap` and `numpy` (`pip install ./python` installs both); without them the test
//! skips with a message, and fails when `ATP_CI=1`.

use atp_tests::{atp, fixture, recording, run_ok, scene, workspace_root, TempDir};
use schemas::*;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

const STEPS: u64 = 20;

fn python(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new("python3")
        .args(args)
        .env("PYTHONPATH", workspace_root().join("python"))
        .output()
        .unwrap_or_else(|e| panic!("cannot start python3: {e}"))
}

fn python_ready() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import mcap, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        assert!(
            std::env::var("ATP_CI").as_deref() != Ok("1"),
            "ATP_CI=1 but `python3 -c 'import mcap, numpy'` fails: `pip install ./python` (or mcap numpy)"
        );
        eprintln!(
            "SKIP python_reader: `python3 -c 'import mcap, numpy'` fails (pip install ./python)"
        );
    }
    ok
}

/// A value as the Python dump writes it: every f64 replaced by its bit pattern.
fn f64_as_bits(v: Value) -> Value {
    match v {
        Value::Number(n) if n.is_f64() => Value::from(n.as_f64().unwrap_or(f64::NAN).to_bits()),
        Value::Array(a) => Value::Array(a.into_iter().map(f64_as_bits).collect()),
        Value::Object(o) => {
            Value::Object(o.into_iter().map(|(k, v)| (k, f64_as_bits(v))).collect())
        }
        v => v,
    }
}

fn body_json(topic: Topic, run: &str, bytes: &[u8]) -> Value {
    fn j<T: serde::de::DeserializeOwned + serde::Serialize>(
        t: Topic,
        run: &str,
        b: &[u8],
    ) -> Value {
        let (_, body): (Envelope, T) = decode(t, run, b).unwrap_or_else(|e| panic!("{e}"));
        serde_json::to_value(&body).unwrap_or_else(|e| panic!("{e}"))
    }
    f64_as_bits(match topic {
        Topic::SetupContinuum => j::<SetupContinuum>(topic, run, bytes),
        Topic::SetupMd => j::<SetupMd>(topic, run, bytes),
        Topic::SetupBridge => j::<SetupBridge>(topic, run, bytes),
        Topic::Coarse => j::<Coarse>(topic, run, bytes),
        Topic::MdBc => j::<MdBc>(topic, run, bytes),
        Topic::MdOut => j::<MdOut>(topic, run, bytes),
        Topic::Correction => j::<Correction>(topic, run, bytes),
        Topic::Diag(_) => j::<Diag>(topic, run, bytes),
        Topic::CtlDone => j::<Done>(topic, run, bytes),
        Topic::CtlFinish => j::<Finish>(topic, run, bytes),
        Topic::Snapshot(_) => j::<Snapshot>(topic, run, bytes),
    })
}

/// Compares the Python dump of `mcap` with the Rust decoding, message by message in file order.
fn compare(mcap: &Path, dump: &Path, name: &str) -> usize {
    let rec = recording(mcap);
    let run = rec.run_id().expect("run id").to_string();
    let text = std::fs::read_to_string(dump).unwrap_or_else(|e| panic!("{}: {e}", dump.display()));
    let py: Vec<Value> = serde_json::from_str(&text).unwrap_or_else(|e| panic!("dump: {e}"));
    assert_eq!(
        py.len(),
        rec.messages.len(),
        "{name}: Python decoded {} bincode messages, Rust {}",
        py.len(),
        rec.messages.len()
    );
    for (k, (m, p)) in rec.messages.iter().zip(&py).enumerate() {
        let env = peek_envelope(m.topic, &m.bytes).unwrap_or_else(|e| panic!("{e}"));
        let want = serde_json::json!({
            "topic": m.topic.path(),
            "step": env.step,
            "time": env.time.to_bits(),
            "sender": env.sender.name(),
            "run_id": env.run_id,
            "body": body_json(m.topic, &run, &m.bytes),
        });
        if &want != p {
            let field = want["body"]
                .as_object()
                .and_then(|o| {
                    o.iter()
                        .find(|(f, v)| p["body"].get(f.as_str()) != Some(*v))
                })
                .map(|(f, _)| f.clone())
                .unwrap_or_else(|| "the envelope".into());
            panic!(
                "{name}: message {k} ({} step {}) differs between Python and Rust in {field}",
                m.topic, env.step
            );
        }
    }
    py.len()
}

#[test]
fn the_python_package_decodes_every_message_of_every_coupled_scene() {
    if !python_ready() {
        return;
    }
    let dir = TempDir::new("python-reader");
    // The 3D metal slabs (issue 11) take seconds per step: 3 steps each.
    for (name, steps) in [
        ("chain1d", STEPS),
        ("lattice2d", STEPS),
        ("lattice2d-thermal", STEPS),
        ("lattice2d-patch", STEPS),
        ("lattice2d-patch-thermal", STEPS),
        ("fe-strip", 3),
        ("cu-strip", 3),
        ("fe-patch", 3),
    ] {
        let out = dir.join(name);
        let cache = format!("boundary.cache_dir=\"{}\"", dir.join("kernels").display());
        let steps_set = format!("time.steps={steps}");
        // Snapshot channels too (issue 15): one or two snapshots per role.
        let snap_set = format!("bus.snapshot_every={}", steps.div_ceil(2));
        run_ok(
            &scene(&format!("{name}.toml")),
            &out,
            &["--set", &steps_set, "--set", &cache, "--set", &snap_set],
        );
        let mcap = out.join("run.mcap");
        let o = atp(["summary".as_ref(), mcap.as_os_str()]);
        assert!(o.status.success(), "atp summary: {o:?}");
        let rust_summary = out.join("atp-summary.json");
        std::fs::write(&rust_summary, &o.stdout).expect("write summary");
        let dump = out.join("python-dump.json");
        let steps_s = steps.to_string();
        let o = python(&[
            fixture("atp_mcap_check.py").as_os_str(),
            mcap.as_os_str(),
            rust_summary.as_os_str(),
            dump.as_os_str(),
            steps_s.as_ref(),
        ]);
        assert!(
            o.status.success(),
            "{name}: atp_mcap_check.py failed:\n{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let counts: Value = serde_json::from_slice(&o.stdout).expect("check output");
        let n = compare(&mcap, &dump, name);
        // Every diag message has its JSON copy, and the Python reader read both.
        let diags = recording(&mcap)
            .messages
            .iter()
            .filter(|m| matches!(m.topic, Topic::Diag(_)))
            .count();
        assert_eq!(
            counts["json"].as_u64(),
            Some(diags as u64),
            "{name}: {counts}"
        );
        assert!(n > 4 * steps as usize, "{name}: only {n} messages");
        let snaps = recording(&mcap)
            .messages
            .iter()
            .filter(|m| matches!(m.topic, Topic::Snapshot(_)))
            .count();
        assert!(
            snaps >= 3,
            "{name}: {snaps} snapshot messages (Python read them all)"
        );
        eprintln!(
            "{name}: {} messages decoded by atp_mcap ({n} bincode, {diags} JSON), identical to schemas; summary identical to `atp summary`",
            counts["messages"]
        );
        if name == "lattice2d" {
            // The README's example; it plots with matplotlib (installed by .ci/run) when given a PNG path.
            let plots = python(&["-c".as_ref(), "import matplotlib".as_ref()])
                .status
                .success();
            assert!(
                plots || std::env::var("ATP_CI").as_deref() != Ok("1"),
                "ATP_CI=1 but `python3 -c 'import matplotlib'` fails: `pip install matplotlib`"
            );
            let png = out.join("energy.png");
            let example = workspace_root().join("python/examples/lattice2d_energy.py");
            let mut args = vec![example.as_os_str(), mcap.as_os_str()];
            if plots {
                args.push(png.as_os_str());
            } else {
                eprintln!("SKIP the example's plot: `import matplotlib` fails");
            }
            let o = python(&args);
            assert!(
                o.status.success(),
                "lattice2d_energy.py failed:\n{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            let text = String::from_utf8_lossy(&o.stdout);
            eprintln!("{text}");
            assert!(text.contains(&format!("{STEPS} md_out")), "{text}");
            if plots {
                let size = std::fs::metadata(&png).map(|m| m.len()).unwrap_or(0);
                assert!(size > 10_000, "{}: {size} bytes", png.display());
            }
        }
    }
}

#[test]
fn a_damaged_message_is_one_clear_error_in_python() {
    if !python_ready() {
        return;
    }
    // Trailing bytes, a cut body, a wrong schema id: each refused with a DecodeError naming the topic.
    let env = Envelope::new(Topic::Coarse, "r1", Role::Continuum, 3, 0.5);
    let body = Coarse {
        d: vec![1.0, -2.5],
        v: vec![0.25],
        a: vec![],
        temperature: vec![],
        heat_flux: vec![],
        kinetic: 1.5,
        strain: 0.0,
    };
    let good = encode(Topic::Coarse, &env, &body).expect("encode");
    let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
    let mut trailing = good.clone();
    trailing.push(0);
    let script = format!(
        r#"
import atp_mcap
c = atp_mcap.Codec()
env, body = c.decode("coarse", bytes.fromhex("{good}"))
assert (env.step, env.time, env.sender, env.run_id) == (3, 0.5, "Continuum", "r1"), env
assert body.d.tolist() == [1.0, -2.5] and body.v.tolist() == [0.25] and body.kinetic == 1.5, body
for name, b, topic in [("trailing", "{trailing}", "coarse"), ("cut", "{cut}", "coarse"), ("schema", "{good}", "md_out")]:
    try:
        c.decode(topic, bytes.fromhex(b))
    except atp_mcap.DecodeError as e:
        print(name, e)
    else:
        raise SystemExit(name + " was accepted")
"#,
        good = hex(&good),
        trailing = hex(&trailing),
        cut = hex(&good[..good.len() - 3]),
    );
    let o = python(&["-c".as_ref(), script.as_ref()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        text.contains("trailing message on coarse has 1 trailing bytes"),
        "{text}"
    );
    assert!(text.contains("cut unexpected end of message"), "{text}");
    assert!(
        text.contains("schema message on md_out carries schema 4, expected 6"),
        "{text}"
    );
}

#[test]
fn the_python_summary_with_a_reference_equals_atp_summary() {
    if !python_ready() {
        return;
    }
    let dir = TempDir::new("python-reference");
    let cache = format!("boundary.cache_dir=\"{}\"", dir.join("kernels").display());
    // chain1d: md_displacement_rel_l2 (the packet has left by step 150); the patch: the spurious energy
    // and its corner share.
    for (name, reference, steps) in [
        ("chain1d", "chain1d-fullmd", 150),
        ("lattice2d-patch", "lattice2d-patch-fullmd", 20),
    ] {
        let steps = format!("time.steps={steps}");
        let (out, refd) = (dir.join(name), dir.join(reference));
        let sets = ["--set", steps.as_str(), "--set", cache.as_str()];
        run_ok(&scene(&format!("{reference}.toml")), &refd, &sets);
        run_ok(&scene(&format!("{name}.toml")), &out, &sets);
        let mcap = out.join("run.mcap");
        let o = atp([
            "summary".as_ref(),
            mcap.as_os_str(),
            "--reference".as_ref(),
            refd.as_os_str(),
        ]);
        assert!(o.status.success(), "atp summary --reference: {o:?}");
        let rust_summary = out.join("atp-summary.json");
        std::fs::write(&rust_summary, &o.stdout).expect("write summary");
        let want: Value = serde_json::from_slice(&o.stdout).expect("summary json");
        let metric = if name == "chain1d" {
            "md_displacement_rel_l2"
        } else {
            "spurious_energy_corner_fraction"
        };
        assert!(want["metrics"][metric].is_f64(), "{name}: {want}");
        let script = r#"
import json, sys, atp_mcap
want = json.load(open(sys.argv[1]))
got = atp_mcap.summary(sys.argv[2], reference=sys.argv[3])
if got != want:
    print({k: (want["metrics"].get(k), got["metrics"].get(k)) for k in set(want["metrics"]) | set(got["metrics"]) if want["metrics"].get(k) != got["metrics"].get(k)})
    raise SystemExit(1)
print(sys.argv[4], sys.argv[5], got["metrics"][sys.argv[5]])
"#;
        let o = python(&[
            "-c".as_ref(),
            script.as_ref(),
            rust_summary.as_os_str(),
            mcap.as_os_str(),
            refd.join("run.mcap").as_os_str(),
            name.as_ref(),
            metric.as_ref(),
        ]);
        assert!(
            o.status.success(),
            "{name}: atp_mcap.summary(reference=…) differs from atp summary --reference: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        eprint!("{}", String::from_utf8_lossy(&o.stdout));
    }
}
