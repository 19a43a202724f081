//! Process faults: the core asks ([`Output::Control`](swarmrank_sim_world::world_core::Output)),
//! the world forwards to the coordinator, which owns the processes
//! ([`ToCoordinator::Control`]), and tells the core once it answered
//! ([`ToWorld::ControlDone`](swarmrank_protocol::frames::ToWorld::ControlDone)) — for
//! a restart, once the new process also said hello (it has replayed its journal by then).
//! No answer within [`CONTROL_TIMEOUT`] once the coordinator has caught up with the records
//! before the fault's step (or no hello within the hello timeout) counts as not carried out.

use std::time::Duration;

use anyhow::Result;
use swarmrank_protocol::frames::{ControlRequest, ToCoordinator};
use swarmrank_protocol::transport::{Transport, monotonic_ns};
use swarmrank_sim_world::world_core::Control;

use super::{HELLO_TIMEOUT, Stepper};

/// How long the world waits for the coordinator to carry out a process fault.
pub const CONTROL_TIMEOUT: Duration = Duration::from_secs(10);

/// A process fault under way.
#[derive(Debug, Clone, Copy)]
pub enum ControlWait {
    /// Asked of the coordinator, not answered yet.
    Asked { control: Control, deadline: u64 },
    /// A restart the coordinator carried out: waiting for the new process's hello.
    Hello { control: Control, deadline: u64 },
}

impl ControlWait {
    fn control(&self) -> Control {
        match *self {
            ControlWait::Asked { control, .. } | ControlWait::Hello { control, .. } => control,
        }
    }
    fn deadline(&self) -> u64 {
        match *self {
            ControlWait::Asked { deadline, .. } | ControlWait::Hello { deadline, .. } => deadline,
        }
    }
}

fn after(d: Duration) -> u64 {
    monotonic_ns().saturating_add(d.as_nanos() as u64)
}

impl Stepper {
    pub(super) fn ask<T: Transport>(&mut self, t: &mut T, control: Control) -> Result<()> {
        match control.request {
            ControlRequest::Restart => self.hello[control.agent].close(),
            // Every frame sent before a kill or a pause is handled (and its telemetry
            // recorded) first, as in process: the stopped incarnation's state is complete.
            // Only the record of the step being opened stays.
            ControlRequest::Kill | ControlRequest::Pause => self.drain_records(t, 1)?,
            _ => {}
        }
        self.control = Some(ControlWait::Asked {
            control,
            deadline: after(CONTROL_TIMEOUT),
        });
        let msg = ToCoordinator::Control {
            step: control.step,
            agent: control.agent as u16,
            request: control.request,
        };
        self.send_coordinator(t, &msg, true)
    }

    /// The coordinator's answer.
    pub(super) fn on_control_done(
        &mut self,
        step: u64,
        agent: u16,
        request: ControlRequest,
        ok: bool,
    ) {
        let Some(ControlWait::Asked { control, .. }) = self.control else {
            return;
        };
        let asked = (control.step, control.agent, control.request);
        if asked != (step, usize::from(agent), request) {
            return;
        }
        // As the coordinator's collector does on carrying it out: a kill leaves the agent
        // out of the consensus from its step on, a restart that spawned brings it back.
        if let Some(c) = &mut self.consensus_stop {
            match request {
                ControlRequest::Kill => c.killed(control.agent, step),
                ControlRequest::Restart if ok => c.restarted(control.agent, step),
                _ => {}
            }
        }
        if ok && request == ControlRequest::Restart && !self.hello[control.agent].is_open() {
            self.control = Some(ControlWait::Hello {
                control,
                deadline: after(HELLO_TIMEOUT),
            });
            return;
        }
        self.finish_control(control, ok);
    }

    /// An agent's process `pid` said hello: the restart waiting for it is done.
    pub(super) fn on_hello(&mut self, agent: usize, pid: u32) {
        // No pid is expected (the coordinator owns the processes): every hello opens.
        self.hello[agent].on_hello(pid);
        if let Some(ControlWait::Hello { control, .. }) = self.control
            && control.agent == agent
        {
            self.finish_control(control, true);
        }
    }

    pub(super) fn control_deadline(&self) -> Option<u64> {
        self.control.map(|c| c.deadline())
    }

    /// A process fault that was not answered in time did not take effect. The time counts
    /// only once the coordinator has acknowledged every record before the fault's step: one
    /// that is still working through them (a watched run paced by its live view) has not
    /// read the request yet.
    pub(super) fn check_control_deadline(&mut self, now: u64) {
        let Some(wait) = self.control else { return };
        if let ControlWait::Asked { control, .. } = wait
            && self.acked.saturating_add(1) < control.step
        {
            self.control = Some(ControlWait::Asked {
                control,
                deadline: after(CONTROL_TIMEOUT),
            });
            return;
        }
        if now >= wait.deadline() {
            self.finish_control(wait.control(), false);
        }
    }

    fn finish_control(&mut self, control: Control, ok: bool) {
        self.control = None;
        let a = control.agent;
        if ok && control.request == ControlRequest::Kill {
            self.hello[a].close();
            self.late_telemetry[a] = None;
            self.unwoken[a] = 0;
        }
        self.core
            .handle_control_done(monotonic_ns(), a, control.request, ok);
    }
}
