//! Consensus of the whole swarm: one [`ConsensusTracker`] per estimator, fed with every live
//! agent's estimates each step.
//!
//! The coordinator's figures (`MetricsTracker`) and the world process's stop at consensus
//! both use this type, so "every estimator reached consensus at step S" is decided by the
//! same code on the same snapshots wherever it is asked.

use super::consensus::{AgreementCheck, ConsensusParams, ConsensusTracker};
use crate::estimate::Estimate;
use crate::machine::EstimatorKind;

/// One estimator's check at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub check: AgreementCheck,
    /// Consensus was confirmed by this check (the first time).
    pub reached_now: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SwarmConsensus {
    /// In [`EstimatorKind::ALL`] order.
    trackers: Vec<ConsensusTracker>,
}

fn index(kind: EstimatorKind) -> usize {
    EstimatorKind::ALL
        .iter()
        .position(|&k| k == kind)
        .unwrap_or_default()
}

impl SwarmConsensus {
    pub fn new(params: ConsensusParams) -> Self {
        SwarmConsensus {
            trackers: EstimatorKind::ALL
                .iter()
                .map(|_| ConsensusTracker::new(params))
                .collect(),
        }
    }

    /// Checks `kind` at `step` over `agents` (call once per estimator per step, steps
    /// increasing).
    pub fn observe<A: AsRef<[Estimate]>>(
        &mut self,
        kind: EstimatorKind,
        step: u64,
        agents: &[A],
    ) -> Observation {
        let t = &mut self.trackers[index(kind)];
        let was = t.first_consensus_step().is_some();
        let check = t.observe(step, agents);
        Observation {
            check,
            reached_now: !was && t.first_consensus_step().is_some(),
        }
    }

    /// First consensus step of `kind` (`None`: censored so far).
    pub fn first(&self, kind: EstimatorKind) -> Option<u64> {
        self.trackers[index(kind)].first_consensus_step()
    }

    /// Every estimator has reached consensus.
    pub fn all_reached(&self) -> bool {
        self.trackers
            .iter()
            .all(|t| t.first_consensus_step().is_some())
    }

    /// Per-estimator first consensus steps, in [`EstimatorKind::ALL`] order.
    pub fn status(&self) -> Vec<(EstimatorKind, Option<u64>)> {
        EstimatorKind::ALL
            .iter()
            .map(|&k| (k, self.first(k)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn known(m: f64) -> Estimate {
        Estimate::Known { mean: m, var: 1.0 }
    }

    #[test]
    fn all_reached_needs_every_estimator_and_latches() {
        let mut c = SwarmConsensus::new(ConsensusParams {
            epsilon: 0.1,
            hold: 2,
        });
        let agree = [vec![known(1.0)], vec![known(1.0)]];
        let apart = [vec![known(1.0)], vec![known(2.0)]];
        for step in 1..=2 {
            c.observe(EstimatorKind::Simple, step, &agree);
            c.observe(EstimatorKind::Weighted, step, &agree);
            let o = c.observe(EstimatorKind::Gbp, step, &apart);
            assert!(!o.reached_now);
        }
        assert_eq!(c.first(EstimatorKind::Simple), Some(1));
        assert!(!c.all_reached());
        c.observe(EstimatorKind::Gbp, 3, &agree);
        assert!(!c.all_reached(), "hold 2 needs a second check");
        let o = c.observe(EstimatorKind::Gbp, 4, &agree);
        assert!(o.reached_now && c.all_reached());
        assert_eq!(c.first(EstimatorKind::Gbp), Some(3));
        // Latched: later disagreement changes nothing.
        c.observe(EstimatorKind::Simple, 5, &apart);
        assert_eq!(c.first(EstimatorKind::Simple), Some(1));
    }
}
