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
    for (i, exp) in expected.iter().enumerate() {
        let Some(got) = produced.get(i) else {
            let step = peek_envelope(exp.topic, &exp.bytes)
                .map(|e| e.step)
                .unwrap_or(0);
            return Ok(ReplayOutcome::Differs {
                topic: exp.topic,
                step,
                offset: 0,
                detail: format!(
                    "replay produced {} messages, the recording has {}",
                    produced.len(),
                    expected.len()
                ),
            });
        };
        let step = peek_envelope(exp.topic, &exp.bytes)
            .map(|e| e.step)
            .unwrap_or(0);
        if got.topic != exp.topic {
            return Ok(ReplayOutcome::Differs {
                topic: exp.topic,
                step,
                offset: 0,
                detail: format!(
                    "message {i}: replay published on {}, the recording on {}",
                    got.topic, exp.topic
                ),
            });
        }
        if got.bytes != exp.bytes {
            let offset = got
                .bytes
                .iter()
                .zip(exp.bytes.iter())
                .position(|(a, b)| a != b)
                .unwrap_or(got.bytes.len().min(exp.bytes.len()));
            return Ok(ReplayOutcome::Differs {
                topic: exp.topic,
                step,
                offset,
                detail: format!(
                    "message {i}: {} bytes replayed vs {} recorded",
                    got.bytes.len(),
                    exp.bytes.len()
                ),
            });
        }
    }
    if produced.len() > expected.len() && !truncated {
        let extra = &produced[expected.len()];
        let step = peek_envelope(extra.topic, &extra.bytes)
            .map(|e| e.step)
            .unwrap_or(0);
        return Ok(ReplayOutcome::Differs {
            topic: extra.topic,
            step,
            offset: 0,
            detail: format!(
                "replay produced {} messages, the recording has {}",
                produced.len(),
                expected.len()
            ),
        });
    }
    Ok(ReplayOutcome::Identical {
        compared: expected.len(),
    })
}
