//! The in-process swarm: the [`WorldCore`] driven with in-memory agents, in one thread.
//!
//! The core owns the step order, the fault plan, the channel and the ledger (see
//! `sim-world/src/world_core`); this driver only answers it: each agent is an
//! [`AgentHost`] with an in-memory journal (it survives the agent's death, the agent's state
//! does not), every frame is answered at once (so no step ever times out), and the process
//! faults the core asks for are carried out on the spot — kill drops the host (keeping its
//! counters), restart builds a fresh one that replays the journal, pause and resume need
//! nothing here (the core withholds a paused agent's frames). The world process drives the
//! same core over iceoryx2, so `swarmrank launch` (lockstep) writes the same bytes.
//!
//! After each step the metrics are checked for consensus over the agents that are not dead.

use anyhow::{Context, Result};
use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::journal::JournalRecord;
use swarmrank_agent::machine::{
    Agent, AgentCounters, AgentHost, EstimatorKind, GBP_ROUNDS_PER_STEP,
};
use swarmrank_agent::patrol::IdlenessMonitor;
use swarmrank_protocol::frames::{ControlRequest, Position, VisitRecord};
use swarmrank_sim_world::faults::FaultEvent;
use swarmrank_sim_world::world::{Measurement, World};
use swarmrank_sim_world::world_core::{
    AgentInput, AppliedFault, Control, CoreConfig, Output, Reply, SettleRule, SettledAnswer,
    StepDeadline, StepEvent, WorldCore,
};

use super::evaluation::{RunReport, SeriesPoint};
use super::fusion_report::{AfterSettle, CentralData};
use super::ledger::{Holders, LedgerReport};
use super::models::AgentModelView;
use super::setup::ResolvedRun;
use super::tracking::MetricsTracker;
use swarmrank_agent::estimate::FusionMode;
use swarmrank_agent::estimate::distributed::Ownership;

/// Receives the per-step trace (positions) and every visit; the CSV writer implements it, the
/// sweep passes [`NoTrace`].
pub trait TraceSink {
    fn position(&mut self, step: u64, agent: usize, x: f64, y: f64, target: usize) -> Result<()>;
    fn visit(&mut self, m: &Measurement, truth: f64, next: usize) -> Result<()>;
    /// Whether [`TraceSink::step_closed`] is wanted (building its input costs an allocation
    /// per step, which a sweep should not pay).
    fn wants_steps(&self) -> bool {
        false
    }
    /// A step closed (after its positions and visits): the live agents' estimates, the series
    /// points and plan events of this step. The recorder and the live view build on it.
    fn step_closed(&mut self, _closed: &ClosedStep<'_>) -> Result<()> {
        Ok(())
    }
}

/// What a closed step leaves beyond positions and visits (see [`TraceSink::step_closed`]);
/// the same for the in-process run and the launch collector.
pub struct ClosedStep<'a> {
    pub step: u64,
    /// Every agent not dead at this step, with its estimates in [`EstimatorKind::ALL`] order.
    pub agents: &'a [(usize, [&'a [Estimate]; 3])],
    /// Per robot: its process is not dead.
    pub alive: &'a [bool],
    /// The series points taken at this step (empty off series steps).
    pub series: &'a [SeriesPoint],
    /// The fault plan's events at this step.
    pub faults: &'a [FaultEvent],
    /// Process events the plan did not foresee (an agent that died on its own).
    pub notes: &'a [String],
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

/// A closed step's visits (to the idleness monitor and `visits.csv`) and positions (to
/// `trace.csv`): the same for the in-process run and the launch collector. A visit of a node
/// outside the graph is skipped.
pub fn record_step(
    monitor: &mut IdlenessMonitor,
    central: &mut CentralData,
    trace: &mut dyn TraceSink,
    truth: &[f64],
    step: u64,
    visits: &[VisitRecord],
    positions: &[Position],
) -> Result<()> {
    for v in visits {
        let node = v.node as usize;
        let Some(&value_truth) = truth.get(node) else {
            continue;
        };
        monitor.record_visit(node, v.step, u32::from(v.agent))?;
        central.visit(usize::from(v.agent), node, v.value);
        let m = Measurement {
            step: v.step,
            agent: usize::from(v.agent),
            node,
            value: v.value,
        };
        trace.visit(&m, value_truth, v.next as usize)?;
    }
    for (a, p) in positions.iter().enumerate() {
        trace.position(step, a, p.x_m, p.y_m, p.target as usize)?;
    }
    Ok(())
}

/// An empty [`CentralData`] for `run` (its fusion mode, each robot's precision, its map).
pub fn central_data(run: &ResolvedRun) -> CentralData {
    let precision = run
        .agent_params
        .iter()
        .map(|p| p.measurement_precision)
        .collect();
    CentralData::new(
        run.config.estimators.fusion,
        precision,
        run.bundle.graph.node_count(),
    )
}

/// Who must hold each measurement at the end of `run` (see [`Holders`]).
pub fn ledger_holders(run: &ResolvedRun) -> Holders {
    match run.config.estimators.fusion {
        FusionMode::Replica => Holders::Everyone,
        FusionMode::Gbp => {
            let graph = &run.bundle.graph;
            let own = Ownership::new(graph, run.config.agents);
            let patch = (0..graph.node_count())
                .map(|i| own.patch_of_node(i))
                .collect();
            Holders::rendezvous(patch, run.config.agents)
        }
    }
}

/// When the run's settle phase is complete: its fusion mode's holders and, in mode `gbp`,
/// quiet GBP messages (the world process gets the same rule in its plan).
pub fn settle_rule(run: &ResolvedRun) -> SettleRule {
    SettleRule {
        holders: ledger_holders(run),
        quiet: run.config.estimators.fusion == FusionMode::Gbp,
    }
}

/// The world core's exchange rounds per patrol step: in fusion mode `gbp`, whose owners
/// announce their GBP items every round, [`GBP_ROUNDS_PER_STEP`] (every live agent gets a
/// frame each round and is waited for); 0 in the replica, which speaks only at visits (the
/// world process gets the same from its plan).
pub fn rounds_per_step(run: &ResolvedRun) -> u32 {
    match run.config.estimators.fusion {
        FusionMode::Gbp => GBP_ROUNDS_PER_STEP,
        FusionMode::Replica => 0,
    }
}

/// The core's configuration for a run (the world process builds the same from its spec).
pub fn core_config(run: &ResolvedRun) -> CoreConfig {
    CoreConfig {
        steps: run.config.steps,
        trace_every: run.config.trace_every,
        step_timeout_ns: u64::MAX,
        deadline: StepDeadline::Liveness,
        start_timeout_ns: u64::MAX,
        settle_timeout_ns: u64::MAX,
        settle_max_steps: run.config.settle_max_steps,
    }
}

pub struct Swarm {
    /// The run as resolved (its `world` is the world as set up; the live one is the core's).
    pub run: ResolvedRun,
    core: WorldCore,
    /// One host per robot; `None` while the robot's process is dead.
    hosts: Vec<Option<AgentHost>>,
    /// Each robot's measurement journal (survives its host).
    journals: Vec<Vec<JournalRecord>>,
    /// Counters of agent incarnations that were killed (their work still happened).
    retired: Vec<AgentCounters>,
    truth: Vec<f64>,
    monitor: IdlenessMonitor,
    metrics: MetricsTracker,
}

impl Swarm {
    pub fn new(run: ResolvedRun) -> Result<Swarm> {
        let hosts = run
            .agent_params
            .iter()
            .map(|p| Agent::new(&run.ctx, p.clone()).map(|a| Some(AgentHost::new(a))))
            .collect::<Result<Vec<_>, _>>()?;
        let truth = run.world.truth().to_vec();
        let core = WorldCore::new(
            run.world.clone(),
            core_config(&run),
            &run.config.comms,
            run.plan.clone(),
            run.config.seed,
            run.config.agents,
        )
        .with_settle_rule(settle_rule(&run))
        .with_rounds_per_step(rounds_per_step(&run));
        Ok(Swarm {
            journals: vec![Vec::new(); hosts.len()],
            hosts,
            core,
            retired: Vec::new(),
            metrics: MetricsTracker::new(run.config.consensus, truth.clone(), central_data(&run)),
            monitor: IdlenessMonitor::new(run.bundle.graph.node_count()),
            truth,
            run,
        })
    }

    /// The agents whose processes are not dead, with their ids.
    pub fn agents(&self) -> impl Iterator<Item = (usize, &Agent)> {
        self.hosts
            .iter()
            .enumerate()
            .filter_map(|(i, h)| h.as_ref().map(|h| (i, h.agent())))
    }
    pub fn step(&self) -> u64 {
        self.core.step()
    }
    pub fn truth(&self) -> &[f64] {
        &self.truth
    }
    /// The world as it is now (robots where they stand).
    pub fn world(&self) -> &World {
        self.core.world()
    }
    /// The faults applied so far, in order.
    pub fn applied_faults(&self) -> Vec<AppliedFault> {
        self.core.applied_faults()
    }

    /// Step 0: robots stand on their start nodes, measure there and choose their first target.
    pub fn start(&mut self, trace: &mut dyn TraceSink) -> Result<()> {
        let starts = self.run.start_nodes.clone();
        self.core.start(0, &starts);
        self.drive(trace)?;
        self.close_step(0, trace)
    }

    /// Advances one step; returns true when the run should stop (consensus everywhere, or no
    /// agent left alive and none coming back by the plan).
    pub fn advance(&mut self, trace: &mut dyn TraceSink) -> Result<bool> {
        self.core.advance(0);
        self.drive(trace)?;
        let step = self.core.step();
        let stop = self.check_consensus(step);
        self.close_step(step, trace)?;
        Ok(stop || self.core.all_dead_for_good())
    }

    /// Tells `trace` the step closed, when it listens.
    fn close_step(&self, step: u64, trace: &mut dyn TraceSink) -> Result<()> {
        if !trace.wants_steps() {
            return Ok(());
        }
        let agents: Vec<(usize, [&[Estimate]; 3])> = self
            .agents()
            .map(|(i, a)| (i, EstimatorKind::ALL.map(|k| a.estimates(k))))
            .collect();
        let alive: Vec<bool> = self.hosts.iter().map(Option::is_some).collect();
        trace.step_closed(&ClosedStep {
            step,
            agents: &agents,
            alive: &alive,
            series: self.metrics.series_at(step),
            faults: self.run.plan.at(step),
            notes: &[],
        })
    }

    /// Answers the core until the step closed.
    fn drive(&mut self, trace: &mut dyn TraceSink) -> Result<()> {
        while let Some(output) = self.core.poll() {
            match output {
                Output::Control(c) => {
                    let ok = self.control(c)?;
                    self.core.handle_control_done(0, c.agent, c.request, ok);
                }
                Output::Agent(input) if input.settle => self.feed_settle(input),
                Output::Agent(input) => {
                    let (agent, step) = (input.agent, input.step);
                    if let Some(reply) = self.feed(input) {
                        self.core.handle_reply(0, agent, step, reply);
                    }
                }
                Output::Step(event) if event.settle => {}
                Output::Step(event) => self.record(&event, trace)?,
            }
        }
        anyhow::ensure!(
            self.core.is_closed(),
            "step {} did not close: an in-process agent went unanswered",
            self.core.step()
        );
        Ok(())
    }

    /// One frame to one agent, and its reply (a frame without a visit answers with the
    /// messages of [`AgentHost::tick`]; the core takes them only when it waits for every
    /// agent, see [`rounds_per_step`]).
    fn feed(&mut self, input: AgentInput) -> Option<Reply> {
        let host = self.hosts[input.agent].as_mut()?;
        for env in input.batch.as_slice() {
            host.deliver(input.step, env);
        }
        let Some(visit) = input.visit else {
            if rounds_per_step(&self.run) == 0 {
                return None;
            }
            host.tick(input.step);
            return Some(Reply {
                next: None,
                out: host.take_outbox(),
            });
        };
        let next = host
            .visit(input.step, visit, &mut self.journals[input.agent])
            .ok();
        Some(Reply {
            next,
            out: host.take_outbox(),
        })
    }

    /// One settle frame to one agent, answered at once.
    fn feed_settle(&mut self, input: AgentInput) {
        let Some(host) = self.hosts[input.agent].as_mut() else {
            return;
        };
        for env in input.batch.as_slice() {
            host.deliver(input.step, env);
        }
        let settled = host.settle(input.step);
        let answer = SettledAnswer {
            rows: settled.rows,
            quiet: settled.quiet,
            counts: input.census.then(|| host.agent().counts()),
        };
        let out = Reply {
            next: None,
            out: host.take_outbox(),
        };
        self.core
            .handle_settled(input.agent, input.step, out, answer);
    }

    /// After the patrol: messages and anti-entropy go on until every table is whole (see
    /// the world core's settle phase). Changes no figure of the run.
    pub fn settle(&mut self, trace: &mut dyn TraceSink) -> Result<()> {
        self.core.begin_settle(0);
        self.drive(trace)?;
        while !self.core.settle_done() {
            self.core.advance(0);
            self.drive(trace)?;
        }
        Ok(())
    }

    /// Carries out a process fault at once.
    fn control(&mut self, c: Control) -> Result<bool> {
        let a = c.agent;
        match c.request {
            ControlRequest::Kill => {
                if let Some(h) = self.hosts[a].take() {
                    self.retired.push(*h.agent().counters());
                }
            }
            ControlRequest::Restart => {
                let params = self.run.agent_params[a].clone();
                let fresh = Agent::new(&self.run.ctx, params)
                    .with_context(|| format!("restarting agent {a}"))?;
                self.hosts[a] = Some(AgentHost::restored(fresh, &self.journals[a]));
            }
            ControlRequest::Pause | ControlRequest::Resume => {}
        }
        Ok(true)
    }

    fn record(&mut self, event: &StepEvent, trace: &mut dyn TraceSink) -> Result<()> {
        record_step(
            &mut self.monitor,
            self.metrics.central_mut(),
            trace,
            &self.truth,
            event.step,
            &event.visits,
            &event.positions,
        )
    }

    fn check_consensus(&mut self, step: u64) -> bool {
        let hosts = &self.hosts;
        let all = self.metrics.observe(step, |k| {
            hosts
                .iter()
                .flatten()
                .map(|h| h.agent().estimates(k))
                .collect()
        });
        if self.metrics.wants_models(step) {
            let models = self.models();
            self.metrics.observe_models(step, &models);
        }
        self.run.config.consensus.stop_at_consensus && all
    }

    /// Per-estimator consensus status (for progress displays).
    pub fn consensus_status(&self) -> Vec<(EstimatorKind, Option<u64>)> {
        self.metrics.status()
    }

    /// Runs to consensus or the step limit; `progress` sees the swarm after every step.
    pub fn run_to_end(
        &mut self,
        trace: &mut dyn TraceSink,
        mut progress: impl FnMut(&Swarm),
    ) -> Result<RunReport> {
        self.start(trace)?;
        while self.core.step() < self.run.config.steps {
            if self.advance(trace)? {
                break;
            }
            progress(self);
        }
        // The figures are the stop's; the ledger check is the settled one.
        let mut report = self.report();
        self.settle(trace)?;
        let ledger = self.ledger();
        let handed = ledger.measurements_taken;
        report.set_ledger(Some(ledger), handed);
        report.fusion_after_settle = Some(self.after_settle());
        Ok(report)
    }

    /// The live agents' GBP against the centralised solve now (after the settle phase).
    pub fn after_settle(&self) -> AfterSettle {
        let gbp: Vec<&[Estimate]> = self
            .agents()
            .map(|(_, a)| a.estimates(EstimatorKind::Gbp))
            .collect();
        AfterSettle::of(
            self.metrics.central(),
            &self.run.bundle.graph,
            &self.models(),
            &gbp,
        )
    }

    /// The world's ledger against the tables of the agents alive now, once the messages
    /// still in flight reach them (the run stops, the radio does not).
    pub fn ledger(&self) -> LedgerReport {
        let nodes = self.run.bundle.graph.node_count();
        let ledger = self.core.ledger_counts();
        let tables: Vec<(usize, Vec<u32>)> = self
            .agents()
            .map(|(i, a)| {
                let mut counts = a.counts();
                self.core.fold_in_flight(i, nodes, &mut counts);
                (i, counts)
            })
            .collect();
        LedgerReport::check_held(&ledger, &tables, &self.holders())
            .with_settle(self.core.settle_report())
    }

    /// Who must hold what in this run's fusion mode.
    fn holders(&self) -> Holders {
        ledger_holders(&self.run)
    }

    /// Every live agent's model now.
    fn models(&self) -> Vec<AgentModelView> {
        self.agents()
            .map(|(i, a)| AgentModelView::of_agent(i, a))
            .collect()
    }

    /// The run's figures as of now.
    pub fn report(&self) -> RunReport {
        let hosts = &self.hosts;
        let counters: Vec<AgentCounters> = hosts
            .iter()
            .flatten()
            .map(|h| *h.agent().counters())
            .chain(self.retired.iter().copied())
            .collect();
        let models = self.models();
        let mut report = self.metrics.report(
            self.core.step(),
            |k| {
                hosts
                    .iter()
                    .flatten()
                    .map(|h| h.agent().estimates(k))
                    .collect()
            },
            &self.run.bundle.graph,
            &models,
            &counters,
            self.monitor.metrics(),
            self.core.relay().stats(),
        );
        let ledger = self.ledger();
        let handed = ledger.measurements_taken;
        report.set_ledger(Some(ledger), handed);
        report.faults = self.core.applied_faults();
        report
    }
}
