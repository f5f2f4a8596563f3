//! Roles and topics. Key expressions are `atp/<run-id>/<topic>`; the step travels in the envelope, so one
//! topic is one MCAP channel.

use serde::{Deserialize, Serialize};

/// A participant of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Role {
    /// The RKPM particle solver over the whole body.
    Continuum,
    /// The molecular dynamics of Ω_md.
    Md,
    /// The coupling: ghost atoms, THK boundary, projection, overlap force.
    Bridge,
    /// The MCAP recorder; it also closes the run (`ctl/finish`).
    Record,
    /// `atp run`, watching progress.
    Supervisor,
}

impl Role {
    /// Every role, in a fixed order.
    pub const ALL: [Role; 5] = [
        Role::Continuum,
        Role::Md,
        Role::Bridge,
        Role::Record,
        Role::Supervisor,
    ];

    /// Lower-case name used on the command line, in key expressions and in messages to the user.
    pub fn name(self) -> &'static str {
        match self {
            Role::Continuum => "continuum",
            Role::Md => "md",
            Role::Bridge => "bridge",
            Role::Record => "record",
            Role::Supervisor => "supervisor",
        }
    }

    /// Inverse of [`Role::name`].
    pub fn from_name(s: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == s)
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A topic: what a message is, who sends it, and its schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Topic {
    /// continuum → bridge, once: particle set and kernel ([`crate::SetupContinuum`]).
    SetupContinuum,
    /// md → bridge, once: atoms of Ω_md, boundary and ghost sites ([`crate::SetupMd`]).
    SetupMd,
    /// bridge → continuum, md, once: coupled sets and THK near field ([`crate::SetupBridge`]).
    SetupBridge,
    /// continuum → bridge, each step: coarse coefficients ([`crate::Coarse`]).
    Coarse,
    /// bridge → md, each step: ghost trajectories and THK history ([`crate::MdBc`]).
    MdBc,
    /// md → bridge, each step: atomic state for the coupling ([`crate::MdOut`]).
    MdOut,
    /// bridge → continuum, each step: projected coefficients and overlap force ([`crate::Correction`]).
    Correction,
    /// each → supervisor, recorder: timings and progress ([`crate::Diag`]).
    Diag(Role),
    /// each solver role → recorder, every `bus.snapshot_every` particle steps: the role's dynamic state
    /// ([`crate::Snapshot`]), from which `atp run --resume` restarts it instead of recomputing the run.
    Snapshot(Role),
    /// each → recorder: a role has sent its last message ([`crate::Done`]).
    CtlDone,
    /// recorder → all: every message is recorded, sessions may close ([`crate::Finish`]).
    CtlFinish,
}

impl Topic {
    /// Every data topic (setup and per-step), in a fixed order.
    pub const DATA: [Topic; 7] = [
        Topic::SetupContinuum,
        Topic::SetupMd,
        Topic::SetupBridge,
        Topic::Coarse,
        Topic::MdBc,
        Topic::MdOut,
        Topic::Correction,
    ];

    /// The roles that publish snapshots (the solvers).
    pub const SNAPSHOT_ROLES: [Role; 3] = [Role::Continuum, Role::Md, Role::Bridge];

    /// The topic's path below `atp/<run-id>/`.
    pub fn path(self) -> String {
        match self {
            Topic::SetupContinuum => "setup/continuum".into(),
            Topic::SetupMd => "setup/md".into(),
            Topic::SetupBridge => "setup/bridge".into(),
            Topic::Coarse => "coarse".into(),
            Topic::MdBc => "md_bc".into(),
            Topic::MdOut => "md_out".into(),
            Topic::Correction => "correction".into(),
            Topic::Diag(r) => format!("diag/{}", r.name()),
            Topic::Snapshot(r) => format!("snapshot/{}", r.name()),
            Topic::CtlDone => "ctl/done".into(),
            Topic::CtlFinish => "ctl/finish".into(),
        }
    }

    /// Inverse of [`Topic::path`].
    pub fn from_path(p: &str) -> Option<Topic> {
        if let Some(r) = p.strip_prefix("diag/") {
            return Role::from_name(r).map(Topic::Diag);
        }
        if let Some(r) = p.strip_prefix("snapshot/") {
            return Role::from_name(r)
                .filter(|r| Topic::SNAPSHOT_ROLES.contains(r))
                .map(Topic::Snapshot);
        }
        Topic::DATA
            .into_iter()
            .chain([Topic::CtlDone, Topic::CtlFinish])
            .find(|t| t.path() == p)
    }

    /// The full key expression for a run.
    pub fn key(self, run_id: &str) -> String {
        format!("atp/{run_id}/{}", self.path())
    }

    /// Schema id carried in the envelope; decoding checks it against the topic.
    pub fn schema_id(self) -> u16 {
        match self {
            Topic::SetupContinuum => 1,
            Topic::SetupMd => 2,
            Topic::SetupBridge => 3,
            Topic::Coarse => 4,
            Topic::MdBc => 5,
            Topic::MdOut => 6,
            Topic::Correction => 7,
            Topic::Diag(_) => 8,
            Topic::CtlDone => 9,
            Topic::CtlFinish => 10,
            Topic::Snapshot(_) => 11,
        }
    }

    /// Schema name (MCAP schema record and channel metadata).
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::SetupContinuum => "atp.SetupContinuum",
            Topic::SetupMd => "atp.SetupMd",
            Topic::SetupBridge => "atp.SetupBridge",
            Topic::Coarse => "atp.Coarse",
            Topic::MdBc => "atp.MdBc",
            Topic::MdOut => "atp.MdOut",
            Topic::Correction => "atp.Correction",
            Topic::Diag(_) => "atp.Diag",
            Topic::CtlDone => "atp.Done",
            Topic::CtlFinish => "atp.Finish",
            Topic::Snapshot(_) => "atp.Snapshot",
        }
    }

    /// Position of the topic inside one lock-step round (DESIGN §6): setup, coarse, md_bc, md_out,
    /// correction, then diagnostics and control. Sorting messages by (envelope step, rank) gives the
    /// causal order of a run, whatever order a recorder received them in over different links.
    pub fn lockstep_rank(self) -> u8 {
        match self {
            Topic::SetupContinuum | Topic::SetupMd => 0,
            Topic::SetupBridge => 1,
            Topic::Coarse => 2,
            Topic::MdBc => 3,
            Topic::MdOut => 4,
            Topic::Correction => 5,
            Topic::Diag(_) | Topic::Snapshot(_) => 6,
            Topic::CtlDone => 7,
            Topic::CtlFinish => 8,
        }
    }

    /// The role allowed to send on this topic (`None`: control topics any role may use).
    pub fn sender(self) -> Option<Role> {
        match self {
            Topic::SetupContinuum | Topic::Coarse => Some(Role::Continuum),
            Topic::SetupMd | Topic::MdOut => Some(Role::Md),
            Topic::SetupBridge | Topic::MdBc | Topic::Correction => Some(Role::Bridge),
            Topic::Diag(r) | Topic::Snapshot(r) => Some(r),
            Topic::CtlDone => None,
            Topic::CtlFinish => Some(Role::Record),
        }
    }
}

impl std::fmt::Display for Topic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.path())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_round_trip_and_schema_ids_are_unique() {
        let mut all: Vec<Topic> = Topic::DATA.to_vec();
        all.extend([Topic::CtlDone, Topic::CtlFinish]);
        all.extend(Role::ALL.map(Topic::Diag));
        all.extend(Topic::SNAPSHOT_ROLES.map(Topic::Snapshot));
        for t in &all {
            assert_eq!(Topic::from_path(&t.path()), Some(*t), "{t}");
        }
        let mut ids: Vec<u16> = all
            .iter()
            .filter(|t| !matches!(t, Topic::Diag(_) | Topic::Snapshot(_)))
            .map(|t| t.schema_id())
            .collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), 9);
        assert_eq!(Topic::from_path("snapshot/record"), None);
        assert_eq!(Topic::from_path("nope"), None);
        assert_eq!(Topic::from_path("diag/nobody"), None);
    }
}
