//! An agent's observable state after a step ([`Telemetry`]): the world forwards it to the
//! coordinator without decoding it, so it has no frame header of its own.

use serde::{Deserialize, Serialize};
use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::machine::{AgentCounters, EstimatorKind};
use swarmrank_agent::wire::DropCounters;

use super::FrameError;

/// [`AgentCounters`] on the wire (a mirror: the state machine's type stays serialise-only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct WireCounters {
    pub measurements_taken: u64,
    pub messages_sent: u64,
    pub messages_received: u64,
    pub measurements_learned: u64,
    pub gbp_iterations: u64,
    pub malformed: u64,
    pub too_large: u64,
    pub wrong_version: u64,
    pub wrong_run: u64,
    pub entries_refused: u64,
    pub digests_sent: u64,
    pub digests_received: u64,
    pub entries_resent: u64,
    pub measurements_replayed: u64,
    pub bytes_sent: u64,
    pub peak_fusion_bytes: u64,
    pub gbp_items_sent: u64,
    pub peak_table_bytes: u64,
}

impl From<&AgentCounters> for WireCounters {
    fn from(c: &AgentCounters) -> Self {
        // Destructured in full: a new counter is a compile error here, not a silent omission.
        let AgentCounters {
            measurements_taken,
            messages_sent,
            messages_received,
            measurements_learned,
            gbp_iterations,
            dropped,
            entries_refused,
            digests_sent,
            digests_received,
            entries_resent,
            measurements_replayed,
            bytes_sent,
            peak_fusion_bytes,
            gbp_items_sent,
            peak_table_bytes,
        } = *c;
        let DropCounters {
            malformed,
            too_large,
            wrong_version,
            wrong_run,
        } = dropped;
        WireCounters {
            measurements_taken,
            messages_sent,
            messages_received,
            measurements_learned,
            gbp_iterations,
            malformed,
            too_large,
            wrong_version,
            wrong_run,
            entries_refused,
            digests_sent,
            digests_received,
            entries_resent,
            measurements_replayed,
            bytes_sent,
            peak_fusion_bytes,
            gbp_items_sent,
            peak_table_bytes,
        }
    }
}

impl From<WireCounters> for AgentCounters {
    fn from(w: WireCounters) -> Self {
        AgentCounters {
            measurements_taken: w.measurements_taken,
            messages_sent: w.messages_sent,
            messages_received: w.messages_received,
            measurements_learned: w.measurements_learned,
            gbp_iterations: w.gbp_iterations,
            dropped: DropCounters {
                malformed: w.malformed,
                too_large: w.too_large,
                wrong_version: w.wrong_version,
                wrong_run: w.wrong_run,
            },
            entries_refused: w.entries_refused,
            digests_sent: w.digests_sent,
            digests_received: w.digests_received,
            entries_resent: w.entries_resent,
            measurements_replayed: w.measurements_replayed,
            bytes_sent: w.bytes_sent,
            peak_fusion_bytes: w.peak_fusion_bytes,
            gbp_items_sent: w.gbp_items_sent,
            peak_table_bytes: w.peak_table_bytes,
        }
    }
}

/// An agent's observable state after a step: its three estimates, the model its GBP solves
/// (unary factors, κ, σ and, with a robust kernel, each robot's reliability — what the exact
/// solve needs to be GBP's oracle, and what the report shows it learned) and its counters.
/// Encoded borrowed, decoded owned.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TelemetryRef<'a> {
    pub simple: &'a [Estimate],
    pub weighted: &'a [Estimate],
    pub gbp: &'a [Estimate],
    pub unaries: &'a [(f64, f64)],
    pub kappa: f64,
    pub sigma: f64,
    /// Empty without a robust kernel.
    pub reliability: &'a [f64],
    pub counters: WireCounters,
}

impl TelemetryRef<'_> {
    /// Encodes into `buf` (cleared first, its allocation reused); [`Telemetry::decode`]
    /// reads it back.
    pub fn encode_into(&self, mut buf: Vec<u8>) -> Vec<u8> {
        buf.clear();
        postcard::to_extend(self, buf).unwrap_or_default()
    }
}

#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
pub struct Telemetry {
    pub simple: Vec<Estimate>,
    pub weighted: Vec<Estimate>,
    pub gbp: Vec<Estimate>,
    pub unaries: Vec<(f64, f64)>,
    pub kappa: f64,
    pub sigma: f64,
    pub reliability: Vec<f64>,
    pub counters: WireCounters,
}

impl Telemetry {
    /// Decodes a telemetry blob (it travels inside frames, so it has no header of its own).
    pub fn decode(bytes: &[u8]) -> Result<Telemetry, FrameError> {
        postcard::from_bytes(bytes).map_err(|e| FrameError::Malformed(e.to_string()))
    }

    pub fn estimates(&self, kind: EstimatorKind) -> &[Estimate] {
        match kind {
            EstimatorKind::Simple => &self.simple,
            EstimatorKind::Weighted => &self.weighted,
            EstimatorKind::Gbp => &self.gbp,
        }
    }
}

/// Upper bound of an encoded [`Telemetry`] for a graph of `nodes` nodes and a team of
/// `robots` (the reliabilities).
pub fn telemetry_bound(nodes: usize, robots: usize) -> usize {
    // Per estimate: tag + two f64; per unary: two f64; κ and σ; reliabilities; plus lengths
    // and counters (varints).
    3 * (nodes * 17 + 10) + nodes * 16 + 10 + 16 + robots * 8 + 10 + 18 * 10
}
