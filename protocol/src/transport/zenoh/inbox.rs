//! The state shared by zenoh's callback threads and the transport's owner: the bounded queue
//! of received frames, the wake-up flag a condvar guards, the live peers, and the counters.
//!
//! zenoh delivers samples on its own (tokio) threads. Callbacks do only cheap work here:
//! check the seal, parse the frame flags, push, notify. `receive` swaps the queue out under
//! the lock and hands frames over after releasing it; `wait` sleeps on the condvar, so
//! nothing spins.
//!
//! Frame format inside a seal (or bare, without a swarm key): `[flags: u8][payload]`.
//! [`FLAG_WAKE`] asks the receivers to wake (the sender's `wake` argument);
//! [`FLAG_WAKE_ONLY`] marks the empty frame [`crate::transport::Transport::wake`] sends,
//! which wakes but is not delivered.

use std::collections::{BTreeSet, VecDeque};
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::refusals::{KeyReason, Refusal, RefusalLog};
use crate::transport::Wake;
use crate::transport::auth::{AuthCounters, Opener};

pub const FLAG_WAKE: u8 = 1;
pub const FLAG_WAKE_ONLY: u8 = 2;
const KNOWN_FLAGS: u8 = FLAG_WAKE | FLAG_WAKE_ONLY;

/// A change in the set of live swarm members, from their liveliness tokens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerEvent {
    Joined(u16),
    /// The member closed its session, or its session's lease ran out (it died or fell off
    /// the network).
    Left(u16),
}

/// What the zenoh transport received and dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ZenohCounters {
    /// Frames that failed the swarm-key check, by reason.
    pub auth: AuthCounters,
    /// Frames without a valid flags byte, or liveliness tokens whose key names no member id.
    pub malformed: u64,
    /// Frames larger than the configured bound.
    pub oversized: u64,
    /// Frames dropped (oldest first) because the queue was full.
    pub overflowed: u64,
    /// Frames queued for `receive`.
    pub delivered: u64,
}

impl ZenohCounters {
    /// Every frame dropped, for any reason.
    pub fn dropped(&self) -> u64 {
        self.auth.total() + self.malformed + self.oversized + self.overflowed
    }
}

/// One received frame: the link's index and the payload.
pub type Frame = (usize, Vec<u8>);

#[derive(Debug, Default)]
struct State {
    frames: VecDeque<Frame>,
    notified: bool,
    stop: bool,
    counters: ZenohCounters,
    alive: BTreeSet<u16>,
    events: VecDeque<PeerEvent>,
}

/// Shared between callbacks and the transport (behind an `Arc`).
#[derive(Debug)]
pub struct Inbox {
    state: Mutex<State>,
    cv: Condvar,
    capacity: usize,
    max_frame: usize,
}

/// `wait` re-checks the process's SIGINT/SIGTERM flag this often (feature `ipc`): a signal
/// handler cannot notify a condvar.
#[cfg(feature = "ipc")]
const SIGNAL_CHECK: Duration = Duration::from_millis(100);

fn signal_stop() -> bool {
    #[cfg(feature = "ipc")]
    {
        crate::transport::supervise::stop_requested()
    }
    #[cfg(not(feature = "ipc"))]
    {
        false
    }
}

impl Inbox {
    /// Holds up to `capacity` frames of at most `max_frame` payload bytes.
    pub fn new(capacity: usize, max_frame: usize) -> Inbox {
        Inbox {
            state: Mutex::new(State::default()),
            cv: Condvar::new(),
            capacity: capacity.max(1),
            max_frame,
        }
    }

    /// The state never stays inconsistent across a panic (every update is a single push or
    /// counter increment), so a poisoned lock is taken over rather than propagated into
    /// zenoh's threads.
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Called by link `link`'s subscriber with the bytes as they arrived on key `key`
    /// (`<link key>/<member>`). `opener` and `context` (the link's key expression) check the
    /// seal when the swarm has a key; a reject is also counted in the [`RefusalLog`] against
    /// the member the key claims.
    pub fn on_frame(
        &self,
        link: usize,
        key: &str,
        wire: &[u8],
        opener: Option<&mut Opener>,
        context: &[u8],
    ) {
        let inner = match opener {
            Some(o) => match o.open(context, wire) {
                Ok(opened) => opened.payload,
                Err(e) => {
                    self.lock().counters.auth.count(&e);
                    let claimed = key.rsplit('/').next().unwrap_or(key);
                    RefusalLog::global().record(
                        Refusal::SwarmKey(KeyReason::from(&e)),
                        &format!("member-{claimed}"),
                    );
                    return;
                }
            },
            None => wire,
        };
        let Some((&flags, payload)) = inner.split_first() else {
            self.lock().counters.malformed += 1;
            return;
        };
        if flags & !KNOWN_FLAGS != 0 || (flags & FLAG_WAKE_ONLY != 0 && !payload.is_empty()) {
            self.lock().counters.malformed += 1;
            return;
        }
        if payload.len() > self.max_frame {
            self.lock().counters.oversized += 1;
            return;
        }
        let mut st = self.lock();
        if flags & FLAG_WAKE_ONLY == 0 {
            if st.frames.len() >= self.capacity {
                st.frames.pop_front();
                st.counters.overflowed += 1;
            }
            st.frames.push_back((link, payload.to_vec()));
            st.counters.delivered += 1;
        }
        if flags & (FLAG_WAKE | FLAG_WAKE_ONLY) != 0 {
            st.notified = true;
            self.cv.notify_all();
        }
    }

    /// Called by the liveliness subscriber: token `key` appeared (`put`) or went away.
    /// The own token (`own`) is not a peer. A change wakes the waiter.
    pub fn on_liveliness(&self, own: u16, key: &str, put: bool) {
        let member = key.rsplit('/').next().and_then(|s| s.parse::<u16>().ok());
        let mut st = self.lock();
        let Some(member) = member else {
            st.counters.malformed += 1;
            return;
        };
        if member == own {
            return;
        }
        let changed = if put {
            st.alive.insert(member)
        } else {
            st.alive.remove(&member)
        };
        if changed {
            st.events.push_back(if put {
                PeerEvent::Joined(member)
            } else {
                PeerEvent::Left(member)
            });
            st.notified = true;
            self.cv.notify_all();
        }
    }

    /// Moves every queued frame into `out` (which should be empty), in arrival order.
    pub fn drain_into(&self, out: &mut VecDeque<Frame>) {
        std::mem::swap(&mut self.lock().frames, out);
    }

    pub fn alive(&self) -> Vec<u16> {
        self.lock().alive.iter().copied().collect()
    }

    pub fn take_events(&self) -> Vec<PeerEvent> {
        self.lock().events.drain(..).collect()
    }

    pub fn counters(&self) -> ZenohCounters {
        self.lock().counters
    }

    pub fn request_stop(&self) {
        self.lock().stop = true;
        self.cv.notify_all();
    }

    /// Blocks until a wake-up, a stop, or `timeout`.
    pub fn wait(&self, timeout: Duration) -> Wake {
        let deadline = Instant::now().checked_add(timeout);
        let mut st = self.lock();
        loop {
            if st.stop || signal_stop() {
                st.stop = true;
                return Wake::Stop;
            }
            if st.notified {
                st.notified = false;
                return Wake::Activity;
            }
            let now = Instant::now();
            // A timeout too large for `Instant` waits "forever", in bounded steps.
            let left = match deadline {
                Some(d) if now >= d => return Wake::Timeout,
                Some(d) => d - now,
                None => Duration::from_secs(3600),
            };
            #[cfg(feature = "ipc")]
            let left = left.min(SIGNAL_CHECK);
            st = self
                .cv
                .wait_timeout(st, left)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::auth::{Sealer, SwarmKey};

    #[test]
    fn flags_wake_and_bounds() {
        let inbox = Inbox::new(2, 8);
        inbox.on_frame(0, "k/1", &[0, 1, 2], None, b"");
        assert_eq!(inbox.wait(Duration::ZERO), Wake::Timeout, "no wake flag");
        inbox.on_frame(1, "k/1", &[FLAG_WAKE, 3], None, b"");
        assert_eq!(inbox.wait(Duration::ZERO), Wake::Activity);
        inbox.on_frame(1, "k/1", &[FLAG_WAKE_ONLY], None, b"");
        assert_eq!(inbox.wait(Duration::ZERO), Wake::Activity);
        // Overflow drops the oldest; bad flags, empty and oversized frames are counted.
        inbox.on_frame(0, "k/1", &[0, 4], None, b"");
        inbox.on_frame(0, "k/1", &[], None, b"");
        inbox.on_frame(0, "k/1", &[0x80, 1], None, b"");
        inbox.on_frame(0, "k/1", &[FLAG_WAKE_ONLY, 1], None, b"");
        inbox.on_frame(0, "k/1", &[0; 10], None, b"");
        let mut out = VecDeque::new();
        inbox.drain_into(&mut out);
        assert_eq!(out, VecDeque::from([(1, vec![3]), (0, vec![4])]));
        let c = inbox.counters();
        assert_eq!(
            (c.delivered, c.overflowed, c.malformed, c.oversized),
            (3, 1, 3, 1)
        );
        inbox.request_stop();
        assert_eq!(inbox.wait(Duration::from_secs(1)), Wake::Stop);
    }

    #[test]
    fn sealed_frames_are_checked_before_queueing() {
        let key = SwarmKey::from_bytes([7; 32]);
        let mut sealer = Sealer::new(&key, 1, 5);
        let mut opener = Opener::new(&key);
        let inbox = Inbox::new(8, 64);
        let good = sealer.seal(b"k", &[FLAG_WAKE, 9]);
        inbox.on_frame(0, "k/1", &good, Some(&mut opener), b"k");
        inbox.on_frame(0, "k/1", &good, Some(&mut opener), b"k");
        inbox.on_frame(0, "k/1", &[FLAG_WAKE, 9], Some(&mut opener), b"k");
        let c = inbox.counters();
        assert_eq!((c.delivered, c.auth.replayed, c.auth.malformed), (1, 1, 1));
        // Also in the refusal log, against the member the key claims.
        inbox.on_frame(0, "k/77", &good, Some(&mut opener), b"k");
        let log = super::super::refusals::RefusalLog::global();
        assert_eq!(
            log.count(Refusal::SwarmKey(KeyReason::Replayed), "member-77"),
            1
        );
    }

    #[test]
    fn liveliness_tracks_members_but_not_self() {
        let inbox = Inbox::new(8, 64);
        inbox.on_liveliness(1, "s/alive/1", true);
        inbox.on_liveliness(1, "s/alive/2", true);
        inbox.on_liveliness(1, "s/alive/2", true);
        inbox.on_liveliness(1, "s/alive/x", true);
        assert_eq!(inbox.alive(), vec![2]);
        inbox.on_liveliness(1, "s/alive/2", false);
        assert_eq!(
            inbox.take_events(),
            vec![PeerEvent::Joined(2), PeerEvent::Left(2)]
        );
        assert!(inbox.alive().is_empty());
        assert_eq!(inbox.counters().malformed, 1);
    }
}
