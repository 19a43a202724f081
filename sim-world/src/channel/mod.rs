//! The radio channel between agents, as the world simulates it: range, loss, latency with
//! jitter (which reorders), duplication, a per-agent bandwidth cap and partitions.
//!
//! Everything is seeded (`Stream::Channel`) and iterates receivers in id order, so a seed fixes
//! every delivery. With the default settings (global range, no loss, no latency) every message
//! sent at step t reaches every other agent at step t + 1 in send order — the paper's "upon new
//! data" channel — and the in-process runner skips the model entirely.

/// The `[comms]` table, defined in the protocol (it travels in the world plan).
pub use swarmrank_protocol::comms;
pub mod link;

pub use comms::{CommsConfig, Partition};
pub use link::{Channel, ChannelStats};
