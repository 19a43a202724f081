//! The figures a run reports per estimator: consensus time, summed MSE, rank correlations.

use serde::Serialize;
use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::metrics::{rank_estimates, swarm_error};

/// One estimator's outcome in one run.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EstimatorResult {
    pub estimator: &'static str,
    /// First step of consensus; `None` = censored at the step limit (or not tracked: exact).
    pub consensus_step: Option<u64>,
    /// Step at which the figures below were taken (consensus confirmation, or the run's end).
    pub evaluated_at: u64,
    /// Σ over agents and nodes of (estimate − truth)², Known entries only; `None` when no agent
    /// knows any node (nothing to score: not a perfect 0).
    pub mse_sum: Option<f64>,
    pub unknown_entries: usize,
    /// Of the collective ranking (mean of the agents' estimates) against ground truth.
    pub spearman: Option<f64>,
    pub kendall: Option<f64>,
    pub topk_precision: Option<f64>,
    /// Nodes no agent knows (collective ranking), > 0 means the ranking figures are partial.
    pub unknown_nodes: usize,
}

/// Metrics over time (every `series_every` steps), one row per estimator.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SeriesPoint {
    pub step: u64,
    pub estimator: &'static str,
    /// Largest across-agent std over nodes every agent knows.
    pub max_std: Option<f64>,
    pub unknown_entries: usize,
    pub mse_sum: f64,
    pub spearman: Option<f64>,
    pub kendall: Option<f64>,
    pub topk_precision: Option<f64>,
}

/// The collective estimate: per node, the mean of the agents' Known means (Unknown if no agent
/// knows the node), summed in agent order so equal inputs give equal bits. Its variance is the
/// mean of the agents' variances: the agents share data, so averaging them adds no information.
pub fn collective<A: AsRef<[Estimate]>>(agents: &[A], n: usize) -> Vec<Estimate> {
    // Agent by agent over contiguous slices (each node's sums still run in agent order, so
    // the bits are those of a node-by-node loop); the recording computes this every step.
    let mut acc = vec![(0.0, 0.0, 0usize); n];
    for a in agents {
        for (slot, e) in acc.iter_mut().zip(a.as_ref()) {
            if let Estimate::Known { mean, var } = *e {
                slot.0 += mean;
                slot.1 += var;
                slot.2 += 1;
            }
        }
    }
    acc.into_iter()
        .map(|(sum, var, k)| {
            if k == 0 {
                Estimate::Unknown
            } else {
                Estimate::Known {
                    mean: sum / k as f64,
                    var: var / k as f64,
                }
            }
        })
        .collect()
}

pub fn evaluate<A: AsRef<[Estimate]>>(
    estimator: &'static str,
    agents: &[A],
    truth: &[f64],
    top_k: usize,
    consensus_step: Option<u64>,
    evaluated_at: u64,
) -> EstimatorResult {
    let err = swarm_error(agents, truth);
    let coll = collective(agents, truth.len());
    let rank = rank_estimates(truth, &coll, top_k.min(truth.len()));
    EstimatorResult {
        estimator,
        consensus_step,
        evaluated_at,
        mse_sum: (rank.unknown < truth.len()).then_some(err.sum_sq),
        unknown_entries: err.unknown_entries,
        spearman: rank.spearman,
        kendall: rank.kendall_tau_b,
        topk_precision: rank.top_k_precision,
        unknown_nodes: rank.unknown,
    }
}

/// One estimator's collective ranking when the run stopped: node ids by the mean of the live
/// agents' estimates, highest first (ties: lower id first), and the nodes no agent knows. The
/// live view's last frame shows the same order (one function makes both).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FinalRanking {
    pub estimator: &'static str,
    pub nodes: Vec<u32>,
    pub unknown: Vec<u32>,
}

impl FinalRanking {
    pub fn of<A: AsRef<[Estimate]>>(estimator: &'static str, agents: &[A], n: usize) -> Self {
        let coll = collective(agents, n);
        let means: Vec<Option<f64>> = coll.iter().map(Estimate::mean).collect();
        let (nodes, unknown) = swarmrank_record::order_by_mean(&means);
        FinalRanking {
            estimator,
            nodes,
            unknown,
        }
    }
}

/// Everything a finished run reports.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub steps_run: u64,
    pub estimators: Vec<EstimatorResult>,
    /// Each estimator's collective ranking at `steps_run`.
    pub final_ranking: Vec<FinalRanking>,
    pub patrol: swarmrank_agent::patrol::PatrolMetrics,
    pub measurements_taken: u64,
    pub messages_sent: u64,
    pub messages_dropped: u64,
    pub entries_refused: u64,
    pub gbp_iterations: u64,
    /// Anti-entropy: digests sent, table entries resent in answer to them, and own
    /// measurements replayed from journals by restarted agents.
    pub digests_sent: u64,
    pub entries_resent: u64,
    pub measurements_replayed: u64,
    /// Largest |GBP − exact| over agents and nodes at the end (GBP lag of the schedule).
    pub gbp_max_abs_error_vs_exact: Option<f64>,
    /// Variogram estimate of κ from the pooled data at the end (docs/model.md §8), with the number
    /// of edges it used: how strong the smoothing prior "should" be for this field.
    pub kappa_variogram: Option<f64>,
    pub kappa_variogram_edges: usize,
    /// Each live agent's model at the end: κ, σ and (robust kernels) robots' reliability.
    pub models: Vec<super::models::AgentModel>,
    pub series: Vec<SeriesPoint>,
    /// Each live agent's κ and σ at every series step.
    pub calibration: Vec<super::models::CalibrationPoint>,
    /// The fusion mode's costs and its distance from the centralised solve.
    pub fusion: super::fusion_report::FusionReport,
    /// The fusion's accuracy after the settle phase (absent when no settle phase ran to the
    /// end of a run: a report taken at the stop).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fusion_after_settle: Option<super::fusion_report::AfterSettle>,
    /// What the simulated channel dropped and delivered (absent for the ideal channel).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub channel: Option<swarmrank_sim_world::channel::ChannelStats>,
    /// The world's ledger against the surviving agents' tables ("lose nothing").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ledger: Option<super::ledger::LedgerReport>,
    /// Visits the world handed out (its ledger, one row each in `visits.csv`) that no agent's
    /// last account counts: handed to an agent that died or stopped answering outside the
    /// plan before it next reported, so whether it measured them is unknown.
    /// `measurements_taken` plus this is the number of rows of `visits.csv` (the ledger's
    /// count when the ledger was checked); absent when zero (always, without faults from
    /// outside the plan).
    #[serde(skip_serializing_if = "is_zero")]
    pub measurements_unreported: u64,
    /// Every fault of the plan as it happened, with its step.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<swarmrank_sim_world::world_core::AppliedFault>,
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

impl RunReport {
    /// Sets the ledger check (`None`: it could not be made) and what reconciles the agents'
    /// own counts with the `handed` visits the world handed out (the rows of `visits.csv`):
    /// [`RunReport::measurements_unreported`]. The count does not need the ledger: a table
    /// missing from a stopped agent leaves the ledger unchecked, not its visits uncounted.
    pub fn set_ledger(&mut self, ledger: Option<super::ledger::LedgerReport>, handed: u64) {
        self.measurements_unreported = handed.saturating_sub(self.measurements_taken);
        self.ledger = ledger;
    }
}
