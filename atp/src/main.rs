//! `atp`: the one binary. See README.md for the commands.

mod bench2d;
mod bench_coupled;
mod bench_lammps;
mod components;
mod continuum_run;
mod export;
mod extxyz;
mod kernel;
mod md_run;
mod metrics;
mod metrics2d;
mod plot;
mod roles;
mod runner;
mod scene;
mod soak;
mod table;
mod units;

use schemas::Role;
use std::io::{BufRead, BufReader, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// `println!` that ignores a closed stdout (e.g. `atp summary x | head`) instead of panicking.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

const USAGE: &str = "usage:
  atp run SCENE [--out DIR] [--set key=value ...] [--reference DIR] [--memory]
  atp run --resume DIR [--reference DIR] [--memory] [--no-snapshots]
  atp continuum|md|bridge|record --run-id ID --connect ENDPOINT SCENE [--set key=value ...] [--engine atp|lammps] [--out FILE] [--resume RECORDING [--no-snapshots]]
  atp continuum|md|bridge|record --run-id ID --router ENDPOINT SCENE [...]    (password, if the router asks: ATP_RUN_PASSWORD)
  atp router --listen ENDPOINT [--listen ENDPOINT ...] [--credentials FILE]
  atp replay RECORDING --role continuum|md|bridge [--set key=value ...]
  atp summary RECORDING [--reference DIR]
  atp layout
  atp export RECORDING --to extxyz|vtu|csv [--out DIR]
  atp check SCENE [--set key=value ...]
  atp continuum-run SCENE.toml [--out DIR] [--set key=value ...]
  atp kernel SCENE [--set key=value ...]
  atp bench continuum [PARTICLES] [JITTER]
  atp bench bus [SCENE]
  atp md-run SCENE.toml [--out DIR] [--set key=value ...]
  atp bench md [REPEAT] [ours]
  atp bench thk2d [SCENE] [--out DIR]
  atp bench coupled [SCENE] [fraction=F] [runs=N] [--set key=value ...] [--out DIR]
  atp bench lammps [SCENE] [--set key=value ...]
  atp bench soak [ROUNDS]";

/// A failure: message and exit code (2 = bad input, 1 = the run failed).
struct Fail(String, u8);

fn bad(s: impl Into<String>) -> Fail {
    Fail(s.into(), 2)
}
fn failed(s: impl Into<String>) -> Fail {
    Fail(s.into(), 1)
}

#[derive(Default)]
struct Args {
    positional: Vec<String>,
    sets: Vec<String>,
    out: Option<String>,
    reference: Option<String>,
    run_id: Option<String>,
    connect: Option<String>,
    router: Option<String>,
    listen: Vec<String>,
    credentials: Option<String>,
    role: Option<String>,
    resume: Option<String>,
    to: Option<String>,
    memory: bool,
    no_snapshots: bool,
}

fn parse_args(args: &[String]) -> Result<Args, Fail> {
    let mut a = Args::default();
    let mut it = args.iter();
    while let Some(x) = it.next() {
        let mut val = |name: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| bad(format!("{name} needs a value")))
        };
        match x.as_str() {
            "--set" => a.sets.push(val("--set")?),
            // `--engine X` is `--set md.engine=X` (e.g. `atp md --engine lammps …`).
            "--engine" => a.sets.push(format!("md.engine={}", val("--engine")?)),
            "--out" => a.out = Some(val("--out")?),
            "--reference" => a.reference = Some(val("--reference")?),
            "--run-id" => a.run_id = Some(val("--run-id")?),
            "--connect" => a.connect = Some(val("--connect")?),
            "--router" => a.router = Some(val("--router")?),
            "--listen" => a.listen.push(val("--listen")?),
            "--credentials" => a.credentials = Some(val("--credentials")?),
            "--role" => a.role = Some(val("--role")?),
            "--resume" => a.resume = Some(val("--resume")?),
            "--to" => a.to = Some(val("--to")?),
            "--memory" => a.memory = true,
            "--no-snapshots" => a.no_snapshots = true,
            s if s.starts_with("--") => return Err(bad(format!("unknown option {s}\n{USAGE}"))),
            s => a.positional.push(s.to_string()),
        }
    }
    Ok(a)
}

fn one_positional(a: &Args, what: &str) -> Result<String, Fail> {
    match a.positional.as_slice() {
        [p] => Ok(p.clone()),
        _ => Err(bad(format!("expected exactly one {what}\n{USAGE}"))),
    }
}

fn load_scene(path: &str, sets: &[String]) -> Result<(scene::Scene, String), Fail> {
    let s = scene::load(Path::new(path), sets).map_err(|e| bad(e.0))?;
    let text = scene::to_toml(&s);
    Ok((s, text))
}

/// The LAMMPS-backed engine's setup tried in a child process (`atp lammps-preflight`) before anything is
/// launched or written: a library without C++ exceptions ends the whole process on any LAMMPS error, so
/// only a child can survive it; its LAMMPS message comes back as one line, exit 2.
fn lammps_preflight(sc: &scene::Scene, text: &str) -> Result<(), Fail> {
    if sc.md.as_ref().is_none_or(|m| m.engine != "lammps") {
        return Ok(());
    }
    let exe = std::env::current_exe().map_err(|e| failed(e.to_string()))?;
    let mut child = std::process::Command::new(exe)
        .arg("lammps-preflight")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| failed(format!("cannot start the LAMMPS preflight: {e}")))?;
    if let Some(mut stdin) = child.stdin.take() {
        use std::io::Write;
        let _ = stdin.write_all(text.as_bytes());
    }
    let o = child
        .wait_with_output()
        .map_err(|e| failed(format!("LAMMPS preflight: {e}")))?;
    if o.status.success() {
        return Ok(());
    }
    let err = String::from_utf8_lossy(&o.stderr);
    let line = err
        .lines()
        .find(|l| l.starts_with("ERROR"))
        .map(|l| format!("md.engine = \"lammps\": LAMMPS refused the setup: {l}"))
        .or_else(|| {
            err.lines()
                .find(|l| !l.trim().is_empty())
                .map(|l| l.trim_start_matches("atp lammps-preflight: ").to_string())
        })
        .unwrap_or_else(|| {
            format!(
                "md.engine = \"lammps\": the LAMMPS setup failed ({})",
                o.status
            )
        });
    Err(bad(line))
}

/// `atp lammps-preflight` (internal): builds the scene on stdin's LAMMPS-backed engine and exits.
fn cmd_lammps_preflight() -> Result<(), Fail> {
    use std::io::Read;
    let mut text = String::new();
    std::io::stdin()
        .read_to_string(&mut text)
        .map_err(|e| bad(format!("stdin: {e}")))?;
    let sc = scene::load_str(&text, "<preflight>", &[]).map_err(|e| bad(e.0))?;
    components::lammps::LammpsEngine::new(&sc).map_err(|e| bad(e.0))?;
    Ok(())
}

fn new_run_id() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let h = runner::scene_hash(&format!("{t}-{}", std::process::id()));
    h[..12].to_string()
}

fn write_summary(
    out: &Path,
    reference: Option<&str>,
    steps: u64,
) -> Result<serde_json::Value, Fail> {
    let rec = bus::recorder::read_recording(&out.join("run.mcap")).map_err(failed)?;
    let reference = match reference {
        Some(r) => {
            Some(bus::recorder::read_recording(&Path::new(r).join("run.mcap")).map_err(bad)?)
        }
        None => None,
    };
    let s = metrics::summary(&rec, reference.as_ref(), steps).map_err(failed)?;
    let tmp = out.join("summary.json.tmp");
    std::fs::write(
        &tmp,
        serde_json::to_string_pretty(&s).unwrap_or_default() + "\n",
    )
    .map_err(|e| failed(e.to_string()))?;
    std::fs::rename(&tmp, out.join("summary.json")).map_err(|e| failed(e.to_string()))?;
    Ok(s)
}

struct ChildProc {
    role: Role,
    child: Child,
    /// The child's stdin: the child stops when it closes (this process ended, or asks it to stop).
    pipe: Option<std::process::ChildStdin>,
    tail: Arc<Mutex<Vec<String>>>,
    done: Option<std::process::ExitStatus>,
}

fn spawn_child(
    role: Role,
    run_id: &str,
    ep: &str,
    scene_path: &Path,
    out: &Path,
    resume: Option<&Path>,
) -> Result<ChildProc, Fail> {
    let exe = std::env::current_exe().map_err(|e| failed(e.to_string()))?;
    let mut cmd = Command::new(exe);
    cmd.arg(role.name())
        .args(["--run-id", run_id, "--connect", ep])
        .arg(scene_path);
    if role == Role::Record {
        cmd.arg("--out").arg(out.join("run.mcap"));
    }
    if role == Role::Md {
        cmd.arg("--out").arg(out.join("atoms.xyz"));
    }
    if let Some(r) = resume {
        cmd.arg("--resume").arg(r);
        if no_snapshots() {
            cmd.arg("--no-snapshots");
        }
    }
    let mut child = cmd
        .env("ATP_SUPERVISED", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| failed(format!("cannot start {role}: {e}")))?;
    let tail = Arc::new(Mutex::new(Vec::new()));
    if let Some(err) = child.stderr.take() {
        let tail = tail.clone();
        let log = out.join(format!("{}.log", role.name()));
        std::thread::spawn(move || {
            let mut file = std::fs::File::create(log).ok();
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                if let Some(f) = file.as_mut() {
                    let _ = writeln!(f, "{line}");
                }
                let mut t = tail.lock().unwrap_or_else(|e| e.into_inner());
                t.push(line);
                if t.len() > 5 {
                    t.remove(0);
                }
            }
        });
    }
    Ok(ChildProc {
        role,
        pipe: child.stdin.take(),
        child,
        tail,
        done: None,
    })
}

fn describe_exit(st: std::process::ExitStatus) -> String {
    match st.code() {
        Some(code) => format!("exit code {code}"),
        None => {
            #[cfg(unix)]
            {
                use std::os::unix::process::ExitStatusExt;
                format!("killed by signal {}", st.signal().unwrap_or(0))
            }
            #[cfg(not(unix))]
            {
                "killed".to_string()
            }
        }
    }
}

fn free_port() -> Result<u16, Fail> {
    let l = std::net::TcpListener::bind("127.0.0.1:0")
        .map_err(|e| failed(format!("no free port: {e}")))?;
    l.local_addr()
        .map(|a| a.port())
        .map_err(|e| failed(e.to_string()))
}

/// Progress of `atp run`: on a terminal an `indicatif` bar (steps, rate, ETA, and each role's share of
/// its wall time spent waiting in the bus, from the roles' `diag` messages); otherwise one line per 10 %.
struct Progress {
    total: u64,
    t0: Instant,
    last_pct: u64,
    bar: Option<indicatif::ProgressBar>,
    /// Per role: (Σ wait_s, Σ compute_s) of its diag messages.
    wait: std::collections::BTreeMap<Role, (f64, f64)>,
}

/// A terminal progress bar of `total` steps (also `atp continuum-run`'s); [`progress_rate`] sets its rate.
pub(crate) fn progress_bar(total: u64) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::with_draw_target(
        Some(total),
        indicatif::ProgressDrawTarget::stderr_with_hz(4),
    );
    if let Ok(s) = indicatif::ProgressStyle::with_template(
        "[{bar:30}] {pos}/{len} steps  {prefix}  {elapsed} ETA {eta}  {msg}",
    ) {
        b.set_style(s.progress_chars("=> "));
    }
    b
}

/// Sets the bar's rate, steps per second since `t0`.
pub(crate) fn progress_rate(b: &indicatif::ProgressBar, step: u64, t0: Instant) {
    let el = t0.elapsed().as_secs_f64();
    if el > 0.0 {
        b.set_prefix(format!("{:.0} steps/s", step as f64 / el));
    }
}

impl Progress {
    fn new(total: u64) -> Progress {
        Progress {
            total,
            t0: Instant::now(),
            last_pct: 0,
            bar: std::io::stderr().is_terminal().then(|| progress_bar(total)),
            wait: Default::default(),
        }
    }

    /// A role's diag message: its wait share goes into the bar's message.
    fn diag(&mut self, role: Role, d: &schemas::Diag) {
        let w = self.wait.entry(role).or_default();
        w.0 += d.wait_s;
        w.1 += d.compute_s;
        if let Some(b) = &self.bar {
            let parts: Vec<String> = self
                .wait
                .iter()
                .map(|(r, (w, c))| format!("{r} {:.0} %", 100.0 * w / (w + c).max(1e-300)))
                .collect();
            b.set_message(format!("waiting: {}", parts.join(", ")));
        }
    }

    fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.abandon();
        }
    }

    fn show(&mut self, step: u64) {
        let el = self.t0.elapsed().as_secs_f64();
        let frac = (step as f64 / self.total.max(1) as f64).min(1.0);
        let eta = if step > 0 { el / frac - el } else { f64::NAN };
        if let Some(b) = &self.bar {
            b.set_position(step.min(self.total));
            progress_rate(b, step, self.t0);
        } else {
            let pct = (frac * 10.0) as u64 * 10;
            if pct > self.last_pct {
                self.last_pct = pct;
                eprintln!(
                    "atp run: {step}/{} steps ({pct} %), {el:.1} s, ETA {eta:.1} s",
                    self.total
                );
            }
        }
    }
}

/// Resident memory of the children at a few points of the run (1 %, after 10 000 rounds on long runs,
/// 50 %, 99 %), written to `DIR/memory.json`: a long run's memory must stay flat.
struct MemSamples {
    marks: Vec<(u64, String)>,
    next: usize,
    rows: Vec<serde_json::Value>,
}

/// VmRSS of a process, KiB (None when /proc does not have it).
fn rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
}

impl MemSamples {
    fn new(total: u64) -> MemSamples {
        let mut marks = vec![((total / 100).max(1), "1 %".to_string())];
        if total >= 20_000 {
            marks.push((10_000, "after 10 000 rounds".into()));
        }
        marks.push(((total / 2).max(1), "50 %".into()));
        // Near the end, not at it: at the last step the recorder may already be finishing its file (the
        // last chunk, the summary and indexes), a transient of a few MB that is not growth.
        marks.push((
            (total - total / 100).saturating_sub(1).max(1),
            "99 %".into(),
        ));
        marks.sort_by_key(|m| m.0);
        MemSamples {
            marks,
            next: 0,
            rows: vec![],
        }
    }

    fn sample(&mut self, step: u64, children: &[ChildProc]) {
        while self.next < self.marks.len() && step >= self.marks[self.next].0 {
            let label = &self.marks[self.next].1;
            for c in children.iter().filter(|c| c.done.is_none()) {
                if let Some(k) = rss_kib(c.child.id()) {
                    self.rows.push(serde_json::json!({
                        "at": label, "step": step, "role": c.role.name(), "rss_kib": k
                    }));
                }
            }
            self.next += 1;
        }
    }

    fn write(&self, out: &Path) {
        if !self.rows.is_empty() {
            let _ = std::fs::write(
                out.join("memory.json"),
                serde_json::to_string_pretty(&self.rows).unwrap_or_default(),
            );
        }
    }
}

/// `--no-snapshots` of this `atp run --resume` (passed on to the children).
static NO_SNAPSHOTS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn no_snapshots() -> bool {
    NO_SNAPSHOTS.load(std::sync::atomic::Ordering::Relaxed)
}

fn supervise(
    sc: &scene::Scene,
    out: &Path,
    scene_path: &Path,
    run_id: &str,
    resume: Option<&Path>,
) -> Result<(), Fail> {
    // SIGINT/SIGTERM from now on stop the run cleanly (see `interrupted`).
    let _ = runner::stop_flag();
    // The recorder listens on a Unix socket inside the output directory: unique per run, no port race
    // between concurrent runs. TCP on a free loopback port when the path is too long for a socket.
    let sock = std::fs::canonicalize(out)
        .map_err(|e| failed(e.to_string()))?
        .join("bus.sock");
    let _ = std::fs::remove_file(&sock);
    let ep = match sock.to_str() {
        Some(p) if p.len() < 100 => format!("unixsock-stream/{p}"),
        _ => format!("tcp/127.0.0.1:{}", free_port()?),
    };
    let mut roles = vec![Role::Record];
    roles.extend(sc.roles());
    let mut children = Vec::new();
    for r in roles {
        match spawn_child(r, run_id, &ep, scene_path, out, resume) {
            Ok(c) => children.push(c),
            Err(e) => {
                for c in children.iter_mut() {
                    let _ = c.child.kill();
                }
                return Err(e);
            }
        }
    }
    let clock = if sc.roles().contains(&Role::Continuum) {
        Role::Continuum
    } else {
        Role::Md
    };
    let mut observer =
        bus::zenoh_transport::ZenohTransport::open(&bus::zenoh_transport::ZenohOptions {
            run_id: run_id.into(),
            role: Role::Supervisor,
            listen: vec!["tcp/127.0.0.1:0".into()],
            connect: vec![ep.clone()],
            inputs: Some(
                [Role::Continuum, Role::Md, Role::Bridge]
                    .into_iter()
                    .filter(|r| sc.roles().contains(r))
                    .map(schemas::Topic::Diag)
                    .collect(),
            ),
            outputs: vec![],
            declare_token: false,
            lease: Some(Duration::from_secs_f64(sc.bus.stall_s)),
            via_router: false,
            credentials: None,
        })
        .ok();
    let mut progress = Progress::new(sc.time.steps);
    let mut failure: Option<(Role, String)> = None;
    let stop = runner::stop_flag();
    let mut last_step = 0;
    let mut mem = MemSamples::new(sc.time.steps);
    loop {
        if stop.requested() {
            progress.finish();
            return Err(interrupted(&mut children, out, last_step, sc.time.steps));
        }
        if let Some(o) = observer.as_mut() {
            use bus::Transport;
            while let Ok((t, b)) = o.recv(Duration::from_millis(50)) {
                if let (schemas::Topic::Diag(r), Ok((_, d))) =
                    (t, schemas::decode::<schemas::Diag>(t, run_id, &b))
                {
                    progress.diag(r, &d);
                }
                if t != schemas::Topic::Diag(clock) {
                    continue;
                }
                if let Ok(e) = schemas::peek_envelope(t, &b) {
                    last_step = e.step;
                    progress.show(e.step);
                    mem.sample(e.step, &children);
                }
                if stop.requested() {
                    break;
                }
            }
        } else {
            std::thread::sleep(Duration::from_millis(50));
        }
        for c in children.iter_mut().filter(|c| c.done.is_none()) {
            if let Ok(Some(st)) = c.child.try_wait() {
                c.done = Some(st);
                if !st.success() && failure.is_none() {
                    failure = Some((c.role, describe_exit(st)));
                }
            }
        }
        if failure.is_some() || children.iter().all(|c| c.done.is_some()) {
            break;
        }
    }
    // Blame the role that failed first, not one that stopped because it lost that peer: give the others
    // a moment to exit, then prefer a child killed by a signal, then one whose error is not a lost peer.
    if failure.is_some() {
        let settle = Instant::now() + Duration::from_millis(300);
        while Instant::now() < settle {
            for c in children.iter_mut().filter(|c| c.done.is_none()) {
                if let Ok(Some(st)) = c.child.try_wait() {
                    c.done = Some(st);
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let failed_children: Vec<&ChildProc> = children
            .iter()
            .filter(|c| c.done.is_some_and(|s| !s.success()))
            .collect();
        let lost_peer = |c: &ChildProc| {
            c.tail
                .lock()
                .map(|t| t.iter().any(|l| l.contains("lost peer")))
                .unwrap_or(false)
        };
        let pick = failed_children
            .iter()
            .find(|c| c.done.is_some_and(|s| s.code().is_none()))
            .or_else(|| failed_children.iter().find(|c| !lost_peer(c)))
            .or(failed_children.first());
        if let Some(c) = pick {
            let st = c.done.unwrap_or_default();
            failure = Some((c.role, describe_exit(st)));
        }
    }
    progress.finish();
    mem.write(out);
    if let Some((role, how)) = failure {
        // A stalled peer: every failed child lost the same peer, which is still running.
        let lost: Vec<Option<String>> = children
            .iter()
            .filter(|c| c.done.is_some_and(|s| !s.success()))
            .map(|c| {
                c.tail.lock().ok().and_then(|t| {
                    t.iter().rev().find_map(|l| {
                        l.split("lost peer `")
                            .nth(1)
                            .and_then(|r| r.split('`').next())
                            .map(str::to_string)
                    })
                })
            })
            .collect();
        let stalled = match lost.first() {
            Some(Some(p)) if lost.iter().all(|l| l.as_deref() == Some(p.as_str())) => children
                .iter_mut()
                .filter(|c| c.role.name() == p)
                .find_map(|c| {
                    c.child
                        .try_wait()
                        .ok()
                        .flatten()
                        .is_none()
                        .then_some(c.role)
                }),
            _ => None,
        };
        // A stalled role does not answer any more: no use waiting for it.
        if let Some(c) = stalled.and_then(|r| children.iter_mut().find(|c| c.role == r)) {
            let _ = c.child.kill();
        }
        // The others notice the lost peer and stop (the recorder finishes its file); force after 2 s.
        reap(&mut children, Duration::from_secs(2));
        std::thread::sleep(Duration::from_millis(50));
        let tail = children
            .iter()
            .find(|c| c.role == role)
            .map(|c| c.tail.lock().map(|t| t.join(" | ")).unwrap_or_default())
            .unwrap_or_default();
        let tail = if tail.is_empty() {
            "(no stderr output)".to_string()
        } else {
            tail
        };
        // Every role that failed lost the same peer, and that peer did not fail by itself: it stopped
        // answering (SIGSTOP, a debugger, a hung host) and was killed above.
        if let Some(peer) = stalled {
            return Err(failed(format!(
                "atp run: role `{peer}` stopped answering: no message, not even Zenoh's keep-alive, for bus.stall_s = {} s; the others stopped; `atp run --resume {}` continues the run",
                sc.bus.stall_s,
                out.display()
            )));
        }
        return Err(failed(format!(
            "atp run: role `{role}` failed ({how}); its last stderr lines: {tail}"
        )));
    }
    Ok(())
}

/// The end of a run stopped by SIGINT/SIGTERM: close every child's pipe (they stop within
/// [`bus::STOP_POLL`], the recorder finishing its file), wait up to 1 s, kill what is left; one line
/// naming the signal and how to continue; exit 128 + the signal's number.
fn interrupted(children: &mut [ChildProc], out: &Path, step: u64, steps: u64) -> Fail {
    for c in children.iter_mut() {
        drop(c.pipe.take());
    }
    reap(children, Duration::from_secs(1));
    interrupted_line(out, Some(step), steps)
}

/// Gives the children up to `grace` to exit by themselves, then kills and waits for what is left.
fn reap(children: &mut [ChildProc], grace: Duration) {
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline
        && children
            .iter_mut()
            .any(|c| c.done.is_none() && c.child.try_wait().ok().flatten().is_none())
    {
        std::thread::sleep(Duration::from_millis(10));
    }
    for c in children.iter_mut() {
        if c.child.try_wait().ok().flatten().is_none() {
            let _ = c.child.kill();
        }
        let _ = c.child.wait();
    }
}

fn interrupted_line(out: &Path, step: Option<u64>, steps: u64) -> Fail {
    let stop = runner::stop_flag();
    let code = stop.code.load(std::sync::atomic::Ordering::SeqCst);
    let at = step.map_or(String::new(), |s| format!(" near step {s} of {steps}"));
    Fail(
        format!(
            "atp run: interrupted by {}{at}; the recording is finished up to there: `atp run --resume {}` continues the run",
            stop.reason(),
            out.display()
        ),
        (128 + code.min(127)) as u8,
    )
}

fn cmd_run(a: &Args) -> Result<(), Fail> {
    if let Some(r) = &a.reference {
        if !Path::new(r).join("run.mcap").is_file() {
            return Err(bad(format!(
                "--reference {r}: no run.mcap there (run the reference scene first)"
            )));
        }
    }
    let t0 = Instant::now();
    let (sc, out) = if let Some(dir) = &a.resume {
        resume_run(a, Path::new(dir))?
    } else {
        let path = one_positional(a, "SCENE")?;
        // A continuum-only body or an MD-only system runs without the bus (`atp continuum-run`,
        // `atp md-run`).
        if let Ok(t) = std::fs::read_to_string(&path) {
            match scene::parse_table(&t, &path).map(|t| scene::kind(&t)) {
                Ok(scene::SceneKind::ContinuumOnly) => {
                    return continuum_run::cli(&[path], a.out.as_deref(), &a.sets)
                        .map_err(|e| Fail(e.0, e.1))
                }
                Ok(scene::SceneKind::MdOnly) => {
                    return md_run::run_with_sets(&[path], a.out.as_deref(), &a.sets)
                        .map_err(|(m, c)| Fail(m, c))
                }
                _ => {}
            }
        }
        let (sc, text) = load_scene(&path, &a.sets)?;
        lammps_preflight(&sc, &text)?;
        let out = PathBuf::from(a.out.clone().unwrap_or_else(|| "out".into()));
        std::fs::create_dir_all(&out).map_err(|e| bad(format!("--out {}: {e}", out.display())))?;
        let _ = std::fs::remove_file(out.join("summary.json"));
        let scene_path = out.join("scene.toml");
        std::fs::write(&scene_path, &text).map_err(|e| failed(e.to_string()))?;
        let run_id = new_run_id();
        if a.memory {
            let _ = runner::stop_flag();
            runner::run_in_memory(&sc, &text, &run_id, &out.join("run.mcap"), None).map_err(
                |e| {
                    if runner::stop_flag().requested() {
                        interrupted_line(&out, None, sc.time.steps)
                    } else {
                        failed(e)
                    }
                },
            )?;
        } else {
            supervise(&sc, &out, &scene_path, &run_id, None)?;
        }
        (sc, out)
    };
    let s = write_summary(&out, a.reference.as_deref(), sc.time.steps)?;
    let m = &s["metrics"];
    let mut line = format!(
        "atp run: {} steps in {:.2} s, bus {:.1} µs/round",
        s["steps"],
        t0.elapsed().as_secs_f64(),
        s["bus_s_per_round"].as_f64().unwrap_or(f64::NAN) * 1e6,
    );
    for (key, what) in [
        ("reflected_energy_fraction", "reflected energy fraction"),
        ("md_displacement_rel_l2", "md displacement rel L2"),
        ("md_energy_left_fraction", "energy left in Ω_md"),
        ("spurious_energy_fraction", "spurious energy fraction"),
        ("spurious_kinetic_fraction", "spurious kinetic fraction"),
        ("ghost_force_rel_accel", "ghost-force rel accel"),
        ("thermal_ledger_rel_error", "thermal ledger rel error"),
    ] {
        if let Some(e) = m.get(key).and_then(|v| v.as_f64()) {
            line += &format!(", {what} {e:.3e}");
        }
    }
    out!("{line}; wrote {}", out.join("summary.json").display());
    Ok(())
}

/// An interrupted run found by [`interrupted_recording`].
struct Interrupted {
    /// The recording it was read from.
    path: PathBuf,
    run_id: String,
    /// The scene attachment's text and the scene.
    text: String,
    scene: scene::Scene,
    resume: runner::Resume,
}

/// The interrupted recording of `dir` to resume from: `run.mcap`, or `run.interrupted.mcap` left by an
/// earlier resume that was itself interrupted, whichever reaches further.
fn interrupted_recording(dir: &Path) -> Result<Interrupted, Fail> {
    let mut best: Option<Interrupted> = None;
    let mut first_err = None;
    for name in ["run.mcap", "run.interrupted.mcap"] {
        let path = dir.join(name);
        if !path.is_file() {
            continue;
        }
        let got = (|| {
            let rec = bus::recorder::read_recording(&path)?;
            let text = rec.scene().ok_or_else(|| {
                format!("{}: the recording has no scene attachment", path.display())
            })?;
            let run_id = rec
                .run_id()
                .ok_or_else(|| format!("{}: the recording has no run id", path.display()))?
                .to_string();
            let scene = scene::load_attachment(
                &text,
                &format!("{} (scene attachment)", path.display()),
                &[],
            )
            .map_err(|e| e.0)?;
            let resume = runner::Resume::new(&scene, rec.messages)
                .map_err(|e| format!("{}: {e}", path.display()))?;
            Ok::<_, String>(Interrupted {
                path: path.clone(),
                run_id,
                text,
                scene,
                resume,
            })
        })();
        match got {
            Ok(i) => {
                if best
                    .as_ref()
                    .is_none_or(|b| i.resume.at.step > b.resume.at.step)
                {
                    best = Some(i);
                }
            }
            // A finished run.mcap is never overwritten, whatever an older interrupted file says.
            Err(e) if name == "run.mcap" && e.contains("finished run") => return Err(bad(e)),
            Err(e) => first_err = first_err.or(Some(e)),
        }
    }
    best.ok_or_else(|| {
        bad(first_err.unwrap_or_else(|| {
            format!(
                "--resume {}: no run.mcap there (nothing to resume)",
                dir.display()
            )
        }))
    })
}

/// `atp run --resume DIR`: continues the run recorded in DIR (same scene, same run id) from the last
/// step its recording holds completely. The interrupted recording is kept as `run.interrupted.mcap`;
/// the new `run.mcap` holds the whole run, byte for byte the messages of an uninterrupted one.
fn resume_run(a: &Args, dir: &Path) -> Result<(scene::Scene, PathBuf), Fail> {
    if !a.positional.is_empty() || !a.sets.is_empty() || a.out.is_some() {
        return Err(bad(
            "--resume DIR continues the scene recorded in DIR: give no SCENE, --set or --out",
        ));
    }
    let Interrupted {
        path: src,
        run_id,
        text,
        scene: sc,
        mut resume,
    } = interrupted_recording(dir)?;
    resume.snapshots = !a.no_snapshots;
    NO_SNAPSHOTS.store(a.no_snapshots, std::sync::atomic::Ordering::Relaxed);
    let kept = dir.join("run.interrupted.mcap");
    if src != kept {
        std::fs::rename(&src, &kept).map_err(|e| failed(format!("{}: {e}", src.display())))?;
    }
    let _ = std::fs::remove_file(dir.join("summary.json"));
    let scene_path = dir.join("scene.toml");
    std::fs::write(&scene_path, &text).map_err(|e| failed(e.to_string()))?;
    eprintln!(
        "atp run: resuming run {run_id} after step {} of {} (from {})",
        resume.at.step,
        sc.time.steps,
        kept.display()
    );
    if a.memory {
        runner::run_in_memory(&sc, &text, &run_id, &dir.join("run.mcap"), Some(&resume))
            .map_err(failed)?;
    } else {
        drop(resume);
        supervise(&sc, dir, &scene_path, &run_id, Some(&kept))?;
    }
    Ok((sc, dir.to_path_buf()))
}

fn cmd_role(role: Role, a: &Args) -> Result<(), Fail> {
    // SIGINT/SIGTERM, or (under `atp run`) the supervisor's pipe closing, stop this role's loop.
    let _ = runner::stop_flag();
    runner::watch_supervisor();
    let path = one_positional(a, "SCENE")?;
    let run_id = a
        .run_id
        .clone()
        .ok_or_else(|| bad(format!("atp {role}: --run-id is required")))?;
    let (ep, via_router) = match (&a.connect, &a.router) {
        (Some(c), None) => (c.clone(), false),
        (None, Some(r)) => (r.clone(), true),
        (Some(_), Some(_)) => {
            return Err(bad(format!(
                "atp {role}: give --connect (the loopback mesh) or --router, not both"
            )))
        }
        (None, None) => {
            return Err(bad(format!(
                "atp {role}: --connect or --router is required"
            )))
        }
    };
    let (sc, text) = load_scene(&path, &a.sets)?;
    // --out: the recorder's file, the md role's trajectory (`output.atoms_every`).
    let default_out = if role == Role::Md {
        "atoms.xyz"
    } else {
        "run.mcap"
    };
    let out = PathBuf::from(a.out.clone().unwrap_or_else(|| default_out.into()));
    let resume = match &a.resume {
        None => None,
        Some(f) => {
            let rec = bus::recorder::read_recording(Path::new(f)).map_err(bad)?;
            if rec.run_id() != Some(run_id.as_str()) {
                return Err(bad(format!(
                    "--resume {f}: that recording is of run {}, not {run_id}",
                    rec.run_id().unwrap_or("(none)")
                )));
            }
            let mut r = runner::Resume::new(&sc, rec.messages).map_err(bad)?;
            r.snapshots = !a.no_snapshots;
            Some(r)
        }
    };
    runner::run_role(
        &sc,
        &text,
        role,
        &run_id,
        &ep,
        via_router,
        &out,
        resume.as_ref(),
    )
    .map_err(failed)?;
    Ok(())
}

/// `atp router`: a Zenoh router in this process until SIGINT/SIGTERM. With `--credentials FILE`
/// (`run-id:password` lines) every session must authenticate as one of those runs and may use only its
/// own run's keys (`bus::zenoh_transport::open_router`).
fn cmd_router(a: &Args) -> Result<(), Fail> {
    if !a.positional.is_empty() {
        return Err(bad(format!(
            "atp router takes no positional argument (got {:?})\n{USAGE}",
            a.positional[0]
        )));
    }
    if a.listen.is_empty() {
        return Err(bad(
            "atp router: --listen ENDPOINT is required (e.g. tcp/127.0.0.1:7447)",
        ));
    }
    let stop = runner::stop_flag();
    let creds = a.credentials.as_ref().map(PathBuf::from);
    if let Some(c) = &creds {
        let text = std::fs::read_to_string(c)
            .map_err(|e| bad(format!("atp router: --credentials {}: {e}", c.display())))?;
        bus::zenoh_transport::run_users(&text)
            .map_err(|e| bad(format!("atp router: --credentials {}: {e}", c.display())))?;
    }
    let _session =
        bus::zenoh_transport::open_router(&a.listen, creds.as_deref()).map_err(failed)?;
    eprintln!(
        "atp router: listening on {}{}",
        a.listen.join(", "),
        if creds.is_some() {
            " (access control: each run its own keys)"
        } else {
            ""
        }
    );
    while !stop.requested() {
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(())
}

fn cmd_replay(a: &Args) -> Result<(), Fail> {
    let path = one_positional(a, "RECORDING")?;
    let role_name = a
        .role
        .clone()
        .ok_or_else(|| bad("atp replay: --role is required"))?;
    let role = Role::from_name(&role_name)
        .filter(|r| matches!(r, Role::Continuum | Role::Md | Role::Bridge))
        .ok_or_else(|| {
            bad(format!(
                "--role {role_name}: expected continuum, md or bridge"
            ))
        })?;
    let rec = bus::recorder::read_recording(Path::new(&path)).map_err(bad)?;
    if let Some(why) = &rec.truncated {
        eprintln!("atp replay: warning: {path} is cut short ({why}); comparing the messages before the cut");
    }
    let text = rec
        .scene()
        .ok_or_else(|| bad(format!("{path}: the recording has no scene attachment")))?;
    let run_id = rec
        .run_id()
        .ok_or_else(|| bad(format!("{path}: the recording has no run id")))?
        .to_string();
    // `--set` replays a role under a changed scene: a what-if that must report `differs`.
    let sc = scene::load_attachment(&text, &format!("{path} (scene attachment)"), &a.sets)
        .map_err(|e| bad(e.0))?;
    if !sc.roles().contains(&role) {
        return Err(bad(format!(
            "--role {role}: this recording's scene has no {role}"
        )));
    }
    let mut p = roles::participant(&sc, role, &run_id).map_err(|e| bad(e.0))?;
    match bus::replay::replay(p.as_mut(), &rec.messages, rec.truncated.is_some()).map_err(failed)? {
        bus::replay::ReplayOutcome::Identical { compared } => {
            out!("identical ({compared} messages of {role})");
            Ok(())
        }
        bus::replay::ReplayOutcome::Differs {
            topic,
            step,
            offset,
            detail,
        } => Err(failed(format!(
            "differs: topic {topic}, step {step}, byte offset {offset} ({detail})"
        ))),
    }
}

/// `atp check SCENE`: the resolved scene (every key, its value, unit, and whether it is the default) and
/// the components it composes, or one line naming what is wrong (exit 2).
fn cmd_check(a: &Args) -> Result<(), Fail> {
    let path = one_positional(a, "SCENE")?;
    let text = std::fs::read_to_string(&path).map_err(|e| bad(format!("{path}: {e}")))?;
    let table = scene::parse_table(&text, &path).map_err(|e| bad(e.0))?;
    match scene::kind(&table) {
        scene::SceneKind::ContinuumOnly => {
            let (resolved, defaults) =
                continuum_run::resolved(&path, &a.sets).map_err(|e| Fail(e.0, e.1))?;
            let material =
                continuum_run::describe_material(&path, &a.sets).map_err(|e| Fail(e.0, e.1))?;
            return check_solo(
                &path,
                "continuum",
                &resolved,
                &defaults,
                continuum_run::KEY_DOCS,
                &material,
            );
        }
        scene::SceneKind::MdOnly => {
            let (resolved, defaults) =
                md_run::resolved(&path, &a.sets).map_err(|(m, c)| Fail(m, c))?;
            return check_solo(&path, "md", &resolved, &defaults, md_run::KEY_DOCS, &[]);
        }
        scene::SceneKind::Roles => {}
    }
    let sc = scene::load_str(&text, &path, &a.sets).map_err(|e| bad(e.0))?;
    lammps_preflight(&sc, &scene::to_toml(&sc))?;
    let resolved: toml::Table = scene::to_toml(&sc)
        .parse()
        .map_err(|e| failed(format!("{e}")))?;
    let defaults: toml::Table = scene::to_toml(&scene::Scene {
        md: Some(Default::default()),
        continuum: Some(Default::default()),
        ..Default::default()
    })
    .parse()
    .map_err(|e| failed(format!("{e}")))?;
    out!("{path}: scene resolved");
    for line in components::describe(&sc).map_err(|e| bad(e.0))? {
        out!("{line}");
    }
    // Keys the scene's components do not read are listed too, marked `(unused)`.
    let listing = scene::keys::listing(&resolved, &defaults, scene::keys::KEY_DOCS, &|k| {
        components::unused(&sc, k)
    })
    .map_err(failed)?;
    out!("\n{listing}");
    Ok(())
}

/// `atp check` of a continuum-only or MD-only scene: what it composes (from its resolved keys; `extra`:
/// lines computed from them, printed after the component line — the Cauchy–Born constants of a
/// continuum `cauchy_born` material), then every key.
fn check_solo(
    path: &str,
    what: &str,
    resolved: &toml::Table,
    defaults: &toml::Table,
    docs: &[(&str, &str, &str)],
    extra: &[String],
) -> Result<(), Fail> {
    let get = |k: &str| -> String {
        let mut v = Some(toml::Value::Table(resolved.clone()));
        for p in k.split('.') {
            v = v.and_then(|x| x.get(p).cloned());
        }
        match v {
            Some(toml::Value::String(s)) => s,
            Some(x) => x.to_string(),
            None => "—".into(),
        }
    };
    out!("{path}: scene resolved");
    if what == "continuum" {
        out!("roles: continuum alone (one process, no bus: `atp continuum-run`)");
        let essential: Vec<String> = resolved
            .get("continuum")
            .and_then(|c| c.get("essential"))
            .and_then(|e| e.as_array())
            .map(|a| {
                a.iter()
                    .map(|b| {
                        format!(
                            "{} ({})",
                            b.get("name").and_then(|x| x.as_str()).unwrap_or("?"),
                            b.get("kind").and_then(|x| x.as_str()).unwrap_or("?")
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        out!(
            "continuum: model {}, material {} (eos {}), quadrature {}, particle spacing {} m (support × {}), {} refine zone(s), viscosity {}, boundary method {}",
            get("continuum.model"),
            get("continuum.material.kind"),
            get("continuum.material.eos"),
            get("continuum.quadrature.kind"),
            get("continuum.particles.spacing"),
            get("continuum.particles.support_factor"),
            resolved
                .get("continuum")
                .and_then(|c| c.get("particles"))
                .and_then(|p| p.get("refine"))
                .and_then(|r| r.as_array())
                .map_or(0, |r| r.len()),
            get("continuum.viscosity.enabled"),
            get("continuum.boundary_method")
        );
        for line in extra {
            out!("{line}");
        }
        out!(
            "essential boundaries: {}",
            if essential.is_empty() {
                "none".into()
            } else {
                essential.join(", ")
            }
        );
        out!(
            "time: dt {} (safety {}), t_end {} s, steps {}; ASB criterion ε_p ≥ {} and T ≥ {} K",
            get("time.dt"),
            get("time.safety"),
            get("time.t_end"),
            get("time.steps"),
            get("asb.eps_c"),
            get("asb.t_c")
        );
    } else {
        out!("roles: md alone (one process, no bus: `atp md-run`)");
        out!(
            "md: engine {}, units {}, {} {} scale {} over region {}{}, potential {}{}, δt = {} ({} sub-steps), {} steps, skin {}",
            get("md.engine"),
            get("units"),
            if get("md.data_file").is_empty() { "lattice" } else { "data file" },
            get("md.lattice.style"),
            get("md.lattice.scale"),
            get("md.region"),
            if get("md.data_file").is_empty() { String::new() } else { format!(" ({})", get("md.data_file")) },
            get("md.potential.style"),
            if get("md.potential.file").is_empty() { String::new() } else { format!(" ({})", get("md.potential.file")) },
            get("time.dt"),
            get("md.n_sub"),
            get("time.steps"),
            get("md.skin")
        );
    }
    let listing = scene::keys::listing(resolved, defaults, docs, &|_| false).map_err(failed)?;
    out!("\n{listing}");
    Ok(())
}

fn cmd_summary(a: &Args) -> Result<(), Fail> {
    let path = one_positional(a, "RECORDING")?;
    let rec = bus::recorder::read_recording(Path::new(&path)).map_err(bad)?;
    let reference = match &a.reference {
        Some(r) => {
            Some(bus::recorder::read_recording(&Path::new(r).join("run.mcap")).map_err(bad)?)
        }
        None => None,
    };
    let s = metrics::summary(&rec, reference.as_ref(), u64::MAX >> 1).map_err(failed)?;
    out!("{}", serde_json::to_string_pretty(&s).unwrap_or_default());
    Ok(())
}

fn cmd_export(a: &Args) -> Result<(), Fail> {
    let path = one_positional(a, "RECORDING")?;
    let to =
        a.to.as_deref()
            .ok_or_else(|| bad("atp export: --to extxyz|vtu|csv is required"))?;
    let out = match &a.out {
        Some(o) => PathBuf::from(o),
        None => Path::new(&path)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default(),
    };
    let what = export::export(Path::new(&path), to, &out).map_err(|(m, c)| Fail(m, c))?;
    out!("atp export: {what}");
    Ok(())
}

fn cmd_bench(a: &Args) -> Result<(), Fail> {
    match a.positional.first().map(|s| s.as_str()) {
        Some("bus") => {}
        Some("continuum") => {
            return continuum_run::bench_cli(&a.positional[1..]).map_err(|e| Fail(e.0, e.1))
        }
        Some("md") => return md_run::bench(&a.positional[1..]).map_err(|(m, c)| Fail(m, c)),
        Some("thk2d") => {
            let out = a.out.as_deref().map(Path::new);
            return bench2d::cli(&a.positional[1..], out).map_err(|(m, c)| Fail(m, c));
        }
        Some("coupled") => {
            return bench_coupled::cli(&a.positional[1..], &a.sets, a.out.as_deref())
                .map_err(|(m, c)| Fail(m, c))
        }
        Some("soak") => return soak::cli(&a.positional[1..]).map_err(|(m, c)| Fail(m, c)),
        Some("lammps") => {
            return bench_lammps::cli(&a.positional[1..], &a.sets).map_err(|(m, c)| Fail(m, c))
        }
        _ => {
            return Err(bad(format!(
                "atp bench: expected `bus`, `md`, `continuum`, `thk2d`, `coupled`, `lammps` or `soak`\n{USAGE}"
            )))
        }
    }
    let scene_path = a
        .positional
        .get(1)
        .cloned()
        .unwrap_or_else(|| "scenes/chain1d.toml".into());
    let (sc, text) = load_scene(&scene_path, &a.sets)?;
    let dir = std::env::temp_dir().join(format!("atp-bench-{}", new_run_id()));
    std::fs::create_dir_all(&dir).map_err(|e| failed(e.to_string()))?;
    out!(
        "atp bench bus: {scene_path}, {} lock-step rounds per run, 3 runs per transport",
        sc.time.steps
    );
    out!(
        "{:<28} {:>22} {:>16}",
        "transport",
        "bus µs/round (median)",
        "run wall s"
    );
    for (name, memory) in [
        ("zenoh peers, loopback", false),
        ("in-memory channels", true),
    ] {
        let mut per_round = Vec::new();
        let mut walls = Vec::new();
        for _ in 0..3 {
            let out = dir.join(if memory { "memory" } else { "zenoh" });
            std::fs::create_dir_all(&out).map_err(|e| failed(e.to_string()))?;
            let sp = out.join("scene.toml");
            std::fs::write(&sp, &text).map_err(|e| failed(e.to_string()))?;
            let t0 = Instant::now();
            let id = new_run_id();
            if memory {
                runner::run_in_memory(&sc, &text, &id, &out.join("run.mcap"), None)
                    .map_err(failed)?;
            } else {
                supervise(&sc, &out, &sp, &id, None)?;
            }
            walls.push(t0.elapsed().as_secs_f64());
            let s = write_summary(&out, None, sc.time.steps)?;
            per_round.push(s["bus_s_per_round"].as_f64().unwrap_or(f64::NAN));
        }
        per_round.sort_by(|a, b| a.total_cmp(b));
        walls.sort_by(|a, b| a.total_cmp(b));
        out!(
            "{:<28} {:>22.1} {:>16.3}",
            name,
            per_round[1] * 1e6,
            walls[1]
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(cmd) = args.first() else {
        eprintln!("{USAGE}");
        return ExitCode::from(2);
    };
    let result = parse_args(&args[1..]).and_then(|a| match cmd.as_str() {
        "run" => cmd_run(&a),
        "check" => cmd_check(&a),
        "replay" => cmd_replay(&a),
        "summary" => cmd_summary(&a),
        "export" => cmd_export(&a),
        "layout" => schemas::layout::layout_json()
            .map(|j| {
                use std::io::Write as _;
                let _ = write!(std::io::stdout(), "{j}");
            })
            .map_err(failed),
        "bench" => cmd_bench(&a),
        "router" => cmd_router(&a),
        "continuum-run" => {
            continuum_run::cli(&a.positional, a.out.as_deref(), &a.sets).map_err(|e| Fail(e.0, e.1))
        }
        "kernel" => kernel::cli(&a.positional, &a.sets).map_err(|(m, c)| Fail(m, c)),
        "lammps-preflight" => cmd_lammps_preflight(),
        "md-run" => md_run::run_with_sets(&a.positional, a.out.as_deref(), &a.sets)
            .map_err(|(m, c)| Fail(m, c)),
        "-h" | "--help" | "help" => {
            out!("{USAGE}");
            Ok(())
        }
        other => match Role::from_name(other).filter(|r| *r != Role::Supervisor) {
            Some(r) => cmd_role(r, &a),
            None => Err(bad(format!("unknown command `{other}`\n{USAGE}"))),
        },
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Fail(m, code)) => {
            eprintln!(
                "{}",
                if m.starts_with("atp") {
                    m
                } else {
                    format!("atp {cmd}: {m}")
                }
            );
            ExitCode::from(code)
        }
    }
}
