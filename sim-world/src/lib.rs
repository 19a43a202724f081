//! The simulated world: the occupancy grid robots move on, the hidden signal field, and the
//! measurements a robot takes when it reaches a patrol node. It owns ground truth.

pub mod channel;
pub mod faults;
pub mod field;
pub mod grid;
pub mod pose_error;
pub mod world;
pub mod world_core;
