//! Two transports as one: on a rover the agent talks to its bridge over iceoryx2 (the `down`
//! and `up` links, same host) and to the other rovers over zenoh (the `gbp` link, across
//! hosts). [`Split`] gives the shell one [`Transport`] whose links live on either side.
//!
//! Waiting: neither backend can wake the other's waiter (an iceoryx2 WaitSet and a zenoh
//! condvar), so [`Split::wait`] blocks on the primary side in slices of at most
//! [`SECONDARY_POLL`] and looks at the secondary side between slices. A frame on the secondary
//! side is therefore picked up within one slice (10 ms: far below the 20 Hz RSSI period),
//! for about 100 short wake-ups a second when nothing happens.

use std::time::{Duration, Instant};

use super::{LinkId, Received, Transport, Wake};

/// Longest primary-side wait before the secondary side is checked.
pub const SECONDARY_POLL: Duration = Duration::from_millis(10);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Primary(LinkId),
    Secondary(LinkId),
}

#[derive(Debug, thiserror::Error)]
pub enum SplitError<A: std::error::Error + 'static, B: std::error::Error + 'static> {
    #[error("{0}")]
    Primary(#[source] A),
    #[error("{0}")]
    Secondary(#[source] B),
    #[error("link {0} is not a link of this transport")]
    UnknownLink(usize),
}

/// `primary` carries the links added with [`Split::primary_link`], `secondary` those added
/// with [`Split::secondary_link`]; link ids are this transport's own, in the order added.
pub struct Split<A: Transport, B: Transport> {
    primary: A,
    secondary: B,
    links: Vec<Side>,
    /// Frames the secondary side had when `wait` looked, so `wait` can report them.
    secondary_pending: bool,
}

impl<A: Transport, B: Transport> Split<A, B> {
    pub fn new(primary: A, secondary: B) -> Self {
        Split {
            primary,
            secondary,
            links: Vec::new(),
            secondary_pending: false,
        }
    }

    /// Makes `link` of the primary transport a link of this one.
    pub fn primary_link(&mut self, link: LinkId) -> LinkId {
        self.links.push(Side::Primary(link));
        LinkId(self.links.len() - 1)
    }

    /// Makes `link` of the secondary transport a link of this one.
    pub fn secondary_link(&mut self, link: LinkId) -> LinkId {
        self.links.push(Side::Secondary(link));
        LinkId(self.links.len() - 1)
    }

    pub fn primary(&self) -> &A {
        &self.primary
    }
    pub fn secondary(&self) -> &B {
        &self.secondary
    }

    fn side(&self, link: LinkId) -> Result<Side, SplitError<A::Error, B::Error>> {
        self.links
            .get(link.0)
            .copied()
            .ok_or(SplitError::UnknownLink(link.0))
    }

    fn ours(&self, side: Side) -> Option<LinkId> {
        self.links.iter().position(|s| *s == side).map(LinkId)
    }
}

impl<A: Transport, B: Transport> Transport for Split<A, B> {
    type Error = SplitError<A::Error, B::Error>;

    fn send(&mut self, link: LinkId, bytes: &[u8], wake: bool) -> Result<(), Self::Error> {
        match self.side(link)? {
            Side::Primary(l) => self
                .primary
                .send(l, bytes, wake)
                .map_err(SplitError::Primary),
            Side::Secondary(l) => self
                .secondary
                .send(l, bytes, wake)
                .map_err(SplitError::Secondary),
        }
    }

    fn wake(&mut self, link: LinkId) -> Result<(), Self::Error> {
        match self.side(link)? {
            Side::Primary(l) => self.primary.wake(l).map_err(SplitError::Primary),
            Side::Secondary(l) => self.secondary.wake(l).map_err(SplitError::Secondary),
        }
    }

    fn receive(&mut self, f: &mut dyn FnMut(Received<'_>)) -> Result<usize, Self::Error> {
        self.secondary_pending = false;
        let mut n = 0;
        let mut frames: Vec<(LinkId, Vec<u8>, u64)> = Vec::new();
        self.primary
            .receive(&mut |r| frames.push((r.link, r.bytes.to_vec(), r.sent_at_ns)))
            .map_err(SplitError::Primary)?;
        for (l, bytes, sent_at_ns) in frames.drain(..) {
            if let Some(link) = self.ours(Side::Primary(l)) {
                f(Received {
                    link,
                    bytes: &bytes,
                    sent_at_ns,
                });
                n += 1;
            }
        }
        self.secondary
            .receive(&mut |r| frames.push((r.link, r.bytes.to_vec(), r.sent_at_ns)))
            .map_err(SplitError::Secondary)?;
        for (l, bytes, sent_at_ns) in frames.drain(..) {
            if let Some(link) = self.ours(Side::Secondary(l)) {
                f(Received {
                    link,
                    bytes: &bytes,
                    sent_at_ns,
                });
                n += 1;
            }
        }
        Ok(n)
    }

    fn wait(&mut self, timeout: Duration) -> Result<Wake, Self::Error> {
        if self.secondary_pending {
            return Ok(Wake::Activity);
        }
        let deadline = Instant::now() + timeout;
        loop {
            // The secondary side first, without blocking: a frame that came while the
            // primary side was blocked is reported now.
            match self
                .secondary
                .wait(Duration::ZERO)
                .map_err(SplitError::Secondary)?
            {
                Wake::Activity => {
                    self.secondary_pending = true;
                    return Ok(Wake::Activity);
                }
                Wake::Stop => return Ok(Wake::Stop),
                Wake::Timeout => {}
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(Wake::Timeout);
            }
            let slice = (deadline - now).min(SECONDARY_POLL);
            match self.primary.wait(slice).map_err(SplitError::Primary)? {
                Wake::Timeout => {}
                w => return Ok(w),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::memory::{LinkRole, MemoryHub};

    #[test]
    fn links_route_to_their_side_and_frames_come_back_under_our_ids() {
        let (hub_a, hub_b) = (MemoryHub::new(), MemoryHub::new());
        let mut a = hub_a.endpoint().unwrap();
        let mut b = hub_b.endpoint().unwrap();
        let a_up = a.add_link("up", LinkRole::Both).unwrap();
        let b_gbp = b.add_link("gbp", LinkRole::Both).unwrap();
        let mut peer_a = hub_a.endpoint().unwrap();
        let pa = peer_a.add_link("up", LinkRole::Both).unwrap();
        let mut peer_b = hub_b.endpoint().unwrap();
        let pb = peer_b.add_link("gbp", LinkRole::Both).unwrap();

        let mut s = Split::new(a, b);
        let gbp = s.secondary_link(b_gbp);
        let up = s.primary_link(a_up);
        assert_eq!((gbp, up), (LinkId(0), LinkId(1)));

        s.send(up, b"to-bridge", true).unwrap();
        s.send(gbp, b"to-peers", true).unwrap();
        let mut got_a = Vec::new();
        peer_a
            .receive(&mut |r| got_a.push((r.link, r.bytes.to_vec())))
            .unwrap();
        assert!(got_a.contains(&(pa, b"to-bridge".to_vec())));
        assert!(!got_a.iter().any(|(_, b)| b == b"to-peers"));

        // Drain what our own endpoints saw of our sends (memory links loop back).
        s.receive(&mut |_| {}).unwrap();
        peer_b.send(pb, b"from-peer", true).unwrap();
        assert_eq!(s.wait(Duration::from_secs(5)).unwrap(), Wake::Activity);
        let mut got = Vec::new();
        s.receive(&mut |r| got.push((r.link, r.bytes.to_vec())))
            .unwrap();
        assert_eq!(got, vec![(gbp, b"from-peer".to_vec())]);
        // Memory wake-ups may be spurious once (our own loop-back sends notified us).
        let _ = s.wait(Duration::from_millis(30)).unwrap();
        assert_eq!(s.wait(Duration::from_millis(30)).unwrap(), Wake::Timeout);
        assert!(matches!(
            s.send(LinkId(7), b"x", true),
            Err(SplitError::UnknownLink(7))
        ));
    }
}
