//! The fault plan, carried out by the core at the start of each step (it is the clock), in
//! plan order:
//! * process faults (kill, restart, pause, resume) that apply to the agent's state go out as
//!   [`Output::Control`]; the core goes on once the driver answers
//!   [`WorldCore::handle_control_done`] (for a restart: once the new incarnation is up and
//!   has replayed its journal). Then:
//!   - kill: the agent is dead (no frames, not waited for), its robot inactive, envelopes
//!     travelling to it forgotten;
//!   - restart: the robot is active again and the agent starts at step T from its robot's
//!     target, after that step's batch (or gets the arrival, if its robot reaches the target);
//!   - pause: see [`super::process`]; resume hands over what queued up in step T's frame;
//! * channel faults (partition, loss, range) go to the relay's channel model, sensor faults
//!   to the world's sensor.
//!
//! A process fault that does not apply (a kill of a dead agent, a resume of one not paused)
//! or that the driver could not carry out is recorded as not taking effect.

use swarmrank_protocol::frames::ControlRequest;

use super::process::Process;
use super::{Control, EventOutcome, Output, Phase, WorldCore};
use crate::faults::FaultAction;

fn request_of(action: &FaultAction) -> Option<(usize, ControlRequest)> {
    match *action {
        FaultAction::Kill { agent } => Some((agent, ControlRequest::Kill)),
        FaultAction::Restart { agent } => Some((agent, ControlRequest::Restart)),
        FaultAction::Pause { agent } => Some((agent, ControlRequest::Pause)),
        FaultAction::Resume { agent } => Some((agent, ControlRequest::Resume)),
        _ => None,
    }
}

impl WorldCore {
    /// Carries out the step's events from where the phase stands; stops at a process fault
    /// (to wait for the driver) and moves on to deliveries once all are done.
    pub(super) fn run_faults(&mut self, now: u64) {
        let Phase::Faults { mut next, waiting } = self.phase.clone() else {
            return;
        };
        if waiting.is_some() {
            return;
        }
        let step = self.step;
        let events = self.events_at(step);
        while let Some((i, action)) = events.get(next).cloned() {
            next += 1;
            match request_of(&action) {
                Some((agent, request))
                    if agent < self.n && self.control_applies(agent, request) =>
                {
                    let control = Control {
                        step,
                        agent,
                        request,
                    };
                    self.phase = Phase::Faults {
                        next,
                        waiting: Some(control),
                    };
                    self.pending_event = Some(i);
                    self.out.push_back(Output::Control(control));
                    return;
                }
                Some(_) => self.record(i, false),
                None => {
                    let ok = self.apply_direct(&action);
                    self.record(i, ok);
                }
            }
        }
        self.phase = Phase::Faults {
            next,
            waiting: None,
        };
        self.deliver_and_move(now);
    }

    /// Step 0's events, before the start measurements: only sensor faults may start there
    /// (the plan refuses every other kind at step 0), so `stuck:3=1@0..900` holds from the
    /// first reading on, in every driver.
    pub(super) fn run_start_faults(&mut self) {
        for (i, action) in self.events_at(0) {
            let ok = request_of(&action).is_none() && self.apply_direct(&action);
            self.record(i, ok);
        }
    }

    /// The plan's events of `step` with their indices in the plan, in plan order.
    fn events_at(&self, step: u64) -> Vec<(usize, FaultAction)> {
        self.plan
            .events()
            .iter()
            .enumerate()
            .filter(|(_, e)| e.step == step)
            .map(|(i, e)| (i, e.action.clone()))
            .collect()
    }

    /// An event the core carries out itself (channel or sensor): whether it took effect.
    fn apply_direct(&mut self, action: &FaultAction) -> bool {
        self.relay.apply(action) || matches!(self.world.apply(action), Ok(true))
    }

    /// The driver carried out (`ok`) or failed a process fault the core asked for.
    pub fn handle_control_done(
        &mut self,
        now: u64,
        agent: usize,
        request: ControlRequest,
        ok: bool,
    ) {
        let Phase::Faults {
            next,
            waiting: Some(w),
        } = self.phase.clone()
        else {
            return;
        };
        if w.agent != agent || w.request != request {
            return;
        }
        if ok {
            self.take_effect(agent, request);
        }
        if let Some(i) = self.pending_event.take() {
            self.record(i, ok);
        }
        self.phase = Phase::Faults {
            next,
            waiting: None,
        };
        self.run_faults(now);
    }

    fn take_effect(&mut self, a: usize, request: ControlRequest) {
        match request {
            ControlRequest::Kill => self.mark_dead(a),
            ControlRequest::Restart => {
                self.procs[a] = Process::Alive;
                let _ = self.world.apply(&FaultAction::Restart { agent: a });
                self.restarted.push(a);
            }
            ControlRequest::Pause => {
                self.procs[a] = Process::Paused {
                    inbox: Vec::new(),
                    held: None,
                };
            }
            ControlRequest::Resume => self.resumed.push(a),
        }
    }

    fn record(&mut self, event: usize, ok: bool) {
        self.outcomes.push(EventOutcome {
            step: self.step,
            event,
            ok,
        });
    }
}
