//! Anti-entropy bookkeeping: when to send a digest, which rows peers' digests showed them
//! to be behind on, and where the resend of each such row has got to.
//!
//! "Upon new data" messages reach everyone only if nothing is lost; a replica that missed
//! some (a crashed and restarted agent, a robot out of range) would otherwise learn an
//! entry again only when its owner re-measures that node. Digests close the gap: each agent
//! periodically says how much of every row it holds (the row sums, which only grow), and a
//! peer holding more of a row resends that row's entries. Merging is max-count, so resending
//! what the receiver already has is harmless, just traffic — bounded by a per-announcement
//! cap, with the rest carried over to the next announcement.

use crate::estimate::StatsTable;
use crate::wire::MAX_MESSAGE_BYTES;

/// Entries per resend message. A worst-case entry encodes to 53 bytes (two u16, a u32 and a
/// u64 as varints, four f64) and the worst-case header plus payload tag and length to 39, so
/// 39 + 76 × 53 = 4067 ≤ [`MAX_MESSAGE_BYTES`] (a unit test encodes that worst case).
pub const RESEND_ENTRIES_PER_MESSAGE: usize = 76;

/// Largest team whose digest always fits one message: 39 bytes of header and framing plus 10
/// per row (a u64 varint), within [`MAX_MESSAGE_BYTES`].
pub const MAX_DIGEST_ROWS: usize = (MAX_MESSAGE_BYTES - 39) / 10;

#[derive(Debug, Clone)]
pub(crate) struct AntiEntropy {
    every: u64,
    cap: usize,
    last_digest: Option<u64>,
    /// Rows some peer's digest showed it to be behind on, still to be resent.
    owed: Vec<bool>,
    /// Per owed row, the node the resend continues from.
    cursor: Vec<usize>,
}

impl AntiEntropy {
    pub(crate) fn new(every: u64, cap: usize, robots: usize) -> Self {
        AntiEntropy {
            every,
            cap,
            last_digest: None,
            owed: vec![false; robots],
            cursor: vec![0; robots],
        }
    }

    /// Whether this announcement carries a digest: always at start (a restarted agent asks
    /// for everything at once), then once `every` steps have passed since the last.
    pub(crate) fn digest_due(&self, step: u64, at_start: bool) -> bool {
        if self.every == 0 {
            return false;
        }
        match self.last_digest {
            _ if at_start => true,
            None => true,
            Some(last) => step >= last.saturating_add(self.every),
        }
    }

    pub(crate) fn digest_sent(&mut self, step: u64) {
        self.last_digest = Some(step);
    }

    /// A peer's digest (length already checked): rows this replica holds more of are owed.
    /// Nothing is owed when resending is off (`cap` 0).
    pub(crate) fn on_digest(&mut self, table: &StatsTable, rows: &[u64]) {
        if self.cap == 0 {
            return;
        }
        for (r, &theirs) in rows.iter().enumerate() {
            if table.row_version(r) > theirs {
                // An owed row keeps its cursor: restarting it on every digest would never
                // finish a row longer than the cap while digests keep coming.
                self.owed[r] = true;
            }
        }
    }

    /// The (robot, node) keys to resend now: non-empty entries of owed rows, rows then nodes
    /// ascending, at most `cap`; the rest stays owed for the next announcement.
    pub(crate) fn take_resend(&mut self, table: &StatsTable) -> Vec<(u16, u16)> {
        let mut keys = Vec::new();
        if self.cap == 0 {
            return keys;
        }
        let nodes = table.nodes();
        for r in 0..self.owed.len() {
            if !self.owed[r] {
                continue;
            }
            let row = table.row(r);
            let mut node = self.cursor[r];
            while node < nodes {
                if !row[node].is_empty() {
                    if keys.len() == self.cap {
                        self.cursor[r] = node;
                        return keys;
                    }
                    // Robots < team ≤ u16 range and nodes ≤ u16::MAX: checked by `Agent::new`.
                    keys.push((r as u16, node as u16));
                }
                node += 1;
            }
            self.owed[r] = false;
            self.cursor[r] = 0;
        }
        keys
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{Envelope, Header, Payload, WireEntry, encode};

    fn worst_header() -> Header {
        Header {
            version: u16::MAX,
            run_id: u64::MAX,
            sender: u16::MAX,
            seq: u64::MAX,
            step: u64::MAX,
        }
    }

    #[test]
    fn worst_case_resend_and_digest_fit_the_bound() {
        let e = WireEntry {
            robot: u16::MAX,
            node: u16::MAX,
            count: u32::MAX,
            prec_sum: f64::MAX,
            weighted_sum: f64::MIN,
            sq_sum: f64::MAX,
            pose_var_sum: f64::MAX,
            stamp: u64::MAX,
        };
        let full = Envelope {
            header: worst_header(),
            payload: Payload::Stats {
                entries: vec![e; RESEND_ENTRIES_PER_MESSAGE],
            },
        };
        assert!(encode(&full).is_ok());
        let over = Envelope {
            header: worst_header(),
            payload: Payload::Stats {
                entries: vec![e; RESEND_ENTRIES_PER_MESSAGE + 1],
            },
        };
        assert!(encode(&over).is_err(), "the chunk size is not the largest");
        let digest = Envelope {
            header: worst_header(),
            payload: Payload::Digest {
                rows: vec![u64::MAX; MAX_DIGEST_ROWS],
            },
        };
        assert!(encode(&digest).is_ok());
    }

    #[test]
    fn resend_is_capped_ordered_and_carried_over() {
        let mut t = StatsTable::new(3, 5);
        for (r, n) in [(0, 1), (0, 4), (2, 0), (2, 2), (2, 3)] {
            t.record_own(r, n, 0.5, 1.0).unwrap();
        }
        let mut ae = AntiEntropy::new(1, 2, 3);
        ae.on_digest(&t, &[0, 0, 1]);
        assert_eq!(ae.take_resend(&t), vec![(0, 1), (0, 4)]);
        assert_eq!(ae.take_resend(&t), vec![(2, 0), (2, 2)]);
        assert_eq!(ae.take_resend(&t), vec![(2, 3)]);
        assert_eq!(ae.take_resend(&t), vec![]);
        // A peer that holds as much is owed nothing.
        ae.on_digest(&t, &[2, 0, 3]);
        assert_eq!(ae.take_resend(&t), vec![]);
    }

    #[test]
    fn digest_schedule() {
        let mut ae = AntiEntropy::new(10, 5, 2);
        assert!(ae.digest_due(3, false));
        ae.digest_sent(3);
        assert!(!ae.digest_due(12, false));
        assert!(ae.digest_due(12, true));
        assert!(ae.digest_due(13, false));
        assert!(!AntiEntropy::new(0, 5, 2).digest_due(0, true));
    }
}
