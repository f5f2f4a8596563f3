//! `atp bench soak [ROUNDS]`: a long run of a tiny 1D coupled scene through the supervisor and the four
//! Zenoh processes (default 10⁶ lock-step rounds), then its checks: the recorder's envelope check (every
//! data topic's steps consecutive: nothing lost, duplicated or reordered), each role's resident memory
//! at 1 %, after 10 000 rounds, 50 % and 99 % (`DIR/memory.json`, sampled by the supervisor; flat means
//! the end within 10 % or 4 MiB of the 10 000-round figure, or of the 50 % one on runs under 20 000
//! rounds), and the recording read back by the official Python
//! MCAP reader (`tests/read_mcap.py`, PyPI `mcap`) with the same message count. Exit 1 if any check
//! fails.

use std::path::{Path, PathBuf};
use std::time::Instant;

type Fail = (String, u8);

/// The soak scene: a 21-atom harmonic chain in a short RKPM bar, one MD step per particle step, a
/// truncated exact THK kernel (t_c = 5: the history stays bounded however long the run).
fn scene(rounds: u64) -> String {
    format!(
        r#"# atp bench soak: tiny 1D coupled scene, {rounds} lock-step rounds
units = "lj"

[time]
dt = 0.05
steps = {rounds}

[md]
first = -10
last = 10
n_sub = 1

[md.lattice]
style = "chain"
mass = 1.0

[md.potential]
style = "harmonic"
k = 1.0
r0 = 1.0

[continuum]
model = "bar"
x_min = -40.0
x_max = 40.0
spacing = 5.0
support_factor = 2.0
gauss = 5

[boundary]
type = "thk"
kernel = "exact"
form = "velocity"
t_c = 5.0

[packet]
amplitude = 0.05
sigma = 1.0
modulation = 0.1
center = [0.0]

[bus]
flush_every = 1000
"#
    )
}

fn kib(v: &serde_json::Value) -> f64 {
    v["rss_kib"].as_f64().unwrap_or(f64::NAN)
}

/// The CLI.
pub fn cli(args: &[String]) -> Result<(), Fail> {
    let rounds: u64 = match args.first() {
        Some(r) => r
            .parse()
            .map_err(|_| (format!("atp bench soak: ROUNDS = {r:?} is not a count"), 2))?,
        None => 1_000_000,
    };
    if rounds < 100 {
        return Err(("atp bench soak: ROUNDS must be at least 100".into(), 2));
    }
    let dir = std::env::temp_dir().join(format!("atp-soak-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| (e.to_string(), 1))?;
    let scene_path = dir.join("soak.toml");
    std::fs::write(&scene_path, scene(rounds)).map_err(|e| (e.to_string(), 1))?;
    let out = dir.join("out");
    let exe = std::env::current_exe().map_err(|e| (e.to_string(), 1))?;
    println!("atp bench soak: {rounds} rounds of a 21-atom chain through supervisor + 4 Zenoh processes ({})", out.display());
    let t0 = Instant::now();
    let st = std::process::Command::new(&exe)
        .arg("run")
        .arg(&scene_path)
        .arg("--out")
        .arg(&out)
        .status()
        .map_err(|e| (format!("cannot start atp run: {e}"), 1))?;
    let wall = t0.elapsed().as_secs_f64();
    if !st.success() {
        return Err((format!("atp bench soak: the run failed ({st})"), 1));
    }
    let mut ok = true;
    // Envelopes.
    let rec = bus::recorder::read_recording(&out.join("run.mcap")).map_err(|e| (e, 1))?;
    let env = &rec.envelopes;
    let get = |k: &str| env.get(k).and_then(|v| v.parse::<u64>().ok());
    let (checked, anomalies) = (get("checked"), get("anomalies"));
    println!(
        "wall {wall:.1} s ({:.1} µs/round); data messages checked by the recorder: {}, anomalies: {}",
        wall / rounds as f64 * 1e6,
        checked.map_or("?".into(), |c| c.to_string()),
        anomalies.map_or("?".into(), |c| c.to_string())
    );
    for (k, v) in env.iter().filter(|(k, _)| k.starts_with("count/")) {
        println!("  {k}: {v}");
    }
    if anomalies != Some(0) || checked.is_none() {
        println!(
            "FAIL: envelope anomalies: {}",
            env.get("first_anomalies").cloned().unwrap_or_default()
        );
        ok = false;
    }
    let data = rec
        .messages
        .iter()
        .filter(|m| schemas::Topic::DATA.contains(&m.topic))
        .count() as u64;
    let all = rec.messages.len() as u64;
    if Some(data) != checked {
        println!("FAIL: the file holds {data} data messages, the recorder checked {checked:?}");
        ok = false;
    }
    drop(rec);
    // Memory.
    let mem: Vec<serde_json::Value> = std::fs::read_to_string(out.join("memory.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let roles = ["record", "continuum", "md", "bridge"];
    let labels: Vec<String> = {
        let mut l: Vec<String> = vec![];
        for r in &mem {
            let a = r["at"].as_str().unwrap_or("").to_string();
            if !l.contains(&a) {
                l.push(a);
            }
        }
        l
    };
    print!("{:<10}", "RSS KiB");
    for l in &labels {
        print!(" {l:>20}");
    }
    println!(" {:>14}", "end / base");
    for role in roles {
        print!("{role:<10}");
        let mut at = std::collections::HashMap::new();
        for l in &labels {
            let v = mem
                .iter()
                .find(|r| r["role"] == role && r["at"].as_str() == Some(l.as_str()))
                .map(kib);
            at.insert(l.clone(), v);
            print!(" {:>20}", v.map_or("—".into(), |v| format!("{v:.0}")));
        }
        // The baseline: after 10 000 rounds; on shorter runs the 50 % sample (the recorder's zstd context
        // and buffers are allocated at its first chunk, after `bus.flush_every` = 1000 rounds).
        let base = at
            .get("after 10 000 rounds")
            .copied()
            .flatten()
            .or_else(|| at.get("50 %").copied().flatten());
        let end = at.get("99 %").copied().flatten();
        match (base, end) {
            (Some(b), Some(e)) => {
                let r = e / b;
                println!(" {r:>14.3}");
                // Growth is more than 10 % and more than 4 MiB: the recorder has shown a one-time step of
                // +2.6 MB at a random point of short runs (a queue's high-water mark while it compresses a
                // chunk under load, seen between 1 % and 50 % as often as after), not growth per round.
                if r > 1.10 && e - b > 4096.0 {
                    println!("FAIL: {role}'s memory grew by {:.1} %", (r - 1.0) * 100.0);
                    ok = false;
                }
            }
            _ => {
                println!(" {:>14}", "—");
                println!("FAIL: no memory samples for {role}");
                ok = false;
            }
        }
    }
    // The Python reader.
    let script = python_reader();
    let py = std::process::Command::new("python3")
        .arg(&script)
        .arg(out.join("run.mcap"))
        .output();
    match py {
        Ok(o) if o.status.success() => {
            let j: serde_json::Value =
                serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
            let n = j["messages"].as_u64();
            let complete = j["complete"].as_bool() == Some(true);
            println!(
                "Python MCAP reader: {} bincode messages, footer read: {complete}",
                n.map_or("?".into(), |n| n.to_string())
            );
            if !complete || n != Some(all) {
                println!("FAIL: the Python reader saw {n:?} messages, ours {all}");
                ok = false;
            }
        }
        Ok(o) => {
            println!(
                "FAIL: the Python reader failed: {}",
                String::from_utf8_lossy(&o.stderr)
                    .lines()
                    .last()
                    .unwrap_or("")
            );
            ok = false;
        }
        Err(e) => {
            println!("FAIL: cannot run python3 ({e}); `pip install mcap`");
            ok = false;
        }
    }
    if ok {
        let _ = std::fs::remove_dir_all(&dir);
        println!("soak: all checks passed");
        Ok(())
    } else {
        Err((
            format!("atp bench soak: checks failed (kept {})", dir.display()),
            1,
        ))
    }
}

/// `tests/read_mcap.py` of the source tree (next to the binary's workspace, or the current directory).
fn python_reader() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/read_mcap.py");
    if here.is_file() {
        here
    } else {
        PathBuf::from("tests/read_mcap.py")
    }
}
