//! Resume an interrupted run from its recording (DESIGN §6.4, §9).
//!
//! Every participant is deterministic, so the recording of a run *is* its checkpoint: the state of a
//! role at step m is the result of feeding it its recorded inputs up to step m. [`resume_step`] finds the
//! last step m that the recording holds completely, for every lock-step topic of the run. [`catch_up`]
//! rebuilds one participant by feeding it those inputs (no bus, no waiting), checks each output it
//! produces up to step m against the recording byte for byte (a build or scene that does not reproduce
//! the recording is refused, not continued), and keeps the outputs beyond m: they were in flight at the
//! cut. [`Resumed`] then runs the participant live, publishing those held outputs first. Along causal
//! chains the envelope step never decreases (`coarse(n) → md_bc(n) → md_out(n) → correction(n+1)`), so
//! an input at step ≤ m never depends on a message beyond m: the cut is consistent and the resumed run
//! publishes exactly the bytes of an uninterrupted one.
//!
//! Cost: catching up recomputes steps 0..=m without the bus — unless the recording holds a snapshot of
//! the role (`snapshot/<role>`, every `bus.snapshot_every` steps): then the role restores the last one
//! taken before m and recomputes only the steps after it, checked against the recording as before. Each
//! role catches up on its own, from its own snapshot or from the start (a role without snapshots, e.g.
//! a LAMMPS-backed md, re-runs everything while the others restore theirs).

use crate::participant::{Outgoing, Participant, ParticipantError};
use crate::recorder::RecordedMessage;
use schemas::{peek_envelope, Role, Topic};
use std::collections::{BTreeMap, HashMap};

fn is_setup(t: Topic) -> bool {
    matches!(
        t,
        Topic::SetupContinuum | Topic::SetupMd | Topic::SetupBridge
    )
}

fn step_of(m: &RecordedMessage) -> u64 {
    peek_envelope(m.topic, &m.bytes)
        .map(|e| e.step)
        .unwrap_or(0)
}

/// Where a recording can be resumed from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ResumePoint {
    /// Last step m held completely by every lock-step topic: messages with envelope step ≤ m are kept.
    pub step: u64,
}

/// The resume point of `recording` for a run whose roles publish `topics` (data topics; setup topics
/// must be present once, the others from their first step contiguously). Error, one line: a topic with
/// nothing recorded, a gap in a topic's steps, or a recording that already holds `ctl/done` from every
/// one of `roles` (nothing to resume).
pub fn resume_step(
    recording: &[RecordedMessage],
    topics: &[Topic],
    roles: &[Role],
) -> Result<ResumePoint, String> {
    let done: Vec<Role> = recording
        .iter()
        .filter(|m| m.topic == Topic::CtlDone)
        .filter_map(|m| peek_envelope(m.topic, &m.bytes).ok().map(|e| e.sender))
        .collect();
    if !roles.is_empty() && roles.iter().all(|r| done.contains(r)) {
        return Err("nothing to resume: the recording holds a finished run".into());
    }
    let mut last: BTreeMap<u8, (Topic, Option<u64>)> = BTreeMap::new();
    for &t in topics.iter().filter(|t| !is_setup(**t)) {
        last.insert(t.lockstep_rank(), (t, None));
    }
    for &t in topics.iter().filter(|t| is_setup(**t)) {
        if !recording.iter().any(|m| m.topic == t) {
            return Err(format!(
                "nothing to resume: the recording has no `{t}` message"
            ));
        }
    }
    for m in recording {
        let Some((t, prev)) = last.get_mut(&m.topic.lockstep_rank()) else {
            continue;
        };
        if *t != m.topic {
            continue;
        }
        let s = step_of(m);
        if let Some(p) = *prev {
            if s != p + 1 {
                return Err(format!(
                    "the recording's `{t}` messages jump from step {p} to step {s}: not a recording of one run"
                ));
            }
        }
        *prev = Some(s);
    }
    let mut m = u64::MAX;
    for (t, s) in last.values() {
        match s {
            Some(s) => m = m.min(*s),
            None => {
                return Err(format!(
                    "nothing to resume: the recording has no `{t}` message"
                ))
            }
        }
    }
    if m == u64::MAX {
        return Err("nothing to resume: the run has no lock-step topic".into());
    }
    Ok(ResumePoint { step: m })
}

/// The messages of `recording` up to the resume point (envelope step ≤ `at.step`, `ctl/*` excluded), in
/// file order: what a resumed recording starts with.
pub fn prefix(recording: &[RecordedMessage], at: ResumePoint) -> Vec<RecordedMessage> {
    recording
        .iter()
        .filter(|m| !matches!(m.topic, Topic::CtlDone | Topic::CtlFinish))
        .filter(|m| step_of(m) <= at.step)
        .cloned()
        .collect()
}

/// What [`catch_up`] did.
#[derive(Debug)]
pub struct CaughtUp {
    /// The outputs beyond the resume point (to publish first when the run continues).
    pub held: Vec<Outgoing>,
    /// The step of the snapshot the participant was restored from (`None`: it re-ran every input).
    pub snapshot: Option<u64>,
    /// Particle steps it recomputed ([`Participant::steps_done`] gained after the restore, or in all).
    pub recomputed: u64,
}

/// The last `snapshot/<role>` message of `recording` taken before step `at` (envelope step + 1 ≤ `at`,
/// so that every output of the input it followed is in the recording), with its step and the rank of
/// that input. Error, one line: a snapshot message whose envelope or body does not decode.
fn last_snapshot(
    recording: &[RecordedMessage],
    role: Role,
    at: u64,
) -> Result<Option<(&RecordedMessage, u64, u8)>, String> {
    let topic = Topic::Snapshot(role);
    let mut best = None;
    for m in recording.iter().filter(|m| m.topic == topic) {
        let env = peek_envelope(topic, &m.bytes)
            .map_err(|e| format!("cannot resume: {role}: bad snapshot: {e}"))?;
        if env.step + 1 > at {
            continue;
        }
        let after =
            snapshot_rank(m).map_err(|e| format!("cannot resume: {role}: bad snapshot: {e}"))?;
        if best.is_none_or(|(_, s, _)| env.step >= s) {
            best = Some((m, env.step, after));
        }
    }
    Ok(best)
}

/// The `after` rank of a snapshot message (its envelope and body decoded without the run-id check).
fn snapshot_rank(m: &RecordedMessage) -> Result<u8, String> {
    let env = peek_envelope(m.topic, &m.bytes).map_err(|e| e.to_string())?;
    let (_, body): (schemas::Envelope, schemas::Snapshot) =
        schemas::decode(m.topic, &env.run_id, &m.bytes).map_err(|e| e.to_string())?;
    if body.after > Topic::Correction.lockstep_rank() {
        return Err(format!(
            "message on {}: `after` = {} is not the rank of a lock-step input",
            m.topic, body.after
        ));
    }
    Ok(body.after)
}

/// Rebuilds `p` at the resume point: feeds it its recorded inputs with step ≤ `at.step` in lock-step
/// order (as replay does), checks every output up to the point against the recording, and returns the
/// outputs beyond it (to publish first when the run continues). With `snapshots`, and a snapshot of
/// this role in the recording before the point, the participant handles its setup inputs, restores the
/// snapshot ([`Participant::restore`]), is shown its own recorded outputs up to the snapshot's step
/// ([`Participant::skipped_output`]) and then handles only the inputs after the one the snapshot
/// followed, checked as before. Error, one line, naming the role, topic and step of the first output
/// that differs from the recording (or why the snapshot cannot be restored).
pub fn catch_up(
    p: &mut dyn Participant,
    recording: &[RecordedMessage],
    at: ResumePoint,
    snapshots: bool,
) -> Result<CaughtUp, String> {
    let role = p.role();
    let inputs = p.inputs().unwrap_or_default();
    let snap = if snapshots {
        last_snapshot(recording, role, at.step)?
    } else {
        None
    };
    let mut c = Checker {
        role,
        at,
        recorded: recording
            .iter()
            .filter(|m| Topic::DATA.contains(&m.topic) && m.topic.sender() == Some(role))
            .map(|m| ((m.topic, step_of(m)), m.bytes.as_slice()))
            .collect(),
        held: Vec::new(),
    };
    let e = |x: ParticipantError| format!("{role}: {x}");
    c.take(p.start().map_err(e)?)?;
    let mut feed: Vec<(u64, u8, &RecordedMessage)> = recording
        .iter()
        .filter(|m| Topic::DATA.contains(&m.topic) && inputs.contains(&m.topic))
        .map(|m| (step_of(m), m.topic.lockstep_rank(), m))
        .filter(|(s, _, _)| *s <= at.step)
        .collect();
    feed.sort_by_key(|(s, r, _)| (*s, *r));
    c.drain_ticks(p)?;
    let mut restored: Option<(u64, u8)> = None;
    let mut base = 0;
    for (s, r, m) in feed {
        if let Some((sm, step, after)) = snap {
            if restored.is_none() && !is_setup(m.topic) {
                p.restore(&sm.bytes).map_err(|x| {
                    format!(
                        "cannot resume: {role}: the snapshot of step {step} does not restore: {x}"
                    )
                })?;
                let mut skipped: Vec<(u64, u8, &RecordedMessage)> = recording
                    .iter()
                    .filter(|o| {
                        Topic::DATA.contains(&o.topic)
                            && !is_setup(o.topic)
                            && o.topic.sender() == Some(role)
                    })
                    .map(|o| (step_of(o), o.topic.lockstep_rank(), o))
                    .filter(|(s, _, _)| *s <= step)
                    .collect();
                skipped.sort_by_key(|(s, r, _)| (*s, *r));
                for (_, _, o) in skipped {
                    p.skipped_output(o.topic, &o.bytes).map_err(e)?;
                }
                restored = Some((step, after));
                base = p.steps_done();
            }
            if restored.is_some_and(|k| (s, r) <= k) {
                continue;
            }
        }
        c.take(p.handle(m.topic, &m.bytes).map_err(e)?)?;
        c.drain_ticks(p)?;
    }
    Ok(CaughtUp {
        held: c.held,
        snapshot: restored.map(|(s, _)| s),
        recomputed: p.steps_done().saturating_sub(base),
    })
}

struct Checker<'a> {
    role: Role,
    at: ResumePoint,
    recorded: HashMap<(Topic, u64), &'a [u8]>,
    held: Vec<Outgoing>,
}

impl Checker<'_> {
    /// Outputs up to the resume point must equal the recording (they were delivered before the cut);
    /// the others are held, in order.
    fn take(&mut self, outs: Vec<Outgoing>) -> Result<(), String> {
        let role = self.role;
        for o in outs {
            if matches!(o.topic, Topic::Snapshot(_)) {
                // The recording keeps the snapshots it holds; none is published again.
                continue;
            }
            let s = peek_envelope(o.topic, &o.bytes)
                .map_err(|e| format!("{role}: {e}"))?
                .step;
            if s > self.at.step {
                self.held.push(o);
                continue;
            }
            match self.recorded.get(&(o.topic, s)) {
                Some(b) if *b == o.bytes.as_slice() => {}
                Some(_) => {
                    return Err(format!(
                        "cannot resume: {role} does not reproduce its recorded `{}` of step {s} (this build or scene differs from the recorded run's)",
                        o.topic
                    ))
                }
                None => {
                    return Err(format!(
                        "cannot resume: {role} publishes `{}` of step {s}, which the recording does not hold",
                        o.topic
                    ))
                }
            }
        }
        Ok(())
    }

    /// A self-driven participant (`tick`) advances until it has produced something beyond the point.
    fn drain_ticks(&mut self, p: &mut dyn Participant) -> Result<(), String> {
        while self.held.is_empty() && !p.finished() {
            match p.tick().map_err(|e| format!("{}: {e}", self.role))? {
                Some(outs) => self.take(outs)?,
                None => break,
            }
        }
        Ok(())
    }
}

/// A participant rebuilt by [`catch_up`]: its `start` publishes the held outputs; everything else is the
/// inner participant's.
pub struct Resumed<P: Participant + ?Sized> {
    held: Vec<Outgoing>,
    inner: Box<P>,
}

impl<P: Participant + ?Sized> Resumed<P> {
    /// Wraps `inner` (already caught up) with the outputs `held` beyond the resume point.
    pub fn new(inner: Box<P>, held: Vec<Outgoing>) -> Self {
        Resumed { held, inner }
    }
}

impl<P: Participant + ?Sized> Participant for Resumed<P> {
    fn role(&self) -> Role {
        self.inner.role()
    }
    fn inputs(&self) -> Option<Vec<Topic>> {
        self.inner.inputs()
    }
    fn outputs(&self) -> Vec<Topic> {
        self.inner.outputs()
    }
    fn start(&mut self) -> Result<Vec<Outgoing>, ParticipantError> {
        Ok(std::mem::take(&mut self.held))
    }
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> Result<Vec<Outgoing>, ParticipantError> {
        self.inner.handle(topic, bytes)
    }
    fn tick(&mut self) -> Result<Option<Vec<Outgoing>>, ParticipantError> {
        self.inner.tick()
    }
    fn finished(&self) -> bool {
        self.inner.finished()
    }
    fn steps_done(&self) -> u64 {
        self.inner.steps_done()
    }
    fn restore(&mut self, snapshot: &[u8]) -> Result<(), ParticipantError> {
        self.inner.restore(snapshot)
    }
    fn skipped_output(&mut self, topic: Topic, bytes: &[u8]) -> Result<(), ParticipantError> {
        self.inner.skipped_output(topic, bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use schemas::{decode, encode, Envelope};

    const RUN: &str = "resume-test";
    const STEPS: u64 = 20;

    /// Continuum: x_{n+1} = x_n + c_n, publishes coarse(n) = x_n; bridge: c_n = ½ coarse(n) + gain,
    /// published as correction(n). Both carry state, so a wrong catch-up shows in the bytes.
    struct Toy {
        role: Role,
        x: f64,
        gain: f64,
        n: u64,
        /// A snapshot after every this many handled inputs (0: none).
        every: u64,
    }

    impl Toy {
        fn snapshot(&self, step: u64, after: Topic) -> Outgoing {
            let topic = Topic::Snapshot(self.role);
            let env = Envelope::new(topic, RUN, self.role, step, step as f64);
            let body = schemas::Snapshot {
                after: after.lockstep_rank(),
                state: schemas::to_bytes(&(self.x, self.n)).unwrap(),
            };
            Outgoing {
                topic,
                bytes: encode(topic, &env, &body).unwrap(),
            }
        }
    }

    fn out(role: Role, topic: Topic, step: u64, v: f64) -> Outgoing {
        let env = Envelope::new(topic, RUN, role, step, step as f64);
        Outgoing {
            topic,
            bytes: encode(topic, &env, &v).unwrap(),
        }
    }

    impl Participant for Toy {
        fn role(&self) -> Role {
            self.role
        }
        fn inputs(&self) -> Option<Vec<Topic>> {
            Some(vec![if self.role == Role::Continuum {
                Topic::Correction
            } else {
                Topic::Coarse
            }])
        }
        fn outputs(&self) -> Vec<Topic> {
            vec![if self.role == Role::Continuum {
                Topic::Coarse
            } else {
                Topic::Correction
            }]
        }
        fn start(&mut self) -> Result<Vec<Outgoing>, ParticipantError> {
            Ok(if self.role == Role::Continuum {
                vec![out(self.role, Topic::Coarse, 0, self.x)]
            } else {
                vec![]
            })
        }
        fn handle(
            &mut self,
            topic: Topic,
            bytes: &[u8],
        ) -> Result<Vec<Outgoing>, ParticipantError> {
            let (env, v): (Envelope, f64) = decode(topic, RUN, bytes)?;
            self.n = env.step + 1;
            let mut outs = match self.role {
                Role::Continuum => {
                    self.x += v;
                    if self.n < STEPS {
                        vec![out(self.role, Topic::Coarse, self.n, self.x)]
                    } else {
                        vec![]
                    }
                }
                _ => {
                    self.x = 0.5 * v + self.gain + self.x * 1e-3;
                    vec![out(self.role, Topic::Correction, env.step, self.x)]
                }
            };
            if self.every > 0 && self.n % self.every == 0 {
                outs.push(self.snapshot(env.step, topic));
            }
            Ok(outs)
        }
        fn restore(&mut self, snapshot: &[u8]) -> Result<(), ParticipantError> {
            let topic = Topic::Snapshot(self.role);
            let (_, s): (Envelope, schemas::Snapshot) = decode(topic, RUN, snapshot)?;
            (self.x, self.n) = schemas::from_bytes(&s.state)?;
            Ok(())
        }
        fn finished(&self) -> bool {
            self.n >= STEPS
        }
        fn steps_done(&self) -> u64 {
            self.n
        }
    }

    fn pair(gain: f64) -> (Toy, Toy) {
        pair_every(gain, 0)
    }

    fn pair_every(gain: f64, every: u64) -> (Toy, Toy) {
        (
            Toy {
                role: Role::Continuum,
                x: 1.0,
                gain: 0.0,
                n: 0,
                every,
            },
            Toy {
                role: Role::Bridge,
                x: 0.0,
                gain,
                n: 0,
                every,
            },
        )
    }

    /// Runs the pair to the end, starting from `pending` (messages in flight), and records every message.
    fn drive(c: &mut Toy, b: &mut Toy, mut pending: Vec<Outgoing>) -> Vec<RecordedMessage> {
        let mut rec = Vec::new();
        while !pending.is_empty() {
            let o = pending.remove(0);
            rec.push(RecordedMessage {
                topic: o.topic,
                bytes: o.bytes.clone(),
            });
            if matches!(o.topic, Topic::Snapshot(_)) {
                continue;
            }
            let target: &mut Toy = if o.topic == Topic::Coarse {
                &mut *b
            } else {
                &mut *c
            };
            pending.extend(target.handle(o.topic, &o.bytes).unwrap());
        }
        rec
    }

    fn full_run() -> Vec<RecordedMessage> {
        let (mut c, mut b) = pair(0.25);
        let start = c.start().unwrap();
        drive(&mut c, &mut b, start)
    }

    const TOPICS: [Topic; 2] = [Topic::Coarse, Topic::Correction];

    #[test]
    fn resumed_run_publishes_the_bytes_of_an_uninterrupted_one() {
        let full = full_run();
        assert_eq!(full.len() as u64, 2 * STEPS);
        for cut in [2, 3, 7, 8, 25, 2 * STEPS as usize - 1] {
            let part = &full[..cut];
            let at = resume_step(part, &TOPICS, &[]).unwrap();
            let (mut c, mut b) = pair(0.25);
            let mut held = catch_up(&mut c, part, at, true).unwrap().held;
            held.extend(catch_up(&mut b, part, at, true).unwrap().held);
            let mut resumed = prefix(part, at);
            resumed.extend(drive(&mut c, &mut b, held));
            assert_eq!(
                resumed, full,
                "cut after {cut} messages (resume step {})",
                at.step
            );
        }
    }

    fn full_run_every(every: u64) -> Vec<RecordedMessage> {
        let (mut c, mut b) = pair_every(0.25, every);
        let start = c.start().unwrap();
        drive(&mut c, &mut b, start)
    }

    fn data(r: &[RecordedMessage]) -> Vec<RecordedMessage> {
        r.iter()
            .filter(|m| !matches!(m.topic, Topic::Snapshot(_)))
            .cloned()
            .collect()
    }

    #[test]
    fn a_resume_from_snapshots_recomputes_only_the_steps_after_them() {
        let full = full_run_every(4);
        assert_eq!(data(&full), full_run(), "snapshots change no data message");
        for cut in [3, 12, 25, 31, full.len() - 1] {
            let part = &full[..cut];
            let at = resume_step(part, &TOPICS, &[]).unwrap();
            let (mut c, mut b) = pair_every(0.25, 4);
            let cc = catch_up(&mut c, part, at, true).unwrap();
            let cb = catch_up(&mut b, part, at, true).unwrap();
            for (who, k) in [("continuum", &cc), ("bridge", &cb)] {
                match k.snapshot {
                    // The last snapshot before the point: at most 4 steps (+ the one in flight) again.
                    Some(s) => assert!(s < at.step && k.recomputed <= 5, "{who} {cut}: {k:?}"),
                    None => assert!(at.step < 5, "{who} {cut}: no snapshot at {}", at.step),
                }
            }
            let mut held = cc.held;
            held.extend(cb.held);
            let mut resumed = data(&prefix(part, at));
            resumed.extend(data(&drive(&mut c, &mut b, held)));
            assert_eq!(resumed, data(&full), "cut after {cut} messages");
        }
        // Without snapshots the same cut recomputes everything.
        let part = &full[..full.len() - 1];
        let at = resume_step(part, &TOPICS, &[]).unwrap();
        let (mut c, _) = pair_every(0.25, 4);
        let k = catch_up(&mut c, part, at, false).unwrap();
        assert_eq!((k.snapshot, k.recomputed), (None, STEPS));
    }

    #[test]
    fn a_bad_snapshot_is_one_line() {
        let full = full_run_every(4);
        let part = &full[..30];
        let at = resume_step(part, &TOPICS, &[]).unwrap();
        let i = part
            .iter()
            .rposition(|m| m.topic == Topic::Snapshot(Role::Bridge))
            .unwrap();
        for (what, cut, want) in [
            ("state cut", 2usize, "does not restore"),
            ("body cut", 12, "bad snapshot"),
            ("envelope cut", 1000, "bad snapshot"),
        ] {
            let mut bad = part.to_vec();
            let n = bad[i].bytes.len();
            bad[i].bytes.truncate(n.saturating_sub(cut));
            if what == "state cut" {
                // A well-formed message whose state is short: the role's decoder refuses it.
                let topic = Topic::Snapshot(Role::Bridge);
                let env = Envelope::new(topic, RUN, Role::Bridge, 9, 9.0);
                let body = schemas::Snapshot {
                    after: Topic::Coarse.lockstep_rank(),
                    state: vec![1, 2, 3],
                };
                bad[i].bytes = encode(topic, &env, &body).unwrap();
            }
            let (_, mut b) = pair_every(0.25, 4);
            let e = catch_up(&mut b, &bad, at, true).unwrap_err();
            assert!(e.contains(want) && e.lines().count() == 1, "{what}: {e}");
        }
    }

    #[test]
    fn a_participant_that_does_not_reproduce_the_recording_is_refused() {
        let full = full_run();
        let at = resume_step(&full[..11], &TOPICS, &[]).unwrap();
        let (_, mut b) = pair(0.3);
        let e = catch_up(&mut b, &full[..11], at, true).unwrap_err();
        assert!(
            e.contains("bridge does not reproduce its recorded `correction` of step 0"),
            "{e}"
        );
    }

    #[test]
    fn gaps_missing_topics_and_finished_runs_are_errors() {
        let full = full_run();
        let mut gap = full[..12].to_vec();
        gap.remove(4); // coarse(2)
        let e = resume_step(&gap, &TOPICS, &[]).unwrap_err();
        assert!(
            e.contains("`coarse` messages jump from step 1 to step 3"),
            "{e}"
        );
        let e = resume_step(
            &full[..1],
            &[Topic::Coarse, Topic::Correction, Topic::SetupMd],
            &[],
        )
        .unwrap_err();
        assert!(e.contains("no `setup/md` message"), "{e}");
        let e = resume_step(&full[..1], &TOPICS, &[]).unwrap_err();
        assert!(e.contains("no `correction` message"), "{e}");
        let mut done = full.clone();
        for r in [Role::Continuum, Role::Bridge] {
            let env = Envelope::new(Topic::CtlDone, RUN, r, STEPS, 0.0);
            let d = schemas::Done {
                steps: STEPS,
                wall_s: 0.0,
                compute_s: 0.0,
            };
            done.push(RecordedMessage {
                topic: Topic::CtlDone,
                bytes: encode(Topic::CtlDone, &env, &d).unwrap(),
            });
        }
        let e = resume_step(&done, &TOPICS, &[Role::Continuum, Role::Bridge]).unwrap_err();
        assert!(e.contains("finished run"), "{e}");
    }
}
