//! The three processes as bus participants, each written once and composed from the components the
//! scene selects ([`crate::components`]): no transport here — the same participants run over Zenoh, in
//! memory and in replay.
//!
//! Serial lock-step scheme (DESIGN §6), particle step n from t_n to t_{n+1}: `correction(n)` (atoms at t_n)
//! → continuum: projected coefficients overwrite the projected set, the atomistic force enters the force
//! set, a_n, `coarse(n)` = (d_n, v_n, a_n), advance → bridge: ghost and boundary coarse trajectories, THK
//! history, thermal step → `md_bc(n)` → md: n_sub MD steps with ghosts = coarse + THK fine part →
//! `md_out(n)` (atoms at t_{n+1}) → bridge: history push, projection, overlap force → `correction(n+1)`.

pub mod bridge;
pub mod continuum;
pub mod md;

use crate::components;
use crate::scene::{Scene, SceneError};
use bus::{Outgoing, Participant, ParticipantError};
use schemas::{encode, Envelope, Role, Topic};

pub(crate) type PResult<T> = Result<T, ParticipantError>;

/// An outgoing message: envelope + body, encoded.
pub(crate) fn msg<T: serde::Serialize>(
    topic: Topic,
    run_id: &str,
    sender: Role,
    step: u64,
    time: f64,
    body: &T,
) -> PResult<Outgoing> {
    let env = Envelope::new(topic, run_id, sender, step, time);
    Ok(Outgoing {
        topic,
        bytes: encode(topic, &env, body)?,
    })
}

pub(crate) fn berr(e: impl std::fmt::Display) -> ParticipantError {
    e.to_string().into()
}

/// Whether a role that has handled the input of particle step `n` takes a snapshot now: after every
/// `every` steps done (`every` = 0: never).
pub(crate) fn snapshot_due(every: u64, n: u64) -> bool {
    every > 0 && (n + 1) % every == 0
}

/// A `snapshot/<role>` message: `state` (the role's own struct, in the codec's format) after the input
/// of step `step` on topic `after`.
pub(crate) fn snapshot_msg<T: serde::Serialize>(
    role: Role,
    run_id: &str,
    step: u64,
    time: f64,
    after: Topic,
    state: &T,
) -> PResult<Outgoing> {
    let body = schemas::Snapshot {
        after: after.lockstep_rank(),
        state: schemas::to_bytes(state).map_err(|e| format!("snapshot/{role}: {e}"))?,
    };
    msg(Topic::Snapshot(role), run_id, role, step, time, &body)
}

/// The role's state in a `snapshot/<role>` message of this run (envelope checked as every message's).
pub(crate) fn snapshot_state<T: serde::de::DeserializeOwned>(
    role: Role,
    run_id: &str,
    bytes: &[u8],
) -> PResult<T> {
    let topic = Topic::Snapshot(role);
    let (_, body): (Envelope, schemas::Snapshot) = schemas::decode(topic, run_id, bytes)?;
    schemas::from_bytes(&body.state)
        .map_err(|e| format!("message on {topic}: the {role} state is malformed: {e}").into())
}

/// Overwrites `dst` with `src` when their lengths agree (a snapshot of the same build and scene).
pub(crate) fn put(what: &str, dst: &mut [f64], src: &[f64]) -> PResult<()> {
    if dst.len() != src.len() {
        return Err(format!(
            "snapshot: {what} holds {} values, this run has {}",
            src.len(),
            dst.len()
        )
        .into());
    }
    dst.copy_from_slice(src);
    Ok(())
}

/// The role's outputs ([`role_outputs`]) and its `snapshot/<role>` when it takes snapshots.
pub(crate) fn outputs_with_snapshots(role: Role, snapshot_every: u64) -> Vec<Topic> {
    let mut t = role_outputs(role);
    if snapshot_every > 0 {
        t.push(Topic::Snapshot(role));
    }
    t
}

/// The data topics a solver role publishes (without building it).
pub fn role_outputs(role: Role) -> Vec<Topic> {
    match role {
        Role::Continuum => vec![Topic::SetupContinuum, Topic::Coarse],
        Role::Md => vec![Topic::SetupMd, Topic::MdOut],
        Role::Bridge => vec![Topic::SetupBridge, Topic::MdBc, Topic::Correction],
        _ => vec![],
    }
}

/// The participant of `role` for a scene: the role composed from the scene's components.
pub fn participant(
    scene: &Scene,
    role: Role,
    run_id: &str,
) -> Result<Box<dyn Participant + Send>, SceneError> {
    if !scene.roles().contains(&role) {
        return Err(SceneError(format!("this scene has no `{role}` role")));
    }
    Ok(match role {
        Role::Continuum => Box::new(
            continuum::ContinuumRole::new(
                components::model::build(scene)?,
                scene.units(),
                scene.time.dt,
                scene.time.steps,
                run_id,
            )
            .with_snapshots(scene.bus.snapshot_every),
        ),
        Role::Md => Box::new(md_role(scene, run_id)?),
        Role::Bridge => Box::new(bridge::BridgeRole::new(scene, run_id)?),
        other => return Err(SceneError(format!("role `{other}` has no solver"))),
    })
}

/// The md role of a scene (also for benches that time its engine).
pub fn md_role(scene: &Scene, run_id: &str) -> Result<md::MdRole, SceneError> {
    // The metal's slab once: the engine and the closed patch's near field both need it.
    let slab = match scene.lattice()? {
        crate::scene::Lattice::Slab => Some(components::slab::Slab::new(scene)?),
        _ => None,
    };
    let (engine, layout) = components::engine::build_with(scene, slab.as_ref())?;
    let alone = !scene.coupled();
    let mode = if alone {
        md::GhostMode::Fixed
    } else {
        match scene.boundary.kind.as_str() {
            "thk" => md::GhostMode::Thk,
            "coarse" => md::GhostMode::Coarse,
            _ => md::GhostMode::Fixed,
        }
    };
    let mut role = md::MdRole::new(
        engine,
        layout,
        scene.units(),
        mode,
        alone,
        scene.md().n_sub as usize,
        scene.time.dt,
        scene.time.steps,
        components::kb(scene),
        run_id,
    );
    role.set_snapshot_every(if alone { 0 } else { scene.bus.snapshot_every });
    if let Some(slab) = slab.filter(|s| s.is_patch() && mode == md::GhostMode::Thk) {
        let l = role.layout();
        let near =
            components::kernels::metal_patch_near_field(scene, &slab, &l.b_sites, &l.g_sites)
                .map_err(SceneError)?;
        role.set_patch_near(near);
    }
    Ok(role)
}

#[cfg(test)]
mod snapshot_tests {
    //! The roles' snapshot decoders under hostile bytes (issue 15's fuzzing, for the state inside a
    //! `snapshot/<role>` message; tests/tests/fuzz.rs fuzzes the message decoder): the three roles of a
    //! short chain and hex strip run with snapshots, then every snapshot, mutated, is restored into a
    //! role built from the scene — each must be restored or refused in one line, never panic.
    use super::*;
    use std::collections::VecDeque;
    use std::panic::{catch_unwind, AssertUnwindSafe};

    fn scene(name: &str, sets: &[&str]) -> Scene {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        crate::scene::load(&root.join("scenes").join(name), &sets).expect("scene")
    }

    /// Runs the scene's roles to the end, routing messages in order; every message published.
    fn run(s: &Scene) -> Vec<Outgoing> {
        let mut parts: Vec<Box<dyn Participant + Send>> = s
            .roles()
            .into_iter()
            .map(|r| participant(s, r, "fz").expect("role"))
            .collect();
        let mut pending: VecDeque<Outgoing> = VecDeque::new();
        for p in parts.iter_mut() {
            pending.extend(p.start().expect("start"));
        }
        let mut all = vec![];
        while let Some(o) = pending.pop_front() {
            for p in parts.iter_mut() {
                if p.inputs().unwrap_or_default().contains(&o.topic) {
                    pending.extend(p.handle(o.topic, &o.bytes).expect("handle"));
                }
            }
            all.push(o);
        }
        all
    }

    /// A role of the scene with its setup inputs handled (ready for a restore).
    fn ready(s: &Scene, role: Role, msgs: &[Outgoing]) -> Box<dyn Participant + Send> {
        let mut p = participant(s, role, "fz").expect("role");
        p.start().expect("start");
        let inputs = p.inputs().unwrap_or_default();
        for m in msgs.iter().filter(|m| {
            matches!(
                m.topic,
                Topic::SetupContinuum | Topic::SetupMd | Topic::SetupBridge
            ) && inputs.contains(&m.topic)
        }) {
            p.handle(m.topic, &m.bytes).expect("setup");
        }
        p
    }

    #[test]
    fn mutated_snapshots_are_restored_or_refused_in_one_line() {
        let n: usize = std::env::var("ATP_FUZZ_EXECS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(2000);
        let mut rng = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            rng ^= rng >> 12;
            rng ^= rng << 25;
            rng ^= rng >> 27;
            rng.wrapping_mul(0x2545_F491_4F6C_DD1D)
        };
        for (name, sets) in [
            (
                "chain1d.toml",
                &["time.steps=12", "bus.snapshot_every=4"][..],
            ),
            (
                "lattice2d.toml",
                &["time.steps=8", "bus.snapshot_every=4"][..],
            ),
        ] {
            let s = scene(name, sets);
            let msgs = run(&s);
            for role in [Role::Continuum, Role::Md, Role::Bridge] {
                let seeds: Vec<&Outgoing> = msgs
                    .iter()
                    .filter(|m| m.topic == Topic::Snapshot(role))
                    .collect();
                assert!(!seeds.is_empty(), "{name}: no {role} snapshot");
                let mut p = ready(&s, role, &msgs);
                // The unmutated snapshots restore.
                for m in &seeds {
                    p.restore(&m.bytes).expect("a snapshot restores");
                }
                let (mut ok, mut refused) = (0, 0);
                for k in 0..n {
                    let mut b = seeds[k % seeds.len()].bytes.clone();
                    for _ in 0..1 + next() % 4 {
                        let len = b.len().max(1) as u64;
                        let i = (next() % len) as usize;
                        match next() % 4 {
                            0 if !b.is_empty() => b[i] ^= 1 << (next() % 8),
                            1 if !b.is_empty() => {
                                b[i] = [0, 0x7f, 0xfb, 0xfc, 0xfd, 0xff][(next() % 6) as usize]
                            }
                            2 => b.truncate(i),
                            _ => b.insert(i.min(b.len()), next() as u8),
                        }
                    }
                    match catch_unwind(AssertUnwindSafe(|| p.restore(&b))) {
                        Ok(Ok(())) => ok += 1,
                        Ok(Err(e)) => {
                            let e = e.to_string();
                            assert_eq!(e.lines().count(), 1, "{name} {role}: {e:?}");
                            refused += 1;
                        }
                        Err(_) => panic!("{name} {role}: restore panicked on {b:?}"),
                    }
                }
                println!("{name} {role}: {n} mutated snapshots: {ok} restored, {refused} refused in one line, 0 panics");
            }
        }
    }
}
