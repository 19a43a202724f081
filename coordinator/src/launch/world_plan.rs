//! The world process's plan file (`world-plan.bin`: the channel model and the fault plan),
//! defined once in the protocol crate.

pub use swarmrank_protocol::world_plan::{FILE_NAME, WorldPlan};
