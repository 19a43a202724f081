//! The fault plan, carried out by the world at step boundaries (it is the clock).
//!
//! The events of step T act at the start of step T, before that step's deliveries and
//! movement, in plan order:
//! * process faults (kill, restart, pause, resume): the world asks the coordinator, which owns
//!   the processes ([`ToCoordinator::Control`]), and waits for its answer
//!   ([`ToWorld::ControlDone`](swarmrank_agent::transport::frames::ToWorld::ControlDone),
//!   at most [`CONTROL_TIMEOUT`]). Then:
//!   - kill: the agent is no longer live (no frames, not waited for), its robot is inactive
//!     (`World::apply`: no movement, no measurement), envelopes travelling to it are
//!     forgotten;
//!   - restart: the world waits for the new process's hello, the robot is active again, and
//!     the agent gets `Visit::Start { node: <its robot's current target>, value: None }` in
//!     step T (or the arrival, if its robot reaches its target in step T); its reply's next
//!     target applies;
//!   - pause: the agent stays live but is never waited for (see `late.rs`); resume undoes it
//!     and re-sends an arrival it did not answer;
//! * channel faults (partition, loss, range) go to the channel model, sensor faults to the
//!   world's sensor.
//!
//! Every event is recorded with its step and whether it took effect ([`AppliedFault`]), for
//! run.json.

use std::time::{Duration, Instant};

use anyhow::Result;
use swarmrank_agent::transport::Transport;
use swarmrank_agent::transport::frames::{AppliedFault, ControlRequest, ToCoordinator};
use swarmrank_sim_world::faults::{FaultAction, FaultPlan};

use super::{HELLO_TIMEOUT, POLL, Stepper};

/// How long the world waits for the coordinator to carry out a process fault.
pub const CONTROL_TIMEOUT: Duration = Duration::from_secs(10);

pub struct FaultState {
    plan: FaultPlan,
    applied: Vec<AppliedFault>,
    /// The coordinator's answers not consumed yet: (step, agent, request, ok).
    answers: Vec<(u64, u16, ControlRequest, bool)>,
}

impl FaultState {
    pub fn new(plan: FaultPlan, _agents: usize) -> FaultState {
        FaultState {
            plan,
            applied: Vec::new(),
            answers: Vec::new(),
        }
    }

    pub fn done(&mut self, step: u64, agent: u16, request: ControlRequest, ok: bool) {
        self.answers.push((step, agent, request, ok));
    }

    pub fn applied(&self) -> &[AppliedFault] {
        &self.applied
    }

    fn take_answer(&mut self, step: u64, agent: u16, request: ControlRequest) -> Option<bool> {
        let i = self
            .answers
            .iter()
            .position(|&(s, a, r, _)| s == step && a == agent && r == request)?;
        Some(self.answers.swap_remove(i).3)
    }
}

impl Stepper {
    /// Carries out the plan's events of `step`; returns the agents restarted (to start them
    /// in this step).
    pub(super) fn apply_faults<T: Transport>(
        &mut self,
        t: &mut T,
        step: u64,
    ) -> Result<Vec<usize>> {
        let events: Vec<(usize, FaultAction)> = self
            .faults
            .plan
            .events()
            .iter()
            .enumerate()
            .filter(|(_, e)| e.step == step)
            .map(|(i, e)| (i, e.action.clone()))
            .collect();
        let mut restarted = Vec::new();
        for (i, action) in events {
            let ok = match action {
                FaultAction::Kill { agent } if agent < self.n => {
                    self.kill(t, step, agent, &action)?
                }
                FaultAction::Restart { agent } if agent < self.n => {
                    let ok = self.restart(t, step, agent, &action)?;
                    if ok {
                        restarted.push(agent);
                    }
                    ok
                }
                FaultAction::Pause { agent } if agent < self.n => {
                    let ok =
                        self.live[agent] && self.control(t, step, agent, ControlRequest::Pause)?;
                    if ok {
                        self.paused[agent] = true;
                        let _ = self.apply_to_world(&action);
                    }
                    ok
                }
                FaultAction::Resume { agent } if agent < self.n => {
                    let ok =
                        self.live[agent] && self.control(t, step, agent, ControlRequest::Resume)?;
                    if ok {
                        self.paused[agent] = false;
                        let _ = self.apply_to_world(&action);
                        self.resend_soon(agent);
                    }
                    ok
                }
                FaultAction::PartitionStart { .. }
                | FaultAction::PartitionHeal { .. }
                | FaultAction::SetLoss { .. }
                | FaultAction::SetRange { .. } => self.relay.apply(&action),
                FaultAction::SensorFault { .. } | FaultAction::SensorClear { .. } => {
                    self.apply_to_world(&action)
                }
                // An agent outside the team: the plan is validated, so this is not reached.
                _ => false,
            };
            self.faults.applied.push(AppliedFault {
                step,
                event: i as u32,
                ok,
            });
            if self.stop.is_some() {
                break;
            }
        }
        Ok(restarted)
    }

    fn kill<T: Transport>(
        &mut self,
        t: &mut T,
        step: u64,
        a: usize,
        action: &FaultAction,
    ) -> Result<bool> {
        let was_live = self.live[a];
        let ok = was_live && self.control(t, step, a, ControlRequest::Kill)?;
        self.live[a] = false;
        self.paused[a] = false;
        self.hello[a] = false;
        self.parked[a] = None;
        self.late_telemetry[a] = None;
        self.unwoken[a] = 0;
        let _ = self.apply_to_world(action);
        self.relay.forget_receiver(a);
        Ok(ok)
    }

    fn restart<T: Transport>(
        &mut self,
        t: &mut T,
        step: u64,
        a: usize,
        action: &FaultAction,
    ) -> Result<bool> {
        if self.live[a] {
            return Ok(false);
        }
        self.hello[a] = false;
        if !self.control(t, step, a, ControlRequest::Restart)? {
            return Ok(false);
        }
        let deadline = Instant::now() + HELLO_TIMEOUT;
        while !self.hello[a] && self.stop.is_none() {
            let now = Instant::now();
            if now >= deadline {
                return Ok(false);
            }
            self.wait(t, (deadline - now).min(POLL))?;
            self.drain(t)?;
            self.emit_ready(t)?;
        }
        if !self.hello[a] {
            return Ok(false);
        }
        self.live[a] = true;
        let _ = self.apply_to_world(action);
        Ok(true)
    }

    /// `World::apply`; an action it refuses (an agent outside the team) did not take effect.
    fn apply_to_world(&mut self, action: &FaultAction) -> bool {
        matches!(self.world.apply(action), Ok(true))
    }

    /// Asks the coordinator to carry out `request` on agent `a`; true once it confirmed.
    fn control<T: Transport>(
        &mut self,
        t: &mut T,
        step: u64,
        a: usize,
        request: ControlRequest,
    ) -> Result<bool> {
        let agent = a as u16;
        self.send_coordinator(
            t,
            &ToCoordinator::Control {
                step,
                agent,
                request,
            },
            true,
        )?;
        let deadline = Instant::now() + CONTROL_TIMEOUT;
        loop {
            self.drain(t)?;
            if let Some(ok) = self.faults.take_answer(step, agent, request) {
                return Ok(ok);
            }
            // Records complete meanwhile still go out: the coordinator keeps up.
            self.emit_ready(t)?;
            let now = Instant::now();
            if now >= deadline || self.stop.is_some() {
                return Ok(false);
            }
            self.wait(t, (deadline - now).min(POLL))?;
        }
    }
}
