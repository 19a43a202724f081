//! The swarmrank core: everything one robot knows and decides, with no I/O.
//!
//! The in-process runner, the iceoryx2 agent process and the rover binary all drive the same
//! [`machine::Agent`] state machine; they differ only in how observations and peer messages reach
//! it. Nothing in this crate touches sockets, clocks or threads; the only file access is
//! [`map::files`], used by binaries to read a user's map, and [`journal::file`], the agent
//! process's measurement log (its byte format, [`journal::codec`], is pure). The exception is
//! [`transport`]: its trait and frames are I/O-free, while its iceoryx2 backend and process
//! helpers (feature `ipc`, on by default) and the `swarmrank-agent` binary are the agent's process shell.

pub mod error_text;
pub mod estimate;
pub mod journal;
pub mod machine;
pub mod map;
pub mod metrics;
pub mod patrol;
pub mod rng;
pub mod transport;
pub mod wire;
