//! Fault injection: declarative fault specs ([`FaultSpec`], the `[[faults]]` table and the
//! `--fault` flag syntax), their resolution into a seeded timeline ([`FaultPlan`] of
//! [`FaultEvent`]s), and the actions the channel and the world apply ([`FaultAction`]).
//!
//! This module owns no runtime state: it lives in the protocol because the world plan carries
//! the resolved plan to the world process and the coordinator reports it. sim-world's channel
//! (`Channel::apply`) and world (`World::apply`) carry out the actions (sim-world re-exports
//! this module as `swarmrank_sim_world::faults`); the coordinator signals agent processes.

pub mod action;
mod as_flags;
pub mod flag;
pub mod plan;
mod random;
pub mod spec;

pub use action::{FaultAction, FaultEvent, SensorFault};
pub use as_flags::as_flags;
pub use flag::{FlagText, parse_fault_flag};
pub use plan::FaultPlan;
pub use spec::{
    AgentAt, AgentWindow, FaultSpec, LossSpec, PartitionSpec, RandomKillSpec, RandomPauseSpec,
    RangeSpec, SensorSpec,
};
