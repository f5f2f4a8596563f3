//! Runs participants: one role over Zenoh (a process), or every role in one process over the in-memory
//! transport (tests, benchmarks).

use crate::roles::{participant, role_outputs};
use crate::scene::Scene;
use bus::memory::MemoryBus;
use bus::recorder::{RecordedMessage, Recorder, RecorderConfig};
use bus::resume::{catch_up, prefix, resume_step, ResumePoint, Resumed};
use bus::zenoh_transport::{ZenohOptions, ZenohTransport};
use bus::{run_participant, LoopConfig, LoopStats, Participant, StopFlag};
use schemas::{Role, Topic};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

/// Roles that must be alive before the start: the scene's roles and the recorder.
pub fn all_roles(scene: &Scene) -> Vec<Role> {
    let mut r = scene.roles();
    r.push(Role::Record);
    r
}

fn loop_config(scene: &Scene, run_id: &str) -> LoopConfig {
    LoopConfig {
        run_id: run_id.into(),
        roles: all_roles(scene),
        timeout: Duration::from_secs_f64(scene.bus.timeout_s),
        stop: Some(stop_flag().clone()),
    }
}

/// This process's stop flag: SIGINT and SIGTERM set it (the participant loops then stop within
/// [`bus::STOP_POLL`]; the recorder finishes its file as it is dropped). Registered once.
pub fn stop_flag() -> &'static StopFlag {
    static FLAG: std::sync::OnceLock<StopFlag> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let f = StopFlag::default();
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // Registration fails only for forbidden signals; without it a signal kills as before.
            let _ = signal_hook::flag::register_usize(sig, f.code.clone(), sig as usize);
        }
        f
    })
}

/// For a role process started by `atp run` (`ATP_SUPERVISED=1`, stdin a pipe from the supervisor): stops
/// the process's loops when that pipe closes — the supervisor ended, even by SIGKILL. Roles started by
/// hand are not affected.
pub fn watch_supervisor() {
    if std::env::var_os("ATP_SUPERVISED").is_none() {
        return;
    }
    let flag = stop_flag().clone();
    std::thread::spawn(move || {
        use std::io::Read;
        let mut buf = [0u8; 64];
        let mut stdin = std::io::stdin();
        loop {
            match stdin.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(_) => {}
            }
        }
        flag.request(StopFlag::PARENT_GONE);
    });
}

/// The recorder of a run.
pub fn recorder(
    scene: &Scene,
    scene_text: &str,
    run_id: &str,
    path: &Path,
) -> Result<Recorder, String> {
    let mut metadata = BTreeMap::new();
    metadata.insert("scene_hash".into(), scene_hash(scene_text));
    Recorder::create(RecorderConfig {
        path: path.to_path_buf(),
        run_id: run_id.into(),
        roles: scene.roles(),
        scene: scene_text.into(),
        clock: if scene.roles().contains(&Role::Continuum) {
            Topic::Coarse
        } else {
            Topic::MdOut
        },
        flush_every: scene.bus.flush_every,
        metadata,
        viz_every: scene.output.viz_every,
        // The atoms are coloured by temperature in thermal scenes, by |u| otherwise (k_B = 0).
        kb: if scene.thermal.enabled || scene.md.as_ref().is_some_and(|m| m.temperature > 0.0) {
            crate::components::kinetic_kb(scene)
        } else {
            0.0
        },
    })
    .map_err(|e| e.to_string())
}

/// An interrupted run to continue: its recorded messages and the step to continue after.
pub struct Resume {
    /// Messages of the interrupted recording, in file order.
    pub messages: Vec<RecordedMessage>,
    /// Last step the recording holds completely.
    pub at: ResumePoint,
    /// Whether the roles restore the recording's snapshots (else they re-run every input).
    pub snapshots: bool,
}

impl Resume {
    /// The resume point of `messages` for the scene's roles (one line on error).
    pub fn new(scene: &Scene, messages: Vec<RecordedMessage>) -> Result<Resume, String> {
        let topics: Vec<Topic> = scene.roles().into_iter().flat_map(role_outputs).collect();
        let at = resume_step(&messages, &topics, &scene.roles())?;
        Ok(Resume {
            messages,
            at,
            snapshots: true,
        })
    }
}

/// Resuming with snapshots: the interrupted run's trajectory `atoms.xyz` kept as `atoms.interrupted.xyz`
/// (the longer of the two when an earlier resume left one: their frames agree where both have them),
/// for the md role to copy the frames its snapshot skips. `None` when there is neither.
fn keep_interrupted_atoms(path: &Path) -> Result<Option<std::path::PathBuf>, String> {
    let kept = path.with_extension("interrupted.xyz");
    let len = |p: &Path| std::fs::metadata(p).map(|m| m.len()).ok();
    match (len(path), len(&kept)) {
        (Some(a), b) if b.is_none_or(|b| a >= b) => {
            std::fs::rename(path, &kept).map_err(|e| format!("{}: {e}", path.display()))?
        }
        (_, None) => return Ok(None),
        _ => {}
    }
    Ok(Some(kept))
}

/// The solver of `role`, caught up to the resume point when resuming. The md role writes its
/// extended-XYZ trajectory to `atoms` when the scene asks for one (`output.atoms_every`).
fn solver(
    scene: &Scene,
    role: Role,
    run_id: &str,
    resume: Option<&Resume>,
    atoms: Option<&Path>,
) -> Result<Box<dyn Participant + Send>, String> {
    // The md role's snapshot skips trajectory frames whose `pe` column no recording carries: without the
    // interrupted run's atoms.xyz beside the recording it recomputes from step 0, as a role without
    // snapshots does (its frames are then its own again).
    let mut frames_missing = false;
    let mut p: Box<dyn Participant + Send> = match atoms {
        Some(path) if role == Role::Md && scene.output.atoms_every > 0 => {
            let mut m = crate::roles::md_role(scene, run_id).map_err(|e| e.to_string())?;
            let previous = match resume {
                Some(r) if r.snapshots => keep_interrupted_atoms(path)?,
                _ => None,
            };
            frames_missing = resume.is_some_and(|r| r.snapshots) && previous.is_none();
            m.write_atoms(
                path,
                scene.output.atoms_every,
                &crate::components::species(scene),
                previous.as_deref(),
            )?;
            Box::new(m)
        }
        _ => participant(scene, role, run_id).map_err(|e| e.to_string())?,
    };
    Ok(match resume {
        None => p,
        Some(r) => {
            let t0 = std::time::Instant::now();
            let snapshots = r.snapshots && !frames_missing;
            let k = catch_up(p.as_mut(), &r.messages, r.at, snapshots).map_err(|e| {
                if r.snapshots && e.contains("snapshot") {
                    format!(
                        "{e} (`atp run --resume DIR --no-snapshots` recomputes the run instead)"
                    )
                } else {
                    e
                }
            })?;
            // One line per role (the role's log under the supervisor): where its catch-up started.
            let from = match k.snapshot {
                Some(s) => format!("from its snapshot of step {s}"),
                None if !r.snapshots => "from step 0 (--no-snapshots)".into(),
                None if frames_missing => format!(
                    "from step 0 (its snapshots skip trajectory frames, and no interrupted {} is there to copy them from)",
                    atoms.map(|a| a.display().to_string()).unwrap_or_default()
                ),
                None if p.outputs().contains(&Topic::Snapshot(role)) => {
                    "from step 0 (no snapshot before the resume point)".into()
                }
                None => "from step 0 (this role keeps no snapshots)".into(),
            };
            eprintln!(
                "atp {role}: caught up {from}: recomputed {} steps in {:.2} s",
                k.recomputed,
                t0.elapsed().as_secs_f64()
            );
            Box::new(Resumed::new(p, k.held))
        }
    })
}

/// The recorder, holding the interrupted run's messages up to the resume point when resuming.
fn resumed_recorder(
    scene: &Scene,
    scene_text: &str,
    run_id: &str,
    path: &Path,
    resume: Option<&Resume>,
) -> Result<Recorder, String> {
    let mut rec = recorder(scene, scene_text, run_id, path)?;
    if let Some(r) = resume {
        rec.prefill(&prefix(&r.messages, r.at))
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(rec)
}

/// FNV-1a 64-bit hash of the scene text, hex (identifies the scene in summaries and recordings).
pub fn scene_hash(text: &str) -> String {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    format!("{h:016x}")
}

/// Runs every role of the scene and the recorder in this process over the in-memory transport
/// (continuing an interrupted run with `resume`).
pub fn run_in_memory(
    scene: &Scene,
    scene_text: &str,
    run_id: &str,
    mcap: &Path,
    resume: Option<&Resume>,
) -> Result<(), String> {
    let bus = MemoryBus::new();
    let cfg = loop_config(scene, run_id);
    // The solvers are built (and, resuming, caught up) each on its own thread, as their processes do
    // over Zenoh: the catch-ups of the three roles take as long as the slowest, not their sum.
    let atoms = mcap.with_file_name("atoms.xyz");
    let mut parts: Vec<Box<dyn Participant + Send>> = std::thread::scope(|s| {
        let handles: Vec<_> = scene
            .roles()
            .into_iter()
            .map(|r| {
                let atoms = &atoms;
                s.spawn(move || solver(scene, r, run_id, resume, Some(atoms)))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("a participant panicked while it was built".into()))
            })
            .collect::<Result<Vec<_>, String>>()
    })?;
    parts.push(Box::new(resumed_recorder(
        scene, scene_text, run_id, mcap, resume,
    )?));
    let endpoints: Vec<_> = parts
        .iter()
        .map(|p| bus.endpoint(p.role(), p.inputs()))
        .collect();
    let results: Vec<Result<LoopStats, String>> = std::thread::scope(|s| {
        let handles: Vec<_> = parts
            .into_iter()
            .zip(endpoints)
            .map(|(mut p, mut t)| {
                let cfg = cfg.clone();
                s.spawn(move || {
                    run_participant(p.as_mut(), &mut t, &cfg).map_err(|e| e.to_string())
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("a participant panicked".into()))
            })
            .collect()
    });
    for r in results {
        r?;
    }
    Ok(())
}

/// The environment variable holding the run's password for a router with access control
/// (`atp router --credentials`); the user name is the run id, or [`USER_VAR`] when that is set.
pub const PASSWORD_VAR: &str = "ATP_RUN_PASSWORD";
/// The environment variable naming the router user when it is not the run id (a session of one run
/// trying another run's keys: tests/tests/router.rs's intruder).
pub const USER_VAR: &str = "ATP_RUN_USER";

/// Runs one role as this process over Zenoh. The recorder listens on `endpoint`; the others connect to
/// it and listen on an ephemeral loopback port. With `via_router`, every role (the recorder too) is a
/// client of the router at `endpoint`, authenticated as the run id with the password in
/// [`PASSWORD_VAR`] when that is set. With `resume`, the role first catches up to the resume point from
/// the interrupted recording. `out` is the recorder's file, the md role's trajectory.
#[allow(clippy::too_many_arguments)]
pub fn run_role(
    scene: &Scene,
    scene_text: &str,
    role: Role,
    run_id: &str,
    endpoint: &str,
    via_router: bool,
    out: &Path,
    resume: Option<&Resume>,
) -> Result<LoopStats, String> {
    let mut p: Box<dyn Participant> = match role {
        Role::Record => Box::new(resumed_recorder(scene, scene_text, run_id, out, resume)?),
        r => solver(scene, r, run_id, resume, Some(out))?,
    };
    let (listen, connect) = if via_router {
        (vec![], vec![endpoint.to_string()])
    } else if role == Role::Record {
        (vec![endpoint.to_string()], vec![])
    } else {
        (
            vec!["tcp/127.0.0.1:0".to_string()],
            vec![endpoint.to_string()],
        )
    };
    let mut t = ZenohTransport::open(&ZenohOptions {
        run_id: run_id.into(),
        role,
        listen,
        connect,
        inputs: p.inputs(),
        outputs: p.outputs(),
        declare_token: true,
        lease: Some(Duration::from_secs_f64(scene.bus.stall_s)),
        via_router,
        credentials: std::env::var(PASSWORD_VAR)
            .ok()
            .filter(|p| !p.is_empty())
            .map(|p| {
                let user = std::env::var(USER_VAR).unwrap_or_else(|_| run_id.to_string());
                (user, p)
            }),
    })
    .map_err(|e| e.to_string())?;
    run_participant(p.as_mut(), &mut t, &loop_config(scene, run_id)).map_err(|e| e.to_string())
}
