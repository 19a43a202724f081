//! Turns the world's step records into the same figures and files as the in-process run.
//!
//! Per record, in step order: visits go to the idleness monitor and `visits.csv`, positions
//! to `trace.csv`, telemetry replaces the sender's snapshot; then (steps ≥ 1) every estimator
//! is checked for consensus over the live agents' snapshots with [`MetricsTracker`], exactly
//! as `Swarm::advance` does over its agents. An agent that was not contacted in a step did not
//! change, so its previous snapshot is its state at that step.

use anyhow::Result;
use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::machine::{AgentCounters, EstimatorKind};
use swarmrank_agent::patrol::IdlenessMonitor;
use swarmrank_agent::transport::frames::{StepRecord, Telemetry};
use swarmrank_sim_world::world::Measurement;

use crate::run::setup::ResolvedRun;
use crate::run::{MetricsTracker, RunReport, TraceSink};

/// Why collection ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Finish {
    StepLimit(u64),
    Consensus(u64),
}

pub struct Collector {
    n: usize,
    steps: u64,
    stop_at_consensus: bool,
    truth: Vec<f64>,
    metrics: MetricsTracker,
    monitor: IdlenessMonitor,
    snapshots: Vec<Option<Telemetry>>,
    /// An agent declared dead after step s is left out of the views from step s + 1 on.
    dead_after: Vec<Option<u64>>,
    last_step: Option<u64>,
    finished: Option<Finish>,
    /// Steps whose record never arrived (a lossy overwrite; should stay 0).
    pub records_missing: u64,
    /// Telemetry blobs that did not decode.
    pub telemetry_malformed: u64,
    /// Steps at which some contacted agent did not answer in time.
    pub steps_with_missing_replies: u64,
}

impl Collector {
    pub fn new(run: &ResolvedRun) -> Collector {
        let truth = run.world.truth().to_vec();
        let n = run.agent_params.len();
        Collector {
            n,
            steps: run.config.steps,
            stop_at_consensus: run.config.consensus.stop_at_consensus,
            metrics: MetricsTracker::new(run.config.consensus, truth.clone()),
            monitor: IdlenessMonitor::new(run.bundle.graph.node_count()),
            truth,
            snapshots: vec![None; n],
            dead_after: vec![None; n],
            last_step: None,
            finished: None,
            records_missing: 0,
            telemetry_malformed: 0,
            steps_with_missing_replies: 0,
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
        if let Some(d) = self.dead_after.get_mut(agent)
            && d.is_none()
        {
            *d = Some(self.last_step.unwrap_or(0));
        }
    }

    fn live_at(dead_after: &[Option<u64>], agent: usize, step: u64) -> bool {
        dead_after[agent].is_none_or(|d| step <= d)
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
        for v in &rec.visits {
            let node = v.node as usize;
            let Some(&truth) = self.truth.get(node) else {
                continue;
            };
            self.monitor
                .record_visit(node, v.step, u32::from(v.agent))?;
            let m = Measurement {
                step: v.step,
                agent: usize::from(v.agent),
                node,
                value: v.value,
            };
            trace.visit(&m, truth, v.next as usize)?;
        }
        for (a, p) in rec.positions.iter().enumerate() {
            trace.position(rec.step, a, p.x_m, p.y_m, p.target as usize)?;
        }
        for (a, bytes) in &rec.telemetry {
            let a = usize::from(*a);
            match Telemetry::decode(bytes) {
                Ok(t) if a < self.n => self.snapshots[a] = Some(t),
                _ => self.telemetry_malformed += 1,
            }
        }
        if !rec.missing.is_empty() {
            self.steps_with_missing_replies += 1;
        }
        let step = rec.step;
        self.last_step = Some(step);
        if step >= 1 {
            let (snapshots, dead_after) = (&self.snapshots, &self.dead_after);
            let all = self
                .metrics
                .observe(step, |k| views(snapshots, dead_after, step, k));
            if self.stop_at_consensus && all {
                self.finished = Some(Finish::Consensus(step));
            }
        }
        if self.finished.is_none() && step >= self.steps {
            self.finished = Some(Finish::StepLimit(step));
        }
        Ok(self.finished)
    }

    /// The run's figures as of the last processed step (what `Swarm::report` computes).
    pub fn report(&self, run: &ResolvedRun) -> RunReport {
        let step = self.last_step.unwrap_or(0);
        let (snapshots, dead_after) = (&self.snapshots, &self.dead_after);
        let unaries: Vec<Vec<(f64, f64)>> = (0..self.n)
            .filter(|&a| Self::live_at(dead_after, a, step))
            .filter_map(|a| snapshots[a].as_ref().map(|t| t.unaries.clone()))
            .collect();
        let gbp = run.agent_params.first().map(|p| p.gbp).unwrap_or_default();
        let counters: Vec<AgentCounters> = snapshots
            .iter()
            .flatten()
            .map(|t| AgentCounters::from(t.counters))
            .collect();
        // The first live agent's replica stands for the pool, as in `Swarm::report`.
        self.metrics.report(
            step,
            |k| views(snapshots, dead_after, step, k),
            &run.bundle.graph,
            &gbp,
            &unaries,
            &counters,
            self.monitor.metrics(),
            None,
        )
    }

    /// Agent `a`'s last known counters.
    pub fn counters(&self, a: usize) -> Option<AgentCounters> {
        self.snapshots
            .get(a)?
            .as_ref()
            .map(|t| AgentCounters::from(t.counters))
    }
}

/// Each live agent's estimates of `kind` at `step`, in agent order.
fn views<'a>(
    snapshots: &'a [Option<Telemetry>],
    dead_after: &[Option<u64>],
    step: u64,
    kind: EstimatorKind,
) -> Vec<&'a [Estimate]> {
    snapshots
        .iter()
        .enumerate()
        .filter(|(a, _)| Collector::live_at(dead_after, *a, step))
        .filter_map(|(_, s)| s.as_ref().map(|t| t.estimates(kind)))
        .collect()
}
