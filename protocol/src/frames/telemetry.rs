//! An agent's observable state after a step ([`Telemetry`]): the world forwards it to the
//! coordinator without decoding it, so it has no frame header of its own.

use serde::{Deserialize, Serialize};
use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::machine::{AgentCounters, EstimatorKind};

use super::FrameError;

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
    pub counters: AgentCounters,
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
    pub counters: AgentCounters,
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

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrank_agent::wire::DropCounters;

    #[test]
    fn telemetry_fits_its_bound() {
        let est = vec![
            Estimate::Known {
                mean: 1.0,
                var: 2.0
            };
            40
        ];
        let un = vec![(1.0, 2.0); 40];
        let t = TelemetryRef {
            simple: &est,
            weighted: &est,
            gbp: &est,
            unaries: &un,
            kappa: 450.0,
            sigma: 0.1,
            reliability: &[0.5; 8],
            counters: AgentCounters {
                gbp_iterations: u64::MAX,
                ..AgentCounters::default()
            },
        };
        let bytes = postcard::to_allocvec(&t).unwrap();
        assert!(bytes.len() <= telemetry_bound(40, 8));
        let back = Telemetry::decode(&bytes).unwrap();
        assert_eq!(back.gbp, est);
    }

    /// The counters travel as the agent's own type: postcard writes its fields in declaration
    /// order with `dropped` inline, the order the link has carried since version 3 (18
    /// varints). Values 1..=18 in that order must encode as the bytes 1..=18.
    #[test]
    fn counters_keep_the_link_order() {
        let c = AgentCounters {
            measurements_taken: 1,
            messages_sent: 2,
            messages_received: 3,
            measurements_learned: 4,
            gbp_iterations: 5,
            dropped: DropCounters {
                malformed: 6,
                too_large: 7,
                wrong_version: 8,
                wrong_run: 9,
            },
            entries_refused: 10,
            digests_sent: 11,
            digests_received: 12,
            entries_resent: 13,
            measurements_replayed: 14,
            bytes_sent: 15,
            peak_fusion_bytes: 16,
            gbp_items_sent: 17,
            peak_table_bytes: 18,
        };
        let bytes = postcard::to_allocvec(&c).unwrap();
        assert_eq!(bytes, (1..=18).collect::<Vec<u8>>());
        assert_eq!(postcard::from_bytes::<AgentCounters>(&bytes).unwrap(), c);
    }
}
