//! The swarmrank core: everything one robot knows and decides, with no I/O.
//!
//! The in-process runner, the iceoryx2 agent process and the rover binary all drive the same
//! [`machine::Agent`] state machine; they differ only in how observations and peer messages reach
//! it. Nothing in this crate touches files, sockets, clocks or threads: callers hand in bytes and
//! values and get values back.

pub mod map;
pub mod rng;
