//! Distributed GBP: fusion mode `gbp`, where robots exchange GBP messages over the radio
//! instead of replicating everyone's statistics ([`super::stats_table`], mode `replica`).
//!
//! # Who holds what (the Robot Web rule)
//!
//! Every factor lives on exactly one robot, and a message crosses the radio only along a
//! factor–variable edge whose two ends live on different robots (Murai et al., "A Robot Web
//! for Distributed Many-Device Localisation", T-RO 2024):
//!
//! * **Variables by spatial ownership.** Node `i`'s variable lives on one robot, chosen by a
//!   deterministic partition of the patrol graph into connected breadth-first patches of
//!   near-equal size ([`ownership`]), computed by every robot from the map and the team size
//!   alone. Who owns a patch is a function of who is believed alive ([`membership`],
//!   [`rendezvous`]): robot `p` while it lives, otherwise the next live robot of the patch's
//!   rendezvous order, and back to `p` when it restarts (docs/model.md §17).
//! * **Measurement factors on the robot that measured.** Robot `r` holds one factor per node
//!   it visited, the sum of its readings there `(P_ri, S_ri)`. A unary factor's message to its
//!   variable is the factor itself, so `r` sends it to the owner ([`crate::wire::GbpItem::Unary`],
//!   latest-wins by reading count) — or, as the owner, to the patch's backup, which keeps it so
//!   an owner's death loses none; to an owner out of contact it goes as a carried factor that
//!   other robots take custody of ([`GbpItem::Factor`](crate::wire::GbpItem::Factor)). The owner
//!   adds the latest factor of each robot: every reading counts exactly once, which is the "no
//!   double counting" rule.
//! * **Edge (smoothness) factors on the owner of their lower-id end.** An edge inside one
//!   patch is entirely local; a *cut* edge exchanges a variable → factor message one way and
//!   a factor → variable message the other, each computed only by the robot that holds its
//!   source.
//! * **Beliefs carried for ranking.** Every robot ranks every node: its own beliefs where it
//!   owns the node, else the newest owner belief it carries ([`carried`]: from the owner or
//!   relayed by any robot, with digests and anti-entropy), Unknown where it has none. A
//!   carried belief is an estimate only; it never enters a factor, so it cannot be counted
//!   twice. It brings the owner's simple and visit-weighted baselines with it.
//!
//! **Why this scheme and not robot-local copies tied by inter-robot factors:** copies of one
//! node on several robots are tied by equality (infinite-precision) factors, which GBP handles
//! only approximately (a finite tie precision moves the fixed point away from the exact solve;
//! a very stiff one destroys the diagonal dominance that guarantees convergence, docs/model.md §7).
//! With ownership the distributed factor graph *is* the centralised one, cut into patches, so
//! its fixed point is exactly the centralised GBP fixed point, whose means are the exact solve
//! (walk-summable model: any asynchronous schedule, with stale or lost messages, converges,
//! docs/model.md §7). A takeover hands over no state: every robot resends its own factors to
//! the new owner (and the backup already held the old owner's), and every owner keeps only the
//! latest factor per robot, so a half-finished hand-over can delay the fixed point but never
//! count a reading twice.
//!
//! # Messages
//!
//! Canonical `(η, Λ)` items in [`crate::wire::Payload::Gbp`] (versioned postcard, bounded by
//! [`crate::wire::MAX_MESSAGE_BYTES`], at most [`crate::wire::GBP_ITEMS_PER_MESSAGE`] items).
//! Every item is soft state replacing the receiver's copy: duplicates are harmless, a lost
//! item leaves the old one in place, a stale reordered one is refused by its version (the
//! reading count for unary factors, the sender's `(step, seq)` [`Stamp`] for the rest). A
//! robot sends what changed since it last sent it (`outbox`) plus a small round-robin
//! refresh of everything, which is what repairs loss without acknowledgements. A robot that
//! (re)starts says hello; its peers then resend all they owe it, and it rebuilds its own
//! factors from its journal.
//!
//! # The learned model
//!
//! With `smoothness_kappa = "auto"` the swarm learns κ and every robot's noise scale by
//! *epochs* ([`epoch`], docs/model.md §16): each robot publishes, per epoch, a few sums
//! computed where its factors live ([`model_stats`]: its edge factors' expected squared
//! increments from their pairwise beliefs, which components it has data in, its own
//! readings' scatter); once a robot holds every robot's record of an epoch it computes the
//! next model from them, the same bits on every robot, and re-weighs its patch. Between
//! epochs the model is fixed, so the fixed point is the exact solve of the current model. A
//! robot dead for good is not waited for once suspected: the epochs go on without its record
//! (its patch, edges and readings, is its new owner's), and a switch that left out a
//! different set of robots than the one before makes everyone publish once more, so robots
//! that suspected it at different moments end on one model. A takeover rebuilds the patch
//! under the current model and its robust weights, so the fixed point is still the exact
//! solve of the learned, weighted model.
//!
//! # What this mode does not do
//!
//! Readings are attributed to their node as they are (pose-aware attribution is refused,
//! [`DistributedError::UnsupportedFit`]: its widening needs the field's gradient from every
//! robot's means). Robust kernels discount a robot only at the nodes where its rows disagree
//! (no robot reliabilities, `reweight`). Cut-edge messages cross one radio hop only (they
//! are not carried).

pub mod carried;
#[cfg(test)]
mod carry_tests;
mod custody;
pub mod epoch;
#[cfg(test)]
mod learn_tests;
mod local;
pub mod membership;
pub mod model_stats;
mod outbox;
pub mod ownership;
pub mod peer;
pub mod rendezvous;
mod reweight;
#[cfg(test)]
mod tests;

pub use outbox::SEND_REL_TOL;
pub use ownership::Ownership;
pub use peer::{DistributedGbp, ItemTally};

use crate::estimate::model::ModelError;

/// Version of a non-unary item: the sender's header `(step, seq)`, compared
/// lexicographically. A restarted robot resumes at a later step, so its messages supersede
/// its previous incarnation's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Stamp {
    pub step: u64,
    pub seq: u64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DistributedError {
    #[error("fusion = \"gbp\" needs {0}")]
    UnsupportedFit(&'static str),
    #[error("robot id {id} is outside a team of {team} (at most 65536)")]
    BadId { id: u16, team: usize },
    #[error("graph has {0} nodes; the wire protocol addresses at most 65535")]
    TooManyNodes(usize),
    #[error("node {node} out of range ({nodes} nodes)")]
    NodeOutOfRange { node: usize, nodes: usize },
    #[error("reading {value} with precision {precision} is not data (need finite, precision > 0)")]
    BadReading { value: f64, precision: f64 },
    #[error("model: {0}")]
    Model(#[from] ModelError),
}
