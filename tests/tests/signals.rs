//! Issue 15, signals: SIGTERM or SIGINT to `atp run` stops every role within 1 s, the recorder finishing
//! its file, and the supervisor exits 128 + the signal with one line that says how to continue; SIGKILL of
//! the supervisor stops its children within 2 s (they watch the pipe it holds). Each time `atp run
//! --resume` finishes the run with the bytes of an uninterrupted run. Stalls: a role stopped (SIGSTOP)
//! longer than `bus.stall_s` is reported by name; SIGCONT before that lets the run go on; a long step is
//! not a stall. The times are measured and printed.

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

/// Starts the long chain1d run over Zenoh processes (with `extra` sets), waits until it is well under way
/// (a few chunks recorded, four children), and returns the guard (supervisor + children), the reader of
/// its stderr, and its pid.
fn start(dir: &TempDir, extra: &[&str]) -> (Guard, std::thread::JoinHandle<String>, u32) {
    let mut cmd = atp_cmd([
        "run".as_ref(),
        scene("chain1d.toml").as_os_str(),
        "--out".as_ref(),
        dir.path().as_os_str(),
    ]);
    cmd.args(SETS)
        .args(extra)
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
    let t0 = Instant::now();
    loop {
        let len = std::fs::metadata(dir.join("run.mcap"))
            .map(|m| m.len())
            .unwrap_or(0);
        if len > 16 * 1024 && t0.elapsed() > Duration::from_secs(1) && children_of(pid).len() == 4 {
            break;
        }
        assert!(
            sup.0.try_wait().expect("try_wait").is_none(),
            "atp run ended early"
        );
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the run did not get under way"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    sup.1 = children_of(pid);
    (sup, stderr, pid)
}

/// Sends `signal` to the supervisor of a run under way and returns (seconds until every child had
/// stopped, the supervisor's exit code, its stderr).
fn interrupt(dir: &TempDir, signal: &str) -> (f64, Option<i32>, String) {
    let (mut sup, stderr, pid) = start(dir, &[]);
    let kids = sup.1.clone();
    send(signal, pid);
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
    atp_tests::assert_resume_identical(dir.path(), &SETS);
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

/// The run of [`start`] with `bus.stall_s`, and the pid of its md child.
fn start_with_stall(dir: &TempDir, stall_s: &str) -> (Guard, std::thread::JoinHandle<String>, u32) {
    let stall = format!("bus.stall_s={stall_s}");
    let (sup, stderr, _) = start(dir, &["--set", &stall]);
    let md = sup
        .1
        .iter()
        .copied()
        .find(|&p| atp_tests::cmdline(p).windows(4).any(|w| w == b"\0md\0"))
        .expect("an md child");
    (sup, stderr, md)
}

fn send(sig: &str, pid: u32) {
    let k = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .expect("kill");
    assert!(k.success(), "kill {sig} {pid}");
}

/// A role stopped (SIGSTOP) for longer than `bus.stall_s` is reported by name, the run stops, and the
/// resume finishes it identically.
#[test]
fn a_role_stopped_past_stall_s_is_reported_by_name() {
    let dir = TempDir::new("stall-past");
    let (mut sup, stderr, md) = start_with_stall(&dir, "1");
    send("-STOP", md);
    let sent = Instant::now();
    let status = loop {
        if let Some(st) = sup.0.try_wait().expect("try_wait") {
            break st;
        }
        assert!(
            sent.elapsed() < Duration::from_secs(20),
            "no report 20 s after SIGSTOP"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = sent.elapsed().as_secs_f64();
    let err = stderr.join().unwrap_or_default();
    eprintln!("SIGSTOP of md with bus.stall_s = 1: reported after {took:.2} s");
    assert!(!status.success());
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains("role `md` stopped answering") && last.contains("bus.stall_s = 1"),
        "last line {last:?}"
    );
    std::thread::sleep(Duration::from_millis(200));
    assert!(!alive(md), "the stalled md {md} was left behind");
    resume_is_identical(&dir);
}

/// SIGCONT before `bus.stall_s` lets the run go on: it finishes with an uninterrupted run's bytes.
#[test]
fn a_role_continued_before_stall_s_lets_the_run_go_on() {
    let dir = TempDir::new("stall-before");
    let (mut sup, stderr, md) = start_with_stall(&dir, "4");
    send("-STOP", md);
    std::thread::sleep(Duration::from_millis(1500));
    send("-CONT", md);
    let status = sup.0.wait().expect("wait");
    let err = stderr.join().unwrap_or_default();
    assert!(status.success(), "the run failed after SIGCONT: {err}");
    let whole = dir.join("uninterrupted");
    let mut extra = SETS.to_vec();
    extra.extend(["--set", "bus.stall_s=4", "--memory"]);
    run_ok(&scene("chain1d.toml"), &whole, &extra);
    assert!(
        data_bodies(&dir.join("run.mcap")) == data_bodies(&whole.join("run.mcap")),
        "a paused run's messages differ from an uninterrupted run's"
    );
}

/// A long step is not a stall: the bridge builds a numeric THK kernel that takes longer than
/// `bus.stall_s` (timed here by `atp check` of the same kernel in displacement form, which the scene check
/// builds to test its static gain: the same impulse response), while Zenoh keeps its links alive; the run
/// finishes.
#[test]
fn a_step_longer_than_stall_s_is_not_a_stall() {
    let sets = ["boundary.kernel=numeric", "time.steps=600"];
    let mut check = vec![
        "check".to_string(),
        scene("chain1d.toml").display().to_string(),
    ];
    for s in sets.iter().chain(&["boundary.form=displacement"]) {
        check.push("--set".into());
        check.push(s.to_string());
    }
    let t0 = Instant::now();
    let o = atp(&check);
    let build = t0.elapsed().as_secs_f64();
    assert!(o.status.success());
    let stall = (build / 2.0).max(0.2);
    eprintln!("numeric kernel build {build:.2} s; bus.stall_s = {stall:.2} s");
    let dir = TempDir::new("stall-long-step");
    let stall_set = format!("bus.stall_s={stall}");
    let extra = ["--set", sets[0], "--set", sets[1], "--set", &stall_set];
    run_ok(&scene("chain1d.toml"), dir.path(), &extra);
}
