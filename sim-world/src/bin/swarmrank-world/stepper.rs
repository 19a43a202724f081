//! The world's step loop over a [`Transport`].
//!
//! Lockstep, step t ≥ 1 (the in-process order of `coordinator/src/run/swarm.rs`):
//! 1. the robots move one cell; robots reaching their target measure (`World::step`);
//! 2. every live agent that has something to do gets one `Step` frame: the envelopes sent in
//!    step t−1 (all agents, whenever there are any) and its measurement (arrivals only);
//!    an agent handles the batch in order, then its visit, exactly as in-process;
//! 3. the world waits until every contacted live agent that *arrived* replied (or the
//!    per-step timeout): only their answers (next target, new envelopes) shape step t+1;
//! 4. arrivals, by agent id: set the next target, record the visit; the replies' envelopes,
//!    by agent id, become the batch of step t+1;
//! 5. once every contacted live agent has replied (or the timeout passed), the step's record
//!    (visits, positions, every contacted agent's telemetry) goes to the coordinator, in step
//!    order.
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
//! Realtime: the world ticks at a fixed rate whatever the agents do; arrivals are sent as
//! they happen, replies set targets when they come (a robot waits on its node meanwhile), and
//! agents exchange envelopes among themselves on `gbp`.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use swarmrank_agent::transport::frames::{
    Bytes, FromAgent, Position, ProcessStats, StepRecord, StopReason, ToAgent, ToCoordinator,
    ToWorld, Visit, VisitRecord, WorldSummary, decode_frame, encode_frame,
};
use swarmrank_agent::transport::spec::{ClockMode, LaunchSpec};
use swarmrank_agent::transport::{LinkId, Received, Transport, Wake, monotonic_ns, supervise};
use swarmrank_sim_world::world::{Measurement, World};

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

/// A lockstep step whose record is not sent yet.
struct Pending {
    step: u64,
    contacted: Vec<bool>,
    /// Contacted agents with a visit: the step cannot close without their replies.
    arrived: Vec<bool>,
    replies: Vec<Option<Reply>>,
    deadline: Instant,
    /// Visits and positions, once the step's arrivals are applied.
    closed: Option<(Vec<VisitRecord>, Vec<Position>)>,
}

pub struct Stepper {
    spec: LaunchSpec,
    world: World,
    links: WorldLinks,
    parent: u32,
    n: usize,
    live: Vec<bool>,
    hello: Vec<bool>,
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
    /// Envelopes of the previous step, in global send order.
    in_flight: Vec<Vec<u8>>,
    acked: u64,
    stop: Option<StopReason>,
    frames_dropped: u64,
    late_replies: u64,
    step_timeouts: u64,
    wakeups: u64,
    buf: Vec<u8>,
    started_ns: u64,
}

impl Stepper {
    pub fn new(spec: LaunchSpec, world: World, links: WorldLinks, parent: u32) -> Stepper {
        let n = spec.agents;
        Stepper {
            world,
            links,
            parent,
            n,
            live: vec![true; n],
            hello: vec![false; n],
            pending: std::collections::VecDeque::new(),
            pipeline: pipeline_depth(),
            unwoken: vec![0; n],
            pending_arrival: vec![None; n],
            rt_visits: Vec::new(),
            rt_telemetry: vec![None; n],
            finals: vec![None; n],
            in_flight: Vec::new(),
            acked: 0,
            stop: None,
            frames_dropped: 0,
            late_replies: 0,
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

    /// Handles every pending frame.
    fn drain<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        let mut frames: Vec<(LinkId, Vec<u8>)> = Vec::new();
        t.receive(&mut |r: Received<'_>| frames.push((r.link, r.bytes.to_vec())))
            .context("receiving")?;
        for (link, bytes) in frames {
            if link == self.links.up {
                self.on_agent_frame(t, &bytes)?;
            } else if link == self.links.control {
                self.on_control_frame(&bytes);
            }
        }
        Ok(())
    }

    fn on_control_frame(&mut self, bytes: &[u8]) {
        match decode_frame::<ToWorld>(bytes, self.run_id()) {
            Ok(ToWorld::Ack { step }) => self.acked = self.acked.max(step),
            Ok(ToWorld::AgentDead { agent }) => {
                if let Some(l) = self.live.get_mut(usize::from(agent)) {
                    *l = false;
                }
            }
            Ok(ToWorld::Stop) => {
                self.stop.get_or_insert(StopReason::Requested);
            }
            Err(_) => self.frames_dropped += 1,
        }
    }

    fn on_agent_frame<T: Transport>(&mut self, t: &mut T, bytes: &[u8]) -> Result<()> {
        let frame: FromAgent<'_> = match decode_frame(bytes, self.run_id()) {
            Ok(f) => f,
            Err(_) => {
                self.frames_dropped += 1;
                return Ok(());
            }
        };
        let agent = match &frame {
            FromAgent::Hello { agent, .. }
            | FromAgent::Reply { agent, .. }
            | FromAgent::Telemetry { agent, .. }
            | FromAgent::Final { agent, .. } => usize::from(*agent),
        };
        if agent >= self.n {
            self.frames_dropped += 1;
            return Ok(());
        }
        match frame {
            FromAgent::Hello { .. } => self.hello[agent] = true,
            FromAgent::Final { stats, .. } => self.finals[agent] = Some(stats),
            FromAgent::Telemetry { telemetry, .. } => {
                self.rt_telemetry[agent] = Some(telemetry.to_vec());
            }
            FromAgent::Reply {
                step,
                next,
                out,
                telemetry,
                ..
            } => {
                let slot = self
                    .pending
                    .iter_mut()
                    .find(|p| p.step == step && p.contacted[agent] && p.replies[agent].is_none());
                if let Some(p) = slot {
                    p.replies[agent] = Some(Reply {
                        next,
                        out: out.iter().map(|b| b.to_vec()).collect(),
                        telemetry: telemetry.to_vec(),
                    });
                } else if self.spec.realtime() {
                    self.on_realtime_reply(t, agent, step, next, &telemetry)?;
                } else {
                    self.late_replies += 1;
                }
            }
        }
        Ok(())
    }

    fn on_realtime_reply<T: Transport>(
        &mut self,
        _t: &mut T,
        agent: usize,
        step: u64,
        next: Option<u32>,
        telemetry: &[u8],
    ) -> Result<()> {
        self.rt_telemetry[agent] = Some(telemetry.to_vec());
        match self.pending_arrival[agent] {
            Some(m) if m.step == step => {
                self.pending_arrival[agent] = None;
                let next = self.apply_next(agent, next);
                self.rt_visits.push(VisitRecord {
                    step: m.step,
                    agent: agent as u16,
                    node: m.node as u32,
                    value: m.value,
                    next,
                });
            }
            _ => self.late_replies += 1,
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

    /// Sends each contacted agent its frame for `step` (`visits[a]` may be None) and opens
    /// the step's pending record.
    fn contact<T: Transport>(
        &mut self,
        t: &mut T,
        step: u64,
        visits: &[Option<Visit>],
        everyone: bool,
        timeout: Duration,
    ) -> Result<()> {
        let batch: Vec<Bytes<'_>> = self.in_flight.iter().map(|b| Bytes(b)).collect();
        // Agents without a visit all get the same bytes: encode them once.
        let mut plain = Vec::new();
        encode_frame(
            self.spec.run_id,
            &ToAgent::Step {
                step,
                visit: None,
                batch: batch.clone(),
            },
            &mut plain,
        )?;
        let mut own = Vec::new();
        let mut contacted = vec![false; self.n];
        let mut arrived = vec![false; self.n];
        for (a, visit) in visits.iter().enumerate().take(self.n) {
            if !self.live[a] || !(everyone || visit.is_some()) {
                continue;
            }
            contacted[a] = true;
            arrived[a] = visit.is_some();
            let bytes = match *visit {
                None => &plain,
                Some(v) => {
                    encode_frame(
                        self.spec.run_id,
                        &ToAgent::Step {
                            step,
                            visit: Some(v),
                            batch: batch.clone(),
                        },
                        &mut own,
                    )?;
                    &own
                }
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
            replies: (0..self.n).map(|_| None).collect(),
            deadline: Instant::now() + timeout,
            closed: None,
        });
        Ok(())
    }

    /// True when `p` has every reply it needs (`all`: of every contacted agent; else of the
    /// arrived ones), counting dead agents as answered.
    fn answered(live: &[bool], p: &Pending, all: bool) -> bool {
        (0..live.len()).all(|a| {
            !p.contacted[a] || !live[a] || (!all && !p.arrived[a]) || p.replies[a].is_some()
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
                p.closed.is_some()
                    || Self::answered(&self.live, p, self.pipeline == 0)
                    || now >= p.deadline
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

    /// Sends the oldest records while they are closed and answered (or past their deadline).
    fn emit_ready<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        let now = Instant::now();
        while let Some(p) = self.pending.front() {
            let done =
                p.closed.is_some() && (Self::answered(&self.live, p, true) || now >= p.deadline);
            if !done {
                return Ok(());
            }
            let Some(p) = self.pending.pop_front() else {
                return Ok(());
            };
            self.send_record(t, p)?;
        }
        Ok(())
    }

    fn send_record<T: Transport>(&mut self, t: &mut T, p: Pending) -> Result<()> {
        let missing: Vec<u16> = (0..self.n)
            .filter(|&a| p.contacted[a] && self.live[a] && p.replies[a].is_none())
            .map(|a| a as u16)
            .collect();
        if !missing.is_empty() {
            self.step_timeouts += 1;
        }
        let (visits, positions) = p.closed.unwrap_or_default();
        let record = StepRecord {
            step: p.step,
            visits,
            positions,
            telemetry: p
                .replies
                .iter()
                .enumerate()
                .filter_map(|(a, r)| r.as_ref().map(|r| (a as u16, Bytes(&r.telemetry))))
                .collect(),
            missing,
        };
        let wake = p.step.is_multiple_of(NOTIFY_EVERY) || p.step == self.spec.steps;
        self.send_coordinator(t, &ToCoordinator::Step(record), wake)
    }

    /// Applies the newest step's arrivals (next targets, visit records, next batch).
    fn close_newest(&mut self, arrivals: &[(usize, Measurement)]) {
        let Some(mut p) = self.pending.pop_back() else {
            return;
        };
        let mut visits = Vec::with_capacity(arrivals.len());
        self.in_flight.clear();
        for (a, m) in arrivals {
            let reply = p.replies[*a].as_mut();
            let next = reply.as_ref().and_then(|r| r.next);
            if let Some(r) = reply {
                self.in_flight.append(&mut r.out);
            }
            let next = self.apply_next(*a, next);
            if m.node != usize::MAX {
                visits.push(VisitRecord {
                    step: p.step,
                    agent: *a as u16,
                    node: m.node as u32,
                    value: m.value,
                    next,
                });
            }
        }
        p.closed = Some((visits, self.positions(p.step)));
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
        self.contact(t, 0, &visits, true, timeout)?;
        self.barrier(t, false)?;
        // Every agent "arrives" at step 0; only the measured ones make a visit record.
        let arrivals: Vec<(usize, Measurement)> = (0..self.n)
            .map(|a| match starts.iter().find(|m| m.agent == a) {
                Some(m) => (a, *m),
                None => (
                    a,
                    Measurement {
                        step: 0,
                        agent: a,
                        node: usize::MAX,
                        value: 0.0,
                    },
                ),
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
            if !self.live.iter().any(|l| *l) {
                self.stop = Some(StopReason::NoAgents);
                return Ok(());
            }
            let arrivals: Vec<Measurement> = self.world.step().to_vec();
            let mut visits = vec![None; self.n];
            for m in &arrivals {
                visits[m.agent] = Some(Visit::Arrive {
                    node: m.node as u32,
                    value: m.value,
                });
            }
            let everyone = !self.in_flight.is_empty();
            self.contact(t, step, &visits, everyone, timeout)?;
            self.barrier(t, false)?;
            if self.stop.is_some() {
                return Ok(());
            }
            let arrivals: Vec<(usize, Measurement)> =
                arrivals.into_iter().map(|m| (m.agent, m)).collect();
            self.close_newest(&arrivals);
            self.emit_ready(t)?;
        }
        self.barrier(t, true)
    }

    fn realtime<T: Transport>(&mut self, t: &mut T, hz: f64) -> Result<()> {
        let period = Duration::from_secs_f64(1.0 / hz.max(0.001));
        let t0 = Instant::now();
        for step in 1..=self.spec.steps {
            self.idle_until(t, t0 + period.mul_f64(step as f64))?;
            self.flow_control(t, step)?;
            if self.stop.is_some() {
                return Ok(());
            }
            if !self.live.iter().any(|l| *l) {
                self.stop = Some(StopReason::NoAgents);
                return Ok(());
            }
            let arrivals: Vec<Measurement> = self.world.step().to_vec();
            let mut arrived = vec![false; self.n];
            for m in &arrivals {
                if !self.live[m.agent] {
                    continue;
                }
                arrived[m.agent] = true;
                self.pending_arrival[m.agent] = Some(*m);
                let frame = ToAgent::Step {
                    step,
                    visit: Some(Visit::Arrive {
                        node: m.node as u32,
                        value: m.value,
                    }),
                    batch: Vec::new(),
                };
                encode_frame(self.spec.run_id, &frame, &mut self.buf)?;
                t.send(self.links.down[m.agent], &self.buf, true)
                    .with_context(|| format!("sending step {step} to agent {}", m.agent))?;
            }
            encode_frame(self.spec.run_id, &ToAgent::Tick { step }, &mut self.buf)?;
            for (a, &arrived) in arrived.iter().enumerate() {
                if self.live[a] && !arrived {
                    t.send(self.links.down[a], &self.buf, true)
                        .with_context(|| format!("sending tick {step} to agent {a}"))?;
                }
            }
            // The record of this tick: replies and telemetry that came in since the last one.
            let visits = std::mem::take(&mut self.rt_visits);
            let telemetry_owned: Vec<(u16, Vec<u8>)> = (0..self.n)
                .filter_map(|a| self.rt_telemetry[a].take().map(|b| (a as u16, b)))
                .collect();
            let record = StepRecord {
                step,
                visits,
                positions: self.positions(step),
                telemetry: telemetry_owned
                    .iter()
                    .map(|(a, b)| (*a, Bytes(b)))
                    .collect(),
                missing: Vec::new(),
            };
            let wake = step.is_multiple_of(NOTIFY_EVERY.min(8)) || step == self.spec.steps;
            self.send_coordinator(t, &ToCoordinator::Step(record), wake)?;
        }
        Ok(())
    }

    /// Tells every live agent to stop, forwards their final accounts, reports `Done`.
    fn shutdown<T: Transport>(&mut self, t: &mut T, reason: StopReason, last: u64) -> Result<()> {
        encode_frame(self.spec.run_id, &ToAgent::Stop, &mut self.buf)?;
        for a in 0..self.n {
            if self.live[a] {
                // Best effort: a dead agent's link may be gone.
                let _ = t.send(self.links.down[a], &self.buf, true);
            }
        }
        let deadline = Instant::now() + FINAL_TIMEOUT;
        loop {
            // A second signal must not cut the final accounts short: ignore `stop` here.
            let _ = self.drain(t);
            if (0..self.n).all(|a| !self.live[a] || self.finals[a].is_some()) {
                break;
            }
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            let _ = t.wait((deadline - now).min(POLL));
        }
        for a in 0..self.n {
            if let Some(stats) = self.finals[a] {
                let _ = self.send_coordinator(
                    t,
                    &ToCoordinator::Final {
                        agent: a as u16,
                        stats,
                    },
                    false,
                );
            }
        }
        let mut stats = supervise::resource_usage();
        stats.wall_s = monotonic_ns().saturating_sub(self.started_ns) as f64 / 1e9;
        stats.wakeups = self.wakeups;
        stats.frames_dropped = self.frames_dropped;
        let summary = WorldSummary {
            last_step: last,
            reason,
            frames_dropped: self.frames_dropped,
            late_replies: self.late_replies,
            step_timeouts: self.step_timeouts,
            stats,
        };
        self.send_coordinator(t, &ToCoordinator::Done(summary), true)
    }
}
