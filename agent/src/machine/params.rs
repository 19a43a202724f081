//! What an agent is told at start-up.

use crate::estimate::{GbpParams, Schedule};
use crate::patrol::{PatrolKind, PatrolParams};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentParams {
    /// This robot's index in the team, `0..team_size`.
    pub id: u16,
    pub team_size: usize,
    /// Run identity written into every message header.
    pub run_id: u64,
    /// Run seed; the agent derives its own patrol RNG stream from it.
    pub seed: u64,
    pub patrol: PatrolKind,
    pub patrol_params: PatrolParams,
    /// Precision of one of this robot's measurements (already resolved from the sensor model).
    pub measurement_precision: f64,
    pub gbp: GbpParams,
    pub schedule: Schedule,
    /// Forward entries of other robots learned since one's last message (spreads data
    /// transitively when not everyone hears everyone).
    pub relay: bool,
    /// Upper bound of relayed entries per message, keeping messages under the wire bound.
    pub relay_cap: usize,
}
