//! Message types exchanged between agents.

use serde::{Deserialize, Serialize};

use super::gbp::GbpItem;

/// Bumped whenever the encoding of [`Envelope`] changes; receivers drop other versions.
/// 2: [`Payload::Digest`] (anti-entropy). 4: [`Payload::Gbp`] (distributed-GBP fusion).
/// 5: carried beliefs, heartbeats, belief digests and relayed factors in [`Payload::Gbp`].
/// 6: learned-model records (`GbpItem::ModelStat`) in [`Payload::Gbp`].
pub const PROTOCOL_VERSION: u16 = 6;

/// Fixed header on every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    pub version: u16,
    /// Identifies one run (one launch); a message from a stale swarm sharing the bus is dropped.
    pub run_id: u64,
    pub sender: u16,
    /// Per-sender sequence number, starting at 0 and growing by one per message sent.
    pub seq: u64,
    /// The sender's simulation step when it sent the message.
    pub step: u64,
}

/// One (robot, node) entry of the sufficient-statistics table as sent on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WireEntry {
    /// Owner of the row (the robot that took these measurements).
    pub robot: u16,
    pub node: u16,
    pub count: u32,
    pub prec_sum: f64,
    pub weighted_sum: f64,
    pub sq_sum: f64,
    /// `Σ` of the readings' per-axis pose variances (m²); 0 without pose uncertainty.
    pub pose_var_sum: f64,
    /// The owner's row version when this entry last changed (see the statistics table).
    pub stamp: u64,
}

/// What a message says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Payload {
    /// "I reached `node` and will go to `next`" (SEBS intentions and shared idleness).
    Visit { node: u16, next: u16 },
    /// Table entries: the sender's own new entry first, then entries of other robots it
    /// learned since its last message (relay). Receivers merge by max count.
    Stats { entries: Vec<WireEntry> },
    /// Anti-entropy: "this is how much of each robot's row I hold". `rows[r]` is the sum of
    /// the counts of robot r's row in the sender's replica (one per team member). A receiver
    /// that holds more of some row resends that row's entries, so a replica that missed
    /// messages catches up. Last variant, so the tags of the others stay as they were.
    Digest { rows: Vec<u64> },
    /// Distributed-GBP messages (fusion mode `gbp`, see [`super::gbp`]); `hello` says the
    /// sender has just (re)started and holds nothing from its peers, so they resend what they
    /// owe it. Last variant, so the tags of the others stay as they were.
    Gbp { hello: bool, items: Vec<GbpItem> },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    pub header: Header,
    pub payload: Payload,
}
