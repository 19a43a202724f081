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

/// Whether `new` differs enough from `old` (as last sent) to be sent again.
pub(super) fn moved(new: [f64; 2], old: [f64; 2]) -> bool {
    if old[0].is_nan() {
        return true;
    }
    (0..2).any(|k| {
        let d = (new[k] - old[k]).abs();
        d > SEND_REL_TOL * new[k].abs().max(old[k].abs()) && d > 0.0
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
    }
}
