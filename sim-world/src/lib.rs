//! The simulated world: the occupancy grid robots move on, the hidden signal field, and the
//! measurements a robot takes when it reaches a patrol node. It owns ground truth.

pub mod channel;
/// The fault types (specs, flags, the seeded plan), defined in the protocol: the world plan
/// and the coordinator name them too. The world carries them out (`world_core`, `channel`).
pub use swarmrank_protocol::faults;
pub mod field;
pub mod grid;
pub mod pose_error;
pub mod world;
pub mod world_core;
