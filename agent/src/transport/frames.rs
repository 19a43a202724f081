//! The link protocol of the multi-process runtime: what the world, the agents and the
//! coordinator say to each other, as postcard frames.
//!
//! Agent-to-agent messages stay [`crate::wire::Envelope`] bytes; the frames here carry them
//! verbatim (`&[u8]`), so the world relays exactly the bytes an agent encoded and every receiver
//! decodes (and drop-counts) them with [`crate::machine::Agent::on_bytes`], as on any bus.
//!
//! Every frame starts with a [`FrameHeader`] (link protocol version, run id). A frame with
//! another version or run, or bytes that do not decode, is refused with a [`FrameError`]; the
//! receiving process counts it and carries on.
//!
//! Who sends what, in lockstep (the world is the barrier and the channel):
//! * world → agent `i` ([`ToAgent`] on `down/i`): `Step { step, visit, batch }`: the envelopes
//!   sent during the previous step in global send order, then (if the robot reached its target)
//!   the measurement. Step 0 carries `Visit::Start`.
//! * agent → world ([`FromAgent`] on `up`): `Reply { step, next, out, telemetry }`: the next
//!   target, the envelopes to relay next step, and the agent's estimates after the step.
//! * world → coordinator ([`ToCoordinator`] on `report`): one [`StepRecord`] per step with the
//!   visits, positions and the telemetry of every agent that acted.
//! * coordinator → world ([`ToWorld`] on `control`): acks (flow control), deaths, stop.
//! * faults: at the start of step T the world asks the coordinator to kill, restart, pause or
//!   continue an agent process ([`ToCoordinator::Control`]) and waits for
//!   [`ToWorld::ControlDone`] before it goes on (it is the clock; the coordinator owns the
//!   processes).
//!
//! In realtime mode agents also broadcast their envelopes on `gbp` directly to each other, and
//! the world sends every agent a `Tick` per step.

use serde::{Deserialize, Serialize};

use crate::estimate::Estimate;
use crate::machine::AgentCounters;
use crate::wire::DropCounters;

/// A borrowed byte string that serde writes as *bytes* (length + raw copy) rather than as a
/// sequence of `u8` values one by one (serde's default for `&[u8]`). Same encoding on the
/// wire as a `&[u8]` field; decoding borrows from the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bytes<'a>(pub &'a [u8]);

impl Serialize for Bytes<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0)
    }
}

impl<'de: 'a, 'a> Deserialize<'de> for Bytes<'a> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = &'de [u8];
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("borrowed bytes")
            }
            fn visit_borrowed_bytes<E: serde::de::Error>(
                self,
                v: &'de [u8],
            ) -> Result<Self::Value, E> {
                Ok(v)
            }
        }
        d.deserialize_bytes(V).map(Bytes)
    }
}

impl std::ops::Deref for Bytes<'_> {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        self.0
    }
}

/// Bumped whenever a frame's encoding changes; receivers refuse other versions.
pub const LINK_VERSION: u16 = 3;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameHeader {
    pub version: u16,
    pub run_id: u64,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("frame does not decode: {0}")]
    Malformed(String),
    #[error("link protocol version {found}, expected {LINK_VERSION}")]
    WrongVersion { found: u16 },
    #[error("frame from run {found:#x}, expected {expected:#x}")]
    WrongRun { found: u64, expected: u64 },
    #[error("frame does not encode: {0}")]
    Encode(String),
}

/// Encodes `body` behind a header into `buf` (cleared first, so the allocation is reused).
pub fn encode_frame<T: Serialize>(
    run_id: u64,
    body: &T,
    buf: &mut Vec<u8>,
) -> Result<(), FrameError> {
    buf.clear();
    let header = FrameHeader {
        version: LINK_VERSION,
        run_id,
    };
    let taken = std::mem::take(buf);
    let out = postcard::to_extend(&(header, body), taken)
        .map_err(|e| FrameError::Encode(e.to_string()))?;
    *buf = out;
    Ok(())
}

/// Decodes a frame of `run_id`; trailing bytes are malformed.
pub fn decode_frame<'a, T: Deserialize<'a>>(bytes: &'a [u8], run_id: u64) -> Result<T, FrameError> {
    let (header, rest): (FrameHeader, &[u8]) =
        postcard::take_from_bytes(bytes).map_err(|e| FrameError::Malformed(e.to_string()))?;
    if header.version != LINK_VERSION {
        return Err(FrameError::WrongVersion {
            found: header.version,
        });
    }
    if header.run_id != run_id {
        return Err(FrameError::WrongRun {
            found: header.run_id,
            expected: run_id,
        });
    }
    let (body, rest): (T, &[u8]) =
        postcard::take_from_bytes(rest).map_err(|e| FrameError::Malformed(e.to_string()))?;
    if !rest.is_empty() {
        return Err(FrameError::Malformed(format!(
            "{} trailing bytes",
            rest.len()
        )));
    }
    Ok(body)
}

/// What the robot found when it reached a node.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Visit {
    /// Step 0: the robot stands on its start node; `value` is `None` when it was displaced
    /// from the node's cell and measured nothing.
    Start {
        node: u32,
        value: Option<f64>,
        /// Per-axis variance (m²) of the robot's believed position (0: exact).
        pose_var: f64,
    },
    /// The robot (believes it) reached its target `node` and measured `value`.
    Arrive {
        node: u32,
        value: f64,
        /// Per-axis variance (m²) of the robot's believed position (0: exact).
        pose_var: f64,
    },
}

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
        /// An encoded [`Telemetry`]: the world forwards it without decoding.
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
    /// The agent's [`Telemetry`] as the run left it (after the settle phase), just before its
    /// end-of-run table: the estimates the report's after-settle figures are computed from.
    FinalTelemetry {
        agent: u16,
        #[serde(borrow)]
        telemetry: Bytes<'a>,
    },
}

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
    /// (agent, encoded [`Telemetry`]) of the agents whose state changed, in agent order.
    #[serde(borrow)]
    pub telemetry: Vec<(u16, Bytes<'a>)>,
    /// Agents that were contacted this step and did not answer in time (lockstep).
    pub missing: Vec<u16>,
    /// The channel model's totals once the step closed (`None`: ideal channel). The
    /// coordinator reports those of the step it finished at, as `swarmrank run` does.
    pub channel: Option<WireChannelStats>,
}

/// `swarmrank_sim_world::channel::ChannelStats` on the wire (the agent crate cannot name it;
/// the fields mirror it one to one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct WireChannelStats {
    pub delivered: u64,
    pub dropped_range: u64,
    pub dropped_loss: u64,
    pub dropped_partition: u64,
    pub dropped_bandwidth: u64,
    pub duplicated: u64,
    /// Copies travelling to an agent when it was killed.
    pub dropped_dead: u64,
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
    pub channel: Option<WireChannelStats>,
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
    /// An agent's [`FromAgent::FinalTelemetry`], forwarded (before its table).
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

/// [`AgentCounters`] on the wire (a mirror: the state machine's type stays serialise-only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct WireCounters {
    pub measurements_taken: u64,
    pub messages_sent: u64,
    pub messages_received: u64,
    pub measurements_learned: u64,
    pub gbp_iterations: u64,
    pub malformed: u64,
    pub too_large: u64,
    pub wrong_version: u64,
    pub wrong_run: u64,
    pub entries_refused: u64,
    pub digests_sent: u64,
    pub digests_received: u64,
    pub entries_resent: u64,
    pub measurements_replayed: u64,
    pub bytes_sent: u64,
    pub peak_fusion_bytes: u64,
    pub gbp_items_sent: u64,
    pub peak_table_bytes: u64,
}

impl From<&AgentCounters> for WireCounters {
    fn from(c: &AgentCounters) -> Self {
        // Destructured in full: a new counter is a compile error here, not a silent omission.
        let AgentCounters {
            measurements_taken,
            messages_sent,
            messages_received,
            measurements_learned,
            gbp_iterations,
            dropped,
            entries_refused,
            digests_sent,
            digests_received,
            entries_resent,
            measurements_replayed,
            bytes_sent,
            peak_fusion_bytes,
            gbp_items_sent,
            peak_table_bytes,
        } = *c;
        let DropCounters {
            malformed,
            too_large,
            wrong_version,
            wrong_run,
        } = dropped;
        WireCounters {
            measurements_taken,
            messages_sent,
            messages_received,
            measurements_learned,
            gbp_iterations,
            malformed,
            too_large,
            wrong_version,
            wrong_run,
            entries_refused,
            digests_sent,
            digests_received,
            entries_resent,
            measurements_replayed,
            bytes_sent,
            peak_fusion_bytes,
            gbp_items_sent,
            peak_table_bytes,
        }
    }
}

impl From<WireCounters> for AgentCounters {
    fn from(w: WireCounters) -> Self {
        AgentCounters {
            measurements_taken: w.measurements_taken,
            messages_sent: w.messages_sent,
            messages_received: w.messages_received,
            measurements_learned: w.measurements_learned,
            gbp_iterations: w.gbp_iterations,
            dropped: DropCounters {
                malformed: w.malformed,
                too_large: w.too_large,
                wrong_version: w.wrong_version,
                wrong_run: w.wrong_run,
            },
            entries_refused: w.entries_refused,
            digests_sent: w.digests_sent,
            digests_received: w.digests_received,
            entries_resent: w.entries_resent,
            measurements_replayed: w.measurements_replayed,
            bytes_sent: w.bytes_sent,
            peak_fusion_bytes: w.peak_fusion_bytes,
            gbp_items_sent: w.gbp_items_sent,
            peak_table_bytes: w.peak_table_bytes,
        }
    }
}

/// An agent's observable state after a step: its three estimates, the model its GBP solves
/// (unary factors, κ, σ and, with a robust kernel, each robot's reliability — what the exact
/// solve needs to be GBP's oracle, and what the report shows it learned) and its counters.
/// Encoded borrowed, decoded owned.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TelemetryRef<'a> {
    pub simple: &'a [Estimate],
    pub weighted: &'a [Estimate],
    pub gbp: &'a [Estimate],
    pub unaries: &'a [(f64, f64)],
    pub kappa: f64,
    pub sigma: f64,
    /// Empty without a robust kernel.
    pub reliability: &'a [f64],
    pub counters: WireCounters,
}

impl TelemetryRef<'_> {
    /// Encodes into `buf` (cleared first, its allocation reused); [`Telemetry::decode`]
    /// reads it back.
    pub fn encode_into(&self, mut buf: Vec<u8>) -> Vec<u8> {
        buf.clear();
        postcard::to_extend(self, buf).unwrap_or_default()
    }
}

#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
pub struct Telemetry {
    pub simple: Vec<Estimate>,
    pub weighted: Vec<Estimate>,
    pub gbp: Vec<Estimate>,
    pub unaries: Vec<(f64, f64)>,
    pub kappa: f64,
    pub sigma: f64,
    pub reliability: Vec<f64>,
    pub counters: WireCounters,
}

impl Telemetry {
    /// Decodes a telemetry blob (it travels inside frames, so it has no header of its own).
    pub fn decode(bytes: &[u8]) -> Result<Telemetry, FrameError> {
        postcard::from_bytes(bytes).map_err(|e| FrameError::Malformed(e.to_string()))
    }

    pub fn estimates(&self, kind: crate::machine::EstimatorKind) -> &[Estimate] {
        match kind {
            crate::machine::EstimatorKind::Simple => &self.simple,
            crate::machine::EstimatorKind::Weighted => &self.weighted,
            crate::machine::EstimatorKind::Gbp => &self.gbp,
        }
    }
}

/// Upper bound of an encoded [`Telemetry`] for a graph of `nodes` nodes and a team of
/// `robots` (the reliabilities).
pub fn telemetry_bound(nodes: usize, robots: usize) -> usize {
    // Per estimate: tag + two f64; per unary: two f64; κ and σ; reliabilities; plus lengths
    // and counters (varints).
    3 * (nodes * 17 + 10) + nodes * 16 + 10 + 16 + robots * 8 + 10 + 18 * 10
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_borrowing_the_payloads() {
        let env = [1u8, 2, 3];
        let msg = ToAgent::Step {
            step: 9,
            visit: Some(Visit::Arrive {
                pose_var: 0.0,
                node: 4,
                value: 0.25,
            }),
            batch: vec![Bytes(&env), Bytes(&env[..1])],
        };
        let mut buf = Vec::new();
        encode_frame(7, &msg, &mut buf).unwrap();
        let back: ToAgent<'_> = decode_frame(&buf, 7).unwrap();
        assert_eq!(back, msg);
    }

    #[test]
    fn foreign_and_broken_frames_are_refused() {
        let mut buf = Vec::new();
        encode_frame(7, &ToWorld::Stop, &mut buf).unwrap();
        assert!(matches!(
            decode_frame::<ToWorld>(&buf, 8),
            Err(FrameError::WrongRun { .. })
        ));
        for cut in 0..buf.len() {
            assert!(decode_frame::<ToWorld>(&buf[..cut], 7).is_err());
        }
        let mut padded = buf.clone();
        padded.push(0);
        assert!(decode_frame::<ToWorld>(&padded, 7).is_err());
        assert!(decode_frame::<ToWorld>(&[0xff; 40], 7).is_err());
    }

    #[test]
    fn telemetry_fits_its_bound() {
        let est = vec![
            Estimate::Known {
                mean: 1.0,
                var: 2.0
            };
            40
        ];
        let un = vec![(1.0, 2.0); 40];
        let t = TelemetryRef {
            simple: &est,
            weighted: &est,
            gbp: &est,
            unaries: &un,
            kappa: 450.0,
            sigma: 0.1,
            reliability: &[0.5; 8],
            counters: WireCounters {
                gbp_iterations: u64::MAX,
                ..WireCounters::default()
            },
        };
        let bytes = postcard::to_allocvec(&t).unwrap();
        assert!(bytes.len() <= telemetry_bound(40, 8));
        let back = Telemetry::decode(&bytes).unwrap();
        assert_eq!(back.gbp, est);
    }
}
