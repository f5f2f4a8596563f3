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
        Role::Continuum => Box::new(continuum::ContinuumRole::new(
            components::model::build(scene)?,
            scene.units(),
            scene.time.dt,
            scene.time.steps,
            run_id,
        )),
        Role::Md => Box::new(md_role(scene, run_id)?),
        Role::Bridge => Box::new(bridge::BridgeRole::new(scene, run_id)?),
        other => return Err(SceneError(format!("role `{other}` has no solver"))),
    })
}

/// The md role of a scene (also for benches that time its engine).
pub fn md_role(scene: &Scene, run_id: &str) -> Result<md::MdRole, SceneError> {
    let (engine, layout) = components::engine::build(scene)?;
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
    Ok(md::MdRole::new(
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
    ))
}
