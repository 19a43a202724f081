//! What a robot still owes its peers: which of its outgoing GBP items changed since it last
//! sent them, and the round-robin refresh that makes a lost item harmless.
//!
//! Every item a robot can send has a fixed slot: its unary factor at each node it does not
//! own, two per kept edge (the variable → factor or factor → variable message whose receiver
//! is elsewhere, one per end), and the belief of each owned node. A slot remembers the value
//! last sent; an item is *due* when its value moved by more than [`SEND_REL_TOL`] (relative)
//! since, or when a peer's hello cleared the slot. Due items go first, scanned from a rotating
//! cursor so a capped message does not starve the tail; then up to `refresh` slots are resent
//! whatever their state, cycling over all of them. On a lossy channel the refresh is what
//! eventually carries the final value of every message (there is no acknowledgement).

/// An item is due when it moved by more than this fraction of its magnitude since it was last
/// sent. Far below the 1e-6 exactness target: the fixed point the peers see differs from the
/// exact one by about this times the GBP condition number (tiny here, docs/model.md §7).
pub const SEND_REL_TOL: f64 = 1e-12;

/// The value last sent in one slot (NaN: never sent, or cleared by a hello).
#[derive(Debug, Clone)]
pub(super) struct Outbox {
    pub last: Vec<[f64; 2]>,
    /// Rotating start of the due scan and the refresh cursor.
    pub scan: usize,
    pub refresh: usize,
}

/// The coarser tolerance of an exchange round between announcements: a round sends only
/// what moved by more than this fraction, so the tail of a patch's convergence (changes far
/// below any ranking's resolution) does not cost a message every round. The announcements
/// at visits and in the settle phase still send at [`SEND_REL_TOL`], so the fixed point the
/// peers end on is the same.
pub const ROUND_REL_TOL: f64 = 1e-6;

/// The tolerance of an owner's beliefs in an exchange round. A belief is sent for the
/// receivers' rankings only: no message, factor or statistic is computed from it, so the
/// tail of its convergence (a relative move of 1e-4 is a thousandth of a posterior standard
/// deviation or less at these noise levels) need not go out every round. Announcements still
/// send beliefs at [`SEND_REL_TOL`], so after the settle phase every robot holds the exact
/// value.
pub const BELIEF_ROUND_REL_TOL: f64 = 1e-4;

/// What one message of a robot's own items sends: the tolerances below which a slot is not
/// due, and whether it refreshes a learning record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SendRule {
    /// Unary factors and edge messages.
    pub tol: f64,
    /// Owner beliefs.
    pub belief_tol: f64,
    /// Resend one complete learning record round-robin (records accepted or published since
    /// the last message go out whatever this says).
    pub refresh_records: bool,
}

impl SendRule {
    /// An announcement (a visit, the settle phase): everything that moved at all, and the
    /// records' refresh, which repairs a lost record.
    pub const ANNOUNCEMENT: SendRule = SendRule {
        tol: SEND_REL_TOL,
        belief_tol: SEND_REL_TOL,
        refresh_records: true,
    };
    /// An exchange round between announcements: what moved by more than [`ROUND_REL_TOL`]
    /// ([`BELIEF_ROUND_REL_TOL`] for beliefs), new and relayed records, and a records'
    /// refresh only while a run of epochs is under way (the caller adds that). The refresh
    /// of one record every round (four a step, for the whole run, settled or not) was a
    /// third of everything mode `gbp` sent with a learned model; while learning it is also
    /// what carries records between visits to robots out of range of their authors, so it
    /// stays there, and a settled swarm repairs a lost record at its announcements.
    pub const ROUND: SendRule = SendRule {
        tol: ROUND_REL_TOL,
        belief_tol: BELIEF_ROUND_REL_TOL,
        refresh_records: false,
    };
}

/// Whether `new` differs enough from `old` (as last sent) to be sent again.
pub(super) fn moved(new: [f64; 2], old: [f64; 2]) -> bool {
    moved_by(new, old, SEND_REL_TOL)
}

/// [`moved`] under the relative tolerance `tol`.
pub(super) fn moved_by(new: [f64; 2], old: [f64; 2], tol: f64) -> bool {
    if old[0].is_nan() {
        return true;
    }
    (0..2).any(|k| {
        let d = (new[k] - old[k]).abs();
        d > tol * new[k].abs().max(old[k].abs()) && d > 0.0
    })
}

impl Outbox {
    pub fn new(slots: usize) -> Outbox {
        Outbox {
            last: vec![[f64::NAN; 2]; slots],
            scan: 0,
            refresh: 0,
        }
    }

    pub fn slots(&self) -> usize {
        self.last.len()
    }

    /// Forgets what slot `k` last sent, so it is due again.
    pub fn clear(&mut self, k: usize) {
        self.last[k] = [f64::NAN; 2];
    }

    pub fn heap_bytes(&self) -> usize {
        self.last.capacity() * std::mem::size_of::<[f64; 2]>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moved_is_relative_and_nan_means_due() {
        assert!(moved([1.0, 2.0], [f64::NAN; 2]));
        assert!(!moved([1.0, 2.0], [1.0, 2.0]));
        assert!(!moved([1.0 + 1e-14, 2.0], [1.0, 2.0]));
        assert!(moved([1.0 + 1e-9, 2.0], [1.0, 2.0]));
        assert!(moved([0.0, 1e-300], [0.0, 0.0]));
        assert!(!moved([0.0, 0.0], [0.0, 0.0]));
        assert!(!moved_by([1.0 + 1e-9, 2.0], [1.0, 2.0], ROUND_REL_TOL));
        assert!(moved_by([1.0 + 1e-5, 2.0], [1.0, 2.0], ROUND_REL_TOL));
    }
}
