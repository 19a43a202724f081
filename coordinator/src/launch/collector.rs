//! Turns the world's step records into the same figures and files as the in-process run.
//!
//! Per record, in step order: visits go to the idleness monitor and `visits.csv`, positions
//! to `trace.csv`, telemetry replaces the sender's snapshot; then (steps ≥ 1) every estimator
//! is checked for consensus over the live agents' snapshots with [`MetricsTracker`], exactly
//! as `Swarm::advance` does over its agents. An agent that was not contacted in a step did not
//! change, so its previous snapshot is its state at that step.

use anyhow::Result;
use swarmrank_agent::estimate::GbpParams;
use swarmrank_agent::machine::{AgentCounters, EstimatorKind};
use swarmrank_agent::patrol::IdlenessMonitor;
use swarmrank_protocol::frames::{AppliedFault as WorldFault, StepRecord, Telemetry};
use swarmrank_protocol::swarm_view::SwarmView;
use swarmrank_sim_world::channel::ChannelStats;

use crate::run::fusion_report::AfterSettle;
use crate::run::setup::ResolvedRun;
use crate::run::swarm::ClosedStep;
use crate::run::swarm::{central_data, record_step};
use crate::run::{AgentModelView, MetricsTracker, RunReport, TraceSink};
use swarmrank_agent::estimate::Estimate;
use swarmrank_sim_world::faults::FaultPlan;

/// Why collection ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Finish {
    StepLimit(u64),
    Consensus(u64),
}

pub struct Collector {
    steps: u64,
    stop_at_consensus: bool,
    truth: Vec<f64>,
    metrics: MetricsTracker,
    monitor: IdlenessMonitor,
    /// Every agent's latest telemetry and the steps it was dead (retired incarnations'
    /// counters kept, as `Swarm::report` keeps them).
    view: SwarmView,
    /// The channel model's totals at the last processed step (`None`: ideal channel).
    channel: Option<ChannelStats>,
    last_step: Option<u64>,
    finished: Option<Finish>,
    /// The model parameters telemetry does not carry (damping, edge model; κ it does).
    base_params: GbpParams,
    /// Steps whose record never arrived (a lossy overwrite; should stay 0).
    pub records_missing: u64,
    /// Telemetry blobs that did not decode.
    pub telemetry_malformed: u64,
    /// Steps at which some contacted agent did not answer in time.
    pub steps_with_missing_replies: u64,
    /// Visits the records handed out (the rows of `visits.csv`).
    pub visits_handed: u64,
    /// The plan, for the events a closed step reports.
    plan: FaultPlan,
    /// Deaths nobody planned, not yet reported with a closed step.
    notes: Vec<String>,
    /// The plan events the world carried out, as its records told them (what `report.faults`
    /// lists when the world died before its own account).
    faults: Vec<WorldFault>,
}

impl Collector {
    pub fn new(run: &ResolvedRun) -> Collector {
        let truth = run.world.truth().to_vec();
        let n = run.agent_params.len();
        Collector {
            steps: run.config.steps,
            stop_at_consensus: run.config.consensus.stop_at_consensus,
            metrics: MetricsTracker::new(run.config.consensus, truth.clone(), central_data(run)),
            monitor: IdlenessMonitor::new(run.bundle.graph.node_count()),
            truth,
            view: SwarmView::new(n),
            channel: None,
            last_step: None,
            finished: None,
            base_params: run.agent_params.first().map(|p| p.gbp).unwrap_or_default(),
            records_missing: 0,
            telemetry_malformed: 0,
            steps_with_missing_replies: 0,
            visits_handed: 0,
            plan: run.plan.clone(),
            notes: Vec::new(),
            faults: Vec::new(),
        }
    }

    pub fn finished(&self) -> Option<Finish> {
        self.finished
    }

    /// Last step fully processed.
    pub fn last_step(&self) -> Option<u64> {
        self.last_step
    }

    pub fn consensus_status(&self) -> Vec<(EstimatorKind, Option<u64>)> {
        self.metrics.status()
    }

    /// Leaves `agent` out of every step after the last processed one.
    pub fn mark_dead(&mut self, agent: usize) {
        let from = self.last_step.map_or(1, |s| s + 1);
        self.mark_dead_from(agent, from);
        self.notes.push(format!(
            "agent {agent} died (not planned) before step {from}"
        ));
    }

    /// Leaves `agent` out of the views from `step` on (a planned kill at `step`).
    pub fn mark_dead_from(&mut self, agent: usize, step: u64) {
        self.view.mark_dead_from(agent, step);
    }

    /// `agent` counts again from `step` on (restarted at `step`).
    pub fn revive(&mut self, agent: usize, step: u64) {
        self.view.revive(agent, step);
    }

    /// Whether `agent` is dead at the end of collection (it does not count at the end).
    pub fn dead_now(&self, agent: usize) -> bool {
        self.view.dead_now(agent)
    }

    /// Handles one record; returns the finish once the run is over (later records are ignored).
    pub fn on_record(
        &mut self,
        rec: &StepRecord<'_>,
        trace: &mut dyn TraceSink,
    ) -> Result<Option<Finish>> {
        if self.finished.is_some() {
            return Ok(self.finished);
        }
        let expected = self.last_step.map_or(0, |s| s + 1);
        if rec.step < expected {
            return Ok(None); // a duplicate; cannot happen with one FIFO publisher
        }
        self.records_missing += rec.step - expected;
        self.faults.extend_from_slice(&rec.faults);
        self.visits_handed += rec.visits.len() as u64;
        record_step(
            &mut self.monitor,
            self.metrics.central_mut(),
            trace,
            &self.truth,
            rec.step,
            &rec.visits,
            &rec.positions,
        )?;
        for (a, bytes) in &rec.telemetry {
            let a = usize::from(*a);
            let taken = Telemetry::decode(bytes).is_ok_and(|t| self.view.take(a, rec.step, t));
            if !taken {
                self.telemetry_malformed += 1;
            }
        }
        if !rec.missing.is_empty() {
            self.steps_with_missing_replies += 1;
        }
        if rec.channel.is_some() {
            self.channel = rec.channel;
        }
        let step = rec.step;
        self.last_step = Some(step);
        if step >= 1 {
            let view = &self.view;
            let all = self.metrics.observe(step, |k| view.views(step, k));
            if self.metrics.wants_models(step) {
                let models = self.models(step);
                self.metrics.observe_models(step, &models);
            }
            if self.stop_at_consensus && all {
                self.finished = Some(Finish::Consensus(step));
            }
        }
        if trace.wants_steps() {
            self.close_step(step, trace)?;
        }
        if self.finished.is_none() && step >= self.steps {
            self.finished = Some(Finish::StepLimit(step));
        }
        Ok(self.finished)
    }

    /// Tells `trace` the step closed, exactly as `Swarm` does.
    fn close_step(&mut self, step: u64, trace: &mut dyn TraceSink) -> Result<()> {
        let view = &self.view;
        let agents: Vec<(usize, [&[Estimate]; 3])> = view
            .live(step)
            .map(|(a, t)| (a, EstimatorKind::ALL.map(|k| t.estimates(k))))
            .collect();
        let alive: Vec<bool> = (0..view.agents()).map(|a| view.live_at(a, step)).collect();
        let notes = std::mem::take(&mut self.notes);
        trace.step_closed(&ClosedStep {
            step,
            agents: &agents,
            alive: &alive,
            series: self.metrics.series_at(step),
            faults: self.plan.at(step),
            notes: &notes,
        })
    }

    /// The run's figures as of the last processed step (what `Swarm::report` computes).
    pub fn report(&self, run: &ResolvedRun) -> RunReport {
        let step = self.last_step.unwrap_or(0);
        let view = &self.view;
        let models = self.models(step);
        let counters = view.all_counters();
        // The first live agent's replica stands for the pool, as in `Swarm::report`.
        self.metrics.report(
            step,
            |k| view.views(step, k),
            &run.bundle.graph,
            &models,
            &counters,
            self.monitor.metrics(),
            self.channel,
        )
    }

    /// Every agent live at `step`, its model as its telemetry tells it.
    fn models(&self, step: u64) -> Vec<AgentModelView> {
        self.view
            .live(step)
            .map(|(a, t)| AgentModelView::of_telemetry(a, t, self.base_params))
            .collect()
    }

    /// The after-settle figures from each agent's final telemetry (`finals[a]`, of the agents
    /// alive at the end), as [`crate::run::Swarm::after_settle`] computes them in process.
    pub fn after_settle(&self, run: &ResolvedRun, finals: &[(usize, Telemetry)]) -> AfterSettle {
        let models: Vec<AgentModelView> = finals
            .iter()
            .map(|(a, t)| AgentModelView::of_telemetry(*a, t, self.base_params))
            .collect();
        let gbp: Vec<&[Estimate]> = finals.iter().map(|(_, t)| t.gbp.as_slice()).collect();
        AfterSettle::of(self.metrics.central(), &run.bundle.graph, &models, &gbp)
    }

    /// The plan events carried out in the steps whose records arrived.
    pub fn faults(&self) -> &[WorldFault] {
        &self.faults
    }

    /// Agent `a`'s last known counters.
    pub fn counters(&self, a: usize) -> Option<AgentCounters> {
        self.view.snapshot(a).map(|t| t.counters)
    }
}
