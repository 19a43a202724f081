//! The world process's plan file (`world-plan.bin`: the channel model and the fault plan).
//!
//! The type is defined once, in the world binary's folder, and compiled into the coordinator
//! from there, so the writer (here) and the reader (`swarmrank-world`) share one definition.

#[path = "../../../sim-world/src/bin/swarmrank-world/plan.rs"]
mod shared;

pub use shared::{FILE_NAME, WorldPlan};
