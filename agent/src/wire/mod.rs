//! The wire protocol: what robots say to each other, as bytes.
//!
//! The same encoded bytes travel through the in-process channel, iceoryx2 shared memory and
//! zenoh, so a message is a versioned, size-bounded value with a header that lets a receiver
//! drop anything from another protocol version, another run, or a corrupt buffer, and count it.

pub mod codec;
pub mod gbp;
pub mod message;
pub mod settle;

pub use codec::{DecodeError, DropCounters, MAX_MESSAGE_BYTES, decode, encode, encoded_len};
pub use gbp::{GBP_ITEMS_PER_MESSAGE, GbpItem, MeasurementFactor, chunk_items};
pub use message::{Envelope, Header, PROTOCOL_VERSION, Payload, WireEntry};
pub use settle::fold_counts;
