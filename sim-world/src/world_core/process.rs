//! Each agent's process as the world core sees it, and the arrivals parked on an agent that
//! did not answer in time.
//!
//! * Alive: contacted when it has something to do; its arrivals are waited for.
//! * Paused (SIGSTOP on the plan's order): contacted with nothing; the envelopes the relay
//!   delivers to it queue up here and its arrival is held (its robot waits on the node), and
//!   on resume it gets both in one frame. Nothing is lost to a full subscriber buffer, and the
//!   outcome does not depend on how long the driver takes.
//! * Dead: killed (plan) or reported dead (from outside); its robot is inactive, envelopes to
//!   it are forgotten.
//!
//! A step closes at its deadline whatever is missing: an arrival closed without its reply
//! *parks* the robot on its node (it keeps the node as target). Its frame is sent again every
//! [`RESEND_EVERY`] steps until answered (a driver may have lost it: frames to a process
//! stopped from outside can be overwritten in its full buffer); the agent host de-duplicates
//! by step, so a re-send never records a measurement twice. A late reply for the parked
//! arrival applies its target and its envelopes go onto the relay as sent at the step it is
//! handled. The unanswered visit, its re-send schedule and the matching of replies by step are
//! the agent crate's [`VisitChannel`] (the rover bridge uses the same); parking the robot on
//! its node is the core's (only a simulated world moves the robot).

use swarmrank_agent::wire::Envelope;
use swarmrank_protocol::contact::VisitChannel;
use swarmrank_protocol::frames::ControlRequest;

use super::io::{Reply, ReplyFate, StepDeadline};
use super::{AgentInput, Batch, Output, Phase, WorldCore};
use crate::faults::FaultAction;
use crate::world::Measurement;

/// Steps between re-sends of an unanswered arrival.
pub const RESEND_EVERY: u64 = 50;

#[derive(Debug, Clone, PartialEq)]
pub enum Process {
    Alive,
    Paused {
        inbox: Vec<Envelope>,
        /// The arrival its robot made while paused (at most one: it then waits).
        held: Option<Measurement>,
    },
    Dead,
}

/// Agent `a`'s contact: its parked arrival (sent at its step, unanswered when the step closed),
/// re-sent every [`RESEND_EVERY`] steps.
pub(super) fn parking() -> VisitChannel {
    VisitChannel::new(RESEND_EVERY)
}

impl WorldCore {
    /// Agent `a`'s reply for `step`, at `now`.
    ///
    /// A reply to the open step also pushes the step's deadline to `now` + the step timeout:
    /// the timeout is a liveness guard (no awaited reply for that long), not a bound on the
    /// whole step. Hundreds of agents on two cores answer one after another for seconds, and
    /// a fixed deadline from the step's opening closed steps on agents that were alive and
    /// busy, which a lockstep run must never do.
    pub fn handle_reply(&mut self, now: u64, a: usize, step: u64, reply: Reply) -> ReplyFate {
        if a >= self.n || !matches!(self.procs[a], Process::Alive) {
            return ReplyFate::Ignored;
        }
        if self.phase == Phase::Replies
            && let Some(open) = self.open.as_mut()
            && open.step == step
            && open.awaited[a]
            && (open.visits[a].is_some() || (self.rounds > 0 && self.settling.is_none()))
            && open.replies[a].is_none()
        {
            open.replies[a] = Some(reply);
            if self.cfg.deadline == StepDeadline::Liveness {
                open.deadline = open
                    .deadline
                    .max(now.saturating_add(self.cfg.step_timeout_ns));
            }
            self.try_close();
            return ReplyFate::Taken;
        }
        if self.parked[a].answer(step).is_none() {
            return ReplyFate::Ignored;
        }
        self.counters.late_replies_applied += 1;
        self.apply_next(a, reply.next);
        let (positions, alive) = self.channel_view();
        let at = self.radio_time(self.world.now());
        self.relay.post(at, a, reply.out, &positions, &alive);
        ReplyFate::Late
    }

    /// The agent's process died (reported from outside the plan): the robot stops as if
    /// killed, messages to it are forgotten.
    pub fn handle_agent_dead(&mut self, a: usize) {
        if a >= self.n || matches!(self.procs[a], Process::Dead) {
            return;
        }
        self.mark_dead(a);
        if self.phase == Phase::Replies {
            self.try_close();
        }
    }

    pub(super) fn mark_dead(&mut self, a: usize) {
        self.procs[a] = Process::Dead;
        self.parked[a].clear();
        let _ = self.world.apply(&FaultAction::Kill { agent: a });
        self.relay.forget_receiver(a);
    }

    /// Who can receive on the channel: every process that exists (a paused one buffers).
    pub(super) fn alive_mask(&self) -> Vec<bool> {
        (0..self.n).map(|a| self.exists(a)).collect()
    }

    /// Whether agent `a` is paused.
    pub fn is_paused(&self, a: usize) -> bool {
        matches!(self.procs[a], Process::Paused { .. })
    }

    /// Sends every parked arrival that is due again (live, unpaused agents only).
    pub(super) fn resend_parked(&mut self, now_step: u64) {
        for a in 0..self.n {
            if !matches!(self.procs[a], Process::Alive) {
                continue;
            }
            let Some(p) = self.parked[a].due(now_step) else {
                continue;
            };
            self.out.push_back(Output::Agent(AgentInput {
                agent: a,
                step: p.step,
                batch: Batch::empty(),
                visit: Some(p.visit),
                settle: false,
                census: false,
            }));
            self.counters.resends += 1;
        }
    }

    /// What agent `a` needs from the driver for a process fault of the plan, if it applies
    /// to the agent's state.
    pub(super) fn control_applies(&self, a: usize, request: ControlRequest) -> bool {
        match (request, &self.procs[a]) {
            (ControlRequest::Kill, p) => !matches!(p, Process::Dead),
            (ControlRequest::Restart, p) => matches!(p, Process::Dead),
            (ControlRequest::Pause, p) => matches!(p, Process::Alive),
            (ControlRequest::Resume, p) => matches!(p, Process::Paused { .. }),
        }
    }
}
