//! A crashed participant fails the run fast and leaves a readable recording: SIGKILL the md child of a
//! Zenoh run midway, the supervisor exits non-zero naming `md`, writes no summary, and the recording is
//! read alike by the Rust reader and by the official (Python) MCAP reader. `atp run --resume` then
//! finishes the run, with the bytes of an uninterrupted run.

use atp_tests::{atp_cmd, children_of, cmdline, fixture, recording, scene, summary, TempDir};
use schemas::Topic;
use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills the supervisor if the test bails out early.
struct Guard(Child);
impl Drop for Guard {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

fn find_md_child(supervisor: u32) -> Option<u32> {
    children_of(supervisor)
        .into_iter()
        .find(|&p| cmdline(p).windows(4).any(|w| w == b"\0md\0"))
}

fn mcap_count_python(path: &std::path::Path) -> Option<serde_json::Value> {
    let has_mcap = Command::new("python3")
        .args(["-c", "import mcap"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !has_mcap {
        if std::env::var("ATP_CI").as_deref() == Ok("1") {
            panic!(
                "ATP_CI=1 but `python3 -c 'import mcap'` fails: install it with `pip install mcap`"
            );
        }
        eprintln!("SKIP the Python half of the kill test: `python3 -c 'import mcap'` fails (pip install mcap)");
        return None;
    }
    let o = Command::new("python3")
        .arg(fixture("read_mcap.py"))
        .arg(path)
        .output()
        .expect("run python3 read_mcap.py");
    assert!(
        o.status.success(),
        "read_mcap.py {} failed: {}{}",
        path.display(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    Some(serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "read_mcap.py output: {e}: {}",
            String::from_utf8_lossy(&o.stdout)
        )
    }))
}

// t_c = 100 bounds the THK history: with t_c = 0 (whole run) building the 4000-step kernel alone takes
// tens of seconds in each process before the first step.
const SETS: [&str; 6] = [
    "--set",
    "time.steps=4000",
    "--set",
    "bus.flush_every=5",
    "--set",
    "boundary.t_c=100",
];

#[test]
fn sigkill_of_md_fails_the_run_naming_md_and_leaves_a_readable_recording() {
    let dir = TempDir::new("kill-md");
    let mcap = dir.join("run.mcap");
    let mut cmd = atp_cmd([
        "run".as_ref(),
        scene("chain1d.toml").as_os_str(),
        "--out".as_ref(),
        dir.path().as_os_str(),
    ]);
    cmd.args(SETS)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut sup = Guard(cmd.spawn().expect("start atp run"));
    let pid = sup.0.id();
    let mut stderr_pipe = sup.0.stderr.take().expect("stderr");
    let stderr = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr_pipe.read_to_string(&mut s);
        s
    });

    // Wait for the run to be well under way: the recording has flushed a few chunks.
    let t0 = Instant::now();
    loop {
        let len = std::fs::metadata(&mcap).map(|m| m.len()).unwrap_or(0);
        if len > 16 * 1024 && t0.elapsed() > Duration::from_secs(1) {
            break;
        }
        assert!(
            sup.0.try_wait().expect("try_wait").is_none(),
            "atp run ended before the kill: {}",
            stderr.join().unwrap_or_default()
        );
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "run.mcap stayed at {len} bytes for 20 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let md = find_md_child(pid).unwrap_or_else(|| {
        panic!(
            "no child of {pid} runs `atp md`: children {:?}",
            children_of(pid)
        )
    });
    let k = Command::new("kill")
        .args(["-9", &md.to_string()])
        .status()
        .expect("run kill");
    assert!(k.success(), "kill -9 {md} failed");
    let killed_at = Instant::now();

    let status = loop {
        if let Some(st) = sup.0.try_wait().expect("try_wait") {
            break st;
        }
        assert!(
            killed_at.elapsed() < Duration::from_secs(5),
            "atp run still running 5 s after md was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let took = killed_at.elapsed();
    let err = stderr.join().unwrap_or_default();
    eprintln!(
        "supervisor exited {status} {:.2} s after the kill",
        took.as_secs_f64()
    );
    assert!(
        !status.success(),
        "atp run exited 0 after md was killed; stderr: {err}"
    );
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains("role `md` failed"),
        "the last stderr line should name md as the failing role: {last:?}\nfull: {err}"
    );
    assert!(
        !dir.join("summary.json").exists(),
        "a failed run must not write summary.json"
    );

    // Nothing left running under the supervisor.
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        !std::path::Path::new(&format!("/proc/{md}/cmdline")).exists() || cmdline(md).is_empty(),
        "md {md} still alive"
    );

    // The recorder finished the file on the lost peer: the Rust reader reads it whole.
    let rec = recording(&mcap);
    let rust_md_out = rec
        .messages
        .iter()
        .filter(|m| m.topic == Topic::MdOut)
        .count();
    assert!(rust_md_out >= 1, "the recording has no md_out");
    assert!(
        rust_md_out < 4000,
        "the run finished ({rust_md_out} md_out) before md was killed"
    );
    let run = rec.run_id().expect("run id").to_string();
    for m in &rec.messages {
        let e = schemas::peek_envelope(m.topic, &m.bytes).expect("envelope");
        assert_eq!(e.run_id, run, "message on {} of another run", m.topic);
    }

    if let Some(py) = mcap_count_python(&mcap) {
        eprintln!("read_mcap.py: {py}");
        let py_md_out = py["md_out"].as_u64().expect("md_out count") as usize;
        assert!(
            py_md_out >= 1,
            "the Python MCAP reader found no md_out: {py}"
        );
        assert_eq!(
            py_md_out, rust_md_out,
            "Python MCAP reader and bus::recorder::read_recording disagree: {py}"
        );
        assert_eq!(
            py["messages"].as_u64(),
            Some(rec.messages.len() as u64),
            "message counts disagree: {py}"
        );
    }

    // Resume the killed run over Zenoh processes: same bytes and metrics as an uninterrupted run.
    let s_whole = atp_tests::assert_resume_identical(dir.path(), &SETS);
    assert_eq!(summary(dir.path())["metrics"], s_whole["metrics"]);
}
