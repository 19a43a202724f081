//! The world process's driver of the [`WorldCore`] over a [`Transport`] (iceoryx2).
//!
//! Lockstep: the core owns the step order, the fault plan, the channel relay, parking and
//! re-sending (see `sim-world/src/world_core`); this driver only moves its outputs and inputs:
//! * [`Output::Agent`] → one `Step` frame to the agent (envelopes encoded; an agent that only
//!   has a batch is woken every [`WAKE_BATCH`] frames or when the world would block);
//! * [`Output::Control`] → asks the coordinator, which owns the processes (`control.rs`);
//! * the agents' replies → [`WorldCore::handle_reply`] (their envelopes decoded; one that does
//!   not decode is dropped and counted), their telemetry into the step's record;
//! * [`Output::Step`] → the step's record, sent to the coordinator once every contacted agent's
//!   telemetry is in (or its deadline passed), in step order (`reports.rs`).
//!
//! The world waits for a step to close (every arrived agent answered, or the core's deadline),
//! not for agents that only read a batch: their records wait instead, at most [`PIPELINE`]
//! steps of them, which turns a round trip per agent per step into a few coalesced wake-ups.
//! Flow control: the world stays at most `report_window` steps ahead of the coordinator's last
//! ack, so the lossy report service never overwrites a record.
//!
//! Realtime (both kinds) is the same loop paced at the tick rate, a step's deadline being its
//! tick: arrivals not answered by then park their robot on its node until the reply comes. In
//! direct realtime the agents exchange envelopes on `gbp` themselves (the core's relay
//! carries nothing) and every agent the core has no frame for gets a `Tick`; the telemetry
//! they send on a tick goes into that tick's record.

mod consensus;
mod control;
mod inbox;
mod reports;

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use swarmrank_agent::metrics::ConsensusParams;
use swarmrank_agent::wire::{Envelope, encode};
use swarmrank_protocol::contact::HelloGate;
use swarmrank_protocol::frames::{
    Bytes, ProcessStats, StopReason, ToAgent, ToCoordinator, encode_frame,
};
use swarmrank_protocol::launch_spec::{ClockMode, LaunchSpec};
use swarmrank_protocol::table_chunks::TableAssembly;
use swarmrank_protocol::transport::{LinkId, Transport, Wake, monotonic_ns, supervise};
use swarmrank_sim_world::world_core::{AgentInput, Batch, Output, StepEvent, WorldCore};

use consensus::ConsensusStop;
use control::ControlWait;

/// Wake the coordinator every this many records (it also polls on a short timer).
const NOTIFY_EVERY: u64 = 32;
/// How long the world waits for every agent's hello, and for final accounts at the end.
const HELLO_TIMEOUT: Duration = Duration::from_secs(30);
/// Added to [`HELLO_TIMEOUT`] per agent while waiting for hellos: the coordinator spawns the
/// agents one after the other, and on a loaded machine a thousand spawns stalled for more
/// than 30 s between two hellos (958 of 1 024 agents had said hello when the world gave up).
const HELLO_PER_AGENT: Duration = Duration::from_millis(100);
/// At the end: how long without a new final account before the world stops waiting.
const FINAL_TIMEOUT: Duration = Duration::from_millis(1500);
/// Longest single wait (between parent checks).
const POLL: Duration = Duration::from_millis(100);
/// Steps whose records may wait for telemetry at once (below the agents' `down` buffer of
/// 16, so no frame to a lagging agent is ever overwritten). `SWARMRANK_PIPELINE=0` in the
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

/// A step whose record is not sent yet.
struct Record {
    step: u64,
    /// Per agent: the telemetry of its reply for this step.
    telemetry: Vec<Option<Vec<u8>>>,
    deadline: Instant,
    /// The core's account of the step, once it closed.
    closed: Option<StepEvent>,
}

/// The encoded envelopes of the last shared (ideal-channel) batch.
struct SharedCache {
    batch: Arc<[Envelope]>,
    bytes: Vec<Vec<u8>>,
}

pub struct Stepper {
    spec: LaunchSpec,
    core: WorldCore,
    links: WorldLinks,
    parent: u32,
    n: usize,
    /// Per agent: whether its current process said hello (nothing is sent to it before).
    hello: Vec<HelloGate>,
    control: Option<ControlWait>,
    records: VecDeque<Record>,
    pipeline: usize,
    /// Per agent: frames sent without a wake-up since its last one.
    unwoken: Vec<usize>,
    /// Telemetry of replies whose record was gone (with their step): sent with the next record
    /// of a later step the agent does not answer.
    late_telemetry: Vec<Option<(u64, Vec<u8>)>>,
    /// Agents that got a frame from the core in the step being run (direct realtime: the
    /// others get a `Tick`).
    contacted_now: Vec<bool>,
    finals: Vec<Option<ProcessStats>>,
    /// Agents told they may exit (their final account is in).
    released: Vec<bool>,
    /// Each agent's table counts at the end (`FromAgent::Table` chunks).
    tables: Vec<TableAssembly>,
    /// Each agent's telemetry at the end (`FromAgent::FinalTelemetry`).
    final_telemetry: Vec<Option<Vec<u8>>>,
    /// Each agent's table at the settle census, with the census step.
    census: Vec<(u64, TableAssembly)>,
    acked: u64,
    stop: Option<StopReason>,
    /// The coordinator asked to finish (consensus): settle before `Done`.
    finish: bool,
    frames_dropped: u64,
    envelopes_undecodable: u64,
    /// Replies that came after their step's record was sent (realtime: after the arrival
    /// they answered was gone).
    late_replies: u64,
    wakeups: u64,
    buf: Vec<u8>,
    shared: Option<SharedCache>,
    started_ns: u64,
    /// Lockstep with `stop_at_consensus`: the world stops the patrol at the consensus step.
    consensus_stop: Option<ConsensusStop>,
}

impl Stepper {
    pub fn new(
        spec: LaunchSpec,
        core: WorldCore,
        links: WorldLinks,
        parent: u32,
        stop_at_consensus: Option<ConsensusParams>,
    ) -> Stepper {
        let n = spec.agents;
        let nodes = spec.world.truth.len();
        Stepper {
            consensus_stop: stop_at_consensus
                .filter(|_| !spec.realtime())
                .map(|p| ConsensusStop::new(n, nodes, p)),
            core,
            links,
            parent,
            n,
            hello: vec![HelloGate::default(); n],
            control: None,
            records: VecDeque::new(),
            pipeline: pipeline_depth(),
            unwoken: vec![0; n],
            late_telemetry: vec![None; n],
            contacted_now: vec![false; n],
            finals: vec![None; n],
            released: vec![false; n],
            tables: vec![TableAssembly::default(); n],
            final_telemetry: vec![None; n],
            census: vec![(0, TableAssembly::default()); n],
            acked: 0,
            stop: None,
            finish: false,
            frames_dropped: 0,
            envelopes_undecodable: 0,
            late_replies: 0,
            wakeups: 0,
            buf: Vec::new(),
            shared: None,
            started_ns: monotonic_ns(),
            spec,
        }
    }

    fn run_id(&self) -> u64 {
        self.spec.run_id
    }

    pub fn run<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        let mut outcome = self.run_inner(t);
        // The ledger is checked after a settle phase wherever `run` has one: at the step
        // limit, at consensus, and when every agent is down for good (then with nobody to
        // wait for), so that `launch --lockstep` writes what `run` writes.
        let settle = match self.stop {
            None | Some(StopReason::NoAgents) => true,
            Some(StopReason::Requested | StopReason::Consensus) => self.finish,
            Some(_) => false,
        } && !self.spec.realtime();
        if outcome.is_ok() && settle {
            outcome = self.settle(t);
        }
        // Records already complete still go out (e.g. after a stop request).
        let _ = self.emit_ready(t);
        let reason = self.stop.unwrap_or(StopReason::StepLimit);
        let last = self.core.world().now();
        self.shutdown(t, reason, last)?;
        outcome
    }

    fn run_inner<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        if !self.await_hellos(t)? {
            return Ok(());
        }
        let ready = ToCoordinator::Ready {
            agents: self.n as u16,
        };
        self.send_coordinator(t, &ready, true)?;
        self.start(t)?;
        match self.spec.clock {
            ClockMode::Lockstep { pace_hz, .. } => self.lockstep(t, pace_hz),
            // The same loop at the tick rate; a step's deadline is its tick. Direct realtime:
            // the agents' envelopes go on `gbp`, so the core's relay carries nothing, and
            // every agent the core has nothing for gets a `Tick`.
            ClockMode::Realtime { hz } | ClockMode::RealtimeRelayed { hz } => {
                self.lockstep(t, Some(hz))
            }
        }
    }

    /// Waits for every agent's hello, for as long as hellos keep coming (HELLO_TIMEOUT
    /// without a new one ends it: a thousand agents starting on two cores take minutes); false
    /// if stopped first.
    fn await_hellos<T: Transport>(&mut self, t: &mut T) -> Result<bool> {
        let quiet = HELLO_TIMEOUT + HELLO_PER_AGENT * self.n as u32;
        let mut deadline = Instant::now() + quiet;
        let mut said = 0;
        loop {
            self.drain(t)?;
            if self.stop.is_some() {
                return Ok(false);
            }
            if (0..self.n).all(|a| self.hello[a].is_open() || !self.core.exists(a)) {
                return Ok(true);
            }
            let now = Instant::now();
            let count = self.hello.iter().filter(|h| h.is_open()).count();
            if count > said {
                said = count;
                deadline = now + quiet;
            }
            anyhow::ensure!(
                now < deadline,
                "only {count} of {} agents said hello, none in the last {:?}",
                self.n,
                quiet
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

    /// Whether the world waits for agent `a`'s telemetry.
    fn awaited(&self, a: usize) -> bool {
        self.core.exists(a) && !self.core.is_paused(a)
    }

    fn step_timeout(&self) -> Duration {
        match self.spec.clock {
            ClockMode::Lockstep {
                step_timeout_ms, ..
            } => Duration::from_millis(step_timeout_ms),
            ClockMode::Realtime { hz } | ClockMode::RealtimeRelayed { hz } => {
                Duration::from_secs_f64(1.0 / hz)
            }
        }
    }

    /// Opens the record of the step the core is about to run.
    fn open_record(&mut self, step: u64, timeout: Duration) {
        self.contacted_now.fill(false);
        self.records.push_back(Record {
            step,
            telemetry: vec![None; self.n],
            deadline: Instant::now() + timeout,
            closed: None,
        });
    }

    /// Carries out every output the core has.
    fn pump<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        while let Some(output) = self.core.poll() {
            match output {
                Output::Agent(input) => self.send_input(t, input)?,
                Output::Control(c) => self.ask(t, c)?,
                Output::Step(event) if event.settle => {}
                Output::Step(event) => {
                    if let Some(r) = self.records.iter_mut().find(|r| r.step == event.step) {
                        r.closed = Some(event);
                    }
                }
            }
        }
        Ok(())
    }

    /// One `Step` frame to one agent.
    fn send_input<T: Transport>(&mut self, t: &mut T, input: AgentInput) -> Result<()> {
        let a = input.agent;
        self.contacted_now[a] = true;
        let own: Vec<Vec<u8>>;
        let bytes: &[Vec<u8>] = match &input.batch {
            Batch::Shared(all) => {
                let fresh = self
                    .shared
                    .as_ref()
                    .is_none_or(|c| !Arc::ptr_eq(&c.batch, all));
                if fresh {
                    self.shared = Some(SharedCache {
                        batch: all.clone(),
                        bytes: all.iter().filter_map(|e| encode(e).ok()).collect(),
                    });
                }
                self.shared.as_ref().map_or(&[], |c| c.bytes.as_slice())
            }
            Batch::Own(envs) => {
                own = envs.iter().filter_map(|e| encode(e).ok()).collect();
                &own
            }
        };
        let batch = bytes.iter().map(|b| Bytes(b)).collect();
        let frame = if input.settle {
            ToAgent::Settle {
                step: input.step,
                census: input.census,
                batch,
            }
        } else {
            ToAgent::Step {
                step: input.step,
                visit: input.visit,
                batch,
            }
        };
        encode_frame(self.spec.run_id, &frame, &mut self.buf)?;
        let wake = input.visit.is_some() || input.settle || self.pipeline == 0 || {
            self.unwoken[a] += 1;
            self.unwoken[a] >= WAKE_BATCH
        };
        if wake {
            self.unwoken[a] = 0;
        }
        t.send(self.links.down[a], &self.buf, wake)
            .with_context(|| format!("sending step {} to agent {a}", input.step))
    }

    /// Wakes every agent that has frames it was not woken for (before the world blocks).
    fn wake_laggards<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        for a in 0..self.n {
            if self.unwoken[a] > 0 {
                self.unwoken[a] = 0;
                if self.core.exists(a) {
                    t.wake(self.links.down[a])
                        .with_context(|| format!("waking agent {a}"))?;
                }
            }
        }
        Ok(())
    }

    /// Step 0: every robot stands on its start node; every agent starts (lockstep barrier in
    /// both clock modes, so every robot has a first target).
    fn start<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        let timeout = self.step_timeout().max(Duration::from_secs(5));
        self.open_record(0, timeout);
        let starts = self.spec.world.start_nodes.clone();
        self.core.start(monotonic_ns(), &starts);
        self.until_closed(t)?;
        self.flush(t)
    }

    /// Drives the core until the open step closed (or a stop request).
    fn until_closed<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        loop {
            self.pump(t)?;
            self.drain(t)?;
            let now = monotonic_ns();
            self.check_control_deadline(now);
            self.core.handle_timeout(now);
            self.pump(t)?;
            self.emit_ready(t)?;
            if self.core.is_closed() || self.stop.is_some() {
                return Ok(());
            }
            let until = [self.core.poll_timeout(), self.control_deadline()]
                .into_iter()
                .flatten()
                .min()
                .unwrap_or(now + POLL.as_nanos() as u64);
            self.wake_laggards(t)?;
            let pause = Duration::from_nanos(until.saturating_sub(now));
            self.wait(t, pause.clamp(Duration::from_micros(50), POLL))?;
        }
    }

    /// Waits while more than `depth` records are unsent.
    fn drain_records<T: Transport>(&mut self, t: &mut T, depth: usize) -> Result<()> {
        loop {
            self.drain(t)?;
            self.pump(t)?;
            self.emit_ready(t)?;
            if self.records.len() <= depth || self.stop.is_some() {
                return Ok(());
            }
            let now = Instant::now();
            let next = self
                .records
                .iter()
                .map(|r| r.deadline)
                .min()
                .unwrap_or(now + POLL);
            self.wake_laggards(t)?;
            let pause = next.saturating_duration_since(now);
            self.wait(t, pause.clamp(Duration::from_micros(50), POLL))?;
        }
    }

    /// Sends every record (waiting for their telemetry or deadlines).
    fn flush<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        self.drain_records(t, 0)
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

    /// After the patrol: the step a stop request cut short is finished, the patrol's records
    /// go out, then the core's settle phase runs (no records) until it is done or a signal
    /// comes.
    fn settle<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        let reason = self.stop.take();
        if !self.core.is_closed() {
            self.until_closed(t)?;
        }
        if self.stop.is_none() && self.core.is_closed() {
            self.flush(t)?;
            self.core.begin_settle(monotonic_ns());
            loop {
                self.until_closed(t)?;
                if self.core.settle_done() || self.stop.is_some() || !self.core.is_closed() {
                    break;
                }
                self.core.advance(monotonic_ns());
            }
        }
        self.stop = self.stop.or(reason);
        Ok(())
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
            if self.core.all_dead_for_good() {
                self.stop = Some(StopReason::NoAgents);
                return Ok(());
            }
            if self.stopped_at_consensus(t)? {
                return Ok(());
            }
            self.open_record(step, timeout);
            self.core.advance(monotonic_ns());
            self.tick_the_rest(t, step)?;
            self.until_closed(t)?;
            if self.stop.is_some() {
                return Ok(());
            }
            self.drain_records(t, self.pipeline)?;
        }
        self.flush(t)
    }

    /// Direct realtime: every live agent the core sent nothing this step gets a `Tick` (its
    /// clock, and the moment it reports estimates changed by peer messages).
    fn tick_the_rest<T: Transport>(&mut self, t: &mut T, step: u64) -> Result<()> {
        if !self.spec.realtime() {
            return Ok(());
        }
        self.pump(t)?;
        encode_frame(self.spec.run_id, &ToAgent::Tick { step }, &mut self.buf)?;
        for a in 0..self.n {
            if self.core.is_alive(a) && !self.contacted_now[a] {
                t.send(self.links.down[a], &self.buf, true)
                    .with_context(|| format!("sending tick {step} to agent {a}"))?;
            }
        }
        Ok(())
    }

    /// Before opening a step: when the last one may have reached consensus, waits for every
    /// record and stops the patrol (then settles) if it did. See `consensus.rs`.
    fn stopped_at_consensus<T: Transport>(&mut self, t: &mut T) -> Result<bool> {
        let Some(c) = &mut self.consensus_stop else {
            return Ok(false);
        };
        // The last step's record may be out already (and have reached consensus).
        if c.reached().is_none() {
            c.read_ledger(self.core.world().ledger());
            if !c.possible() {
                return Ok(false);
            }
            c.waits += 1;
            self.drain_records(t, 0)?;
            let reached = self.consensus_stop.as_ref().and_then(|c| c.reached());
            if reached.is_none() {
                return Ok(false);
            }
        }
        self.finish = true;
        self.stop.get_or_insert(StopReason::Consensus);
        Ok(true)
    }
}
