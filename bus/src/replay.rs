//! Replay (DESIGN §7): serve one participant its inputs from a recording, in recorded order, and compare
//! what it publishes with what its role published in the recording, byte for byte. Possible because every
//! participant is deterministic.

use crate::participant::{Outgoing, Participant};
use crate::recorder::RecordedMessage;
use schemas::{peek_envelope, Topic};

/// Result of a replay.
#[derive(Debug, Clone, PartialEq)]
pub enum ReplayOutcome {
    /// Every output equal to the recording.
    Identical {
        /// Number of messages compared.
        compared: usize,
    },
    /// The first output that differs.
    Differs {
        /// Topic of the differing message.
        topic: Topic,
        /// Its envelope step.
        step: u64,
        /// First differing byte (or the shorter length).
        offset: usize,
        /// What differs, one line.
        detail: String,
    },
}

fn is_data(t: Topic) -> bool {
    Topic::DATA.contains(&t)
}

/// Replays `p` against `recording`. Errors from the participant are returned as one line. With
/// `truncated` (a recording cut short), outputs beyond the last recorded one are not a difference.
pub fn replay(
    p: &mut dyn Participant,
    recording: &[RecordedMessage],
    truncated: bool,
) -> Result<ReplayOutcome, String> {
    let role = p.role();
    let inputs: Vec<Topic> = p.inputs().unwrap_or_default();
    let expected: Vec<&RecordedMessage> = recording
        .iter()
        .filter(|m| is_data(m.topic) && m.topic.sender() == Some(role))
        .collect();
    let mut produced: Vec<Outgoing> = Vec::new();
    let keep = |outs: Vec<Outgoing>, produced: &mut Vec<Outgoing>| {
        produced.extend(outs.into_iter().filter(|o| is_data(o.topic)));
    };
    keep(
        p.start().map_err(|e| format!("{role}: {e}"))?,
        &mut produced,
    );
    // Inputs in causal (lock-step) order: a recorder receives messages from different senders over
    // different links, so its file order need not be the order the role saw them in.
    let mut feed: Vec<(u64, u8, &RecordedMessage)> = recording
        .iter()
        .filter(|m| is_data(m.topic) && inputs.contains(&m.topic))
        .map(|m| {
            (
                peek_envelope(m.topic, &m.bytes)
                    .map(|e| e.step)
                    .unwrap_or(0),
                m.topic.lockstep_rank(),
                m,
            )
        })
        .collect();
    feed.sort_by_key(|(step, rank, _)| (*step, *rank));
    for m in feed.into_iter().map(|(_, _, m)| m) {
        while let Some(outs) = p.tick().map_err(|e| format!("{role}: {e}"))? {
            keep(outs, &mut produced);
        }
        if p.finished() {
            break;
        }
        keep(
            p.handle(m.topic, &m.bytes)
                .map_err(|e| format!("{role}: {e}"))?,
            &mut produced,
        );
    }
    while !p.finished() {
        match p.tick().map_err(|e| format!("{role}: {e}"))? {
            Some(outs) => keep(outs, &mut produced),
            None => break,
        }
    }
    // The first difference, located at message `m` (topic and envelope step) and byte `offset`.
    let differs = |m: (Topic, &[u8]), offset: usize, detail: String| ReplayOutcome::Differs {
        topic: m.0,
        step: peek_envelope(m.0, m.1).map(|e| e.step).unwrap_or(0),
        offset,
        detail,
    };
    let count = || {
        format!(
            "replay produced {} messages, the recording has {}",
            produced.len(),
            expected.len()
        )
    };
    for (i, exp) in expected.iter().enumerate() {
        let at = (exp.topic, exp.bytes.as_slice());
        let Some(got) = produced.get(i) else {
            return Ok(differs(at, 0, count()));
        };
        if got.topic != exp.topic {
            let detail = format!(
                "message {i}: replay published on {}, the recording on {}",
                got.topic, exp.topic
            );
            return Ok(differs(at, 0, detail));
        }
        if got.bytes != exp.bytes {
            let offset = got
                .bytes
                .iter()
                .zip(exp.bytes.iter())
                .position(|(a, b)| a != b)
                .unwrap_or(got.bytes.len().min(exp.bytes.len()));
            let detail = format!(
                "message {i}: {} bytes replayed vs {} recorded",
                got.bytes.len(),
                exp.bytes.len()
            );
            return Ok(differs(at, offset, detail));
        }
    }
    if produced.len() > expected.len() && !truncated {
        let extra = &produced[expected.len()];
        return Ok(differs((extra.topic, extra.bytes.as_slice()), 0, count()));
    }
    Ok(ReplayOutcome::Identical {
        compared: expected.len(),
    })
}
