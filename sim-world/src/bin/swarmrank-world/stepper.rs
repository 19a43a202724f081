//! The world's step loop over a [`Transport`].
//!
//! Lockstep, step t ≥ 1 (the in-process order of `coordinator/src/run/swarm.rs`):
//! 1. the robots move one cell; robots reaching their target measure (`World::step`);
//! 2. every live agent that has something to do gets one `Step` frame: the envelopes sent in
//!    step t−1 (all agents, whenever there are any) and its measurement (arrivals only);
//!    an agent handles the batch in order, then its visit, exactly as in-process;
//! 3. the world waits until every contacted live agent replied (or the per-step timeout);
//! 4. arrivals, by agent id: set the next target, record the visit; the replies' envelopes,
//!    by agent id, become the batch of step t+1;
//! 5. the step's record (visits, positions, telemetry) goes to the coordinator.
//!
//! Agents that have neither messages nor a measurement in a step are not contacted: their
//! state cannot change, so their last telemetry still holds. Flow control: the world stays at
//! most `report_window` steps ahead of the coordinator's last ack, so the lossy report
//! service never overwrites a record.
//!
//! Realtime: the world ticks at a fixed rate whatever the agents do; arrivals are sent as
//! they happen, replies set targets when they come (a robot waits on its node meanwhile), and
//! agents exchange envelopes among themselves on `gbp`.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use swarmrank_agent::transport::frames::{
    FromAgent, Position, ProcessStats, StepRecord, StopReason, ToAgent, ToCoordinator, ToWorld,
    Visit, VisitRecord, WorldSummary, decode_frame, encode_frame,
};
use swarmrank_agent::transport::spec::{ClockMode, LaunchSpec};
use swarmrank_agent::transport::{LinkId, Received, Transport, Wake, monotonic_ns, supervise};
use swarmrank_sim_world::world::{Measurement, World};

/// Wake the coordinator every this many records (it also polls on a short timer).
const NOTIFY_EVERY: u64 = 32;
/// How long the world waits for every agent's hello, and for final accounts at the end.
const HELLO_TIMEOUT: Duration = Duration::from_secs(30);
const FINAL_TIMEOUT: Duration = Duration::from_millis(600);
/// Longest single wait (between parent checks).
const POLL: Duration = Duration::from_millis(100);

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

pub struct Stepper {
    spec: LaunchSpec,
    world: World,
    links: WorldLinks,
    parent: u32,
    n: usize,
    live: Vec<bool>,
    hello: Vec<bool>,
    /// Lockstep: the step whose replies are awaited, and who was contacted.
    awaiting: Option<u64>,
    contacted: Vec<bool>,
    replies: Vec<Option<Reply>>,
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
            awaiting: None,
            contacted: vec![false; n],
            replies: (0..n).map(|_| None).collect(),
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
                if self.awaiting == Some(step)
                    && self.contacted[agent]
                    && self.replies[agent].is_none()
                {
                    self.replies[agent] = Some(Reply {
                        next,
                        out: out.iter().map(|b| b.to_vec()).collect(),
                        telemetry: telemetry.to_vec(),
                    });
                } else if self.spec.realtime() {
                    self.on_realtime_reply(t, agent, step, next, telemetry)?;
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

    /// Sends each contacted agent its frame for `step` (`visits[a]` may be None).
    fn contact<T: Transport>(
        &mut self,
        t: &mut T,
        step: u64,
        visits: &[Option<Visit>],
        everyone: bool,
    ) -> Result<()> {
        let batch: Vec<&[u8]> = self.in_flight.iter().map(Vec::as_slice).collect();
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
        for a in 0..self.n {
            self.contacted[a] = false;
            self.replies[a] = None;
            if !self.live[a] || !(everyone || visits[a].is_some()) {
                continue;
            }
            self.contacted[a] = true;
            let bytes = match visits[a] {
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
            t.send(self.links.down[a], bytes, true)
                .with_context(|| format!("sending step {step} to agent {a}"))?;
        }
        self.awaiting = Some(step);
        Ok(())
    }

    /// The lockstep barrier: until every contacted live agent replied, or the timeout.
    fn barrier<T: Transport>(&mut self, t: &mut T, timeout: Duration) -> Result<Vec<u16>> {
        let deadline = Instant::now() + timeout;
        loop {
            self.drain(t)?;
            let done = (0..self.n)
                .all(|a| !self.contacted[a] || !self.live[a] || self.replies[a].is_some());
            if done || self.stop.is_some() {
                break;
            }
            let now = Instant::now();
            if now >= deadline {
                self.step_timeouts += 1;
                break;
            }
            self.wait(t, (deadline - now).min(POLL))?;
        }
        self.awaiting = None;
        Ok((0..self.n)
            .filter(|&a| self.contacted[a] && self.replies[a].is_none())
            .map(|a| a as u16)
            .collect())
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
        self.contact(t, 0, &visits, true)?;
        let missing = self.barrier(t, self.step_timeout().max(Duration::from_secs(5)))?;
        let mut records = Vec::new();
        for a in 0..self.n {
            let next = self.replies[a].as_ref().and_then(|r| r.next);
            let next = self.apply_next(a, next);
            if let Some(m) = starts.iter().find(|m| m.agent == a) {
                records.push(VisitRecord {
                    step: 0,
                    agent: a as u16,
                    node: m.node as u32,
                    value: m.value,
                    next,
                });
            }
        }
        self.finish_step(t, 0, records, missing)
    }

    /// Closes a lockstep step: next batch, record to the coordinator.
    fn finish_step<T: Transport>(
        &mut self,
        t: &mut T,
        step: u64,
        visits: Vec<VisitRecord>,
        missing: Vec<u16>,
    ) -> Result<()> {
        self.in_flight.clear();
        let mut telemetry_owned: Vec<(u16, Vec<u8>)> = Vec::new();
        for a in 0..self.n {
            if let Some(r) = self.replies[a].take() {
                self.in_flight.extend(r.out);
                telemetry_owned.push((a as u16, r.telemetry));
            }
        }
        let record = StepRecord {
            step,
            visits,
            positions: self.positions(step),
            telemetry: telemetry_owned
                .iter()
                .map(|(a, b)| (*a, b.as_slice()))
                .collect(),
            missing,
        };
        let wake = step.is_multiple_of(NOTIFY_EVERY) || step == self.spec.steps;
        self.send_coordinator(t, &ToCoordinator::Step(record), wake)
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
            self.contact(t, step, &visits, everyone)?;
            let missing = self.barrier(t, timeout)?;
            let mut records = Vec::with_capacity(arrivals.len());
            for m in &arrivals {
                let next = self.replies[m.agent].as_ref().and_then(|r| r.next);
                let next = self.apply_next(m.agent, next);
                records.push(VisitRecord {
                    step,
                    agent: m.agent as u16,
                    node: m.node as u32,
                    value: m.value,
                    next,
                });
            }
            self.finish_step(t, step, records, missing)?;
        }
        Ok(())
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
            for a in 0..self.n {
                if self.live[a] && !arrived[a] {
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
                    .map(|(a, b)| (*a, b.as_slice()))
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
