//! In-memory transport: the same loop, all participants in one process (threads), for fast tests.
//! Delivery is FIFO per sender, like a Zenoh link; a participant whose endpoint is dropped before it
//! finished is reported to the others as a lost peer.

use crate::{BusError, Transport};
use schemas::{Role, Topic};
use std::collections::HashSet;
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::Duration;

enum Event {
    Msg(Topic, Vec<u8>),
    Lost(Role),
}

struct Member {
    role: Role,
    inputs: Option<HashSet<Topic>>,
    tx: Sender<Event>,
}

/// A hub that endpoints are taken from, one per role.
#[derive(Clone, Default)]
pub struct MemoryBus {
    members: Arc<Mutex<Vec<Member>>>,
}

/// One participant's endpoint on a [`MemoryBus`].
pub struct MemoryTransport {
    role: Role,
    bus: MemoryBus,
    rx: Receiver<Event>,
    finished: bool,
}

impl MemoryBus {
    /// An empty bus.
    pub fn new() -> MemoryBus {
        MemoryBus::default()
    }

    /// Takes the endpoint of `role`, subscribed to `inputs` (`None`: everything) and `ctl/finish`.
    /// Take every endpoint before starting any participant.
    pub fn endpoint(&self, role: Role, inputs: Option<Vec<Topic>>) -> MemoryTransport {
        let (tx, rx) = channel();
        let inputs = inputs.map(|v| v.into_iter().chain([Topic::CtlFinish]).collect());
        self.members
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(Member { role, inputs, tx });
        MemoryTransport {
            role,
            bus: self.clone(),
            rx,
            finished: false,
        }
    }
}

impl Transport for MemoryTransport {
    fn wait_ready(&mut self, roles: &[Role], _timeout: Duration) -> Result<(), BusError> {
        let members = self.bus.members.lock().unwrap_or_else(|e| e.into_inner());
        for r in roles {
            if !members.iter().any(|m| m.role == *r) {
                return Err(BusError::Transport {
                    role: self.role,
                    reason: format!("no endpoint for role {r}"),
                });
            }
        }
        Ok(())
    }

    fn publish(&mut self, topic: Topic, bytes: &[u8]) -> Result<(), BusError> {
        let members = self.bus.members.lock().unwrap_or_else(|e| e.into_inner());
        for m in members.iter() {
            if m.role == self.role {
                continue;
            }
            if m.inputs.as_ref().is_none_or(|s| s.contains(&topic)) {
                // A member that already left does not need the message.
                let _ = m.tx.send(Event::Msg(topic, bytes.to_vec()));
            }
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<(Topic, Vec<u8>), BusError> {
        match self.rx.recv_timeout(timeout) {
            Ok(Event::Msg(t, b)) => Ok((t, b)),
            Ok(Event::Lost(peer)) => Err(BusError::PeerLost {
                role: self.role,
                peer,
            }),
            Err(RecvTimeoutError::Timeout) => Err(BusError::Timeout {
                role: self.role,
                what: "the next message".into(),
                secs: timeout.as_secs_f64(),
            }),
            Err(RecvTimeoutError::Disconnected) => Err(BusError::Transport {
                role: self.role,
                reason: "bus closed".into(),
            }),
        }
    }

    fn mark_finished(&mut self) {
        self.finished = true;
    }
}

impl Drop for MemoryTransport {
    fn drop(&mut self) {
        if self.finished {
            return;
        }
        let members = self.bus.members.lock().unwrap_or_else(|e| e.into_inner());
        for m in members.iter().filter(|m| m.role != self.role) {
            let _ = m.tx.send(Event::Lost(self.role));
        }
    }
}
