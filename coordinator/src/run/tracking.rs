//! Consensus and accuracy tracking over a run, fed with every agent's estimates each step.
//!
//! Kept apart from the step loop so the in-process swarm and the multi-process coordinator
//! (which receives the agents' estimates as telemetry) compute figures with the same code.

use swarmrank_agent::estimate::variogram_kappa;
use swarmrank_agent::estimate::{Estimate, exact_solve};
use swarmrank_agent::machine::{AgentCounters, EstimatorKind};
use swarmrank_agent::map::PatrolGraph;
use swarmrank_agent::metrics::{ConsensusParams, SwarmConsensus};
use swarmrank_agent::patrol::PatrolMetrics;

use super::evaluation::{EstimatorResult, FinalRanking, RunReport, SeriesPoint, evaluate};
use super::fusion_report::{CentralData, fusion_report};
use super::models::{AgentModel, AgentModelView, CalibrationPoint};
use crate::config::{ConsensusConfig, EvaluateAt};

pub struct MetricsTracker {
    cfg: ConsensusConfig,
    truth: Vec<f64>,
    consensus: SwarmConsensus,
    /// Per estimator (in [`EstimatorKind::ALL`] order): figures captured when consensus was
    /// confirmed.
    at_consensus: Vec<Option<EstimatorResult>>,
    series: Vec<SeriesPoint>,
    calibration: Vec<CalibrationPoint>,
    /// Every measurement handed out, for the fusion figures' centralised solve.
    central: CentralData,
}

/// The consensus criterion of a run's configuration.
pub fn consensus_params(cfg: &ConsensusConfig) -> ConsensusParams {
    ConsensusParams {
        epsilon: cfg.epsilon,
        hold: u32::try_from(cfg.hold).unwrap_or(u32::MAX),
    }
}

impl MetricsTracker {
    /// `central` starts empty and is fed by the step records ([`Self::central_mut`]).
    pub fn new(cfg: ConsensusConfig, truth: Vec<f64>, central: CentralData) -> Self {
        MetricsTracker {
            central,
            consensus: SwarmConsensus::new(consensus_params(&cfg)),
            at_consensus: vec![None; EstimatorKind::ALL.len()],
            cfg,
            truth,
            series: Vec::new(),
            calibration: Vec::new(),
        }
    }

    pub fn truth(&self) -> &[f64] {
        &self.truth
    }

    /// Where the step records' measurements go.
    pub fn central(&self) -> &CentralData {
        &self.central
    }

    pub fn central_mut(&mut self) -> &mut CentralData {
        &mut self.central
    }

    /// Checks every estimator at `step`; `views(kind)` gives each live agent's estimates in agent
    /// order. Returns true once every estimator has reached consensus.
    pub fn observe<'a>(
        &mut self,
        step: u64,
        mut views: impl FnMut(EstimatorKind) -> Vec<&'a [Estimate]>,
    ) -> bool {
        let every = self.cfg.series_every;
        for (i, &kind) in EstimatorKind::ALL.iter().enumerate() {
            let v = views(kind);
            let seen = self.consensus.observe(kind, step, &v);
            let first = self.consensus.first(kind);
            if seen.reached_now {
                let (truth, k) = (&self.truth, self.cfg.top_k);
                self.at_consensus[i] = Some(evaluate(kind.as_str(), &v, truth, k, first, step));
            }
            if every > 0 && step.is_multiple_of(every) {
                let r = evaluate(kind.as_str(), &v, &self.truth, self.cfg.top_k, None, step);
                self.series.push(SeriesPoint {
                    step,
                    estimator: r.estimator,
                    max_std: seen.check.max_std,
                    unknown_entries: seen.check.unknown_entries,
                    mse_sum: r.mse_sum.unwrap_or(0.0),
                    spearman: r.spearman,
                    kendall: r.kendall,
                    topk_precision: r.topk_precision,
                });
            }
        }
        self.all_reached()
    }

    /// Whether `step` is a series step, at which the agents' models are recorded too.
    pub fn wants_models(&self, step: u64) -> bool {
        self.cfg.series_every > 0 && step.is_multiple_of(self.cfg.series_every)
    }

    /// Records every live agent's κ and σ at a series step.
    pub fn observe_models(&mut self, step: u64, models: &[AgentModelView]) {
        self.calibration
            .extend(models.iter().map(|m| CalibrationPoint::new(step, m)));
    }

    pub fn all_reached(&self) -> bool {
        self.consensus.all_reached()
    }

    /// Per-estimator consensus status, for live progress displays.
    pub fn status(&self) -> Vec<(EstimatorKind, Option<u64>)> {
        self.consensus.status()
    }

    pub fn series(&self) -> &[SeriesPoint] {
        &self.series
    }

    /// The series points taken at `step` (the last ones, if any).
    pub fn series_at(&self, step: u64) -> &[SeriesPoint] {
        let from = self
            .series
            .iter()
            .rposition(|p| p.step != step)
            .map_or(0, |i| i + 1);
        &self.series[from..]
    }

    /// The whole run report, the same for the in-process swarm and the launcher: the final
    /// figures of [`Self::finish`], the variogram κ̂ of the first replica's model (every
    /// replica converges to the same table), each live agent's model, and the agents'
    /// counters summed.
    #[allow(clippy::too_many_arguments)]
    pub fn report<'a>(
        &self,
        step: u64,
        mut views: impl FnMut(EstimatorKind) -> Vec<&'a [Estimate]>,
        graph: &PatrolGraph,
        models: &[AgentModelView],
        counters: &[AgentCounters],
        patrol: PatrolMetrics,
        channel: Option<swarmrank_sim_world::channel::ChannelStats>,
    ) -> RunReport {
        let gbp_now = views(EstimatorKind::Gbp);
        let fusion = fusion_report(&self.central, step, graph, models, &gbp_now, counters);
        let (estimators, gbp_err, final_ranking) = self.finish(step, views, graph, models);
        let kappa = models
            .first()
            .and_then(|m| variogram_kappa(graph, &m.unaries));
        let total = |f: fn(&AgentCounters) -> u64| -> u64 { counters.iter().map(f).sum() };
        RunReport {
            steps_run: step,
            estimators,
            final_ranking,
            patrol,
            measurements_taken: total(|c| c.measurements_taken),
            messages_sent: total(|c| c.messages_sent),
            messages_dropped: total(|c| c.dropped.total()),
            entries_refused: total(|c| c.entries_refused),
            gbp_iterations: total(|c| c.gbp_iterations),
            digests_sent: total(|c| c.digests_sent),
            entries_resent: total(|c| c.entries_resent),
            measurements_replayed: total(|c| c.measurements_replayed),
            gbp_max_abs_error_vs_exact: gbp_err,
            kappa_variogram: kappa.map(|k| k.kappa),
            kappa_variogram_edges: kappa.map_or(0, |k| k.edges_used),
            models: models.iter().map(AgentModel::from).collect(),
            series: self.series.clone(),
            calibration: self.calibration.clone(),
            channel,
            fusion,
            fusion_after_settle: None,
            ledger: None,
            measurements_unreported: 0,
            faults: Vec::new(),
        }
    }

    /// Final figures: each estimator at consensus (or at `step` if censored), then the exact
    /// solve of every live agent's own model (its κ, its unaries: what its GBP solves).
    /// Also returns the largest |GBP − exact| over agents and nodes.
    pub fn finish<'a>(
        &self,
        step: u64,
        mut views: impl FnMut(EstimatorKind) -> Vec<&'a [Estimate]>,
        graph: &PatrolGraph,
        models: &[AgentModelView],
    ) -> (Vec<EstimatorResult>, Option<f64>, Vec<FinalRanking>) {
        let rankings = EstimatorKind::ALL
            .iter()
            .map(|&kind| FinalRanking::of(kind.as_str(), &views(kind), self.truth.len()))
            .collect();
        let mut out: Vec<EstimatorResult> = EstimatorKind::ALL
            .iter()
            .zip(&self.at_consensus)
            .map(|(&kind, at)| match (at, self.cfg.evaluate_at) {
                (Some(r), EvaluateAt::Consensus) => r.clone(),
                _ => evaluate(
                    kind.as_str(),
                    &views(kind),
                    &self.truth,
                    self.cfg.top_k,
                    self.consensus.first(kind),
                    step,
                ),
            })
            .collect();
        let exact: Vec<Vec<Estimate>> = models
            .iter()
            .map(|m| {
                exact_solve(graph, &m.params, &m.unaries)
                    .unwrap_or_else(|_| vec![Estimate::Unknown; m.unaries.len()])
            })
            .collect();
        let gbp_now = views(EstimatorKind::Gbp);
        let gbp_err = gbp_now
            .iter()
            .zip(&exact)
            .flat_map(|(g, ex)| {
                g.iter()
                    .zip(ex)
                    .filter_map(|(g, e)| Some((g.mean()? - e.mean()?).abs()))
            })
            .fold(None, |m: Option<f64>, e| Some(m.map_or(e, |m| m.max(e))));
        out.push(evaluate(
            "exact",
            &exact,
            &self.truth,
            self.cfg.top_k,
            None,
            step,
        ));
        (out, gbp_err, rankings)
    }
}
