//! The swarmrank core: everything one robot knows and decides, with no I/O.
//!
//! The in-process runner, the iceoryx2 agent process and the rover binary all drive the same
//! [`machine::Agent`] state machine (through [`machine::AgentHost`]); they differ only in how
//! observations and peer messages reach it. Nothing in this crate touches sockets, clocks,
//! threads or processes; the only file access is [`map::files`], used by binaries to read a
//! user's map, and [`journal::file`], the agent process's measurement log (its byte format,
//! [`journal::codec`], is pure). What processes say to each other and how (frames,
//! transports, the agent process's loop) is the `swarmrank-protocol` crate's, which depends
//! on this one and never the other way.

pub mod error_text;
pub mod estimate;
pub mod journal;
pub mod machine;
pub mod map;
pub mod metrics;
pub mod patrol;
pub mod rng;
pub mod run_id;
pub mod wire;
