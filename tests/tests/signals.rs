//! Issue 15, signals: SIGTERM or SIGINT to `atp run` stops every role within 1 s, the recorder finishing
//! its file, and the supervisor exits 128 + the signal with one line that says how to continue; SIGKILL of
//! the supervisor stops its children within 2 s (they watch the pipe it holds). Each time `atp run
//! --resume` finishes the run with the bytes of an uninterrupted run. The times are measured and printed.

use atp_tests::{atp, atp_cmd, children_of, data_bodies, run_ok, scene, TempDir};
use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills the supervisor and its children if the test bails out early.
struct Guard(Child, Vec<u32>);
impl Drop for Guard {
    fn drop(&mut self) {
        for p in &self.1 {
            let _ = Command::new("kill").args(["-9", &p.to_string()]).status();
        }
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Whether process `pid` still runs (not gone, not a zombie).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => {
            let state = stat
                .rsplit_once(')')
                .and_then(|(_, r)| r.split_whitespace().next())
                .unwrap_or("");
            state != "Z" && state != "X"
        }
        Err(_) => false,
    }
}

const SETS: [&str; 6] = [
    "--set",
    "time.steps=4000",
    "--set",
    "bus.flush_every=5",
    "--set",
    "boundary.t_c=100",
];

/// Starts a long chain1d run over Zenoh processes, waits until it is well under way, sends `signal` to
/// the supervisor, and returns (seconds until every child had stopped, the supervisor's exit code, its
/// stderr).
fn interrupt(dir: &TempDir, signal: &str) -> (f64, Option<i32>, String) {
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
    let mut sup = Guard(cmd.spawn().expect("start atp run"), vec![]);
    let pid = sup.0.id();
    let mut pipe = sup.0.stderr.take().expect("stderr");
    let stderr = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = pipe.read_to_string(&mut s);
        s
    });
    let mcap = dir.join("run.mcap");
    let t0 = Instant::now();
    loop {
        let len = std::fs::metadata(&mcap).map(|m| m.len()).unwrap_or(0);
        if len > 16 * 1024 && t0.elapsed() > Duration::from_secs(1) && children_of(pid).len() == 4 {
            break;
        }
        assert!(
            sup.0.try_wait().expect("try_wait").is_none(),
            "atp run ended before the signal"
        );
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the run did not get under way"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let kids = children_of(pid);
    sup.1 = kids.clone();
    let k = Command::new("kill")
        .args([signal, &pid.to_string()])
        .status()
        .expect("run kill");
    assert!(k.success(), "kill {signal} {pid}");
    let sent = Instant::now();
    while kids.iter().any(|&k| alive(k)) {
        assert!(
            sent.elapsed() < Duration::from_secs(10),
            "children {kids:?} still running 10 s after {signal}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let took = sent.elapsed().as_secs_f64();
    let status = loop {
        if let Some(st) = sup.0.try_wait().expect("try_wait") {
            break st;
        }
        assert!(
            sent.elapsed() < Duration::from_secs(10),
            "supervisor still running"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    let err = stderr.join().unwrap_or_default();
    eprintln!(
        "{signal}: every child stopped {:.0} ms after the signal; supervisor {status}",
        took * 1e3
    );
    (took, status.code(), err)
}

/// `atp run --resume DIR` finishes the run; its messages are an uninterrupted run's.
fn resume_is_identical(dir: &TempDir) {
    let o = atp(["run", "--resume", &dir.path().display().to_string()]);
    assert!(
        o.status.success(),
        "atp run --resume failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let whole = dir.join("uninterrupted");
    let mut extra = SETS.to_vec();
    extra.push("--memory");
    run_ok(&scene("chain1d.toml"), &whole, &extra);
    assert!(
        data_bodies(&dir.join("run.mcap")) == data_bodies(&whole.join("run.mcap")),
        "the resumed run's messages differ from an uninterrupted run's"
    );
}

fn graceful(signal: &str, code: i32, name: &str) {
    let dir = TempDir::new(&format!("signal-{name}"));
    let (took, status, err) = interrupt(&dir, signal);
    assert!(
        took <= 1.0,
        "{name}: children took {took:.2} s to stop (> 1 s)"
    );
    assert_eq!(status, Some(code), "{name}: exit code; stderr: {err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains(&format!("interrupted by {name}")) && last.contains("--resume"),
        "{name}: last line {last:?}"
    );
    assert!(
        !dir.join("summary.json").exists(),
        "an interrupted run wrote summary.json"
    );
    resume_is_identical(&dir);
}

#[test]
fn sigterm_stops_every_role_within_1_s_and_resume_is_identical() {
    graceful("-TERM", 143, "SIGTERM");
}

#[test]
fn sigint_stops_every_role_within_1_s_and_resume_is_identical() {
    graceful("-INT", 130, "SIGINT");
}

#[test]
fn sigkill_of_the_supervisor_stops_its_children_within_2_s_and_resume_is_identical() {
    let dir = TempDir::new("signal-kill");
    let (took, status, _) = interrupt(&dir, "-KILL");
    assert_eq!(status, None, "the supervisor was killed by a signal");
    assert!(
        took <= 2.0,
        "children took {took:.2} s to stop after the supervisor died (> 2 s)"
    );
    resume_is_identical(&dir);
}
