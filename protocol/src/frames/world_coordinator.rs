//! World ↔ coordinator: the per-step records and the end-of-run account on `report`
//! ([`ToCoordinator`]), the flow control, deaths and process-fault answers on `control`
//! ([`ToWorld`]).

use serde::{Deserialize, Serialize};

use super::Bytes;
use super::agent_world::ProcessStats;
use crate::channel_stats::ChannelStats;

/// One visit as the trace and the idleness monitor need it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VisitRecord {
    pub step: u64,
    pub agent: u16,
    pub node: u32,
    pub value: f64,
    pub next: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Position {
    pub x_m: f64,
    pub y_m: f64,
    pub target: u32,
}

/// Everything of one step the coordinator needs for metrics and outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord<'a> {
    pub step: u64,
    /// In agent order (lockstep); in reply order (realtime).
    pub visits: Vec<VisitRecord>,
    /// Every robot's position, on traced steps only (else empty).
    pub positions: Vec<Position>,
    /// (agent, encoded [`Telemetry`](super::telemetry::Telemetry)) of the agents whose state changed, in agent order.
    #[serde(borrow)]
    pub telemetry: Vec<(u16, Bytes<'a>)>,
    /// Agents that were contacted this step and did not answer in time (lockstep).
    pub missing: Vec<u16>,
    /// The channel model's totals once the step closed (`None`: ideal channel). The
    /// coordinator reports those of the step it finished at, as `swarmrank run` does.
    pub channel: Option<ChannelStats>,
    /// The plan events carried out at this step, taking effect or not (the same entries as
    /// `Done`'s `faults`): a world that dies before `Done` still leaves its faults known.
    pub faults: Vec<AppliedFault>,
}

/// Why the world stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    StepLimit,
    /// The coordinator asked (consensus, a signal, a failure).
    Requested,
    /// SIGINT/SIGTERM reached the world itself.
    Signal,
    /// Every agent is dead.
    NoAgents,
    /// Every estimator reached consensus (`stop_at_consensus`, decided by the world).
    Consensus,
}

/// The world's end-of-run account.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldSummary {
    pub last_step: u64,
    pub reason: StopReason,
    /// Frames refused (malformed, other run or version).
    pub frames_dropped: u64,
    /// Replies for a step the world had already closed.
    pub late_replies: u64,
    /// Late replies whose robot was still parked on that arrival: their next target and
    /// envelopes were applied at the step they came in.
    pub late_replies_applied: u64,
    /// Arrival frames sent again to an agent that had not answered them.
    pub resends: u64,
    /// Steps closed by the per-step timeout with an answer missing.
    pub step_timeouts: u64,
    /// The channel model's totals at the last step (`None`: ideal channel).
    pub channel: Option<ChannelStats>,
    /// Envelopes the channel model could not decode (dropped by the world).
    pub envelopes_undecodable: u64,
    /// Envelopes held back a step because a receiver's batch was full.
    pub envelopes_deferred: u64,
    /// Measurements handed out per (robot, node), robot-major (`World::ledger_counts`).
    pub ledger: Vec<u32>,
    /// The fault events the world carried out, in order.
    pub faults: Vec<AppliedFault>,
    pub stats: ProcessStats,
    /// Steps of the settle phase after the patrol (0: none).
    pub settle_steps: u64,
    /// Measurements not yet in every surviving table when the patrol stopped (`None`: no
    /// settle phase).
    pub measurements_pending_at_stop: Option<u64>,
    /// Surviving agents the census at the stop did not see (paused, or silent).
    pub pending_unchecked_agents: Vec<u16>,
    /// Steps before which the lockstep world waited for every record to decide whether the
    /// previous step reached consensus (the cost of stopping at exactly that step).
    pub consensus_waits: u64,
}

/// At the end of a run, the longest the world waits per agent for the final accounts while
/// they keep coming (hundreds of agents stopping at once on a few cores take seconds); the
/// coordinator's grace for an interrupted world is sized from the same figure.
pub const FINAL_WAIT_PER_AGENT: std::time::Duration = std::time::Duration::from_millis(100);

/// One fault event as the world carried it out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct AppliedFault {
    pub step: u64,
    /// Index into the plan's events.
    pub event: u32,
    /// False when the action could not be carried out (e.g. the coordinator did not confirm
    /// a process fault in time, or the agent was already gone).
    pub ok: bool,
}

/// What the world asks the coordinator to do to an agent process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ControlRequest {
    /// SIGKILL it and clean up its iceoryx2 node.
    Kill,
    /// Spawn it again (same spec and prefix; it replays its journal).
    Restart,
    /// SIGSTOP.
    Pause,
    /// SIGCONT.
    Resume,
}

/// World → coordinator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ToCoordinator<'a> {
    /// Every agent said hello; stepping starts.
    Ready {
        agents: u16,
    },
    Step(#[serde(borrow)] StepRecord<'a>),
    /// An agent's end-of-run account, forwarded.
    Final {
        agent: u16,
        stats: ProcessStats,
    },
    /// One chunk of an agent's table counts at the end (see `table_chunks`), forwarded with
    /// the entries of the envelopes still travelling to it folded in (max count per entry, as
    /// its merge would: the run stops, the radio does not).
    Table {
        agent: u16,
        offset: u32,
        total: u32,
        counts: Vec<u32>,
    },
    /// Boxed: the summary is far larger than every other variant (postcard encodes a box
    /// as its contents, so the bytes are the same).
    Done(Box<WorldSummary>),
    /// An agent's [`FromAgent::FinalTelemetry`](super::agent_world::FromAgent::FinalTelemetry), forwarded (before its table).
    FinalTelemetry {
        agent: u16,
        #[serde(borrow)]
        telemetry: Bytes<'a>,
    },
    /// Carry out `request` on agent `agent` at the start of `step`, then answer
    /// [`ToWorld::ControlDone`].
    Control {
        step: u64,
        agent: u16,
        request: ControlRequest,
    },
}

/// Coordinator → world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ToWorld {
    /// Records up to `step` are processed (flow control; also the coordinator's heartbeat).
    Ack {
        step: u64,
    },
    /// The agent's process is gone: stop waiting for it.
    AgentDead {
        agent: u16,
    },
    Stop,
    /// The answer to [`ToCoordinator::Control`]: `ok` is false if it could not be done.
    ControlDone {
        step: u64,
        agent: u16,
        request: ControlRequest,
        ok: bool,
    },
    /// Stop patrolling (the run reached consensus): settle, then say `Done` as for a stop.
    Finish,
}
