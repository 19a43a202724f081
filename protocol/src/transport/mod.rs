//! How a process's bytes leave and reach it: a small [`Transport`] trait, with no I/O of its
//! own, and its backends, each behind the feature that pulls its dependencies.
//!
//! A transport is a set of *links*, each a named, one-directional-or-both broadcast channel:
//! [`Transport::send`] puts one frame on a link for every receiver on the far side,
//! [`Transport::receive`] hands over every pending frame, [`Transport::wait`] blocks until
//! something may be pending (never a busy loop). Frames are opaque bytes (postcard), so every
//! backend carries the same bytes:
//!
//! * [`memory`]: in-process queues (tests of the agent process, single-process experiments);
//! * [`split`]: two transports as one (the rover's agent: the bridge on iceoryx2, peers on zenoh);
//! * [`iox`] (feature `ipc`): iceoryx2 0.10 shared memory, one pub-sub `[u8]` service plus an
//!   event service of the same name per link, waited on with a `WaitSet`;
//! * `zenoh` (feature `zenoh`): zenoh 1.x in peer mode across hosts (the rovers), one key
//!   expression per link, liveliness tokens for peer death, frames optionally sealed with the
//!   swarm key ([`auth`]: HMAC-SHA256, replay marks; pure and always built).
//!
//! [`secret_file`] writes key files owner-only and refuses readable ones.
//! [`supervise`] (feature `ipc`) holds the process helpers every binary shares (signals,
//! resource use, the monotonic clock). What travels over a transport is [`crate::frames`].

pub mod auth;
pub mod memory;
pub mod secret_file;
pub mod split;

#[cfg(feature = "ipc")]
pub mod iox;
#[cfg(feature = "ipc")]
pub mod supervise;
#[cfg(feature = "zenoh")]
pub mod zenoh;

use std::time::Duration;

/// The rule for a shared-memory prefix (`--iox-prefix`, a rover's `swarm.prefix`): what
/// iceoryx2 accepts as a file-name prefix and what cannot escape `/dev/shm`. `None` if
/// `prefix` keeps it, else what is wrong, for the caller to name its field with.
pub fn prefix_problem(prefix: &str) -> Option<&'static str> {
    let ok = !prefix.is_empty()
        && prefix.len() <= 64
        && prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    (!ok).then_some("letters, digits, `_` and `-` only, 1 to 64 of them")
}

/// One link of a transport, numbered in the order the transport was built with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LinkId(pub usize);

/// Why [`Transport::wait`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// A receiving link was notified: frames may be pending (or were already drained).
    Activity,
    /// The timeout passed without a notification.
    Timeout,
    /// The process was asked to stop (SIGINT/SIGTERM on the iceoryx2 backend).
    Stop,
}

/// One received frame.
#[derive(Debug, Clone, Copy)]
pub struct Received<'a> {
    pub link: LinkId,
    pub bytes: &'a [u8],
    /// Sender's monotonic clock (ns) when it sent the frame; 0 if the backend has none.
    /// Processes on one host share the clock, so `now - sent_at_ns` is the one-way latency.
    pub sent_at_ns: u64,
}

/// A set of links carrying opaque frames. Implementations do no interpretation of the bytes.
pub trait Transport {
    type Error: std::error::Error + Send + Sync + 'static;

    /// Sends one frame on `link` to every receiver on the far side. `wake` notifies the
    /// receivers; a sender of many frames can leave it off and wake them once with [`Transport::wake`].
    fn send(&mut self, link: LinkId, bytes: &[u8], wake: bool) -> Result<(), Self::Error>;

    /// Wakes the receivers of `link` without sending.
    fn wake(&mut self, link: LinkId) -> Result<(), Self::Error>;

    /// Hands every pending frame of every receiving link to `f` (per link in send order);
    /// returns how many.
    fn receive(&mut self, f: &mut dyn FnMut(Received<'_>)) -> Result<usize, Self::Error>;

    /// Blocks until a receiving link is notified, `timeout` passes, or a stop is requested.
    fn wait(&mut self, timeout: Duration) -> Result<Wake, Self::Error>;
}

/// Nanoseconds of `CLOCK_MONOTONIC`, one clock for every process of a host, so a receiver
/// can subtract a sender's timestamp. Without the `ipc` feature (no libc) it counts from the
/// first call in this process, which serves in-process use.
pub fn monotonic_ns() -> u64 {
    #[cfg(feature = "ipc")]
    {
        supervise::clock_monotonic_ns()
    }
    #[cfg(not(feature = "ipc"))]
    {
        use std::sync::OnceLock;
        use std::time::Instant;
        static ORIGIN: OnceLock<Instant> = OnceLock::new();
        let origin = ORIGIN.get_or_init(Instant::now);
        u64::try_from(origin.elapsed().as_nanos()).unwrap_or(u64::MAX)
    }
}
