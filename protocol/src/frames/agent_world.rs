//! World ↔ agent: the frames of the `down/i` links ([`ToAgent`]) and the `up` link
//! ([`FromAgent`]), and the process account an agent sends at the end ([`ProcessStats`]).

use serde::{Deserialize, Serialize};

use super::Bytes;
use swarmrank_agent::machine::Visit;

/// World → one agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ToAgent<'a> {
    /// Handle `batch` (envelope bytes in global send order), then `visit`; answer with
    /// [`FromAgent::Reply`] for this step.
    Step {
        step: u64,
        visit: Option<Visit>,
        #[serde(borrow)]
        batch: Vec<Bytes<'a>>,
    },
    /// Realtime: the world's clock advanced to `step`; send telemetry if it changed.
    Tick { step: u64 },
    /// Send [`FromAgent::Final`] and exit.
    Stop,
    /// The world has the agent's final account: it may exit. An agent's publisher goes with
    /// its process, so frames it sent that were not read yet would be lost if it exited at
    /// once; it waits for this (a bounded while) instead.
    Release,
    /// The settle phase after the patrol: handle `batch`, then only anti-entropy; answer with
    /// [`FromAgent::Settled`].
    Settle {
        step: u64,
        /// The first settle step: answer with the table's counts too.
        census: bool,
        #[serde(borrow)]
        batch: Vec<Bytes<'a>>,
    },
}

/// Agent → world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum FromAgent<'a> {
    /// Sent until the first frame from the world arrives (the world starts when all said it).
    Hello {
        agent: u16,
        pid: u32,
    },
    Reply {
        agent: u16,
        step: u64,
        /// The next target, when the step had a visit.
        next: Option<u32>,
        /// Envelopes to relay (lockstep; empty in realtime, where they go on `gbp`).
        #[serde(borrow)]
        out: Vec<Bytes<'a>>,
        /// An encoded [`Telemetry`](super::telemetry::Telemetry): the world forwards it without decoding.
        #[serde(borrow)]
        telemetry: Bytes<'a>,
    },
    /// Realtime: estimates changed by peer messages since the last reply.
    Telemetry {
        agent: u16,
        step: u64,
        #[serde(borrow)]
        telemetry: Bytes<'a>,
    },
    Final {
        agent: u16,
        stats: ProcessStats,
    },
    /// One chunk of the agent's statistics table (`StatsTable::counts()`: robot-major counts,
    /// `robot * nodes + node`; see `table_chunks`): at the end, just before
    /// [`FromAgent::Final`], for the ledger check (`census_step` None), or for the settle
    /// census, just before that step's [`FromAgent::Settled`].
    Table {
        agent: u16,
        census_step: Option<u64>,
        offset: u32,
        total: u32,
        counts: Vec<u32>,
    },
    /// The answer to [`ToAgent::Settle`]: the envelopes to relay and how many measurements of
    /// each robot the table holds (row sums, by robot id). At the census its table went
    /// ahead as [`FromAgent::Table`] chunks.
    Settled {
        agent: u16,
        step: u64,
        #[serde(borrow)]
        out: Vec<Bytes<'a>>,
        rows: Vec<u64>,
        /// It had no news to send (fusion mode `gbp`; see `AgentHost::settle`).
        quiet: bool,
    },
    /// The agent's [`Telemetry`](super::telemetry::Telemetry) as the run left it (after the settle phase), just before its
    /// end-of-run table: the estimates the report's after-settle figures are computed from.
    FinalTelemetry {
        agent: u16,
        #[serde(borrow)]
        telemetry: Bytes<'a>,
    },
}

/// Latency of received frames (one way, sender's send call to receiver's receive call).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LatencySummary {
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

impl LatencySummary {
    /// From samples in nanoseconds (sorted in place).
    pub fn from_ns(samples: &mut [u64]) -> LatencySummary {
        if samples.is_empty() {
            return LatencySummary::default();
        }
        samples.sort_unstable();
        let q = |p: f64| {
            let i = ((samples.len() - 1) as f64 * p).round() as usize;
            samples[i.min(samples.len() - 1)] as f64 / 1000.0
        };
        LatencySummary {
            count: samples.len() as u64,
            p50_us: q(0.50),
            p99_us: q(0.99),
            max_us: q(1.0),
        }
    }
}

/// One process's resource use and what it refused.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ProcessStats {
    pub pid: u32,
    pub user_cpu_s: f64,
    pub sys_cpu_s: f64,
    pub max_rss_kib: u64,
    pub voluntary_switches: u64,
    pub involuntary_switches: u64,
    /// Time from process start to the final account.
    pub wall_s: f64,
    /// Times `wait` returned with activity.
    pub wakeups: u64,
    /// Link frames refused (not agent messages: those are in the agent's counters).
    pub frames_dropped: u64,
    /// Frames from the world (lockstep input path).
    pub down_latency: LatencySummary,
    /// Envelopes from peers on `gbp` (realtime agent-to-agent path).
    pub gbp_latency: LatencySummary,
}
