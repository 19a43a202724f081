//! The channel model's totals ([`ChannelStats`]): kept by sim-world's channel, reported in
//! run.json and carried to the coordinator in every [`crate::frames::StepRecord`] and the
//! world's summary, as one type (postcard: the fields in declaration order).

use serde::{Deserialize, Serialize};

/// What the channel did, for the run summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChannelStats {
    /// Message copies handed to receivers.
    pub delivered: u64,
    pub dropped_range: u64,
    pub dropped_loss: u64,
    pub dropped_partition: u64,
    pub dropped_bandwidth: u64,
    pub duplicated: u64,
    /// Message copies for receivers that were not alive: skipped at send time, or queued and
    /// dropped when the receiver was killed (the channel's `forget_receiver`).
    pub dropped_dead: u64,
}
