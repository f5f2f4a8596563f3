//! The AtP wire format: every message that crosses between the `continuum`, `md` and `bridge` processes,
//! the topics they travel on, the envelope that heads each one, and the codec (DESIGN §5).
//!
//! Shape rules, so that 2D/3D and the thermal coupling fit without a breaking change:
//! - the spatial dimension travels as data (`dim`), never in a type;
//! - bulk arrays are flat `Vec<f64>`, components interleaved (`x[i*dim + k]`), and arrays indexed by
//!   MD sub-step are `[substep][site][component]`;
//! - fields that a scene does not use are sent empty (e.g. temperatures when `thermal = false`).
//!
//! All quantities are in the scene's unit system, named in every setup message ([`Units`]).
#![deny(missing_docs)]

pub mod codec;
pub mod layout;
pub mod messages;
pub mod topics;

pub use codec::{
    decode, encode, from_bytes, peek_envelope, to_bytes, CodecError, Envelope, MAX_MESSAGE_BYTES,
    SCHEMA_VERSION,
};
pub use messages::*;
pub use topics::{Role, Topic};
