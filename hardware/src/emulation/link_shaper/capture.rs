//! What crossed a relay, kept for inspection (the tee): the first bytes of each direction,
//! so a test can check whether a known payload travelled in the clear.

use std::sync::Mutex;

/// Which way bytes went through a relay.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From the connecting side to the upstream it was relayed to.
    Forward,
    /// From the upstream back to the connecting side.
    Back,
}

/// A snapshot of a tee: the first bytes seen each way (up to the tee's limit), all
/// connections of the link concatenated in arrival order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Capture {
    pub forward: Vec<u8>,
    pub back: Vec<u8>,
    /// Bytes seen each way in total, also those past the limit.
    pub seen_forward: u64,
    pub seen_back: u64,
}

/// A payload found in a capture: where it was readable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{len}-byte payload readable in the clear, {direction:?} at byte {offset} of the capture")]
pub struct Cleartext {
    pub direction: Direction,
    pub offset: usize,
    pub len: usize,
}

impl Capture {
    /// Where `needle` first occurs (forward first). An empty needle is never found.
    pub fn find(&self, needle: &[u8]) -> Option<(Direction, usize)> {
        if needle.is_empty() {
            return None;
        }
        let pos = |hay: &[u8]| hay.windows(needle.len()).position(|w| w == needle);
        pos(&self.forward)
            .map(|o| (Direction::Forward, o))
            .or_else(|| pos(&self.back).map(|o| (Direction::Back, o)))
    }

    /// `Ok` when `payload` is nowhere in the capture (what an encrypted link must give);
    /// the error says where it was readable.
    pub fn check_unreadable(&self, payload: &[u8]) -> Result<(), Cleartext> {
        match self.find(payload) {
            None => Ok(()),
            Some((direction, offset)) => Err(Cleartext {
                direction,
                offset,
                len: payload.len(),
            }),
        }
    }
}

/// The tee a relay writes into; `limit` bytes per direction are kept (0: count only).
#[derive(Debug, Default)]
pub(crate) struct Tee {
    limit: usize,
    inner: Mutex<Capture>,
}

impl Tee {
    pub(crate) fn new(limit: usize) -> Tee {
        Tee {
            limit,
            inner: Mutex::new(Capture::default()),
        }
    }

    pub(crate) fn record(&self, direction: Direction, bytes: &[u8]) {
        let mut guard = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        let c = &mut *guard;
        let (buf, seen) = match direction {
            Direction::Forward => (&mut c.forward, &mut c.seen_forward),
            Direction::Back => (&mut c.back, &mut c.seen_back),
        };
        *seen += bytes.len() as u64;
        let room = self.limit.saturating_sub(buf.len());
        buf.extend_from_slice(&bytes[..room.min(bytes.len())]);
    }

    pub(crate) fn snapshot(&self) -> Capture {
        self.inner.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_payload_is_found_where_it_crossed_and_the_limit_holds() {
        let tee = Tee::new(8);
        tee.record(Direction::Forward, b"abc");
        tee.record(Direction::Back, b"xxsecret");
        tee.record(Direction::Back, b"more");
        let c = tee.snapshot();
        assert_eq!(c.forward, b"abc");
        assert_eq!(c.back, b"xxsecret");
        assert_eq!((c.seen_forward, c.seen_back), (3, 12));
        assert_eq!(
            c.check_unreadable(b"secret"),
            Err(Cleartext {
                direction: Direction::Back,
                offset: 2,
                len: 6
            })
        );
        assert_eq!(c.check_unreadable(b"more"), Ok(()), "past the limit");
        assert_eq!(c.find(b""), None);
    }
}
