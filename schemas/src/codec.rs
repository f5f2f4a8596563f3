//! The one place that knows the byte format: bincode 2.0.1 (serde), standard configuration (little
//! endian, variable-length integers), a decode size limit. Golden-byte tests pin the format so the codec
//! can be swapped without changing what is on the wire or in recordings.

use crate::topics::{Role, Topic};
use serde::{de::DeserializeOwned, Deserialize, Serialize};

/// Version of the whole message set; bump on any change to a message type.
pub const SCHEMA_VERSION: u16 = 2;

/// Largest message accepted by [`decode`], bytes.
pub const MAX_MESSAGE_BYTES: usize = 256 << 20;

const LIMIT: usize = MAX_MESSAGE_BYTES;

fn config() -> bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Varint,
    bincode::config::Limit<LIMIT>,
> {
    bincode::config::standard().with_limit::<LIMIT>()
}

/// Heads every message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// Schema id of the body ([`Topic::schema_id`]).
    pub schema: u16,
    /// [`SCHEMA_VERSION`] of the sender.
    pub version: u16,
    /// Run id; keeps concurrent runs apart.
    pub run_id: String,
    /// Particle step the message belongs to (0 for setup messages).
    pub step: u64,
    /// Simulation time of the message, time units of the scene.
    pub time: f64,
    /// Sending role.
    pub sender: Role,
}

impl Envelope {
    /// Envelope for a message on `topic` from `sender`.
    pub fn new(topic: Topic, run_id: &str, sender: Role, step: u64, time: f64) -> Envelope {
        Envelope {
            schema: topic.schema_id(),
            version: SCHEMA_VERSION,
            run_id: run_id.to_string(),
            step,
            time,
            sender,
        }
    }
}

/// A message that could not be decoded or does not belong where it arrived.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CodecError {
    /// Larger than [`MAX_MESSAGE_BYTES`].
    #[error("message on {topic} is {len} bytes, above the {MAX_MESSAGE_BYTES}-byte limit")]
    TooLarge {
        /// Topic it arrived on.
        topic: Topic,
        /// Its size, bytes.
        len: usize,
    },
    /// Bytes that are not a message of the topic's type.
    #[error("message on {topic} is malformed: {reason}")]
    Malformed {
        /// Topic it arrived on.
        topic: Topic,
        /// What the decoder said.
        reason: String,
    },
    /// Trailing bytes after a complete message.
    #[error("message on {topic} has {extra} trailing bytes")]
    Trailing {
        /// Topic it arrived on.
        topic: Topic,
        /// Unread bytes.
        extra: usize,
    },
    /// The envelope names another schema.
    #[error("message on {topic} carries schema {found}, expected {expected}")]
    WrongSchema {
        /// Topic it arrived on.
        topic: Topic,
        /// Schema id expected for the topic.
        expected: u16,
        /// Schema id found.
        found: u16,
    },
    /// The sender speaks another version of the message set.
    #[error("message on {topic} has schema version {found}, this build speaks {SCHEMA_VERSION}")]
    WrongVersion {
        /// Topic it arrived on.
        topic: Topic,
        /// Version found.
        found: u16,
    },
    /// The message belongs to another run.
    #[error("message on {topic} belongs to run {found:?}, expected run {expected:?}")]
    WrongRun {
        /// Topic it arrived on.
        topic: Topic,
        /// Expected run id.
        expected: String,
        /// Run id found.
        found: String,
    },
    /// The sender may not publish on this topic.
    #[error("message on {topic} was sent by {found}, only {expected} may send it")]
    WrongSender {
        /// Topic it arrived on.
        topic: Topic,
        /// The topic's sender.
        expected: Role,
        /// The envelope's sender.
        found: Role,
    },
    /// Encoding failed (a bug, or a message above the limit).
    #[error("cannot encode message on {topic}: {reason}")]
    Encode {
        /// Topic.
        topic: Topic,
        /// What the encoder said.
        reason: String,
    },
}

/// Encodes `body` headed by `env` for `topic`.
pub fn encode<T: Serialize>(topic: Topic, env: &Envelope, body: &T) -> Result<Vec<u8>, CodecError> {
    bincode::serde::encode_to_vec((env, body), config()).map_err(|e| CodecError::Encode {
        topic,
        reason: e.to_string(),
    })
}

/// Decodes only the envelope (for routing and recording), checking nothing.
pub fn peek_envelope(topic: Topic, bytes: &[u8]) -> Result<Envelope, CodecError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(CodecError::TooLarge {
            topic,
            len: bytes.len(),
        });
    }
    bincode::serde::decode_from_slice::<Envelope, _>(bytes, config())
        .map(|(e, _)| e)
        .map_err(|e| CodecError::Malformed {
            topic,
            reason: e.to_string(),
        })
}

/// Decodes a message that arrived on `topic` for run `run_id`, checking size, schema id, version, run id,
/// sender and that no bytes are left over.
pub fn decode<T: DeserializeOwned>(
    topic: Topic,
    run_id: &str,
    bytes: &[u8],
) -> Result<(Envelope, T), CodecError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(CodecError::TooLarge {
            topic,
            len: bytes.len(),
        });
    }
    let env = peek_envelope(topic, bytes)?;
    if env.schema != topic.schema_id() {
        return Err(CodecError::WrongSchema {
            topic,
            expected: topic.schema_id(),
            found: env.schema,
        });
    }
    if env.version != SCHEMA_VERSION {
        return Err(CodecError::WrongVersion {
            topic,
            found: env.version,
        });
    }
    if env.run_id != run_id {
        return Err(CodecError::WrongRun {
            topic,
            expected: run_id.to_string(),
            found: env.run_id,
        });
    }
    if let Some(s) = topic.sender() {
        if env.sender != s {
            return Err(CodecError::WrongSender {
                topic,
                expected: s,
                found: env.sender,
            });
        }
    }
    let ((_, body), used): ((Envelope, T), usize) =
        bincode::serde::decode_from_slice(bytes, config()).map_err(|e| CodecError::Malformed {
            topic,
            reason: e.to_string(),
        })?;
    if used != bytes.len() {
        return Err(CodecError::Trailing {
            topic,
            extra: bytes.len() - used,
        });
    }
    Ok((env, body))
}

/// A value (e.g. a role's state inside a [`crate::Snapshot`]) in the codec's format.
pub fn to_bytes<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    bincode::serde::encode_to_vec(value, config()).map_err(|e| e.to_string())
}

/// Decodes [`to_bytes`], checking the size limit and that no bytes are left over. Error, one line.
pub fn from_bytes<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(format!(
            "{} bytes, above the {MAX_MESSAGE_BYTES}-byte limit",
            bytes.len()
        ));
    }
    let (v, used): (T, usize) =
        bincode::serde::decode_from_slice(bytes, config()).map_err(|e| e.to_string())?;
    if used != bytes.len() {
        return Err(format!("{} trailing bytes", bytes.len() - used));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::*;

    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02x}")).collect()
    }

    fn sample_coarse() -> (Envelope, Coarse) {
        let env = Envelope::new(Topic::Coarse, "r1", Role::Continuum, 3, 0.5);
        let body = Coarse {
            d: vec![1.0, -2.5],
            v: vec![0.25],
            a: vec![],
            temperature: vec![],
            heat_flux: vec![],
            kinetic: 1.5,
            strain: 0.0,
        };
        (env, body)
    }

    /// Pins the wire format: a change here breaks every recording and every peer.
    #[test]
    fn golden_bytes_coarse() {
        let (env, body) = sample_coarse();
        let bytes = encode(Topic::Coarse, &env, &body).unwrap();
        assert_eq!(
            hex(&bytes),
            concat!(
                "0402",
                "0272 31",
                "03",
                "000000000000e03f",
                "00",
                "02",
                "000000000000f03f",
                "00000000000004c0",
                "01",
                "000000000000d03f",
                "00",
                "00",
                "00",
                "000000000000f83f",
                "0000000000000000"
            )
            .replace(' ', "")
        );
        let (e2, b2): (Envelope, Coarse) = decode(Topic::Coarse, "r1", &bytes).unwrap();
        assert_eq!((e2, b2), (env, body));
    }

    #[test]
    fn golden_bytes_envelope_of_setup_md() {
        let env = Envelope::new(Topic::SetupMd, "abc", Role::Md, 0, 0.0);
        let body = MdEnergy {
            kinetic: 0.0,
            potential_interior: 1.0,
            potential_boundary: 0.0,
        };
        let bytes = encode(Topic::SetupMd, &env, &body).unwrap();
        assert_eq!(
            hex(&bytes),
            concat!(
                "020203616263",
                "00",
                "0000000000000000",
                "01",
                "0000000000000000",
                "000000000000f03f",
                "0000000000000000"
            )
        );
    }

    #[test]
    fn decode_refuses_what_does_not_belong() {
        let (env, body) = sample_coarse();
        let bytes = encode(Topic::Coarse, &env, &body).unwrap();
        assert!(matches!(
            decode::<Coarse>(Topic::MdOut, "r1", &bytes),
            Err(CodecError::WrongSchema { .. })
        ));
        assert!(matches!(
            decode::<Coarse>(Topic::Coarse, "r2", &bytes),
            Err(CodecError::WrongRun { .. })
        ));
        let mut trailing = bytes.clone();
        trailing.push(0);
        assert!(matches!(
            decode::<Coarse>(Topic::Coarse, "r1", &trailing),
            Err(CodecError::Trailing { .. })
        ));
        for cut in [0, 1, 5, bytes.len() - 1] {
            assert!(matches!(
                decode::<Coarse>(Topic::Coarse, "r1", &bytes[..cut]),
                Err(CodecError::Malformed { .. })
            ));
        }
        let mut v2 = env.clone();
        v2.version = 99;
        let b = encode(Topic::Coarse, &v2, &body).unwrap();
        assert!(matches!(
            decode::<Coarse>(Topic::Coarse, "r1", &b),
            Err(CodecError::WrongVersion { .. })
        ));
        let mut s = env.clone();
        s.sender = Role::Md;
        let b = encode(Topic::Coarse, &s, &body).unwrap();
        assert!(matches!(
            decode::<Coarse>(Topic::Coarse, "r1", &b),
            Err(CodecError::WrongSender { .. })
        ));
    }

    #[test]
    fn a_length_prefix_above_the_limit_is_refused_without_allocating() {
        let env = Envelope::new(Topic::Coarse, "r1", Role::Continuum, 0, 0.0);
        let mut bytes = encode(Topic::Coarse, &env, &()).unwrap();
        // A Vec<f64> length of 2^40 elements (varint tag 0xfd + u64).
        bytes.push(0xfd);
        bytes.extend_from_slice(&(1u64 << 40).to_le_bytes());
        let r = decode::<Coarse>(Topic::Coarse, "r1", &bytes);
        assert!(matches!(r, Err(CodecError::Malformed { .. })), "{r:?}");
    }
}
