//! The world's step loop over a [`Transport`].
//!
//! Lockstep, step t ≥ 1 (the in-process order of `coordinator/src/run/swarm.rs`):
//! 0. the fault plan's events of step t act (see `faults.rs`): process faults through the
//!    coordinator, channel and sensor faults on the world's own [`Relay`] and [`World`];
//! 1. the robots move one cell; robots reaching their target measure (`World::step`);
//! 2. every live agent that has something to do gets one `Step` frame: the envelopes the
//!    channel delivers to it at step t (see `relay.rs`; ideal channel: every envelope of
//!    step t−1) and its measurement (arrivals only); an agent handles the batch in order,
//!    then its visit, exactly as in-process;
//! 3. the world waits until every contacted live agent that *arrived* replied (or the
//!    per-step timeout): only their answers (next target, new envelopes) shape step t+1;
//! 4. arrivals, by agent id: set the next target, record the visit; the replies' envelopes,
//!    by agent id, go onto the channel as sent at step t;
//! 5. once every contacted live agent has replied (or the timeout passed), the step's record
//!    (visits, positions, every contacted agent's telemetry, the channel's totals) goes to the
//!    coordinator, in step order.
//!
//! Agents that have neither messages nor a measurement in a step are not contacted: their
//! state cannot change, so their last telemetry still holds. Agents that only receive a batch
//! are not waited for in step 3: they work through their frames in order while the world
//! goes on (at most [`PIPELINE`] steps of open records), which turns a round trip per agent
//! per step into a few coalesced wake-ups. Nothing an agent computes depends on when it
//! computes it, so the outputs do not change. Flow control: the world stays at most
//! `report_window` steps ahead of the coordinator's last ack, so the lossy report service
//! never overwrites a record.
//!
//! Agents that do not answer (paused, slow, stopped from outside): see `late.rs`. The
//! realtime clock is in `realtime.rs`.

mod faults;
mod inbox;
mod late;
mod realtime;
mod reports;

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use swarmrank_agent::transport::frames::{
    Bytes, Position, ProcessStats, StopReason, ToAgent, ToCoordinator, Visit, VisitRecord,
    WireChannelStats, encode_frame,
};
use swarmrank_agent::transport::spec::{ClockMode, LaunchSpec};
use swarmrank_agent::transport::{LinkId, Transport, Wake, monotonic_ns, supervise};
use swarmrank_sim_world::channel::ChannelStats;
use swarmrank_sim_world::faults::FaultPlan;
use swarmrank_sim_world::world::{Measurement, World};

use crate::relay::{Batches, Relay};
use faults::FaultState;
use late::Parked;

/// Wake the coordinator every this many records (it also polls on a short timer).
const NOTIFY_EVERY: u64 = 32;
/// How long the world waits for every agent's hello, and for final accounts at the end.
const HELLO_TIMEOUT: Duration = Duration::from_secs(30);
const FINAL_TIMEOUT: Duration = Duration::from_millis(400);
/// Longest single wait (between parent checks).
const POLL: Duration = Duration::from_millis(100);
/// Steps whose records may wait for replies at once (below the agents' `down` buffer of 16,
/// so no frame to a lagging agent is ever overwritten). `SWARMRANK_PIPELINE=0` in the
/// world's environment makes every step wait for every contacted agent (the plain barrier,
/// kept for benchmarks).
const PIPELINE: usize = 8;

/// A batch-only agent is woken at least every this many frames.
const WAKE_BATCH: usize = 4;

fn pipeline_depth() -> usize {
    std::env::var("SWARMRANK_PIPELINE")
        .ok()
        .and_then(|v| v.parse().ok())
        .map_or(PIPELINE, |d: usize| d.min(PIPELINE))
}

pub struct WorldLinks {
    pub down: Vec<LinkId>,
    pub up: LinkId,
    pub report: LinkId,
    pub control: LinkId,
}

struct Reply {
    next: Option<u32>,
    out: Vec<Vec<u8>>,
    telemetry: Vec<u8>,
}

/// What a closed step hands to its record.
struct Closed {
    visits: Vec<VisitRecord>,
    positions: Vec<Position>,
    channel: Option<WireChannelStats>,
}

/// A lockstep step whose record is not sent yet.
struct Pending {
    step: u64,
    contacted: Vec<bool>,
    /// Contacted agents with a visit: the step cannot close without their replies.
    arrived: Vec<bool>,
    /// The visit each agent was sent (to send it again if it is not answered).
    visits: Vec<Option<Visit>>,
    replies: Vec<Option<Reply>>,
    deadline: Instant,
    /// Visits, positions and channel totals, once the step's arrivals are applied.
    closed: Option<Closed>,
}

pub fn wire_stats(s: ChannelStats) -> WireChannelStats {
    WireChannelStats {
        delivered: s.delivered,
        dropped_range: s.dropped_range,
        dropped_loss: s.dropped_loss,
        dropped_partition: s.dropped_partition,
        dropped_bandwidth: s.dropped_bandwidth,
        duplicated: s.duplicated,
        dropped_dead: s.dropped_dead,
    }
}

pub struct Stepper {
    spec: LaunchSpec,
    world: World,
    links: WorldLinks,
    parent: u32,
    n: usize,
    relay: Relay,
    /// The agent's process is believed to run (not killed, not reported dead).
    live: Vec<bool>,
    /// SIGSTOPped on the world's order: contacted, never waited for.
    paused: Vec<bool>,
    hello: Vec<bool>,
    faults: FaultState,
    /// Arrivals whose step closed without the agent's reply (the robot waits on its node).
    parked: Vec<Option<Parked>>,
    /// Telemetry of late replies (with their step), sent with the next record of a later
    /// step.
    late_telemetry: Vec<Option<(u64, Vec<u8>)>>,
    /// Lockstep steps whose records wait for replies, oldest first.
    pending: std::collections::VecDeque<Pending>,
    /// How many of them may be open (0: wait for every reply of each step).
    pipeline: usize,
    /// Per agent: frames sent without a wake-up since its last one.
    unwoken: Vec<usize>,
    /// Realtime: the arrival each agent still owes a reply for.
    pending_arrival: Vec<Option<Measurement>>,
    rt_visits: Vec<VisitRecord>,
    rt_telemetry: Vec<Option<Vec<u8>>>,
    finals: Vec<Option<ProcessStats>>,
    /// Each agent's table counts at the end (`FromAgent::Table`).
    tables: Vec<Option<Vec<u32>>>,
    acked: u64,
    stop: Option<StopReason>,
    frames_dropped: u64,
    late_replies: u64,
    late_replies_applied: u64,
    resends: u64,
    step_timeouts: u64,
    wakeups: u64,
    buf: Vec<u8>,
    started_ns: u64,
}

impl Stepper {
    /// `relay` carries the envelopes between agents; `plan` is the run's fault timeline.
    pub fn new(
        spec: LaunchSpec,
        world: World,
        links: WorldLinks,
        parent: u32,
        relay: Relay,
        plan: FaultPlan,
    ) -> Stepper {
        let n = spec.agents;
        Stepper {
            world,
            links,
            parent,
            n,
            relay,
            live: vec![true; n],
            paused: vec![false; n],
            hello: vec![false; n],
            faults: FaultState::new(plan, n),
            parked: vec![None; n],
            late_telemetry: vec![None; n],
            pending: std::collections::VecDeque::new(),
            pipeline: pipeline_depth(),
            unwoken: vec![0; n],
            pending_arrival: vec![None; n],
            rt_visits: Vec::new(),
            rt_telemetry: vec![None; n],
            finals: vec![None; n],
            tables: vec![None; n],
            acked: 0,
            stop: None,
            frames_dropped: 0,
            late_replies: 0,
            late_replies_applied: 0,
            resends: 0,
            step_timeouts: 0,
            wakeups: 0,
            buf: Vec::new(),
            started_ns: monotonic_ns(),
            spec,
        }
    }

    fn run_id(&self) -> u64 {
        self.spec.run_id
    }

    pub fn run<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        let outcome = self.run_inner(t);
        // Records already complete still go out (e.g. after a stop request).
        let _ = self.emit_ready(t);
        let reason = self.stop.unwrap_or(StopReason::StepLimit);
        let last = self.world.now();
        self.shutdown(t, reason, last)?;
        outcome
    }

    fn run_inner<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        if !self.await_hellos(t)? {
            return Ok(());
        }
        self.send_coordinator(
            t,
            &ToCoordinator::Ready {
                agents: self.n as u16,
            },
            true,
        )?;
        self.start(t)?;
        match self.spec.clock {
            ClockMode::Lockstep { pace_hz, .. } => self.lockstep(t, pace_hz),
            ClockMode::Realtime { hz } => self.realtime(t, hz),
        }
    }

    /// Waits for every agent's hello; false if stopped first.
    fn await_hellos<T: Transport>(&mut self, t: &mut T) -> Result<bool> {
        let deadline = Instant::now() + HELLO_TIMEOUT;
        loop {
            self.drain(t)?;
            if self.stop.is_some() {
                return Ok(false);
            }
            if (0..self.n).all(|a| self.hello[a] || !self.live[a]) {
                return Ok(true);
            }
            let now = Instant::now();
            anyhow::ensure!(
                now < deadline,
                "only {} of {} agents said hello within {:?}",
                self.hello.iter().filter(|h| **h).count(),
                self.n,
                HELLO_TIMEOUT
            );
            self.wait(t, (deadline - now).min(POLL))?;
        }
    }

    /// One wait; records a stop request. Checks the parent on every return.
    fn wait<T: Transport>(&mut self, t: &mut T, timeout: Duration) -> Result<()> {
        match t.wait(timeout).context("waiting")? {
            Wake::Stop => self.stop = Some(StopReason::Signal),
            Wake::Activity => self.wakeups += 1,
            Wake::Timeout => {}
        }
        if !supervise::parent_alive(self.parent) {
            self.stop.get_or_insert(StopReason::Requested);
        }
        Ok(())
    }

    /// Sets the robot's next target; returns the target it now has.
    fn apply_next(&mut self, agent: usize, next: Option<u32>) -> u32 {
        if let Some(next) = next
            && self.world.set_target(agent, next as usize).is_err()
        {
            // A target outside the graph: refuse it, the robot stays parked.
            self.frames_dropped += 1;
        }
        self.world.target(agent) as u32
    }

    fn send_coordinator<T: Transport>(
        &mut self,
        t: &mut T,
        msg: &ToCoordinator<'_>,
        wake: bool,
    ) -> Result<()> {
        encode_frame(self.spec.run_id, msg, &mut self.buf)?;
        t.send(self.links.report, &self.buf, wake)
            .context("sending to the coordinator")
    }

    /// Whether the world waits for agent `a`'s answers.
    fn awaited(&self, a: usize) -> bool {
        self.live[a] && !self.paused[a]
    }

    /// Sends each contacted agent its frame for `step` (`visits[a]` may be None) and opens
    /// the step's pending record. An agent without a visit is contacted when its batch is not
    /// empty.
    fn contact<T: Transport>(
        &mut self,
        t: &mut T,
        step: u64,
        visits: &[Option<Visit>],
        batches: &Batches,
        timeout: Duration,
    ) -> Result<()> {
        // Ideal channel: agents without a visit all get the same bytes: encode them once.
        let mut plain = Vec::new();
        if let Batches::Shared(all) = batches
            && !all.is_empty()
        {
            let batch: Vec<Bytes<'_>> = all.iter().map(|b| Bytes(b)).collect();
            encode_frame(
                self.spec.run_id,
                &ToAgent::Step {
                    step,
                    visit: None,
                    batch,
                },
                &mut plain,
            )?;
        }
        let mut own = Vec::new();
        let mut contacted = vec![false; self.n];
        let mut arrived = vec![false; self.n];
        for (a, visit) in visits.iter().enumerate().take(self.n) {
            let envelopes = batches.for_agent(a);
            if !self.live[a] || (envelopes.is_empty() && visit.is_none()) {
                continue;
            }
            contacted[a] = true;
            arrived[a] = visit.is_some();
            let bytes = if visit.is_none() && !plain.is_empty() {
                &plain
            } else {
                encode_frame(
                    self.spec.run_id,
                    &ToAgent::Step {
                        step,
                        visit: *visit,
                        batch: envelopes.iter().map(|b| Bytes(b)).collect(),
                    },
                    &mut own,
                )?;
                &own
            };
            // An agent that only has a batch to read is woken every WAKE_BATCH frames (or
            // when a record waits for it): it then reads them all in one go.
            let wake = visit.is_some() || self.pipeline == 0 || {
                self.unwoken[a] += 1;
                self.unwoken[a] >= WAKE_BATCH
            };
            if wake {
                self.unwoken[a] = 0;
            }
            t.send(self.links.down[a], bytes, wake)
                .with_context(|| format!("sending step {step} to agent {a}"))?;
        }
        self.pending.push_back(Pending {
            step,
            contacted,
            arrived,
            visits: visits.iter().take(self.n).copied().collect(),
            replies: (0..self.n).map(|_| None).collect(),
            deadline: Instant::now() + timeout,
            closed: None,
        });
        Ok(())
    }

    /// True when `p` has every reply it needs (`all`: of every contacted agent; else of the
    /// arrived ones), counting dead and paused agents as answered.
    fn answered(&self, p: &Pending, all: bool) -> bool {
        (0..self.n).all(|a| {
            !p.contacted[a] || !self.awaited(a) || (!all && !p.arrived[a]) || p.replies[a].is_some()
        })
    }

    /// Waits until the newest step's arrivals answered and at most [`PIPELINE`] records are
    /// open, sending every record that is complete (or past its deadline) on the way.
    fn barrier<T: Transport>(&mut self, t: &mut T, flush: bool) -> Result<()> {
        loop {
            self.drain(t)?;
            self.emit_ready(t)?;
            let now = Instant::now();
            let newest_ok = self.pending.back().is_none_or(|p| {
                p.closed.is_some() || self.answered(p, self.pipeline == 0) || now >= p.deadline
            });
            let depth_ok = if flush {
                self.pending.is_empty()
            } else {
                self.pending.len() <= self.pipeline.max(1)
            };
            if (newest_ok && depth_ok) || self.stop.is_some() {
                return Ok(());
            }
            let next_deadline = self
                .pending
                .iter()
                .map(|p| p.deadline)
                .min()
                .unwrap_or(now + POLL);
            self.wake_laggards(t)?;
            self.wait(
                t,
                next_deadline
                    .saturating_duration_since(now)
                    .clamp(Duration::from_micros(50), POLL),
            )?;
        }
    }

    /// Wakes every agent that has frames it was not woken for (before the world blocks).
    fn wake_laggards<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        for a in 0..self.n {
            if self.unwoken[a] > 0 {
                self.unwoken[a] = 0;
                if self.live[a] {
                    t.wake(self.links.down[a])
                        .with_context(|| format!("waking agent {a}"))?;
                }
            }
        }
        Ok(())
    }

    /// Who can receive on the channel now.
    fn alive_mask(&self) -> Vec<bool> {
        self.live.clone()
    }

    /// Applies the newest step's arrivals (next targets, visit records, channel sends).
    fn close_newest(&mut self, arrivals: &[(usize, Measurement)]) {
        let Some(mut p) = self.pending.pop_back() else {
            return;
        };
        let mut visits = Vec::with_capacity(arrivals.len());
        let alive = self.alive_mask();
        for (a, m) in arrivals {
            let a = *a;
            let reply = p.replies[a].as_mut();
            let answered = reply.is_some();
            let next = reply.as_ref().and_then(|r| r.next);
            if let Some(r) = reply {
                let out = std::mem::take(&mut r.out);
                let world = &self.world;
                let n = self.n;
                self.relay.post(
                    p.step,
                    a,
                    out,
                    &|| (0..n).map(|i| world.position_m(i)).collect(),
                    &alive,
                );
            }
            let next = self.apply_next(a, next);
            if !answered && let Some(v) = p.visits.get(a).copied().flatten() {
                self.park(a, p.step, v);
            } else {
                self.parked[a] = None;
            }
            if m.node != usize::MAX {
                visits.push(VisitRecord {
                    step: p.step,
                    agent: a as u16,
                    node: m.node as u32,
                    value: m.value,
                    next,
                });
            }
        }
        p.closed = Some(Closed {
            visits,
            positions: self.positions(p.step),
            channel: self.relay.stats().map(wire_stats),
        });
        self.pending.push_back(p);
    }

    fn step_timeout(&self) -> Duration {
        match self.spec.clock {
            ClockMode::Lockstep {
                step_timeout_ms, ..
            } => Duration::from_millis(step_timeout_ms),
            ClockMode::Realtime { hz } => Duration::from_secs_f64((2.0 / hz).max(0.05)),
        }
    }

    fn positions(&self, step: u64) -> Vec<Position> {
        if step != 0 && !step.is_multiple_of(self.spec.trace_every.max(1)) {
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

    /// Step 0: every robot stands on its start node; every agent starts (lockstep barrier in
    /// both clock modes, so every robot has a first target).
    fn start<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        let starts = self.world.start_measurements();
        let visits: Vec<Option<Visit>> = (0..self.n)
            .map(|a| {
                let m = starts.iter().find(|m| m.agent == a);
                Some(Visit::Start {
                    node: self.spec.world.start_nodes[a] as u32,
                    value: m.map(|m| m.value),
                })
            })
            .collect();
        let timeout = self.step_timeout().max(Duration::from_secs(5));
        self.contact(t, 0, &visits, &Batches::Shared(Vec::new()), timeout)?;
        self.barrier(t, false)?;
        // Every agent "arrives" at step 0; only the measured ones make a visit record.
        let arrivals: Vec<(usize, Measurement)> = (0..self.n)
            .map(|a| match starts.iter().find(|m| m.agent == a) {
                Some(m) => (a, *m),
                None => (a, no_measurement(0, a)),
            })
            .collect();
        self.close_newest(&arrivals);
        self.barrier(t, true)
    }

    /// Blocks while the world is a full window ahead of the coordinator.
    fn flow_control<T: Transport>(&mut self, t: &mut T, step: u64) -> Result<()> {
        let window = self.spec.report_window.max(1);
        while step > self.acked + window && self.stop.is_none() {
            t.wake(self.links.report)
                .context("waking the coordinator")?;
            self.wait(t, POLL)?;
            self.drain(t)?;
        }
        Ok(())
    }

    /// Waits (handling frames) until `until`.
    fn idle_until<T: Transport>(&mut self, t: &mut T, until: Instant) -> Result<()> {
        loop {
            self.drain(t)?;
            let now = Instant::now();
            if now >= until || self.stop.is_some() {
                return Ok(());
            }
            self.wait(t, (until - now).min(POLL))?;
        }
    }

    fn lockstep<T: Transport>(&mut self, t: &mut T, pace_hz: Option<f64>) -> Result<()> {
        let timeout = self.step_timeout();
        let period = pace_hz
            .filter(|h| *h > 0.0)
            .map(|h| Duration::from_secs_f64(1.0 / h));
        let t0 = Instant::now();
        for step in 1..=self.spec.steps {
            self.drain(t)?;
            self.flow_control(t, step)?;
            if let Some(p) = period {
                self.idle_until(t, t0 + p.mul_f64(step as f64))?;
            }
            if self.stop.is_some() {
                return Ok(());
            }
            let restarted = self.apply_faults(t, step)?;
            if self.stop.is_some() {
                return Ok(());
            }
            if !self.live.iter().any(|l| *l) {
                self.stop = Some(StopReason::NoAgents);
                return Ok(());
            }
            self.resend_parked(t, step)?;
            let batches = self.relay.take(step, self.n);
            let arrivals: Vec<Measurement> = self.world.step().to_vec();
            let mut visits = vec![None; self.n];
            for m in &arrivals {
                visits[m.agent] = Some(Visit::Arrive {
                    node: m.node as u32,
                    value: m.value,
                });
            }
            // A restarted agent starts again where its robot is headed (unless it arrived
            // there this very step: then it gets the measurement).
            let mut starts = Vec::new();
            for &a in &restarted {
                if visits[a].is_none() {
                    visits[a] = Some(Visit::Start {
                        node: self.world.target(a) as u32,
                        value: None,
                    });
                    starts.push((a, no_measurement(step, a)));
                }
            }
            self.contact(t, step, &visits, &batches, timeout)?;
            self.barrier(t, false)?;
            if self.stop.is_some() {
                return Ok(());
            }
            let mut arrivals: Vec<(usize, Measurement)> =
                arrivals.into_iter().map(|m| (m.agent, m)).collect();
            arrivals.extend(starts);
            arrivals.sort_by_key(|(a, _)| *a);
            self.close_newest(&arrivals);
            self.emit_ready(t)?;
        }
        self.barrier(t, true)
    }
}

/// The arrival of an agent that measured nothing (a displaced start, a restart).
fn no_measurement(step: u64, agent: usize) -> Measurement {
    Measurement {
        step,
        agent,
        node: usize::MAX,
        value: 0.0,
    }
}
