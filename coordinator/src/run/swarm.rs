//! The step loop of the in-process swarm.
//!
//! Order within a step (fixed, so a seed fixes every byte of output):
//! 0. the fault plan's events of this step act (kill, restart, pause, resume, channel and
//!    sensor changes; see [`super::faults`]);
//! 1. every agent, in id order, receives the messages sent during the previous step, in the
//!    order they were sent ("upon new data", delivered next step, global range) — or what the
//!    simulated channel delivers this step;
//! 2. the world moves every robot one cell; robots reaching their target node measure;
//! 3. each arriving agent, in id order, journals and records its measurement, picks its next
//!    node and queues its messages;
//! 4. consensus is checked for every estimator, over the agents that are not dead.

use anyhow::{Context, Result};
use swarmrank_agent::machine::{Agent, AgentCounters, EstimatorKind};
use swarmrank_agent::patrol::IdlenessMonitor;
use swarmrank_agent::wire::Envelope;
use swarmrank_sim_world::channel::Channel;
use swarmrank_sim_world::faults::FaultAction;
use swarmrank_sim_world::world::Measurement;

use super::evaluation::RunReport;
use super::faults::{AppliedFault, FaultState, Status};
use super::ledger::{LedgerReport, settle};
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
    /// One state machine per robot; `None` while the robot's process is dead.
    agents: Vec<Option<Agent>>,
    faults: FaultState,
    /// Counters of agent incarnations that were killed (their work still happened).
    retired: Vec<AgentCounters>,
    truth: Vec<f64>,
    /// Messages sent during the previous step, in send order (ideal channel).
    in_flight: Vec<Envelope>,
    /// The simulated channel, when `[comms]` is not the ideal one or faults change it.
    channel: Option<Channel>,
    outbox: Vec<Envelope>,
    monitor: IdlenessMonitor,
    metrics: MetricsTracker,
    step: u64,
}

/// Hands one message to `agent` as its process state allows.
fn deliver(
    agents: &mut [Option<Agent>],
    faults: &mut FaultState,
    agent: usize,
    step: u64,
    env: &Envelope,
) {
    if faults.hold_message(agent, env) {
        return;
    }
    if let Some(a) = agents[agent].as_mut() {
        a.on_message(step, env);
    }
}

impl Swarm {
    pub fn new(run: ResolvedRun) -> Result<Swarm> {
        let agents = run
            .agent_params
            .iter()
            .map(|p| Agent::new(&run.ctx, p.clone()).map(Some))
            .collect::<Result<Vec<_>, _>>()?;
        let truth = run.world.truth().to_vec();
        let metrics = MetricsTracker::new(run.config.consensus, truth.clone());
        let n = run.bundle.graph.node_count();
        let changes_channel = run.plan.events().iter().any(|e| {
            matches!(
                e.action,
                FaultAction::PartitionStart { .. }
                    | FaultAction::SetLoss { .. }
                    | FaultAction::SetRange { .. }
            )
        });
        Ok(Swarm {
            faults: FaultState::new(agents.len()),
            agents,
            retired: Vec::new(),
            truth,
            in_flight: Vec::new(),
            outbox: Vec::new(),
            // The unlimited simulated channel delivers exactly what the ideal path does (a
            // test checks it), so building it only when needed changes no output.
            channel: (!run.config.comms.is_ideal() || changes_channel).then(|| {
                Channel::new(run.config.comms.clone(), run.config.seed, run.config.agents)
            }),
            monitor: IdlenessMonitor::new(n),
            metrics,
            step: 0,
            run,
        })
    }

    /// The agents whose processes are not dead, with their ids.
    pub fn agents(&self) -> impl Iterator<Item = (usize, &Agent)> {
        self.agents
            .iter()
            .enumerate()
            .filter_map(|(i, a)| a.as_ref().map(|a| (i, a)))
    }
    pub fn step(&self) -> u64 {
        self.step
    }
    pub fn truth(&self) -> &[f64] {
        &self.truth
    }
    /// The faults applied so far, in order.
    pub fn applied_faults(&self) -> &[AppliedFault] {
        &self.faults.applied
    }

    /// Step 0: robots stand on their start nodes, measure there and choose their first target.
    pub fn start(&mut self, trace: &mut dyn TraceSink) -> Result<()> {
        let starts = self.run.world.start_measurements();
        for a in 0..self.agents.len() {
            let Some(agent) = self.agents[a].as_mut() else {
                continue;
            };
            let start = self.run.start_nodes[a];
            let m = starts.iter().find(|m| m.agent == a);
            if let Some(m) = m {
                self.faults.log(m);
            }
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

    /// Advances one step; returns true when the run should stop (consensus everywhere, or no
    /// agent left alive).
    pub fn advance(&mut self, trace: &mut dyn TraceSink) -> Result<bool> {
        self.step += 1;
        let step = self.step;
        self.apply_faults(step, trace)?;
        match &mut self.channel {
            None => {
                for a in 0..self.agents.len() {
                    for env in &self.in_flight {
                        deliver(&mut self.agents, &mut self.faults, a, step, env);
                    }
                }
                self.in_flight.clear();
            }
            Some(ch) => {
                for (receiver, env) in ch.deliver(step) {
                    deliver(&mut self.agents, &mut self.faults, receiver, step, &env);
                }
            }
        }
        let arrivals: Vec<Measurement> = self.run.world.step().to_vec();
        for m in &arrivals {
            self.monitor.record_visit(m.node, step, m.agent as u32)?;
            if self.faults.hold_arrival(m) {
                continue;
            }
            self.arrive(step, m, trace)?;
        }
        self.post(step);
        if step.is_multiple_of(self.run.config.trace_every) {
            self.trace_positions(trace)?;
        }
        let stop = self.check_consensus(step);
        Ok(stop || self.agents.iter().all(Option::is_none))
    }

    /// Agent `m.agent` (alive) handles its measurement: journal, record, next target.
    fn arrive(&mut self, step: u64, m: &Measurement, trace: &mut dyn TraceSink) -> Result<()> {
        let Some(agent) = self.agents[m.agent].as_mut() else {
            // An inactive robot does not arrive; nothing to do if one did.
            return Ok(());
        };
        self.faults.log(m);
        let next = agent.on_arrival(step, m.node, m.value, &mut self.outbox);
        self.run.world.set_target(m.agent, next)?;
        trace.visit(m, self.truth[m.node], next)
    }

    fn apply_faults(&mut self, step: u64, trace: &mut dyn TraceSink) -> Result<()> {
        let events = self.run.plan.at(step).to_vec();
        for ev in events {
            match ev.action {
                FaultAction::Kill { agent } => {
                    if let Some(a) = self.agents[agent].take() {
                        self.retired.push(*a.counters());
                    }
                    self.faults.status[agent] = Status::Dead;
                    self.run.world.apply(&ev.action)?;
                    if let Some(ch) = &mut self.channel {
                        ch.forget_receiver(agent);
                    }
                }
                FaultAction::Restart { agent } => self.restart(step, agent)?,
                FaultAction::Pause { agent } => {
                    if self.faults.is_alive(agent) {
                        self.faults.status[agent] = Status::Paused {
                            inbox: Vec::new(),
                            held: None,
                        };
                    }
                }
                FaultAction::Resume { agent } => self.resume(step, agent, trace)?,
                _ => {
                    let used = match &mut self.channel {
                        Some(ch) => ch.apply(&ev.action),
                        None => false,
                    };
                    if !used {
                        self.run.world.apply(&ev.action)?;
                    }
                }
            }
            self.faults.applied.push(AppliedFault {
                step,
                action: ev.action.clone(),
                spec: ev.spec,
            });
        }
        Ok(())
    }

    /// A fresh state machine replays the robot's journal and starts from the node its robot
    /// was heading to; its digest at start asks the peers for everything else.
    fn restart(&mut self, step: u64, agent: usize) -> Result<()> {
        if self.agents[agent].is_some() {
            return Ok(());
        }
        let params = self.run.agent_params[agent].clone();
        let mut fresh = Agent::new(&self.run.ctx, params)
            .with_context(|| format!("restarting agent {agent}"))?;
        for l in &self.faults.journals[agent] {
            fresh.replay_own(l.node, l.value);
        }
        self.run.world.apply(&FaultAction::Restart { agent })?;
        let node = self.run.world.target(agent);
        let next = fresh.start(step, node, None, &mut self.outbox);
        self.run.world.set_target(agent, next)?;
        self.agents[agent] = Some(fresh);
        self.faults.status[agent] = Status::Alive;
        Ok(())
    }

    /// The paused agent reads what queued up, then handles the arrival it made meanwhile.
    fn resume(&mut self, step: u64, agent: usize, trace: &mut dyn TraceSink) -> Result<()> {
        let Status::Paused { inbox, held } =
            std::mem::replace(&mut self.faults.status[agent], Status::Alive)
        else {
            return Ok(());
        };
        if let Some(a) = self.agents[agent].as_mut() {
            for env in &inbox {
                a.on_message(step, env);
            }
        }
        if let Some(m) = held {
            self.arrive(step, &m, trace)?;
        }
        Ok(())
    }

    /// Hands this step's outgoing messages to the channel (or keeps them for the next step).
    fn post(&mut self, step: u64) {
        match &mut self.channel {
            None => std::mem::swap(&mut self.in_flight, &mut self.outbox),
            Some(ch) => {
                let positions: Vec<[f64; 2]> = (0..self.agents.len())
                    .map(|a| self.run.world.position_m(a))
                    .collect();
                let alive = self.faults.exists();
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
        let all = self.metrics.observe(step, |k| {
            agents.iter().flatten().map(|a| a.estimates(k)).collect()
        });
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

    /// The world's ledger against the tables of the agents alive now, once the messages
    /// still in flight reach them (the run stops, the radio does not).
    pub fn ledger(&self) -> LedgerReport {
        let nodes = self.run.bundle.graph.node_count();
        let ledger = self.run.world.ledger_counts(self.agents.len(), nodes);
        let tables: Vec<(usize, Vec<u32>)> = self
            .agents()
            .map(|(i, a)| {
                let mut counts = a.table().counts();
                match &self.channel {
                    None => settle(&mut counts, nodes, i, &self.in_flight),
                    Some(ch) => settle(&mut counts, nodes, i, ch.pending_for(i)),
                }
                (i, counts)
            })
            .collect();
        LedgerReport::check(&ledger, &tables)
    }

    /// The run's figures as of now.
    pub fn report(&self) -> RunReport {
        let agents = &self.agents;
        let unaries: Vec<Vec<(f64, f64)>> = agents
            .iter()
            .flatten()
            .map(|a| a.table().unaries())
            .collect();
        let counters: Vec<AgentCounters> = agents
            .iter()
            .flatten()
            .map(|a| *a.counters())
            .chain(self.retired.iter().copied())
            .collect();
        let gbp = self
            .run
            .agent_params
            .first()
            .map(|p| p.gbp)
            .unwrap_or_default();
        let mut report = self.metrics.report(
            self.step,
            |k| agents.iter().flatten().map(|a| a.estimates(k)).collect(),
            &self.run.bundle.graph,
            &gbp,
            &unaries,
            &counters,
            self.monitor.metrics(),
            self.channel.as_ref().map(Channel::stats),
        );
        report.ledger = Some(self.ledger());
        report.faults = self.faults.applied.clone();
        report
    }
}
