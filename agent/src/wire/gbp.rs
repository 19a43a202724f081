//! The messages of the distributed-GBP fusion mode ([`crate::estimate::distributed`]): what
//! crosses the radio along a factor–variable edge whose two ends live on different robots,
//! plus the owners' beliefs every robot ranks from.
//!
//! Every item is canonical `(η, Λ)` (a unary factor is its own message: `(S, P)`), and every
//! item is *soft state*: the receiver replaces what it held under the same key, never adds.
//! So a duplicate is harmless (it replaces a value by itself), a lost item leaves the previous
//! one in place, and a reordered stale item is refused by its version: the measurement count
//! for a unary factor (it only grows, like the replica's entries), the sender's `(step, seq)`
//! header stamp for everything else (a restarted robot resumes at a later step).

use serde::{Deserialize, Serialize};

/// One GBP message. `node` and `edge` are patrol-graph ids (nodes fit u16: checked by the
/// agent; edges are u32 because a graph may have more edges than nodes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum GbpItem {
    /// The sender's measurement factor at `node`, to the node's owner: `count` readings with
    /// total precision `prec` and `Σ p z` = `sum`. Latest-wins by `count`.
    Unary {
        node: u16,
        count: u32,
        prec: f64,
        sum: f64,
    },
    /// Variable → factor: the belief of `node` (owned by the sender) without the message of
    /// edge factor `edge`, to the robot holding that factor.
    ToFactor {
        edge: u32,
        node: u16,
        eta: f64,
        lam: f64,
    },
    /// Factor → variable: edge factor `edge` (held by the sender) to its end `node`, owned by
    /// another robot.
    ToVariable {
        edge: u32,
        node: u16,
        eta: f64,
        lam: f64,
    },
    /// The belief of `node` by its owner `owner`, for every robot's ranking (not a
    /// factor–variable message: nothing is computed from it but the receiver's estimate of
    /// that node), versioned by the owner's `(step, seq)` when the value last moved, with the
    /// owner's simple and visit-weighted baselines there (`[mean, var]`; `None`: no reading
    /// held). Sent by the owner and carried on by any robot; latest-wins.
    Belief {
        node: u16,
        owner: u16,
        step: u64,
        seq: u64,
        eta: f64,
        lam: f64,
        simple: Option<[f64; 2]>,
        weighted: Option<[f64; 2]>,
    },
    /// The newest heartbeat (its step) the sender has heard of `robot`, relayed.
    Heartbeat { robot: u16, step: u64 },
    /// Anti-entropy of carried beliefs: the sender holds `held` beliefs of patch `patch` from
    /// `owner`, the newest at version `(step, seq)`, with checksum `sum` over their versions.
    Digest {
        patch: u16,
        owner: u16,
        held: u16,
        step: u64,
        seq: u64,
        sum: u64,
    },
    /// Robot `robot`'s measurement factor at `node`, carried for it towards the node's owner
    /// (custody): latest-wins by `count`, as [`GbpItem::Unary`].
    Factor {
        robot: u16,
        node: u16,
        count: u32,
        prec: f64,
        sum: f64,
    },
    /// Part `part` of robot `robot`'s record at `epoch` of a learned model (own or relayed;
    /// immutable, first wins): the epoch's model and that robot's statistics, see
    /// `estimate::distributed::epoch`. Only sent when κ is learned.
    ModelStat {
        robot: u16,
        epoch: u16,
        part: u8,
        a: f64,
        b: f64,
    },
}

/// Items per message of the 25-byte kinds (unary, edge messages). A worst-case item of those
/// encodes to 25 bytes (tag, u32 and u16 varints, two f64) and the worst-case header plus
/// payload tag, flag and length to 40, so 40 + 162 × 25 = 4090 ≤ [`super::MAX_MESSAGE_BYTES`]
/// (a unit test encodes that worst case, and that one item more does not fit). Messages are
/// cut by [`chunk_items`], which counts every kind at its own worst case.
pub const GBP_ITEMS_PER_MESSAGE: usize = 162;

/// Bytes of a message around its items, at worst (header, payload tag, hello flag, length).
const FRAME_WORST: usize = 40;

impl GbpItem {
    /// The most bytes this kind of item can encode to (varints at their longest).
    pub fn worst_len(&self) -> usize {
        match self {
            GbpItem::Unary { .. } | GbpItem::ToFactor { .. } | GbpItem::ToVariable { .. } => 25,
            // tag, node and owner (3 each), two u64 varints, two f64, two optional [f64; 2].
            GbpItem::Belief { .. } => 1 + 3 + 3 + 10 + 10 + 16 + 2 * 17,
            GbpItem::Heartbeat { .. } => 1 + 3 + 10,
            GbpItem::Digest { .. } => 1 + 3 + 3 + 3 + 10 + 10 + 10,
            GbpItem::Factor { .. } => 1 + 3 + 3 + 5 + 16,
            // tag, robot and epoch (3 each), part (one byte), two f64.
            GbpItem::ModelStat { .. } => 1 + 3 + 3 + 1 + 16,
        }
    }
}

/// A robot's measurement factor at one node as a message holds it: sent by the robot itself
/// ([`GbpItem::Unary`]) or carried for it by another ([`GbpItem::Factor`]). Both are one
/// factor to everyone who reads them (the owner's row, the held statistics, a signature).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasurementFactor {
    /// The robot that measured.
    pub robot: u16,
    /// The sender that carried it for `robot`; `None` when `robot` sent it itself.
    pub carrier: Option<u16>,
    pub node: u16,
    /// Readings in it, total precision and `Σ p z`.
    pub count: u32,
    pub prec: f64,
    pub sum: f64,
}

impl GbpItem {
    /// The measurement factor this item holds when `sender` sent it; `None` for the other
    /// kinds.
    pub fn measurement_factor(&self, sender: u16) -> Option<MeasurementFactor> {
        match *self {
            GbpItem::Unary {
                node,
                count,
                prec,
                sum,
            } => Some(MeasurementFactor {
                robot: sender,
                carrier: None,
                node,
                count,
                prec,
                sum,
            }),
            GbpItem::Factor {
                robot,
                node,
                count,
                prec,
                sum,
            } => Some(MeasurementFactor {
                robot,
                carrier: Some(sender),
                node,
                count,
                prec,
                sum,
            }),
            GbpItem::ToFactor { .. }
            | GbpItem::ToVariable { .. }
            | GbpItem::Belief { .. }
            | GbpItem::Heartbeat { .. }
            | GbpItem::Digest { .. }
            | GbpItem::ModelStat { .. } => None,
        }
    }
}

/// Cuts `items` into messages that fit [`super::MAX_MESSAGE_BYTES`] whatever their values, in
/// order (greedy on each item's [`GbpItem::worst_len`]).
pub fn chunk_items(items: &[GbpItem]) -> Vec<Vec<GbpItem>> {
    let budget = super::MAX_MESSAGE_BYTES - FRAME_WORST;
    let mut out: Vec<Vec<GbpItem>> = Vec::new();
    let mut used = budget;
    for item in items {
        let len = item.worst_len();
        if used + len > budget {
            out.push(Vec::new());
            used = 0;
        }
        used += len;
        if let Some(last) = out.last_mut() {
            last.push(*item);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{Envelope, Header, Payload, decode, encode};

    fn worst_header() -> Header {
        Header {
            version: u16::MAX,
            run_id: u64::MAX,
            sender: u16::MAX,
            seq: u64::MAX,
            step: u64::MAX,
        }
    }

    fn env(items: Vec<GbpItem>) -> Envelope {
        Envelope {
            header: worst_header(),
            payload: Payload::Gbp { hello: true, items },
        }
    }

    #[test]
    fn worst_case_message_fits_the_bound() {
        let worst = [
            GbpItem::Unary {
                node: u16::MAX,
                count: u32::MAX,
                prec: f64::MAX,
                sum: f64::MIN,
            },
            GbpItem::ToFactor {
                edge: u32::MAX,
                node: u16::MAX,
                eta: f64::MIN,
                lam: f64::MAX,
            },
            GbpItem::ToVariable {
                edge: u32::MAX,
                node: u16::MAX,
                eta: f64::MIN,
                lam: f64::MAX,
            },
        ];
        for item in worst {
            assert_eq!(item.worst_len(), 25);
            assert!(encode(&env(vec![item; GBP_ITEMS_PER_MESSAGE])).is_ok());
            assert!(
                encode(&env(vec![item; GBP_ITEMS_PER_MESSAGE + 1])).is_err(),
                "the item cap is not the largest that fits"
            );
        }
    }

    #[test]
    fn chunks_of_every_kind_at_their_worst_fit_and_are_full() {
        let worst = [
            GbpItem::Belief {
                node: u16::MAX,
                owner: u16::MAX,
                step: u64::MAX,
                seq: u64::MAX,
                eta: f64::MIN,
                lam: f64::MAX,
                simple: Some([f64::MIN, f64::MAX]),
                weighted: Some([f64::MIN, f64::MAX]),
            },
            GbpItem::Heartbeat {
                robot: u16::MAX,
                step: u64::MAX,
            },
            GbpItem::Digest {
                patch: u16::MAX,
                owner: u16::MAX,
                held: u16::MAX,
                step: u64::MAX,
                seq: u64::MAX,
                sum: u64::MAX,
            },
            GbpItem::Factor {
                robot: u16::MAX,
                node: u16::MAX,
                count: u32::MAX,
                prec: f64::MAX,
                sum: f64::MIN,
            },
            GbpItem::ModelStat {
                robot: u16::MAX,
                epoch: u16::MAX,
                part: u8::MAX,
                a: f64::MIN,
                b: f64::MAX,
            },
        ];
        for item in worst {
            let one = env(vec![item]);
            let bytes = encode(&one).unwrap().len();
            let bare = encode(&env(Vec::new())).unwrap().len();
            assert_eq!(bytes - bare, item.worst_len(), "{item:?}");
            let many = vec![item; 500];
            let chunks = chunk_items(&many);
            assert_eq!(chunks.iter().map(Vec::len).sum::<usize>(), 500);
            for c in &chunks {
                assert!(encode(&env(c.clone())).is_ok(), "{item:?}");
            }
            let mut over = chunks[0].clone();
            over.push(item);
            assert!(encode(&env(over)).is_err(), "{item:?}: chunk not full");
        }
        // Mixed kinds, in order.
        let mixed: Vec<GbpItem> = (0..400).map(|k| worst[k % worst.len()]).collect();
        let chunks = chunk_items(&mixed);
        assert_eq!(chunks.concat(), mixed);
        assert!(chunks.iter().all(|c| encode(&env(c.clone())).is_ok()));
        assert!(chunk_items(&[]).is_empty());
    }

    #[test]
    fn round_trip_and_malformed_bytes_are_errors() {
        let mut e = env(vec![
            GbpItem::Belief {
                node: 3,
                owner: 1,
                step: 7,
                seq: 2,
                eta: 1.5,
                lam: 2.0,
                simple: None,
                weighted: Some([0.5, 0.25]),
            },
            GbpItem::ToVariable {
                edge: 7,
                node: 4,
                eta: -0.5,
                lam: 0.25,
            },
        ]);
        e.header.version = crate::wire::PROTOCOL_VERSION;
        e.header.run_id = 9;
        let bytes = encode(&e).unwrap();
        assert_eq!(decode(&bytes, 9).unwrap(), e);
        for cut in 0..bytes.len() {
            assert!(decode(&bytes[..cut], 9).is_err(), "prefix {cut} decoded");
        }
        // An unknown item tag is malformed, not a panic.
        let mut bad = bytes.clone();
        // The last item is tag, edge 7 and node 4 (one byte each), then two f64.
        let tag_at = bytes.len() - 19;
        bad[tag_at] = 9;
        assert!(decode(&bad, 9).is_err());
    }
}
