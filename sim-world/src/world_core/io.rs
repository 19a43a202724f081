//! What goes into and out of the [`WorldCore`](super::WorldCore): the inputs a driver hands
//! it (agents' replies, the answers to process faults) and the outputs it polls (frames for
//! agents, process faults to carry out, closed steps).

use serde::Serialize;
use swarmrank_agent::wire::Envelope;
use swarmrank_protocol::frames::{ControlRequest, Position, Visit, VisitRecord};

use super::relay::Batch;
use crate::channel::ChannelStats;
use crate::faults::FaultAction;

/// How the core runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreConfig {
    /// The patrol's last step.
    pub steps: u64,
    /// Positions are reported at step 0 and every this many steps.
    pub trace_every: u64,
    /// How long a step waits for the replies of the agents that arrived (nanoseconds of the
    /// driver's clock); then it closes and parks the robots that were not answered.
    pub step_timeout_ns: u64,
    /// Whether that wait is counted from the last reply or from the step's opening.
    pub deadline: StepDeadline,
    /// The same for step 0 (processes may still be warming up).
    pub start_timeout_ns: u64,
    /// The same for a settle step (after the patrol the tick rate no longer matters, and a
    /// settle step that times out counts towards giving up).
    pub settle_timeout_ns: u64,
    /// After the patrol: at most this many settle steps, in which robots stay put and only
    /// messages and anti-entropy go on until every surviving table holds every measurement
    /// (0: no settle phase).
    pub settle_max_steps: u64,
}

pub use swarmrank_protocol::world_plan::DEFAULT_SETTLE_MAX_STEPS;

/// How a step's deadline moves while its replies come in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepDeadline {
    /// Each awaited reply moves it to `step_timeout_ns` after itself (lockstep): the timeout
    /// is a liveness guard, and agents that are alive and busy are waited for.
    Liveness,
    /// Fixed when the step opens, its exchange rounds included (realtime: a step lasts its
    /// tick, and an agent that stops answering holds each step for one timeout, not one per
    /// round after the others' last reply).
    Fixed,
}

/// One frame for one agent: handle `batch` in order, then `visit`; answer with
/// [`WorldCore::handle_reply`](super::WorldCore::handle_reply) for `step`.
#[derive(Debug, Clone)]
pub struct AgentInput {
    pub agent: usize,
    pub step: u64,
    pub batch: Batch,
    pub visit: Option<Visit>,
    /// A settle frame (no visit): answer with
    /// [`WorldCore::handle_settled`](super::WorldCore::handle_settled).
    pub settle: bool,
    /// The settle phase's census (its first step): answer with the table's counts.
    pub census: bool,
}

/// An agent's answer to an [`AgentInput`] with a visit.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Reply {
    /// The robot's next target (`None`: the agent refused the visit).
    pub next: Option<u32>,
    /// What the agent broadcasts, in send order.
    pub out: Vec<Envelope>,
}

/// What became of a reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyFate {
    /// It answered the open step.
    Taken,
    /// It answered a parked arrival: its target and messages applied now.
    Late,
    /// Nothing waited for it (a batch-only frame, a dead incarnation, a duplicate).
    Ignored,
}

/// A process fault for the driver (which owns the processes) to carry out; the core waits
/// for [`WorldCore::handle_control_done`](super::WorldCore::handle_control_done).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Control {
    pub step: u64,
    pub agent: usize,
    pub request: ControlRequest,
}

/// A step that closed: what the report needs of it.
#[derive(Debug, Clone, PartialEq)]
pub struct StepEvent {
    pub step: u64,
    /// The robots that reached a node and measured, by agent id, with the target each has
    /// when the step closes (its own node when its agent did not answer).
    pub visits: Vec<VisitRecord>,
    /// Every robot's position and target (trace steps only, else empty).
    pub positions: Vec<Position>,
    /// The channel model's totals (`None`: ideal channel).
    pub channel: Option<ChannelStats>,
    /// The agents that got a frame in this step (their state may have changed).
    pub contacted: Vec<bool>,
    /// Arrived agents whose reply did not come before the step closed.
    pub missing: Vec<usize>,
    /// A settle step (after the patrol: no movement, no measurement, no record).
    pub settle: bool,
}

/// An agent's answer to a settle frame besides its envelopes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SettledAnswer {
    /// Measurements of each robot its table holds (row sums, by robot id).
    pub rows: Vec<u64>,
    /// It had no news to send (fusion mode `gbp`; always true in the replica).
    pub quiet: bool,
    /// Its table counts, at the census step.
    pub counts: Option<Vec<u32>>,
}

/// What the settle phase did.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct SettleReport {
    /// Settle steps run (the census step included; 0: no settle phase).
    pub steps: u64,
    /// Measurements not yet in every surviving table when the patrol stopped (per robot, the
    /// largest shortfall over the agents that answered; `None`: no census).
    pub pending_at_stop: Option<u64>,
    /// Surviving agents whose table the census did not see (paused at the stop, or silent):
    /// `pending_at_stop` could not count what they lacked.
    pub unchecked_at_stop: Vec<u16>,
    /// Every surviving table held every measurement when the phase ended.
    pub complete: bool,
}

#[derive(Debug, Clone)]
pub enum Output {
    Control(Control),
    Agent(AgentInput),
    Step(StepEvent),
}

/// A fault as it took effect, for run.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AppliedFault {
    pub step: u64,
    pub action: FaultAction,
    /// Index of the `[[faults]]` entry (or `--fault` flag) it came from.
    pub spec: usize,
}

/// Every plan event the core carried out, taking effect or not.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventOutcome {
    pub step: u64,
    /// Index into the plan's events.
    pub event: usize,
    pub ok: bool,
}

/// The core's own account of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CoreCounters {
    /// Replies that answered a parked arrival after its step closed (their target applied).
    pub late_replies_applied: u64,
    /// Parked arrivals sent again.
    pub resends: u64,
    /// Steps that closed with an arrived agent's reply missing.
    pub step_timeouts: u64,
    /// Next targets outside the graph (refused; the robot stays put).
    pub targets_refused: u64,
}
