//! A user-space link shaper for emulated networks where the kernel has no `netem`: a TCP
//! relay per link ([`relay`]) that delays, jitters, "loses" (as TCP would show a loss: a
//! retransmission wait, see [`shaper`]), cuts and restores the link, and tees what crosses it
//! ([`capture`]) so a test can check whether a payload was readable in the clear.

pub mod capture;
pub mod relay;
pub mod shaper;

pub use capture::{Capture, Cleartext, Direction};
pub use relay::{LinkState, Relay, RelayConfig, RelayCounts, RelayError};
pub use shaper::{Release, ShapeError, ShapeParams, Shaper};
