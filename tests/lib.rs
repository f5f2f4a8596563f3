//! Cross-process tests of the `atp` binary (`tests/tests/*.rs`) and their helpers.
//!
//! The tests drive the release binary as a user would. Build it first:
//! `cargo build --release --bin atp` (or point `ATP_BIN` at another build).

use schemas::{MdOut, Topic};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root (the parent of this crate).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".."))
}

/// The `atp` binary under test: `$ATP_BIN`, else `<workspace>/target/release/atp`.
pub fn atp_bin() -> PathBuf {
    let p = match std::env::var_os("ATP_BIN") {
        Some(p) => PathBuf::from(p),
        None => std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| workspace_root().join("target"))
            .join("release")
            .join("atp"),
    };
    assert!(
        p.is_file(),
        "atp binary not found at {}: run `cargo build --release --bin atp` first (or set ATP_BIN)",
        p.display()
    );
    p
}

/// A scene file of the repository, `scenes/<name>`.
pub fn scene(name: &str) -> PathBuf {
    workspace_root().join("scenes").join(name)
}

/// A fixture of this crate, `tests/<rel>`.
pub fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// A fresh directory `<tmp>/atp-tests-<pid>-<name>`, removed on drop (kept, and named on stderr, when the
/// test is failing).
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates (empties) the directory.
    pub fn new(name: &str) -> TempDir {
        let p = std::env::temp_dir().join(format!("atp-tests-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p)
            .unwrap_or_else(|e| panic!("cannot create {}: {e}", p.display()));
        TempDir(p)
    }
    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }
    /// A path inside it.
    pub fn join(&self, rel: &str) -> PathBuf {
        self.0.join(rel)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("keeping {} for inspection", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A command running the `atp` binary with `args`.
pub fn atp_cmd<I, S>(args: I) -> Command
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    let mut c = Command::new(atp_bin());
    c.args(args).current_dir(workspace_root());
    c
}

/// Runs `atp` with `args` to completion.
pub fn atp<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    let mut c = atp_cmd(args);
    c.output()
        .unwrap_or_else(|e| panic!("cannot start {:?}: {e}", c))
}

/// `atp run SCENE --out OUT [extra...]`, asserting exit 0; returns the parsed `summary.json`.
pub fn run_ok(scene: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args: Vec<std::ffi::OsString> =
        vec!["run".into(), scene.into(), "--out".into(), out.into()];
    args.extend(extra.iter().map(Into::into));
    let o = atp(&args);
    assert!(
        o.status.success(),
        "atp {args:?} failed ({}):\nstdout: {}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    summary(out)
}

/// `OUT/summary.json`, parsed.
pub fn summary(out: &Path) -> serde_json::Value {
    let p = out.join("summary.json");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A metric from a summary, as f64 (panics naming it when missing).
pub fn metric(s: &serde_json::Value, name: &str) -> f64 {
    s["metrics"][name]
        .as_f64()
        .unwrap_or_else(|| panic!("summary has no numeric metrics.{name}: {s}"))
}

/// Reads a recording (panics with the reader's message).
pub fn recording(path: &Path) -> bus::recorder::Recording {
    bus::recorder::read_recording(path).unwrap_or_else(|e| panic!("{e}"))
}

/// The `md_out` bodies of a recording by envelope step, envelope stripped (so independent of the run id).
pub fn md_out_bodies(path: &Path) -> Vec<(u64, MdOut)> {
    let rec = recording(path);
    let run = rec
        .run_id()
        .unwrap_or_else(|| panic!("{}: no run id", path.display()))
        .to_string();
    let mut v: Vec<(u64, MdOut)> = rec
        .messages
        .iter()
        .filter(|m| m.topic == Topic::MdOut)
        .map(|m| {
            let (e, b) =
                schemas::decode::<MdOut>(m.topic, &run, &m.bytes).unwrap_or_else(|e| panic!("{e}"));
            (e.step, b)
        })
        .collect();
    v.sort_by_key(|(s, _)| *s);
    v
}

/// Bytes of every data-topic message of a recording with the envelope stripped, by (topic, step), sorted.
/// Two runs of one scene must agree on these whatever their run ids and transports.
pub fn data_bodies(path: &Path) -> Vec<(Topic, u64, Vec<u8>)> {
    let rec = recording(path);
    let mut v: Vec<(Topic, u64, Vec<u8>)> = rec
        .messages
        .iter()
        .filter(|m| Topic::DATA.contains(&m.topic))
        .map(|m| {
            let e = schemas::peek_envelope(m.topic, &m.bytes).unwrap_or_else(|e| panic!("{e}"));
            let env_len = envelope_len(m.topic, &e);
            (m.topic, e.step, m.bytes[env_len..].to_vec())
        })
        .collect();
    v.sort_by_key(|a| (a.0, a.1));
    v
}

/// Encoded length of an envelope (the body follows it).
fn envelope_len(topic: Topic, e: &schemas::Envelope) -> usize {
    schemas::encode(topic, e, &())
        .map(|b| b.len())
        .unwrap_or_else(|err| panic!("{err}"))
}

/// The command line of process `pid` (NUL-separated; empty once it is gone).
pub fn cmdline(pid: u32) -> Vec<u8> {
    std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default()
}

/// The child processes of `ppid`.
pub fn children_of(ppid: u32) -> Vec<u32> {
    if let Ok(s) = std::fs::read_to_string(format!("/proc/{ppid}/task/{ppid}/children")) {
        let v: Vec<u32> = s
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .collect();
        if !v.is_empty() {
            return v;
        }
    }
    // Without CONFIG_PROC_CHILDREN: every process whose ppid (4th field of stat, after the `(comm)`) is ours.
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
        if rest
            .split_whitespace()
            .nth(1)
            .and_then(|p| p.parse::<u32>().ok())
            == Some(ppid)
        {
            v.push(pid);
        }
    }
    v
}

/// `atp run --resume DIR` (over Zenoh processes) finishes the interrupted chain1d run in `dir` made with
/// `sets`, and its messages are those of an uninterrupted run (in memory, into `dir/uninterrupted`),
/// whose summary is returned.
pub fn assert_resume_identical(dir: &Path, sets: &[&str]) -> serde_json::Value {
    let o = atp(["run", "--resume", &dir.display().to_string()]);
    assert!(
        o.status.success(),
        "atp run --resume failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let whole = dir.join("uninterrupted");
    let mut extra = sets.to_vec();
    extra.push("--memory");
    let s = run_ok(&scene("chain1d.toml"), &whole, &extra);
    assert!(
        data_bodies(&dir.join("run.mcap")) == data_bodies(&whole.join("run.mcap")),
        "the resumed run's messages differ from an uninterrupted run's"
    );
    // The recorder checked every data envelope of the whole resumed run (prefill + live): consecutive.
    let env = recording(&dir.join("run.mcap")).envelopes;
    assert_eq!(
        env.get("anomalies").map(String::as_str),
        Some("0"),
        "the resumed recording's envelope check: {env:?}"
    );
    s
}

/// `atp replay RECORDING --role R` for each of `roles`: exit 0, `identical (…)`, and more than 0 messages
/// compared.
pub fn assert_replays_identical(recording: &Path, roles: &[&str]) {
    for &role in roles {
        let o = atp([
            "replay".as_ref(),
            recording.as_os_str(),
            "--role".as_ref(),
            role.as_ref(),
        ]);
        let (out, err) = (
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr),
        );
        assert!(
            o.status.success(),
            "replay --role {role} of {}: {}\nstdout: {out}\nstderr: {err}",
            recording.display(),
            o.status
        );
        assert!(
            out.starts_with("identical ("),
            "replay --role {role}: expected `identical (...)`, got: {out}{err}"
        );
        assert!(
            !out.contains("(0 messages"),
            "replay --role {role} compared nothing: {out}"
        );
    }
}
