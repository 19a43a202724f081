//! The fusion figures of a run (run.json's `fusion`, the sweep's fusion columns), the same
//! for both fusion modes so they can be compared side by side: what the fusion cost (bytes
//! per robot per step, peak state per robot, GBP iterations) and how close every robot's
//! GBP came to the centralised answer — the exact solve of *all* measurements the world
//! handed out, which no robot need hold.
//!
//! [`CentralData`] gathers those measurements from the step records (the same records the
//! in-process run and the launch collector read, so both report the same figures).

use serde::Serialize;
use swarmrank_agent::estimate::{Estimate, FusionMode, GbpParams, exact_solve};
use swarmrank_agent::machine::AgentCounters;
use swarmrank_agent::map::PatrolGraph;
use swarmrank_agent::metrics::rank_estimates;

use super::models::AgentModelView;

/// Every measurement of the run as unary factors `(P, S)` per node.
#[derive(Debug, Clone)]
pub struct CentralData {
    mode: FusionMode,
    /// Each robot's measurement precision.
    precision: Vec<f64>,
    unaries: Vec<(f64, f64)>,
}

impl CentralData {
    pub fn new(mode: FusionMode, precision: Vec<f64>, nodes: usize) -> CentralData {
        CentralData {
            mode,
            precision,
            unaries: vec![(0.0, 0.0); nodes],
        }
    }

    /// A measurement handed to robot `agent` at `node` (non-finite values are not data: the
    /// agents refuse them too).
    pub fn visit(&mut self, agent: usize, node: usize, value: f64) {
        let (Some(&p), Some(u)) = (self.precision.get(agent), self.unaries.get_mut(node)) else {
            return;
        };
        if value.is_finite() {
            u.0 += p;
            u.1 += p * value;
        }
    }

    pub fn unaries(&self) -> &[(f64, f64)] {
        &self.unaries
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FusionReport {
    pub mode: FusionMode,
    /// Encoded bytes sent per robot per step: the mean over robots, and the largest robot.
    /// Per agent incarnation (a restarted robot counts twice, each with its own bytes).
    pub bytes_per_robot_step_mean: f64,
    pub bytes_per_robot_step_max: f64,
    /// The largest fusion state any robot held (bytes).
    pub peak_state_bytes_per_robot: u64,
    /// Mode `gbp`: the largest dense statistics table (plus the unused replica GBP state) any
    /// robot still allocated outside its fusion state, for the ledger check and the baselines
    /// (bytes; grows with the team size). 0 in replica mode, where it is the fusion state.
    pub peak_table_bytes_per_robot: u64,
    /// GBP iterations per robot (mean over incarnations).
    pub gbp_iterations_per_robot: f64,
    /// Largest |GBP mean − centralised exact mean| over live robots and nodes both know, the
    /// centralised solve using each robot's own κ.
    pub max_abs_error_vs_centralised: Option<f64>,
    /// Kendall τ_b of each live robot's GBP ranking against the centralised ranking (over the
    /// nodes the centralised solve knows and the robot knows): mean and minimum over robots.
    pub kendall_vs_centralised_mean: Option<f64>,
    pub kendall_vs_centralised_min: Option<f64>,
}

/// The figures at `steps` (`gbp[i]` is live robot `models[i]`'s GBP estimates).
pub fn fusion_report(
    central: &CentralData,
    steps: u64,
    graph: &PatrolGraph,
    models: &[AgentModelView],
    gbp: &[&[Estimate]],
    counters: &[AgentCounters],
) -> FusionReport {
    let per_step = |b: u64| b as f64 / steps.max(1) as f64;
    let k = counters.len().max(1) as f64;
    let mut solved: Vec<(GbpParams, Vec<Estimate>)> = Vec::new();
    let (mut err, mut taus) = (None::<f64>, Vec::new());
    for (m, est) in models.iter().zip(gbp) {
        let exact = match solved.iter().find(|(p, _)| *p == m.params) {
            Some((_, e)) => e,
            None => {
                let e = exact_solve(graph, &m.params, &central.unaries)
                    .unwrap_or_else(|_| vec![Estimate::Unknown; central.unaries.len()]);
                solved.push((m.params, e));
                &solved[solved.len() - 1].1
            }
        };
        for (g, x) in est.iter().zip(exact) {
            if let (Some(g), Some(x)) = (g.mean(), x.mean()) {
                err = Some(err.map_or((g - x).abs(), |e| e.max((g - x).abs())));
            }
        }
        let (truth, mine): (Vec<f64>, Vec<Estimate>) = exact
            .iter()
            .zip(est.iter())
            .filter_map(|(x, g)| Some((x.mean()?, *g)))
            .unzip();
        if let Some(t) = rank_estimates(&truth, &mine, 1.min(truth.len())).kendall_tau_b {
            taus.push(t);
        }
    }
    FusionReport {
        mode: central.mode,
        bytes_per_robot_step_mean: per_step(counters.iter().map(|c| c.bytes_sent).sum()) / k,
        bytes_per_robot_step_max: per_step(
            counters.iter().map(|c| c.bytes_sent).max().unwrap_or(0),
        ),
        peak_state_bytes_per_robot: counters
            .iter()
            .map(|c| c.peak_fusion_bytes)
            .max()
            .unwrap_or(0),
        peak_table_bytes_per_robot: counters
            .iter()
            .map(|c| c.peak_table_bytes)
            .max()
            .unwrap_or(0),
        gbp_iterations_per_robot: counters.iter().map(|c| c.gbp_iterations).sum::<u64>() as f64 / k,
        max_abs_error_vs_centralised: err,
        kendall_vs_centralised_mean: (!taus.is_empty())
            .then(|| taus.iter().sum::<f64>() / taus.len() as f64),
        kendall_vs_centralised_min: taus.iter().copied().reduce(f64::min),
    }
}

/// How close every live robot's GBP is to the centralised solve once the settle phase let the
/// messages run (run.json's `fusion_after_settle`): the figures of [`FusionReport`] that do
/// not count costs. The target "max |mean − exact| ≤ 1e-6 after settle" is read here.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct AfterSettle {
    pub max_abs_error_vs_centralised: Option<f64>,
    pub kendall_vs_centralised_mean: Option<f64>,
    pub kendall_vs_centralised_min: Option<f64>,
}

impl AfterSettle {
    /// The accuracy figures of the live robots' GBP estimates `gbp` now.
    pub fn of(
        central: &CentralData,
        graph: &PatrolGraph,
        models: &[AgentModelView],
        gbp: &[&[Estimate]],
    ) -> AfterSettle {
        let r = fusion_report(central, 1, graph, models, gbp, &[]);
        AfterSettle {
            max_abs_error_vs_centralised: r.max_abs_error_vs_centralised,
            kendall_vs_centralised_mean: r.kendall_vs_centralised_mean,
            kendall_vs_centralised_min: r.kendall_vs_centralised_min,
        }
    }
}
