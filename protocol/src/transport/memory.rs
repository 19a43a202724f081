//! The in-process transport: named links as queues behind one mutex, woken by a condvar.
//!
//! It has the iceoryx2 backend's semantics where they matter to the shell (broadcast to every
//! receiver of a link including the sender's own endpoint, per-link send order, wake-ups that
//! may be spurious) and none of its limits (queues are unbounded).

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use super::{LinkId, Received, Transport, Wake, monotonic_ns};

/// Whether an endpoint sends, receives or both on a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkRole {
    Send,
    Receive,
    Both,
    /// Neither: only keep the link's services open (a creator that sets the QoS).
    Hold,
}

impl LinkRole {
    pub fn sends(self) -> bool {
        matches!(self, LinkRole::Send | LinkRole::Both)
    }
    pub fn receives(self) -> bool {
        matches!(self, LinkRole::Receive | LinkRole::Both)
    }
}

#[derive(Debug)]
struct Queue {
    link: String,
    endpoint: usize,
    frames: VecDeque<(Vec<u8>, u64)>,
}

#[derive(Debug, Default)]
struct HubState {
    queues: Vec<Queue>,
    /// Per endpoint: notified since its last wait.
    notified: Vec<bool>,
    stop: bool,
}

#[derive(Debug, Default)]
struct Shared {
    state: Mutex<HubState>,
    cv: Condvar,
}

/// A set of named links shared by endpoints (clone it to hand it to another thread).
#[derive(Debug, Clone, Default)]
pub struct MemoryHub {
    shared: Arc<Shared>,
}

#[derive(Debug, thiserror::Error)]
#[error("in-process transport: {0}")]
pub struct MemoryError(String);

impl MemoryHub {
    pub fn new() -> Self {
        Self::default()
    }

    fn lock(&self) -> Result<MutexGuard<'_, HubState>, MemoryError> {
        self.shared
            .state
            .lock()
            .map_err(|_| MemoryError("hub mutex poisoned".into()))
    }

    /// A new endpoint with no links yet.
    pub fn endpoint(&self) -> Result<MemoryTransport, MemoryError> {
        let mut st = self.lock()?;
        st.notified.push(false);
        Ok(MemoryTransport {
            hub: self.clone(),
            id: st.notified.len() - 1,
            links: Vec::new(),
        })
    }

    /// Makes every endpoint's `wait` return [`Wake::Stop`] from now on.
    pub fn request_stop(&self) -> Result<(), MemoryError> {
        self.lock()?.stop = true;
        self.shared.cv.notify_all();
        Ok(())
    }
}

/// One endpoint of a [`MemoryHub`].
#[derive(Debug)]
pub struct MemoryTransport {
    hub: MemoryHub,
    id: usize,
    links: Vec<(String, LinkRole)>,
}

impl MemoryTransport {
    /// Attaches this endpoint to the link `name`.
    pub fn add_link(&mut self, name: &str, role: LinkRole) -> Result<LinkId, MemoryError> {
        if role.receives() {
            let mut st = self.hub.lock()?;
            st.queues.push(Queue {
                link: name.to_string(),
                endpoint: self.id,
                frames: VecDeque::new(),
            });
        }
        self.links.push((name.to_string(), role));
        Ok(LinkId(self.links.len() - 1))
    }

    fn link(&self, link: LinkId) -> Result<&(String, LinkRole), MemoryError> {
        self.links
            .get(link.0)
            .ok_or_else(|| MemoryError(format!("no link {}", link.0)))
    }

    fn notify(&self, st: &mut HubState, name: &str) {
        for q in st.queues.iter().filter(|q| q.link == name) {
            st.notified[q.endpoint] = true;
        }
        self.hub.shared.cv.notify_all();
    }
}

impl Transport for MemoryTransport {
    type Error = MemoryError;

    fn send(&mut self, link: LinkId, bytes: &[u8], wake: bool) -> Result<(), MemoryError> {
        let (name, role) = self.link(link)?.clone();
        if !role.sends() {
            return Err(MemoryError(format!("link `{name}` is receive-only here")));
        }
        let now = monotonic_ns();
        let mut st = self.hub.lock()?;
        for q in st.queues.iter_mut().filter(|q| q.link == name) {
            q.frames.push_back((bytes.to_vec(), now));
        }
        if wake {
            self.notify(&mut st, &name);
        }
        Ok(())
    }

    fn wake(&mut self, link: LinkId) -> Result<(), MemoryError> {
        let name = self.link(link)?.0.clone();
        let mut st = self.hub.lock()?;
        self.notify(&mut st, &name);
        Ok(())
    }

    fn receive(&mut self, f: &mut dyn FnMut(Received<'_>)) -> Result<usize, MemoryError> {
        // Take the frames out first: `f` may run for a while and must not hold the hub.
        let mut taken: Vec<(LinkId, Vec<u8>, u64)> = Vec::new();
        {
            let mut st = self.hub.lock()?;
            for (i, (name, role)) in self.links.iter().enumerate() {
                if !role.receives() {
                    continue;
                }
                if let Some(q) = st
                    .queues
                    .iter_mut()
                    .find(|q| q.endpoint == self.id && &q.link == name)
                {
                    taken.extend(q.frames.drain(..).map(|(b, t)| (LinkId(i), b, t)));
                }
            }
        }
        for (link, bytes, sent_at_ns) in &taken {
            f(Received {
                link: *link,
                bytes,
                sent_at_ns: *sent_at_ns,
            });
        }
        Ok(taken.len())
    }

    fn wait(&mut self, timeout: Duration) -> Result<Wake, MemoryError> {
        let deadline = Instant::now() + timeout;
        let mut st = self.hub.lock()?;
        loop {
            if st.stop {
                return Ok(Wake::Stop);
            }
            if st.notified[self.id] {
                st.notified[self.id] = false;
                return Ok(Wake::Activity);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(Wake::Timeout);
            }
            st = self
                .hub
                .shared
                .cv
                .wait_timeout(st, deadline - now)
                .map_err(|_| MemoryError("hub mutex poisoned".into()))?
                .0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn broadcast_reaches_every_receiver_in_order() {
        let hub = MemoryHub::new();
        let mut a = hub.endpoint().unwrap();
        let mut b = hub.endpoint().unwrap();
        let mut c = hub.endpoint().unwrap();
        let tx = a.add_link("bus", LinkRole::Both).unwrap();
        let rb = b.add_link("bus", LinkRole::Receive).unwrap();
        let _ = c.add_link("other", LinkRole::Receive).unwrap();
        a.send(tx, b"one", false).unwrap();
        a.send(tx, b"two", true).unwrap();
        assert_eq!(b.wait(Duration::from_secs(1)).unwrap(), Wake::Activity);
        let mut got = Vec::new();
        b.receive(&mut |r| got.push((r.link, r.bytes.to_vec())))
            .unwrap();
        assert_eq!(got, vec![(rb, b"one".to_vec()), (rb, b"two".to_vec())]);
        let mut own = 0;
        a.receive(&mut |_| own += 1).unwrap();
        assert_eq!(
            own, 2,
            "a sender on a Both link hears itself, like iceoryx2"
        );
        assert_eq!(c.wait(Duration::from_millis(1)).unwrap(), Wake::Timeout);
        hub.request_stop().unwrap();
        assert_eq!(c.wait(Duration::from_secs(1)).unwrap(), Wake::Stop);
    }
}
