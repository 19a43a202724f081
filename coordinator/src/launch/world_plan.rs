//! The world process's plan file (`world-plan.bin`: the channel model and the fault plan),
//! defined once in the world core's library.

pub use swarmrank_sim_world::world_core::plan::{FILE_NAME, WorldPlan};
