//! Measurement factors carried for other robots towards their owners (custody;
//! docs/model.md §17).
//!
//! A robot that has not heard a node's owner directly for a while sends its factor there as
//! [`crate::wire::GbpItem::Factor`] (its own id inside), asking whoever hears it to carry it;
//! a robot in contact with the owner sends a plain [`crate::wire::GbpItem::Unary`]. A robot
//! that hears a `Factor` it neither owns nor backs up takes custody: it keeps the newest copy
//! per `(robot, node)` (latest-wins by reading count, so the owner counts it once however many
//! copies reach it) and forwards a few per announcement, round-robin. A copy it forwards while
//! in contact with the owner is handed over and dropped (the measurer's own refresh repairs a
//! loss), and so is a copy it hears another custodian forward (that one carries it on: a
//! factor moves along a chain of robots instead of flooding them all). What a robot carries
//! for others is capped; the oldest copy goes first, and every drop is counted. Memory and
//! bytes per announcement are bounded whatever the team size.

use super::local::UnaryRow;
use crate::wire::GbpItem;

/// Factors a robot carries for others at most.
pub const CUSTODY_CAP: usize = 64;
/// Carried factors forwarded per announcement.
pub const CUSTODY_PER_ANNOUNCEMENT: usize = 8;
/// An owner heard directly within this many steps is "in contact": factors go to it plainly.
pub const IN_CONTACT_STEPS: u64 = 50;

#[derive(Debug, Clone, Default)]
pub struct Custody {
    /// `(node, factor)`, oldest taken first.
    held: Vec<(u16, UnaryRow)>,
    cursor: usize,
    /// Copies dropped because the store was full.
    pub dropped: u64,
}

impl Custody {
    /// A carried factor heard from its measurer (`from_measurer`) or from another
    /// custodian: taken into custody when new, or newer than the copy held from the measurer;
    /// a held copy no newer than another custodian's is yielded to it. Returns whether it
    /// changed what is carried.
    pub fn offer(&mut self, node: u16, row: UnaryRow, from_measurer: bool) -> bool {
        if let Some(i) = self
            .held
            .iter()
            .position(|(n, r)| *n == node && r.robot == row.robot)
        {
            let held = self.held[i].1.count;
            if !from_measurer && held <= row.count {
                self.held.remove(i);
                if self.cursor > i {
                    self.cursor -= 1;
                }
                return true;
            }
            if held >= row.count {
                return false;
            }
            self.held[i].1 = row;
            return true;
        }
        self.held.push((node, row));
        if self.held.len() > CUSTODY_CAP {
            self.held.remove(0);
            self.cursor = self.cursor.saturating_sub(1);
            self.dropped += 1;
        }
        true
    }

    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.held.len()
    }

    #[cfg(test)]
    pub fn is_empty(&self) -> bool {
        self.held.is_empty()
    }

    /// Up to `k` carried factors to forward, round-robin; those whose owner is in contact
    /// (`in_contact(node)`) are handed over and no longer carried.
    pub fn take(&mut self, k: usize, in_contact: impl Fn(u16) -> bool) -> Vec<GbpItem> {
        let mut out = Vec::new();
        for _ in 0..self.held.len() {
            if out.len() == k || self.held.is_empty() {
                break;
            }
            let i = self.cursor % self.held.len();
            let (node, r) = self.held[i];
            out.push(GbpItem::Factor {
                robot: r.robot,
                node,
                count: r.count,
                prec: r.prec,
                sum: r.sum,
            });
            if in_contact(node) {
                self.held.remove(i);
                self.cursor = i;
            } else {
                self.cursor = i + 1;
            }
        }
        out
    }

    pub fn heap_bytes(&self) -> usize {
        self.held.capacity() * std::mem::size_of::<(u16, UnaryRow)>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(robot: u16, count: u32) -> UnaryRow {
        UnaryRow {
            robot,
            count,
            prec: f64::from(count),
            sum: 0.5,
        }
    }

    #[test]
    fn latest_wins_capped_with_drops_counted_and_handed_over_in_contact() {
        let mut c = Custody::default();
        assert!(c.offer(3, row(1, 2), true));
        assert!(!c.offer(3, row(1, 2), true), "same count");
        assert!(!c.offer(3, row(1, 1), true), "older");
        assert!(c.offer(3, row(1, 4), true));
        assert_eq!(c.len(), 1);
        // Another custodian forwards an older copy: kept; as new: yielded.
        assert!(!c.offer(3, row(1, 3), false));
        assert!(c.offer(3, row(1, 4), false));
        assert!(c.is_empty());
        assert!(c.offer(3, row(1, 4), false), "a custodian's copy, new here");
        assert_eq!(c.len(), 1);
        for k in 0..CUSTODY_CAP as u16 {
            c.offer(100 + k, row(2, 1), true);
        }
        assert_eq!((c.len(), c.dropped), (CUSTODY_CAP, 1));
        // Out of contact: forwarded round-robin, kept.
        let first = c.take(CUSTODY_PER_ANNOUNCEMENT, |_| false);
        assert_eq!(first.len(), CUSTODY_PER_ANNOUNCEMENT);
        assert_eq!(c.len(), CUSTODY_CAP);
        let second = c.take(CUSTODY_PER_ANNOUNCEMENT, |_| false);
        assert_ne!(first, second);
        // In contact: handed over.
        let all = c.take(usize::MAX, |_| true);
        assert_eq!(all.len(), CUSTODY_CAP);
        assert!(c.is_empty());
        assert!(c.take(4, |_| true).is_empty());
    }
}
