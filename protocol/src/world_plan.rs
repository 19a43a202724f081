//! What the world process is told besides the [`LaunchSpec`]: the channel model and the fault
//! plan, in a second postcard file (`world-plan.bin` next to `launch.spec`).
//!
//! Why a second file: agents read the launch spec and need neither the channel nor the plan.
//! The type is defined once, here, for the coordinator (writer) and the world process
//! (reader). It is encoded as a link frame ([`encode_frame`]: postcard behind the protocol
//! version and run id), so every float arrives bit for bit and a plan of another run is
//! refused.
//!
//! [`LaunchSpec`]: crate::launch_spec::LaunchSpec

use crate::comms::CommsConfig;
use crate::faults::FaultPlan;
use crate::frames::{decode_frame, encode_frame};
use crate::holders::SettleRule;
use serde::{Deserialize, Serialize};
use swarmrank_agent::metrics::ConsensusParams;

/// How many settle steps a run gets unless told otherwise.
pub const DEFAULT_SETTLE_MAX_STEPS: u64 = 1000;

/// The world's channel and its fault timeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldPlan {
    /// `[comms]` of the run (ideal: every envelope to everyone next step).
    pub comms: CommsConfig,
    /// The resolved `[[faults]]` / `--fault` timeline (events of step T act at its start).
    pub faults: FaultPlan,
    /// Settle steps after the patrol (see the world core's settle phase; 0: none).
    pub settle_max_steps: u64,
    /// Stop the patrol at the step every estimator reaches consensus under these criteria
    /// (`None`: run every step). The lockstep world decides it itself, from the telemetry it
    /// forwards, so it stops at exactly the step `swarmrank run` stops at.
    pub stop_at_consensus: Option<ConsensusParams>,
    /// When the settle phase is complete (who must hold what; whether GBP must be quiet):
    /// the fusion mode's rule, the same as `swarmrank run`'s.
    pub settle_rule: SettleRule,
    /// Exchange rounds per patrol step (0: frames for visits and batches only; fusion mode
    /// `gbp`: every live agent gets a frame each round and is waited for, its owners announce
    /// their GBP items every round), as `swarmrank run` does.
    pub rounds_per_step: u32,
}

/// The file name, next to the launch spec.
pub const FILE_NAME: &str = "world-plan.bin";

impl Default for WorldPlan {
    fn default() -> Self {
        WorldPlan {
            comms: CommsConfig::default(),
            faults: FaultPlan::default(),
            settle_max_steps: DEFAULT_SETTLE_MAX_STEPS,
            stop_at_consensus: None,
            settle_rule: SettleRule::default(),
            rounds_per_step: 0,
        }
    }
}

impl WorldPlan {
    /// The coordinator writes the plan.
    pub fn to_bytes(&self, run_id: u64) -> Result<Vec<u8>, String> {
        let mut buf = Vec::new();
        encode_frame(run_id, self, &mut buf)
            .map_err(|e| format!("encoding the world plan: {e}"))?;
        Ok(buf)
    }

    /// Reads the plan of run `run_id` from `path` (the world process).
    pub fn read(path: &std::path::Path, run_id: u64) -> Result<WorldPlan, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("reading {}: {e}", path.display()))?;
        decode_frame(&bytes, run_id)
            .map_err(|e| format!("{} is not this run's world plan: {e}", path.display()))
    }
}
