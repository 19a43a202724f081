//! The world core: one sans-IO state machine that owns a lockstep run — the step order, which
//! agents are contacted and waited for, parking and re-sending, the fault plan, the channel
//! relay and the ledger. `swarmrank run` drives it with in-memory agents, the world process
//! with agents over iceoryx2; both see exactly the same outputs for the same inputs, which is
//! what makes "the process split changed nothing" hold by construction, faults included.
//!
//! The shape is quinn-proto's `Connection`: inputs by `handle_*` methods, outputs by
//! [`WorldCore::poll`], time as an input (`now`, nanoseconds of the driver's clock; the
//! in-process driver passes 0 and never times out). The core never blocks, sleeps, reads a
//! clock or does I/O.
//!
//! Step t ≥ 1, opened by [`WorldCore::advance`]:
//! 0. the plan's events of step t act, in plan order: channel and sensor faults at once;
//!    process faults (kill, restart, pause, resume) go out as [`Output::Control`] and the
//!    core waits for [`WorldCore::handle_control_done`] before the next event;
//! 1. parked arrivals that are due are sent again (see [`process`]);
//! 2. the robots move one cell; robots reaching their target measure (the ledger);
//! 3. every live, unpaused agent with something to do gets one [`AgentInput`]: the envelopes
//!    the relay delivers to it at step t, then its visit — its arrival; `Start` at its
//!    robot's target for an agent restarted at step t (unless it arrived); for an agent
//!    resumed at step t, what queued up while it was paused and the arrival it held;
//! 4. once every agent that got a visit replied (or the step's deadline passed), by agent id:
//!    its next target applies, its envelopes go onto the relay as sent at step t; an arrival
//!    left unanswered parks its robot on its node; the step closes ([`Output::Step`]).
//!
//! A paused agent gets nothing: the core queues its envelopes and holds its arrival (its
//! robot waits on the node), so a pause is the same in every driver. Agents that only receive
//! a batch are not waited for: their answers carry nothing the world needs — unless the core
//! runs in exchange rounds ([`WorldCore::with_rounds_per_step`], fusion mode `gbp`): then
//! every live, unpaused agent gets a frame at every step, visit or not, and the step waits
//! for every one of them; the envelopes of a reply without a visit go onto the relay like an
//! arrival's (by agent id), so an owner's GBP items travel every step, not only when its
//! robot reaches a node. With r rounds per step, after item 4 the step runs r − 1 more
//! exchange rounds before it closes: each delivers what the previous round sent (the
//! channel's clock runs in rounds, [`Relay::set_rounds`]), every live, unpaused agent gets
//! a frame without a visit and is waited for, and its envelopes go onto the relay. The radio
//! is faster than the robots: messages hop r times per step while the robots move once.

/// Who must hold each ledger entry and the settle rule: data of the world plan, defined in
/// the protocol.
pub use swarmrank_protocol::holders;
pub mod io;
/// The world process's plan file, defined in the protocol (the coordinator writes it).
pub use swarmrank_protocol::world_plan as plan;
pub mod process;
pub mod relay;

mod faults;
mod settle;
mod step;

#[cfg(test)]
mod tests;

use std::collections::VecDeque;

use swarmrank_agent::map::NodeId;
use swarmrank_protocol::frames::{Position, Visit};

use crate::channel::CommsConfig;
use crate::faults::{FaultAction, FaultPlan};
use crate::world::{Measurement, World};
pub use holders::{Holders, SettleRule};
pub use io::{
    AgentInput, AppliedFault, Control, CoreConfig, CoreCounters, DEFAULT_SETTLE_MAX_STEPS,
    EventOutcome, Output, Reply, ReplyFate, SettleReport, SettledAnswer, StepDeadline, StepEvent,
};
use process::Process;
pub use relay::{Batch, Relay, batch_budget};
use swarmrank_protocol::contact::VisitChannel;

/// Where the core is within a step.
#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// Before [`WorldCore::start`].
    New,
    /// Carrying out the step's plan events from `next`; `waiting`: a process fault asked for.
    Faults {
        next: usize,
        waiting: Option<Control>,
    },
    /// Inputs sent; waiting for the replies of the arrived agents.
    Replies,
    /// The step closed; [`WorldCore::advance`] opens the next.
    Closed,
}

/// The open step: who got a visit and what they answered.
struct OpenStep {
    step: u64,
    contacted: Vec<bool>,
    /// The agents whose replies the step waits for.
    awaited: Vec<bool>,
    /// Per agent: the visit it was sent (awaited) and its measurement (`None`: a restart's
    /// start, which measured nothing).
    visits: Vec<Option<(Visit, Option<Measurement>)>>,
    /// Arrivals of paused agents (held, not sent): recorded with the step.
    held: Vec<Measurement>,
    replies: Vec<Option<Reply>>,
    deadline: u64,
}

pub struct WorldCore {
    world: World,
    cfg: CoreConfig,
    plan: FaultPlan,
    n: usize,
    step: u64,
    phase: Phase,
    procs: Vec<Process>,
    /// Per agent: its arrival parked unanswered, if any, with its re-send schedule.
    parked: Vec<VisitChannel>,
    relay: Relay,
    open: Option<OpenStep>,
    /// Agents restarted / resumed in the step being opened.
    restarted: Vec<usize>,
    resumed: Vec<usize>,
    /// The plan event whose process fault the driver is carrying out.
    pending_event: Option<usize>,
    outcomes: Vec<EventOutcome>,
    /// The settle phase, once begun.
    settling: Option<settle::Settling>,
    /// When the settle phase is complete (the fusion mode's holders, quiet or not).
    settle_rule: SettleRule,
    /// Exchange rounds per patrol step (0: frames only for visits and batches, the replica;
    /// see the module header).
    rounds: u32,
    /// The round of the open step (0: the step's own frames).
    round: u32,
    /// The open step's event, held while its further rounds run.
    rounds_event: Option<StepEvent>,
    /// Settle steps a message can take to arrive (1 + latency + jitter): how long every agent
    /// must stay quiet before the GBP messages count as settled.
    quiet_window: u64,
    counters: CoreCounters,
    out: VecDeque<Output>,
}

/// True for plan events that change the channel (they need the channel model even over an
/// ideal `[comms]`).
fn changes_channel(action: &FaultAction) -> bool {
    matches!(
        action,
        FaultAction::PartitionStart { .. }
            | FaultAction::PartitionHeal { .. }
            | FaultAction::SetLoss { .. }
            | FaultAction::SetRange { .. }
    )
}

impl WorldCore {
    /// `world` has its robots placed; `seed` seeds the channel model.
    pub fn new(
        world: World,
        cfg: CoreConfig,
        comms: &CommsConfig,
        plan: FaultPlan,
        seed: u64,
        agents: usize,
    ) -> WorldCore {
        let model = plan.events().iter().any(|e| changes_channel(&e.action));
        WorldCore {
            world,
            cfg,
            n: agents,
            step: 0,
            phase: Phase::New,
            procs: vec![Process::Alive; agents],
            parked: vec![process::parking(); agents],
            relay: Relay::new(comms, model, seed, agents),
            open: None,
            restarted: Vec::new(),
            resumed: Vec::new(),
            pending_event: None,
            outcomes: Vec::new(),
            settling: None,
            settle_rule: SettleRule::default(),
            rounds: 0,
            round: 0,
            rounds_event: None,
            quiet_window: 1 + u64::from(comms.latency_steps) + u64::from(comms.jitter_steps),
            counters: CoreCounters::default(),
            out: VecDeque::new(),
            plan,
        }
    }

    /// The settle phase ends by `rule` (default: every table whole, the replica's rule).
    pub fn with_settle_rule(mut self, rule: SettleRule) -> WorldCore {
        self.settle_rule = rule;
        self
    }

    /// With `rounds` ≥ 1, every live, unpaused agent gets a frame at every patrol step (its
    /// batch, empty or not, and its visit if it arrived), the step waits for all of them, and
    /// `rounds − 1` further exchange rounds follow before it closes (see the module header).
    /// Fusion mode `gbp` asks for it: its owners announce their GBP items every round instead
    /// of at their robots' visits. 0 (the default): frames for visits and batches only.
    pub fn with_rounds_per_step(mut self, rounds: u32) -> WorldCore {
        self.rounds = rounds;
        self.relay.set_rounds(rounds);
        self
    }

    /// The channel's clock at `step` and the open round (world steps when not in rounds).
    fn radio_time(&self, step: u64) -> u64 {
        match self.rounds {
            0 => step,
            r => step * u64::from(r) + u64::from(self.round),
        }
    }

    /// The next output, oldest first.
    pub fn poll(&mut self) -> Option<Output> {
        self.out.pop_front()
    }

    /// When the open step times out (`None`: nothing waits on the clock).
    pub fn poll_timeout(&self) -> Option<u64> {
        match self.phase {
            Phase::Replies => self.open.as_ref().map(|o| o.deadline),
            _ => None,
        }
    }

    /// The clock reached `now`: an open step past its deadline closes without the replies
    /// still missing.
    pub fn handle_timeout(&mut self, now: u64) {
        if self.phase == Phase::Replies && self.open.as_ref().is_some_and(|o| now >= o.deadline) {
            self.close();
        }
    }

    /// The last step opened (0 until the first [`WorldCore::advance`]).
    pub fn step(&self) -> u64 {
        self.step
    }

    /// True once the step is closed and the next may open.
    pub fn is_closed(&self) -> bool {
        self.phase == Phase::Closed
    }

    /// True when no agent is left alive (dead ones only).
    pub fn all_dead(&self) -> bool {
        self.procs.iter().all(|p| matches!(p, Process::Dead))
    }

    /// True when no agent is alive and the plan brings none back after the last step opened:
    /// the run has nothing left to do. While a planned restart is ahead the steps go on
    /// (robots stand, the clock runs), so every driver reaches it alike.
    pub fn all_dead_for_good(&self) -> bool {
        self.all_dead()
            && !self.plan.events().iter().any(|e| {
                e.step > self.step
                    && matches!(e.action, FaultAction::Restart { agent } if agent < self.n)
            })
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world for the realtime driver, which runs its own clock (not the core's steps).
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// Folds every envelope still on its way to `receiver` — on the relay, or in replies of
    /// the open step not applied yet — into its robot-major `counts` as its merge would: the
    /// run stops, the radio does not.
    pub fn fold_in_flight(&self, receiver: usize, nodes: usize, counts: &mut [u32]) {
        self.relay.fold_pending(receiver, nodes, counts);
        let open = self.open.iter().flat_map(|o| o.replies.iter().flatten());
        for env in open.flat_map(|r| r.out.iter()) {
            swarmrank_agent::wire::fold_counts(env, receiver, nodes, counts);
        }
    }

    pub fn relay(&self) -> &Relay {
        &self.relay
    }

    pub fn counters(&self) -> &CoreCounters {
        &self.counters
    }

    /// Agent `a`'s process: not dead (a paused process exists).
    pub fn exists(&self, a: usize) -> bool {
        !matches!(self.procs[a], Process::Dead)
    }

    /// Whether agent `a` runs (neither paused nor dead).
    pub fn is_alive(&self, a: usize) -> bool {
        matches!(self.procs.get(a), Some(Process::Alive))
    }

    /// The plan's events carried out so far, taking effect or not.
    pub fn outcomes(&self) -> &[EventOutcome] {
        &self.outcomes
    }

    /// The faults that took effect, in order (run.json's list).
    pub fn applied_faults(&self) -> Vec<AppliedFault> {
        applied_faults(&self.plan, &self.outcomes)
    }

    /// Measurements handed out per (agent, node), robot-major.
    pub fn ledger_counts(&self) -> Vec<u32> {
        self.world.ledger_counts(self.n, self.world.truth().len())
    }

    /// Step 0: every robot stands on its start node; every agent starts there (measuring if
    /// it stands on the node's cell) and is waited for.
    pub fn start(&mut self, now: u64, start_nodes: &[NodeId]) {
        self.run_start_faults();
        let starts = self.world.start_measurements();
        let mut visits = vec![None; self.n];
        for (a, v) in visits.iter_mut().enumerate() {
            let m = starts.iter().find(|m| m.agent == a).copied();
            let visit = Visit::Start {
                node: start_nodes[a] as u32,
                value: m.map(|m| m.value),
                pose_var: self.world.pose_variance(),
            };
            *v = Some((visit, m));
        }
        let batches = vec![Batch::empty(); self.n];
        let stretch = self
            .cfg
            .start_timeout_ns
            .saturating_sub(self.cfg.step_timeout_ns);
        self.open_step(now.saturating_add(stretch), visits, Vec::new(), batches);
    }

    /// Opens the next step (the previous one must be closed).
    pub fn advance(&mut self, now: u64) {
        debug_assert!(self.is_closed(), "advance before the step closed");
        if self.settling.is_some() {
            if !self.settle_done() {
                self.advance_settle(now);
            }
            return;
        }
        self.step += 1;
        self.restarted.clear();
        self.resumed.clear();
        self.phase = Phase::Faults {
            next: 0,
            waiting: None,
        };
        self.run_faults(now);
    }

    /// What the relay needs to send at this step: the robots' positions in metres and who
    /// can receive (empty for the ideal relay, which reads neither).
    fn channel_view(&self) -> (Vec<[f64; 2]>, Vec<bool>) {
        match self.relay {
            Relay::Ideal { .. } => (Vec::new(), Vec::new()),
            Relay::Channel { .. } => (
                (0..self.n).map(|a| self.world.position_m(a)).collect(),
                self.alive_mask(),
            ),
        }
    }

    /// Every robot's position and target, at step 0 and trace steps (else empty).
    pub fn positions(&self, step: u64) -> Vec<Position> {
        if step != 0 && !step.is_multiple_of(self.cfg.trace_every.max(1)) {
            return Vec::new();
        }
        (0..self.n)
            .map(|a| {
                let [x, y] = self.world.position_m(a);
                Position {
                    x_m: x,
                    y_m: y,
                    target: self.world.target(a) as u32,
                }
            })
            .collect()
    }

    /// Sets the robot's next target; a target outside the graph is refused (it stays put).
    fn apply_next(&mut self, agent: usize, next: Option<u32>) {
        if let Some(next) = next
            && self.world.set_target(agent, next as usize).is_err()
        {
            self.counters.targets_refused += 1;
        }
    }
}

/// The events of `outcomes` that took effect, as run.json lists them.
pub fn applied_faults(plan: &FaultPlan, outcomes: &[EventOutcome]) -> Vec<AppliedFault> {
    outcomes
        .iter()
        .filter(|o| o.ok)
        .filter_map(|o| {
            let e = plan.events().get(o.event)?;
            Some(AppliedFault {
                step: o.step,
                action: e.action.clone(),
                spec: e.spec,
            })
        })
        .collect()
}
