//! The AtP bus (DESIGN §6–§7): one lock-step participant loop ([`run_participant`]) written against the
//! [`Transport`] trait, with three transports — Zenoh ([`zenoh_transport`]), in-memory channels
//! ([`memory`]) and MCAP replay ([`replay`]) — and the MCAP [`recorder`].
//!
//! The numerical crates never see this crate: a process wraps its solver in a [`Participant`] that turns
//! encoded inputs into encoded outputs, and the loop moves the bytes.
#![deny(missing_docs)]

pub mod memory;
pub mod participant;
pub mod recorder;
pub mod replay;
pub mod resume;
pub mod viz;
pub mod zenoh_transport;

pub use participant::{
    run_participant, LoopConfig, LoopStats, Outgoing, Participant, ParticipantError, StopFlag,
    STOP_POLL,
};

use schemas::{Role, Topic};
use std::time::Duration;

/// What a transport can fail with. Every variant is one line for the user.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// Nothing arrived within the timeout.
    #[error("{role}: timed out after {secs:.1} s waiting for {what}")]
    Timeout {
        /// Role that waited.
        role: Role,
        /// What it waited for.
        what: String,
        /// Timeout, seconds.
        secs: f64,
    },
    /// A peer's liveliness token disappeared before the run finished.
    #[error("{role}: lost peer `{peer}` (its process ended or hung) before the run finished")]
    PeerLost {
        /// Role that noticed.
        role: Role,
        /// The peer that went away.
        peer: Role,
    },
    /// The transport itself failed.
    #[error("{role}: transport error: {reason}")]
    Transport {
        /// Role.
        role: Role,
        /// Detail.
        reason: String,
    },
    /// A message could not be decoded or does not belong here.
    #[error("{role}: {source}")]
    Codec {
        /// Role that received it.
        role: Role,
        /// The codec's reason.
        #[source]
        source: schemas::CodecError,
    },
    /// The process was asked to stop (a signal, or its supervisor went away) before the run finished.
    #[error("{role}: stopped on request ({why}) before the run finished")]
    Interrupted {
        /// Role.
        role: Role,
        /// What asked.
        why: String,
    },
    /// The participant's own computation failed.
    #[error("{role}: {reason}")]
    Participant {
        /// Role.
        role: Role,
        /// Its error, one line.
        reason: String,
    },
}

/// Moves encoded messages between participants. Implementations: Zenoh, in-memory, replay.
pub trait Transport {
    /// Waits until every role in `roles` is alive with its subscriptions declared and this participant's
    /// publishers are matched.
    fn wait_ready(&mut self, roles: &[Role], timeout: Duration) -> Result<(), BusError>;
    /// Publishes one message (blocking under congestion, never dropping).
    fn publish(&mut self, topic: Topic, bytes: &[u8]) -> Result<(), BusError>;
    /// Next message on a subscribed topic, in arrival order.
    fn recv(&mut self, timeout: Duration) -> Result<(Topic, Vec<u8>), BusError>;
    /// From now on the loss of a peer is expected (the run has finished).
    fn mark_finished(&mut self) {}
}
