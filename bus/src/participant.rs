//! The lock-step participant loop, written once for every process (DESIGN §6).

use crate::{BusError, Transport};
use schemas::{encode, peek_envelope, Diag, Done, Envelope, Role, Topic};
use std::time::{Duration, Instant};

/// Error from a participant's own code, as one line.
pub type ParticipantError = Box<dyn std::error::Error + Send + Sync>;

/// One encoded message to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    /// Topic.
    pub topic: Topic,
    /// Encoded envelope + body.
    pub bytes: Vec<u8>,
}

/// A process's solver seen from the bus: encoded inputs in, encoded outputs out. Must be deterministic
/// (same inputs → same output bytes), and where two inputs may arrive in either order (two setup messages
/// from different senders) its outputs must not depend on that order. Replay depends on both.
pub trait Participant {
    /// Its role.
    fn role(&self) -> Role;
    /// Topics it consumes (`None`: everything of the run — the recorder).
    fn inputs(&self) -> Option<Vec<Topic>>;
    /// Topics it publishes.
    fn outputs(&self) -> Vec<Topic>;
    /// Messages to publish once every role is ready.
    fn start(&mut self) -> Result<Vec<Outgoing>, ParticipantError>;
    /// Handles one message on an input topic.
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> Result<Vec<Outgoing>, ParticipantError>;
    /// Work that needs no input (a self-driven solver, e.g. a full-MD reference): `None` when it must wait.
    fn tick(&mut self) -> Result<Option<Vec<Outgoing>>, ParticipantError> {
        Ok(None)
    }
    /// True when it has published everything.
    fn finished(&self) -> bool;
    /// Particle steps completed (progress).
    fn steps_done(&self) -> u64;
    /// Restores the dynamic state of a `snapshot/<role>` message this participant published (the whole
    /// encoded message): `atp run --resume` then feeds it only the inputs after the one the snapshot
    /// followed. Called after the setup inputs were handled. Default: no snapshots (one line).
    fn restore(&mut self, _snapshot: &[u8]) -> Result<(), ParticipantError> {
        Err(format!("{} keeps no snapshots", self.role()).into())
    }
    /// One of its own recorded outputs that a [`Participant::restore`] skipped recomputing (up to the
    /// snapshot's step, in lock-step order): for side effects that are not messages (the md role's
    /// trajectory file). Default: nothing.
    fn skipped_output(&mut self, _topic: Topic, _bytes: &[u8]) -> Result<(), ParticipantError> {
        Ok(())
    }
}

/// Settings of the loop.
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// Run id (envelopes of diag/ctl messages).
    pub run_id: String,
    /// Roles that must be alive before the start.
    pub roles: Vec<Role>,
    /// Timeout of every wait.
    pub timeout: Duration,
    /// When set, the loop stops within [`STOP_POLL`] of the flag turning true, with
    /// [`BusError::Interrupted`] (the recorder's file is finished as it is dropped).
    pub stop: Option<StopFlag>,
}

/// A request to stop, as a code that a signal handler can store: 0 none, [`StopFlag::PARENT_GONE`] the
/// supervisor went away, otherwise the number of the signal that asked.
#[derive(Debug, Clone, Default)]
pub struct StopFlag {
    /// The code (0 = no stop requested).
    pub code: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl StopFlag {
    /// The code of a stop because the supervisor's pipe closed.
    pub const PARENT_GONE: usize = 1;
    /// Requests the stop with `code` (the first request is kept).
    pub fn request(&self, code: usize) {
        let _ = self.code.compare_exchange(
            0,
            code,
            std::sync::atomic::Ordering::SeqCst,
            std::sync::atomic::Ordering::SeqCst,
        );
    }
    /// Whether a stop was requested.
    pub fn requested(&self) -> bool {
        self.code.load(std::sync::atomic::Ordering::SeqCst) != 0
    }
    /// What asked, for the error line: `SIGINT`, `SIGTERM`, `the supervisor went away`, `signal N`.
    pub fn reason(&self) -> String {
        match self.code.load(std::sync::atomic::Ordering::SeqCst) {
            0 => "no request".into(),
            Self::PARENT_GONE => "the supervisor's pipe closed".into(),
            2 => "SIGINT".into(),
            15 => "SIGTERM".into(),
            n => format!("signal {n}"),
        }
    }
}

/// How often a waiting loop looks at its stop flag.
pub const STOP_POLL: Duration = Duration::from_millis(100);

/// `t.recv` bounded by `cfg.timeout`, in slices of [`STOP_POLL`] when the loop has a stop flag.
fn recv(t: &mut dyn Transport, cfg: &LoopConfig, role: Role) -> Result<(Topic, Vec<u8>), BusError> {
    let Some(stop) = &cfg.stop else {
        return t.recv(cfg.timeout);
    };
    let deadline = Instant::now() + cfg.timeout;
    loop {
        if stop.requested() {
            return Err(BusError::Interrupted {
                role,
                why: stop.reason(),
            });
        }
        let left = deadline.saturating_duration_since(Instant::now());
        match t.recv(left.min(STOP_POLL)) {
            Err(BusError::Timeout { role, what, .. }) => {
                if Instant::now() >= deadline {
                    return Err(BusError::Timeout {
                        role,
                        what,
                        secs: cfg.timeout.as_secs_f64(),
                    });
                }
            }
            r => return r,
        }
    }
}

/// What the loop measured.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoopStats {
    /// Messages handled.
    pub handled: u64,
    /// Wall time from the start barrier to the end, seconds.
    pub wall_s: f64,
    /// Of which in the participant's own code, seconds.
    pub compute_s: f64,
}

fn part_err(role: Role, e: ParticipantError) -> BusError {
    BusError::Participant {
        role,
        reason: e.to_string(),
    }
}

fn publish_all(t: &mut dyn Transport, outs: Vec<Outgoing>) -> Result<(), BusError> {
    for o in outs {
        t.publish(o.topic, &o.bytes)?;
    }
    Ok(())
}

fn diag(
    cfg: &LoopConfig,
    role: Role,
    step: u64,
    compute_s: f64,
    wait_s: f64,
) -> Result<Vec<u8>, BusError> {
    let topic = Topic::Diag(role);
    let env = Envelope::new(topic, &cfg.run_id, role, step, 0.0);
    encode(
        topic,
        &env,
        &Diag {
            step,
            compute_s,
            wait_s,
        },
    )
    .map_err(|source| BusError::Codec { role, source })
}

/// Runs `p` over `t` to the end of the run:
/// 1. waits until every role of `cfg.roles` is ready (no sleeps; [`Transport::wait_ready`]);
/// 2. publishes `p.start()`, then handles inputs (and `tick`s) until `p.finished()`, publishing a
///    `diag/<role>` message with compute and wait times after each;
/// 3. publishes `ctl/done` and waits for the recorder's `ctl/finish` (the application-level end-of-run
///    acknowledgement: Zenoh's close does not guarantee delivery). The recorder itself ends when its
///    participant is finished.
///
/// Every wait is bounded by `cfg.timeout`.
pub fn run_participant(
    p: &mut dyn Participant,
    t: &mut dyn Transport,
    cfg: &LoopConfig,
) -> Result<LoopStats, BusError> {
    let role = p.role();
    t.wait_ready(&cfg.roles, cfg.timeout)?;
    let t0 = Instant::now();
    let mut stats = LoopStats::default();
    let c0 = Instant::now();
    let outs = p.start().map_err(|e| part_err(role, e))?;
    stats.compute_s += c0.elapsed().as_secs_f64();
    publish_all(t, outs)?;
    while !p.finished() {
        let c0 = Instant::now();
        if let Some(outs) = p.tick().map_err(|e| part_err(role, e))? {
            let c = c0.elapsed().as_secs_f64();
            stats.compute_s += c;
            publish_all(t, outs)?;
            let d = diag(cfg, role, p.steps_done(), c, 0.0)?;
            t.publish(Topic::Diag(role), &d)?;
            continue;
        }
        if let Some(stop) = cfg.stop.as_ref().filter(|s| s.requested()) {
            return Err(BusError::Interrupted {
                role,
                why: stop.reason(),
            });
        }
        let w0 = Instant::now();
        let (topic, bytes) = recv(t, cfg, role)?;
        let wait = w0.elapsed().as_secs_f64();
        if topic == Topic::CtlFinish && role != Role::Record {
            return Err(BusError::Participant {
                role,
                reason: "the recorder ended the run before this role finished".into(),
            });
        }
        let step = peek_envelope(topic, &bytes).map(|e| e.step).unwrap_or(0);
        let c0 = Instant::now();
        let outs = p.handle(topic, &bytes).map_err(|e| part_err(role, e))?;
        let c = c0.elapsed().as_secs_f64();
        stats.compute_s += c;
        stats.handled += 1;
        publish_all(t, outs)?;
        if role != Role::Record {
            let d = diag(cfg, role, step, c, wait)?;
            t.publish(Topic::Diag(role), &d)?;
        }
    }
    stats.wall_s = t0.elapsed().as_secs_f64();
    if role != Role::Record {
        let env = Envelope::new(Topic::CtlDone, &cfg.run_id, role, p.steps_done(), 0.0);
        let done = Done {
            steps: p.steps_done(),
            wall_s: stats.wall_s,
            compute_s: stats.compute_s,
        };
        let bytes = encode(Topic::CtlDone, &env, &done)
            .map_err(|source| BusError::Codec { role, source })?;
        t.publish(Topic::CtlDone, &bytes)?;
        loop {
            let (topic, _) = recv(t, cfg, role)?;
            if topic == Topic::CtlFinish {
                break;
            }
        }
    }
    t.mark_finished();
    Ok(stats)
}
