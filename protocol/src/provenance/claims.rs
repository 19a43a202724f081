//! What in a message is one robot's data that others carry on: the *claims* a robot's own
//! key signs, found where they travel, and taken out where their signature fails.
//!
//! * Replica (`Payload::Stats`): every statistics entry, signed by its row's owner
//!   (`robot`), whoever sends it: the sender's own entry and the ones it relays.
//! * Mode `gbp` (`Payload::Gbp`): a measurement factor, sent by its robot as `Unary` and
//!   carried by others as `Factor { robot, .. }` (one claim for both, so a carrier passes on
//!   the measurer's signature); a node's `Belief` by its `owner`; a learned-model record
//!   (`ModelStat`) by its `robot`.
//! * Presence (mode `gbp`): a relayed `Heartbeat { robot, step }` by that `robot`, and the
//!   sender's own presence at its message's step ([`OWN_PRESENCE`]), which it signs with
//!   every `gbp` message so that a receiver holds its signature to relay. Without this, a
//!   member could relay fresh heartbeats of a dead robot and keep it looking alive, holding
//!   off its takeover (docs/model.md §17).
//!
//! The rest of a message (visits, digests, edge messages) is the sender's own word, covered
//! by the sender's signature over the whole message ([`super::Provenance`]).
//! A claim's bytes are a domain tag, the run id and the claim's postcard encoding, so a
//! signature made in one run, or for another kind of claim, verifies nowhere else.

use serde::Serialize;
use swarmrank_agent::wire::{Envelope, GbpItem, Payload, WireEntry};

/// Separates these signatures from every other use of a member's key.
const CLAIM_DOMAIN: &[u8] = b"swarmrank/claim/v1";

/// The canonical form that is signed.
#[derive(Serialize)]
enum Claim<'a> {
    Entry(&'a WireEntry),
    Factor {
        robot: u16,
        node: u16,
        count: u32,
        prec: f64,
        sum: f64,
    },
    Item(&'a GbpItem),
    /// `robot` was alive at its step `step` (last: the other variants' bytes stay as they
    /// were).
    Presence {
        robot: u16,
        step: u64,
    },
}

/// The [`Found::index`] of a `gbp` message's own presence claim: not an item, never taken out
/// (its sender's message signature already vouches for the header).
pub const OWN_PRESENCE: usize = usize::MAX;

/// One claim of a message: its position in the payload's list, its author and the bytes
/// its author signs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Found {
    pub index: usize,
    pub author: u16,
    pub bytes: Vec<u8>,
}

fn claim_bytes(run_id: u64, claim: &Claim<'_>) -> Vec<u8> {
    let mut out = Vec::with_capacity(CLAIM_DOMAIN.len() + 8 + 48);
    out.extend_from_slice(CLAIM_DOMAIN);
    out.extend_from_slice(&run_id.to_le_bytes());
    // A claim of plain numbers always encodes.
    match postcard::to_extend(claim, out) {
        Ok(v) => v,
        Err(_) => unreachable!("a claim of numbers encodes"),
    }
}

/// The author and claim of a GBP item, if it carries one.
fn item_claim(sender: u16, item: &GbpItem) -> Option<(u16, Claim<'_>)> {
    // One claim for both ways a measurement factor travels: the carrier passes on the
    // measurer's signature.
    if let Some(f) = item.measurement_factor(sender) {
        let claim = Claim::Factor {
            robot: f.robot,
            node: f.node,
            count: f.count,
            prec: f.prec,
            sum: f.sum,
        };
        return Some((f.robot, claim));
    }
    match *item {
        GbpItem::Belief { owner, .. } => Some((owner, Claim::Item(item))),
        GbpItem::ModelStat { robot, .. } => Some((robot, Claim::Item(item))),
        GbpItem::Heartbeat { robot, step } => Some((robot, Claim::Presence { robot, step })),
        GbpItem::Unary { .. }
        | GbpItem::Factor { .. }
        | GbpItem::ToFactor { .. }
        | GbpItem::ToVariable { .. }
        | GbpItem::Digest { .. } => None,
    }
}

/// Every claim of `env`, in payload order, a `gbp` message's own presence last.
pub fn claims(env: &Envelope) -> Vec<Found> {
    let run_id = env.header.run_id;
    let sender = env.header.sender;
    match &env.payload {
        Payload::Stats { entries } => entries
            .iter()
            .enumerate()
            .map(|(index, e)| Found {
                index,
                author: e.robot,
                bytes: claim_bytes(run_id, &Claim::Entry(e)),
            })
            .collect(),
        Payload::Gbp { items, .. } => {
            let mut found: Vec<Found> = items
                .iter()
                .enumerate()
                .filter_map(|(index, item)| {
                    let (author, claim) = item_claim(sender, item)?;
                    Some(Found {
                        index,
                        author,
                        bytes: claim_bytes(run_id, &claim),
                    })
                })
                .collect();
            let presence = Claim::Presence {
                robot: sender,
                step: env.header.step,
            };
            found.push(Found {
                index: OWN_PRESENCE,
                author: sender,
                bytes: claim_bytes(run_id, &presence),
            });
            found
        }
        Payload::Visit { .. } | Payload::Digest { .. } => Vec::new(),
    }
}

/// Removes the payload's entries or items at the positions in `drop` (ascending;
/// [`OWN_PRESENCE`] is none of them).
pub fn remove(env: &mut Envelope, drop: &[usize]) {
    fn retain<T>(list: &mut Vec<T>, drop: &[usize]) {
        let mut i = 0;
        list.retain(|_| {
            let keep = drop.binary_search(&i).is_err();
            i += 1;
            keep
        });
    }
    match &mut env.payload {
        Payload::Stats { entries } => retain(entries, drop),
        Payload::Gbp { items, .. } => retain(items, drop),
        Payload::Visit { .. } | Payload::Digest { .. } => {}
    }
}
