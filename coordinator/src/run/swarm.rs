//! The step loop of the in-process swarm.
//!
//! Order within a step (fixed, so a seed fixes every byte of output):
//! 1. every agent, in id order, receives the messages sent during the previous step, in the
//!    order they were sent ("upon new data", delivered next step, global range);
//! 2. the world moves every robot one cell; robots reaching their target node measure;
//! 3. each arriving agent, in id order, records its measurement, picks its next node and
//!    queues its messages;
//! 4. consensus is checked for every estimator.

use anyhow::Result;
use swarmrank_agent::estimate::{Estimate, exact_solve};
use swarmrank_agent::machine::{Agent, EstimatorKind};
use swarmrank_agent::metrics::{ConsensusParams, ConsensusTracker};
use swarmrank_agent::patrol::IdlenessMonitor;
use swarmrank_agent::wire::Envelope;
use swarmrank_sim_world::world::Measurement;

use super::evaluation::{EstimatorResult, RunReport, SeriesPoint, evaluate};
use super::setup::ResolvedRun;

/// Receives the per-step trace (positions) and every visit; the CSV writer implements it, the
/// sweep passes [`NoTrace`].
pub trait TraceSink {
    fn position(&mut self, step: u64, agent: usize, x: f64, y: f64, target: usize) -> Result<()>;
    fn visit(&mut self, m: &Measurement, truth: f64, next: usize) -> Result<()>;
}

pub struct NoTrace;

impl TraceSink for NoTrace {
    fn position(&mut self, _: u64, _: usize, _: f64, _: f64, _: usize) -> Result<()> {
        Ok(())
    }
    fn visit(&mut self, _: &Measurement, _: f64, _: usize) -> Result<()> {
        Ok(())
    }
}

struct Tracked {
    kind: EstimatorKind,
    tracker: ConsensusTracker,
    /// Figures captured when consensus was confirmed.
    at_consensus: Option<EstimatorResult>,
}

pub struct Swarm {
    pub run: ResolvedRun,
    agents: Vec<Agent>,
    truth: Vec<f64>,
    /// Messages sent during the previous step, in send order.
    in_flight: Vec<Envelope>,
    outbox: Vec<Envelope>,
    monitor: IdlenessMonitor,
    tracked: Vec<Tracked>,
    series: Vec<SeriesPoint>,
    step: u64,
}

impl Swarm {
    pub fn new(run: ResolvedRun) -> Result<Swarm> {
        let agents = run
            .agent_params
            .iter()
            .map(|p| Agent::new(&run.ctx, p.clone()))
            .collect::<Result<Vec<_>, _>>()?;
        let truth = run.world.truth().to_vec();
        let params = ConsensusParams {
            epsilon: run.config.consensus.epsilon,
            hold: u32::try_from(run.config.consensus.hold).unwrap_or(u32::MAX),
        };
        let tracked = EstimatorKind::ALL
            .iter()
            .map(|&kind| Tracked { kind, tracker: ConsensusTracker::new(params), at_consensus: None })
            .collect();
        let n = run.bundle.graph.node_count();
        Ok(Swarm {
            agents,
            truth,
            in_flight: Vec::new(),
            outbox: Vec::new(),
            monitor: IdlenessMonitor::new(n),
            tracked,
            series: Vec::new(),
            step: 0,
            run,
        })
    }

    pub fn agents(&self) -> &[Agent] {
        &self.agents
    }
    pub fn step(&self) -> u64 {
        self.step
    }
    pub fn truth(&self) -> &[f64] {
        &self.truth
    }

    /// Step 0: robots stand on their start nodes, measure there and choose their first target.
    pub fn start(&mut self, trace: &mut dyn TraceSink) -> Result<()> {
        let starts = self.run.world.start_measurements();
        for (a, agent) in self.agents.iter_mut().enumerate() {
            let start = self.run.start_nodes[a];
            let m = starts.iter().find(|m| m.agent == a);
            let next = agent.start(0, start, m.map(|m| m.value), &mut self.outbox);
            self.run.world.set_target(a, next)?;
            if let Some(m) = m {
                self.monitor.record_visit(m.node, 0, a as u32)?;
                trace.visit(m, self.truth[m.node], next)?;
            }
        }
        std::mem::swap(&mut self.in_flight, &mut self.outbox);
        self.trace_positions(trace)?;
        Ok(())
    }

    /// Advances one step; returns true when the run should stop (consensus everywhere).
    pub fn advance(&mut self, trace: &mut dyn TraceSink) -> Result<bool> {
        self.step += 1;
        let step = self.step;
        for agent in &mut self.agents {
            for env in &self.in_flight {
                agent.on_message(step, env);
            }
        }
        self.in_flight.clear();
        let arrivals: Vec<Measurement> = self.run.world.step().to_vec();
        for m in &arrivals {
            let next = self.agents[m.agent].on_arrival(step, m.node, m.value, &mut self.outbox);
            self.run.world.set_target(m.agent, next)?;
            self.monitor.record_visit(m.node, step, m.agent as u32)?;
            trace.visit(m, self.truth[m.node], next)?;
        }
        std::mem::swap(&mut self.in_flight, &mut self.outbox);
        if step % self.run.config.trace_every == 0 {
            self.trace_positions(trace)?;
        }
        Ok(self.check_consensus(step))
    }

    fn trace_positions(&self, trace: &mut dyn TraceSink) -> Result<()> {
        for a in 0..self.agents.len() {
            let [x, y] = self.run.world.position_m(a);
            trace.position(self.step, a, x, y, self.run.world.target(a))?;
        }
        Ok(())
    }

    fn check_consensus(&mut self, step: u64) -> bool {
        let every = self.run.config.consensus.series_every;
        let top_k = self.run.config.consensus.top_k;
        for t in &mut self.tracked {
            let views: Vec<&[Estimate]> = self.agents.iter().map(|a| a.estimates(t.kind)).collect();
            let was = t.tracker.first_consensus_step();
            let check = t.tracker.observe(step, &views);
            if was.is_none() && t.tracker.first_consensus_step().is_some() {
                t.at_consensus = Some(evaluate(
                    t.kind.as_str(),
                    &views,
                    &self.truth,
                    top_k,
                    t.tracker.first_consensus_step(),
                    step,
                ));
            }
            if every > 0 && step % every == 0 {
                let r = evaluate(t.kind.as_str(), &views, &self.truth, top_k, None, step);
                self.series.push(SeriesPoint {
                    step,
                    estimator: r.estimator,
                    max_std: check.max_std,
                    unknown_entries: check.unknown_entries,
                    mse_sum: r.mse_sum,
                    spearman: r.spearman,
                    kendall: r.kendall,
                    topk_precision: r.topk_precision,
                });
            }
        }
        self.run.config.consensus.stop_at_consensus && self.tracked.iter().all(|t| t.at_consensus.is_some())
    }

    /// Runs to consensus or the step limit.
    pub fn run_to_end(&mut self, trace: &mut dyn TraceSink, mut progress: impl FnMut(u64)) -> Result<RunReport> {
        self.start(trace)?;
        while self.step < self.run.config.steps {
            if self.advance(trace)? {
                break;
            }
            progress(self.step);
        }
        Ok(self.report())
    }

    /// The run's figures as of now.
    pub fn report(&self) -> RunReport {
        let top_k = self.run.config.consensus.top_k;
        let mut estimators: Vec<EstimatorResult> = self
            .tracked
            .iter()
            .map(|t| {
                t.at_consensus.clone().unwrap_or_else(|| {
                    let views: Vec<&[Estimate]> = self.agents.iter().map(|a| a.estimates(t.kind)).collect();
                    evaluate(t.kind.as_str(), &views, &self.truth, top_k, None, self.step)
                })
            })
            .collect();
        // The oracle: the exact posterior of each agent's own table at the end of the run.
        let exact: Vec<Vec<Estimate>> = self
            .agents
            .iter()
            .map(|a| {
                let unaries = a.table().unaries();
                exact_solve(&self.run.bundle.graph, &a.params().gbp, &unaries)
                    .unwrap_or_else(|_| vec![Estimate::Unknown; unaries.len()])
            })
            .collect();
        let gbp_err = self
            .agents
            .iter()
            .zip(&exact)
            .flat_map(|(a, ex)| {
                a.estimates(EstimatorKind::Gbp).iter().zip(ex).filter_map(|(g, e)| Some((g.mean()? - e.mean()?).abs()))
            })
            .fold(None, |m: Option<f64>, e| Some(m.map_or(e, |m| m.max(e))));
        estimators.push(evaluate("exact", &exact, &self.truth, top_k, None, self.step));
        let total = |f: fn(&swarmrank_agent::machine::AgentCounters) -> u64| -> u64 {
            self.agents.iter().map(|a| f(a.counters())).sum()
        };
        RunReport {
            steps_run: self.step,
            estimators,
            patrol: self.monitor.metrics(),
            measurements_taken: total(|c| c.measurements_taken),
            messages_sent: total(|c| c.messages_sent),
            messages_dropped: total(|c| c.dropped.total()),
            entries_refused: total(|c| c.entries_refused),
            gbp_iterations: total(|c| c.gbp_iterations),
            gbp_max_abs_error_vs_exact: gbp_err,
            series: self.series.clone(),
        }
    }
}
