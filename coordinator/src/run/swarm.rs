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
use swarmrank_agent::machine::{Agent, EstimatorKind};
use swarmrank_agent::patrol::IdlenessMonitor;
use swarmrank_agent::wire::Envelope;
use swarmrank_sim_world::channel::Channel;
use swarmrank_sim_world::world::Measurement;

use super::evaluation::RunReport;
use super::setup::ResolvedRun;
use super::tracking::MetricsTracker;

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

pub struct Swarm {
    pub run: ResolvedRun,
    agents: Vec<Agent>,
    truth: Vec<f64>,
    /// Messages sent during the previous step, in send order (ideal channel).
    in_flight: Vec<Envelope>,
    /// The simulated channel, when `[comms]` is not the ideal one.
    channel: Option<Channel>,
    outbox: Vec<Envelope>,
    monitor: IdlenessMonitor,
    metrics: MetricsTracker,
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
        let metrics = MetricsTracker::new(run.config.consensus, truth.clone());
        let n = run.bundle.graph.node_count();
        Ok(Swarm {
            agents,
            truth,
            in_flight: Vec::new(),
            outbox: Vec::new(),
            channel: (!run.config.comms.is_ideal()).then(|| {
                Channel::new(run.config.comms.clone(), run.config.seed, run.config.agents)
            }),
            monitor: IdlenessMonitor::new(n),
            metrics,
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
        self.post(0);
        self.trace_positions(trace)?;
        Ok(())
    }

    /// Advances one step; returns true when the run should stop (consensus everywhere).
    pub fn advance(&mut self, trace: &mut dyn TraceSink) -> Result<bool> {
        self.step += 1;
        let step = self.step;
        match &mut self.channel {
            None => {
                for agent in &mut self.agents {
                    for env in &self.in_flight {
                        agent.on_message(step, env);
                    }
                }
                self.in_flight.clear();
            }
            Some(ch) => {
                for (receiver, env) in ch.deliver(step) {
                    self.agents[receiver].on_message(step, &env);
                }
            }
        }
        let arrivals: Vec<Measurement> = self.run.world.step().to_vec();
        for m in &arrivals {
            let next = self.agents[m.agent].on_arrival(step, m.node, m.value, &mut self.outbox);
            self.run.world.set_target(m.agent, next)?;
            self.monitor.record_visit(m.node, step, m.agent as u32)?;
            trace.visit(m, self.truth[m.node], next)?;
        }
        self.post(step);
        if step.is_multiple_of(self.run.config.trace_every) {
            self.trace_positions(trace)?;
        }
        Ok(self.check_consensus(step))
    }

    /// Hands this step's outgoing messages to the channel (or keeps them for the next step).
    fn post(&mut self, step: u64) {
        match &mut self.channel {
            None => std::mem::swap(&mut self.in_flight, &mut self.outbox),
            Some(ch) => {
                let positions: Vec<[f64; 2]> = (0..self.agents.len())
                    .map(|a| self.run.world.position_m(a))
                    .collect();
                let alive = vec![true; self.agents.len()];
                for env in self.outbox.drain(..) {
                    ch.send(
                        step,
                        usize::from(env.header.sender),
                        &env,
                        &positions,
                        &alive,
                    );
                }
            }
        }
    }

    fn trace_positions(&self, trace: &mut dyn TraceSink) -> Result<()> {
        for a in 0..self.agents.len() {
            let [x, y] = self.run.world.position_m(a);
            trace.position(self.step, a, x, y, self.run.world.target(a))?;
        }
        Ok(())
    }

    fn check_consensus(&mut self, step: u64) -> bool {
        let agents = &self.agents;
        let all = self
            .metrics
            .observe(step, |k| agents.iter().map(|a| a.estimates(k)).collect());
        self.run.config.consensus.stop_at_consensus && all
    }

    /// Per-estimator consensus status (for progress displays).
    pub fn consensus_status(&self) -> Vec<(EstimatorKind, Option<u64>)> {
        self.metrics.status()
    }

    /// Runs to consensus or the step limit.
    pub fn run_to_end(
        &mut self,
        trace: &mut dyn TraceSink,
        mut progress: impl FnMut(u64),
    ) -> Result<RunReport> {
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
        let agents = &self.agents;
        let unaries: Vec<Vec<(f64, f64)>> = agents.iter().map(|a| a.table().unaries()).collect();
        let counters: Vec<_> = agents.iter().map(|a| *a.counters()).collect();
        let gbp = self
            .run
            .agent_params
            .first()
            .map(|p| p.gbp)
            .unwrap_or_default();
        self.metrics.report(
            self.step,
            |k| agents.iter().map(|a| a.estimates(k)).collect(),
            &self.run.bundle.graph,
            &gbp,
            &unaries,
            &counters,
            self.monitor.metrics(),
            self.channel.as_ref().map(Channel::stats),
        )
    }
}
