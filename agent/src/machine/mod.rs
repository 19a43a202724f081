//! The agent state machine: one robot's whole behaviour, sans I/O.
//!
//! Callers feed it what happened (the robot reached a node and measured; a peer's message
//! arrived) and get back what to do (the next target node, messages to broadcast). The
//! in-process runner, the iceoryx2 agent process and the rover binary drive this same type,
//! which is what makes "the process split changed nothing" testable byte for byte.

pub mod agent;
pub mod anti_entropy;
pub mod gbp_mode;
pub mod host;
pub mod params;

pub use agent::{Agent, AgentCounters, EstimatorKind};
pub use anti_entropy::{MAX_DIGEST_ROWS, RESEND_ENTRIES_PER_MESSAGE};
pub use gbp_mode::{
    GBP_MESSAGES_PER_ANNOUNCEMENT, GBP_REFRESH_PER_ANNOUNCEMENT, GBP_ROUNDS_PER_STEP,
};
pub use host::{AgentHost, MeasurementLog, SettleAnswer, Visit, VisitError};
pub use params::AgentParams;
