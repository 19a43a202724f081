//! Swarm consensus over time, and the swarm's total error against the truth.
//!
//! **Consensus at one check**: every live agent has a Known estimate at every node AND, at
//! every node, the population standard deviation of the agents' means (divide by the number
//! of agents, summed in agent order) is `< ε`. With no agent there is no consensus; a single
//! agent with every node known is trivially in consensus.
//!
//! **Default ε = 0.01 severity units** (1 % of the [0, 1] signal range): well below the
//! differences a ranking has to resolve, and at the upper end of the GBP lag of paper mode
//! (1e-5 – 1e-2, docs/model.md §9), so with `PerMeasurement(3)` part of the time-to-consensus can
//! be GBP lag rather than disagreement in the data; report results under both schedules.
//!
//! **Hold window H** (default 1): consensus must hold at H consecutive checks; the reported
//! step is the first step of the first such window. Until then the run is censored (`None`).

use serde::{Deserialize, Serialize};

use crate::estimate::Estimate;

/// Consensus criterion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConsensusParams {
    /// Threshold on the across-agent population std at every node (severity units).
    pub epsilon: f64,
    /// Consecutive checks the criterion must hold (values below 1 act as 1).
    pub hold: u32,
}

impl Default for ConsensusParams {
    fn default() -> Self {
        ConsensusParams {
            epsilon: 0.01,
            hold: 1,
        }
    }
}

/// The state of agreement at one moment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AgreementCheck {
    /// Every agent knows every node and the max std is below ε.
    pub holds: bool,
    /// Largest across-agent std over nodes where every agent is Known (`None` if no such node).
    pub max_std: Option<f64>,
    /// (agent, node) pairs that are Unknown.
    pub unknown_entries: usize,
}

/// Checks agreement among `agents` (each a per-node estimate slice, all the same length).
/// Agents whose slice length differs from the first agent's make the check fail.
pub fn check_agreement<A: AsRef<[Estimate]>>(agents: &[A], epsilon: f64) -> AgreementCheck {
    let Some(first) = agents.first() else {
        return AgreementCheck {
            holds: false,
            max_std: None,
            unknown_entries: 0,
        };
    };
    let n = first.as_ref().len();
    let same_shape = agents.iter().all(|a| a.as_ref().len() == n);
    let unknown_entries = agents
        .iter()
        .map(|a| a.as_ref().iter().filter(|e| !e.is_known()).count())
        .sum();
    let count = agents.len() as f64;
    let mut max_std: Option<f64> = None;
    if same_shape {
        'nodes: for i in 0..n {
            let mut sum = 0.0;
            for a in agents {
                match a.as_ref()[i].mean() {
                    Some(m) => sum += m,
                    None => continue 'nodes,
                }
            }
            let mean = sum / count;
            let mut ss = 0.0;
            for a in agents {
                if let Some(m) = a.as_ref()[i].mean() {
                    ss += (m - mean) * (m - mean);
                }
            }
            let std = (ss / count).sqrt();
            max_std = Some(max_std.map_or(std, |s| s.max(std)));
        }
    }
    let holds =
        same_shape && unknown_entries == 0 && (n == 0 || max_std.is_some_and(|s| s < epsilon));
    AgreementCheck {
        holds,
        max_std,
        unknown_entries,
    }
}

/// Follows agreement step by step and latches the first consensus step.
#[derive(Debug, Clone, PartialEq)]
pub struct ConsensusTracker {
    params: ConsensusParams,
    /// Start step and length of the current run of consecutive holding checks.
    run_start: Option<u64>,
    run_len: u32,
    first: Option<u64>,
}

impl ConsensusTracker {
    pub fn new(params: ConsensusParams) -> Self {
        ConsensusTracker {
            params,
            run_start: None,
            run_len: 0,
            first: None,
        }
    }

    pub fn params(&self) -> &ConsensusParams {
        &self.params
    }

    /// Records the check at `step` (call once per step, steps increasing) and returns it.
    pub fn observe<A: AsRef<[Estimate]>>(&mut self, step: u64, agents: &[A]) -> AgreementCheck {
        let check = check_agreement(agents, self.params.epsilon);
        if check.holds {
            if self.run_start.is_none() {
                self.run_start = Some(step);
            }
            self.run_len = self.run_len.saturating_add(1);
            if self.first.is_none() && self.run_len >= self.params.hold.max(1) {
                self.first = self.run_start;
            }
        } else {
            self.run_start = None;
            self.run_len = 0;
        }
        check
    }

    /// First step of the first window of `hold` consecutive holding checks; `None` while
    /// censored.
    pub fn first_consensus_step(&self) -> Option<u64> {
        self.first
    }

    /// Whether the most recent check held.
    pub fn holding_now(&self) -> bool {
        self.run_len > 0
    }
}

/// Squared error of all agents' estimates against the truth at one moment.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SwarmError {
    /// `Σ_agents Σ_nodes (mean − truth)²` over Known entries.
    pub sum_sq: f64,
    pub known_entries: usize,
    /// Unknown (agent, node) entries, excluded from `sum_sq`.
    pub unknown_entries: usize,
}

impl SwarmError {
    /// Mean over Known entries (`None` if there are none).
    pub fn mse(&self) -> Option<f64> {
        (self.known_entries > 0).then(|| self.sum_sq / self.known_entries as f64)
    }
}

/// Summed squared error over agents and nodes (agent order, then node order). Nodes beyond
/// `truth.len()` are ignored.
pub fn swarm_error<A: AsRef<[Estimate]>>(agents: &[A], truth: &[f64]) -> SwarmError {
    let mut out = SwarmError::default();
    for a in agents {
        for (e, t) in a.as_ref().iter().zip(truth) {
            match e.mean() {
                Some(m) => {
                    out.sum_sq += (m - t) * (m - t);
                    out.known_entries += 1;
                }
                None => out.unknown_entries += 1,
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(mean: f64) -> Estimate {
        Estimate::Known { mean, var: 1.0 }
    }

    #[test]
    fn agreement_std_and_unknown() {
        let a = vec![k(0.5), k(0.1)];
        let b = vec![k(0.52), k(0.1)];
        let c = check_agreement(&[a.clone(), b.clone()], 0.011);
        assert!(c.holds);
        assert!((c.max_std.unwrap() - 0.01).abs() < 1e-12);
        assert!(!check_agreement(&[a.clone(), b.clone()], 0.009).holds);
        let u = vec![k(0.5), Estimate::Unknown];
        let c = check_agreement(&[a.clone(), u], 1.0);
        assert!(!c.holds);
        assert_eq!(c.unknown_entries, 1);
        assert!(!check_agreement::<Vec<Estimate>>(&[], 1.0).holds);
        assert!(check_agreement(&[a], 1e-12).holds);
    }

    #[test]
    fn hold_window_reports_window_start() {
        let good = vec![vec![k(0.5)], vec![k(0.5)]];
        let bad = vec![vec![k(0.5)], vec![k(0.9)]];
        let mut t = ConsensusTracker::new(ConsensusParams {
            epsilon: 0.01,
            hold: 3,
        });
        for (step, agents) in [&good, &good, &bad, &good, &good, &good, &bad]
            .iter()
            .enumerate()
        {
            t.observe(step as u64, agents);
        }
        assert_eq!(t.first_consensus_step(), Some(3));
        assert!(!t.holding_now());
        let mut never = ConsensusTracker::new(ConsensusParams::default());
        never.observe(0, &bad);
        assert_eq!(never.first_consensus_step(), None);
    }

    #[test]
    fn swarm_error_sums() {
        let e = swarm_error(
            &[vec![k(1.0), Estimate::Unknown], vec![k(0.0), k(2.0)]],
            &[0.5, 1.0],
        );
        assert_eq!(e.sum_sq, 0.25 + 0.25 + 1.0);
        assert_eq!((e.known_entries, e.unknown_entries), (3, 1));
        assert_eq!(e.mse(), Some(0.5));
    }
}
