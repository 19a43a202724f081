//! What an agent is told at start-up.

use super::anti_entropy::RESEND_ENTRIES_PER_MESSAGE;
use crate::estimate::{EstimatorSettings, FitSettings, FusionMode, GbpParams, Schedule};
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
    /// The model's parameters; with `fit.calibration = Auto` its κ is only the start value.
    pub gbp: GbpParams,
    /// What the agent learns about its model (κ, noise scale) and the robust kernel.
    #[serde(default)]
    pub fit: FitSettings,
    pub schedule: Schedule,
    /// Forward entries of other robots learned since one's last message (spreads data
    /// transitively when not everyone hears everyone).
    pub relay: bool,
    /// Upper bound of relayed entries per message, keeping messages under the wire bound.
    pub relay_cap: usize,
    /// Anti-entropy: send a digest of this replica's row sums at most every this many steps
    /// (and at start), so peers resend what it missed. 0 turns anti-entropy off. Defaulted so
    /// launch specs written before the field existed still read.
    #[serde(default)]
    pub anti_entropy_every: u64,
    /// Most table entries resent per announcement in answer to peers' digests (the rest wait
    /// for the next announcement), bounding the extra traffic of one step.
    #[serde(default)]
    pub anti_entropy_cap: usize,
    /// How robots share what they measured: the replica (default) or GBP messages.
    #[serde(default)]
    pub fusion: FusionMode,
}

/// Table entries an agent resends per announcement when peers' digests show they lack them
/// (two envelopes of the wire bound at most): the simulation's and the rovers' cap.
pub const DEFAULT_ANTI_ENTROPY_CAP: usize = 128;

/// Relayed entries per message at most (`relay_cap`): keeps a stats message under the wire
/// bound. The same in the simulation and on rovers.
pub const RELAY_CAP: usize = 64;

/// What the whole team shares besides the estimator settings, as the caller resolved it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeamSettings {
    pub team_size: usize,
    pub run_id: u64,
    pub seed: u64,
    pub patrol: PatrolKind,
    pub patrol_params: PatrolParams,
    /// Precision of one measurement (resolved from the sensor model and
    /// `measurement_precision`).
    pub measurement_precision: f64,
    /// Anti-entropy period in steps (0: off).
    pub anti_entropy_every: u64,
    /// GBP's schedule (the run's, or a caller's own tolerance).
    pub schedule: Schedule,
}

impl AgentParams {
    /// Robot `id`'s parameters: the one place an agent's parameters are assembled from the
    /// estimator settings ([`EstimatorSettings`]) and the team's.
    pub fn for_team(id: u16, team: &TeamSettings, est: &EstimatorSettings) -> AgentParams {
        AgentParams {
            id,
            team_size: team.team_size,
            run_id: team.run_id,
            seed: team.seed,
            patrol: team.patrol,
            patrol_params: team.patrol_params,
            measurement_precision: team.measurement_precision,
            gbp: est.gbp_params(),
            fit: est.fit_settings(),
            schedule: team.schedule,
            relay: est.relay,
            relay_cap: RELAY_CAP,
            anti_entropy_every: team.anti_entropy_every,
            anti_entropy_cap: DEFAULT_ANTI_ENTROPY_CAP,
            fusion: est.fusion,
        }
    }
}

impl AgentParams {
    /// The most envelopes one announcement (start or arrival) can queue: visit and stats,
    /// plus, with anti-entropy, a digest and the resend chunks of `anti_entropy_cap`
    /// entries. What a transport sizing per-step buffers must allow for.
    pub fn max_envelopes_per_announcement(&self) -> usize {
        if self.fusion == FusionMode::Gbp {
            return 1 + super::gbp_mode::GBP_MESSAGES_PER_ANNOUNCEMENT;
        }
        let digest = usize::from(self.anti_entropy_every > 0);
        2 + digest + self.anti_entropy_cap.div_ceil(RESEND_ENTRIES_PER_MESSAGE)
    }
}
