//! The in-process swarm: one world and N agent state machines stepped in one thread.
//!
//! This is the reference execution. `swarmrank run` and the sweep use it directly; the
//! multi-process launcher must reproduce its outputs byte for byte in lockstep mode.

pub mod evaluation;
pub mod fusion_report;
pub mod ledger;
pub mod models;
pub mod setup;
pub mod swarm;
pub mod tracking;

pub use evaluation::{EstimatorResult, RunReport, SeriesPoint};
pub use fusion_report::{CentralData, FusionReport};
pub use ledger::LedgerReport;
pub use models::{AgentModel, AgentModelView, CalibrationPoint};
pub use setup::{ResolvedRun, resolve};
pub use swarm::{NoTrace, Swarm, TraceSink, core_config};
pub use swarmrank_sim_world::world_core::AppliedFault;
pub use tracking::MetricsTracker;
