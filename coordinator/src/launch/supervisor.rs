//! Launch phase 2, supervise: the coordinator's side of the protocol while the swarm runs.
//!
//! It only listens and reacts: the world's step records go to the [`Collector`], the process
//! faults the world asks for are carried out ([`faults::carry_out`]), children are watched
//! (`try_wait`) every poll (an agent that dies is reported to the world, which stops waiting
//! for it, and its dead iceoryx2 node is cleaned at once), consensus asks the world to finish
//! and SIGINT/SIGTERM to stop. It ends when the world said `Done`, failed or died, when the
//! start timed out, or when a stop's grace ran out; then the children are stopped.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use swarmrank_protocol::frames::{
    ControlRequest, FINAL_WAIT_PER_AGENT, ProcessStats, StopReason, Telemetry, ToCoordinator,
    ToWorld, WorldSummary, decode_frame, encode_frame,
};
use swarmrank_protocol::launch_spec::ClockMode;
use swarmrank_protocol::table_chunks::TableAssembly;
use swarmrank_protocol::transport::iox::IoxTransport;
use swarmrank_protocol::transport::{LinkId, Received, Transport, Wake, supervise};

use super::children::{Children, Role, describe};
use super::collector::{Collector, Finish};
use super::faults::{self, AgentCommand, ProcessFault};
use super::prepare::{ChildArgs, Prepared};
use super::progress::Progress;
use super::report::LaunchStop;
use super::watchdog::Watchdog;
use crate::run::TraceSink;

/// How long the coordinator blocks in one wait (children are checked between waits).
const POLL: Duration = Duration::from_millis(20);
/// Ack every this many records (flow control for the world).
const ACK_EVERY: u64 = 16;
/// After a stop request: how long the world gets to stop the agents and say `Done`.
const STOP_GRACE: Duration = Duration::from_millis(500);
/// After a finish request (consensus): how long the world gets to settle and say `Done`.
const FINISH_GRACE: Duration = Duration::from_secs(30);
/// After `Done`: how long the children get to exit before SIGTERM, then SIGKILL.
const EXIT_GRACE: Duration = Duration::from_millis(200);
/// Start-up: every agent must have said hello by then, plus [`READY_PER_AGENT`] each (1 024
/// processes starting on two cores take over a minute; the world's own wait for hellos
/// follows their progress).
const READY_TIMEOUT: Duration = Duration::from_secs(60);
const READY_PER_AGENT: Duration = Duration::from_millis(150);

/// What supervision saw, for the report.
pub struct Supervisor {
    run_id: u64,
    control_link: LinkId,
    buf: Vec<u8>,
    pub ready: bool,
    /// When every process was ready (stepping started).
    pub ready_at: Option<Instant>,
    pub done: Option<WorldSummary>,
    pub finals: Vec<Option<ProcessStats>>,
    /// Each agent's table counts at the end, settled with what was travelling to it.
    pub tables: Vec<Option<Vec<u32>>>,
    /// Each agent's telemetry as the run left it (after the settle phase).
    pub final_telemetry: Vec<Option<Telemetry>>,
    /// The tables' chunks as they come.
    chunks: Vec<TableAssembly>,
    /// Per agent: the last step processed before its unplanned death was noticed.
    pub died: Vec<Option<u64>>,
    /// Process faults the world asked for, not carried out yet.
    commands: Vec<AgentCommand>,
    pub process_faults: Vec<Vec<ProcessFault>>,
    stop_sent: bool,
    pub stop_reason: Option<LaunchStop>,
    pub world_failed: Option<String>,
    processed: u64,
    pub frames_dropped: u64,
    pub wakeups: u64,
    spawned: Instant,
    stop_deadline: Option<Instant>,
    watchdog: Watchdog,
}

/// Runs the swarm of `p` to its end, feeding `collector` and `trace`; the children are
/// stopped when it returns.
pub fn supervise(
    p: &mut Prepared,
    progress: &Progress,
    collector: &mut Collector,
    trace: &mut dyn TraceSink,
) -> Result<Supervisor> {
    let n = p.run.config.agents;
    let mut s = Supervisor::new(p.run.run_id, p.control_link, n, &p.clock);
    let ep =
        p.ep.as_ref()
            .context("the coordinator's endpoint is gone")?;
    let mut t = ep.transport()?;
    let mut last_draw = Instant::now();
    loop {
        s.wait(&mut t)?;
        s.drain(&mut t, collector, trace)?;
        let child = (&mut p.kids, p.agent_bin.as_path(), &p.args);
        s.carry_out_commands(&mut t, child, collector)?;
        if s.ready && s.ready_at.is_none() {
            s.ready_at = Some(Instant::now());
        }
        s.follow_collector(&mut t, collector)?;
        s.watch_children(&mut t, &mut p.kids, collector, trace)?;
        s.watch_world(&p.kids);
        if s.over(&p.kids) {
            break;
        }
        if last_draw.elapsed() > Duration::from_millis(200) {
            progress.draw(collector, s.died.iter().flatten().count());
            last_draw = Instant::now();
        }
    }
    progress.finish(collector);
    match s.done.as_ref().map(|d| d.reason) {
        Some(StopReason::Consensus) => {
            s.stop_reason.get_or_insert(LaunchStop::Consensus);
        }
        Some(StopReason::NoAgents) => {
            s.stop_reason.get_or_insert(LaunchStop::AllAgentsDead);
        }
        // The world's `Done` can overtake the last step records when the coordinator lags
        // (a recording's writer slows it): the collector then sees the step limit only in the
        // drains below, after the loop, and without this the stop would read `unknown`.
        Some(StopReason::StepLimit) => {
            s.stop_reason.get_or_insert(LaunchStop::StepLimit);
        }
        _ => {}
    }
    // Whatever is still in the report buffer (records, finals, done) is taken in.
    s.drain(&mut t, collector, trace)?;
    p.kids.stop_all(EXIT_GRACE);
    s.drain(&mut t, collector, trace)?;
    s.note_world_error_after_done(&p.kids);
    Ok(s)
}

impl Supervisor {
    fn new(run_id: u64, control_link: LinkId, n: usize, clock: &ClockMode) -> Supervisor {
        Supervisor {
            run_id,
            control_link,
            buf: Vec::new(),
            ready: false,
            ready_at: None,
            done: None,
            finals: vec![None; n],
            tables: vec![None; n],
            final_telemetry: vec![None; n],
            chunks: vec![TableAssembly::default(); n],
            died: vec![None; n],
            commands: Vec::new(),
            process_faults: vec![Vec::new(); n],
            stop_sent: false,
            stop_reason: None,
            world_failed: None,
            processed: 0,
            frames_dropped: 0,
            wakeups: 0,
            spawned: Instant::now(),
            stop_deadline: None,
            watchdog: Watchdog::new(clock),
        }
    }

    /// One wait for activity; a signal (to us or seen by the transport) asks the world to
    /// stop.
    fn wait<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        match t.wait(POLL)? {
            Wake::Stop => self.interrupt(t)?,
            Wake::Activity => self.wakeups += 1,
            Wake::Timeout => {}
        }
        if supervise::stop_requested() {
            self.interrupt(t)?;
        }
        Ok(())
    }

    fn interrupt<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        if !self.stop_sent {
            self.stop_reason.get_or_insert(LaunchStop::Interrupted);
            self.request_stop(t)?;
        }
        Ok(())
    }

    /// Carries out the process faults the world asked for and tells it how each went.
    fn carry_out_commands(
        &mut self,
        t: &mut IoxTransport<'_>,
        (kids, agent_bin, child_args): (&mut Children, &Path, &ChildArgs),
        collector: &mut Collector,
    ) -> Result<()> {
        for cmd in std::mem::take(&mut self.commands) {
            let args = |a: usize| child_args.agent(a);
            let ok = faults::carry_out(&cmd, kids, agent_bin, &args, collector);
            if cmd.request == ControlRequest::Kill {
                // The killed node's resources go at once (the services are lossy, but its
                // slots must be free for a restart).
                let _ = t.node().try_cleanup_dead_nodes();
            }
            if let Some(list) = self.process_faults.get_mut(usize::from(cmd.agent)) {
                list.push(ProcessFault {
                    step: cmd.step,
                    request: cmd.request,
                    ok,
                });
            }
            let done = ToWorld::ControlDone {
                step: cmd.step,
                agent: cmd.agent,
                request: cmd.request,
                ok,
            };
            self.send_control(t, &done)?;
        }
        Ok(())
    }

    /// Consensus asks the world to finish (settle, then `Done`); at the step limit the world
    /// stops by itself.
    fn follow_collector<T: Transport>(&mut self, t: &mut T, collector: &Collector) -> Result<()> {
        let Some(f) = collector.finished() else {
            return Ok(());
        };
        if self.stop_sent {
            return Ok(());
        }
        if let Finish::Consensus(_) = f {
            self.stop_reason.get_or_insert(LaunchStop::Consensus);
            self.request_finish(t)
        } else {
            self.stop_reason.get_or_insert(LaunchStop::StepLimit);
            self.stop_sent = true;
            Ok(())
        }
    }

    /// Children that exited: an agent's unplanned death is reported to the world and leaves
    /// it out of the metrics; the world's ends the run.
    fn watch_children(
        &mut self,
        t: &mut IoxTransport<'_>,
        kids: &mut Children,
        collector: &mut Collector,
        trace: &mut dyn TraceSink,
    ) -> Result<()> {
        for role in kids.poll(self.done.is_some() || self.stop_sent) {
            match role {
                Role::Agent(a) => {
                    // A clean exit is an agent the world told to stop (the end of the run
                    // can reach an agent before its last record reaches us): not a death.
                    let clean = kids
                        .get(role)
                        .and_then(|p| p.status)
                        .is_some_and(|s| s.success());
                    if self.done.is_none() && !clean {
                        let a = usize::from(a);
                        self.died[a] = collector.last_step().or(Some(0));
                        collector.mark_dead(a);
                        self.send_control(t, &ToWorld::AgentDead { agent: a as u16 })?;
                        // Clean the dead node now: the services are lossy, but its slots and
                        // shared memory should not linger.
                        let _ = t.node().try_cleanup_dead_nodes();
                    }
                }
                Role::World => {
                    // It may have said `Done` and exited since the last drain: what it sent
                    // before exiting is still readable.
                    if self.done.is_none() {
                        self.drain(t, collector, trace)?;
                    }
                    if self.done.is_none() {
                        let status = kids.get(Role::World).and_then(|p| p.status);
                        self.world_failed = Some(describe(status));
                        // Killed by a signal: it died; an error exit: it failed.
                        let died = status.is_some_and(|s| s.code().is_none());
                        self.stop_reason.get_or_insert(if died {
                            LaunchStop::WorldDied
                        } else {
                            LaunchStop::WorldFailed
                        });
                    }
                }
            }
        }
        Ok(())
    }

    /// A world that said `Done` and then exited with an error code failed: it hit an error
    /// mid-run (e.g. a send that ran out of file descriptors), forwarded the final accounts it
    /// had and stopped. Its `Done` names the stop it had reached, not the failure. (A world
    /// ended by a signal after `Done` was only slow to exit.)
    fn note_world_error_after_done(&mut self, kids: &Children) {
        if self.done.is_none() || self.world_failed.is_some() {
            return;
        }
        let status = kids.get(Role::World).and_then(|p| p.status);
        if status.is_some_and(|s| s.code().is_some_and(|c| c != 0)) {
            self.world_failed = Some(describe(status));
            self.stop_reason = Some(LaunchStop::WorldFailed);
        }
    }

    /// A world that stopped answering (see [`super::watchdog`]) ends the run as failed.
    fn watch_world(&mut self, kids: &Children) {
        if self.done.is_some() || self.world_failed.is_some() {
            return;
        }
        let Some(pid) = kids
            .get(Role::World)
            .filter(|p| p.status.is_none())
            .map(|p| p.pid)
        else {
            return;
        };
        let listening = self.ready && !self.stop_sent;
        if let Some(why) = self.watchdog.check(pid, listening) {
            self.world_failed = Some(why);
            self.stop_reason.get_or_insert(LaunchStop::WorldFailed);
            // Hung: it gets no grace (a stopped process would only wake to a SIGCONT).
            supervise::signal(pid, libc::SIGKILL);
        }
    }

    /// Whether supervision is over.
    fn over(&mut self, kids: &Children) -> bool {
        if self.world_failed.is_some() || self.done.is_some() {
            return true;
        }
        let ready_by = READY_TIMEOUT + READY_PER_AGENT * self.finals.len() as u32;
        if !self.ready && self.spawned.elapsed() > ready_by {
            self.stop_reason.get_or_insert(LaunchStop::StartTimeout);
            return true;
        }
        if self.stop_sent && self.stop_reason != Some(LaunchStop::StepLimit) {
            // A finishing world settles first (bounded by `settle_max_steps` and the step
            // timeout); an interrupted one only stops.
            let grace = if self.stop_reason == Some(LaunchStop::Consensus) {
                FINISH_GRACE
            } else {
                STOP_GRACE + FINAL_WAIT_PER_AGENT * self.finals.len() as u32
            };
            let d = *self
                .stop_deadline
                .get_or_insert_with(|| Instant::now() + grace);
            let over = Instant::now() > d;
            if over && self.world_failed.is_none() {
                // A world stopped from outside cannot answer the stop: say so (it is
                // continued and stopped with the rest), rather than report a clean stop.
                let pid = kids.get(Role::World).filter(|p| p.status.is_none());
                if let Some(p) = pid.filter(|p| Watchdog::stopped(p.pid)) {
                    supervise::signal(p.pid, libc::SIGKILL);
                    self.stop_reason = Some(LaunchStop::WorldFailed);
                    self.world_failed = Some(format!(
                        "was stopped from outside (state T, e.g. kill -STOP) and did not \
                         answer the stop request within {:.1} s",
                        grace.as_secs_f64()
                    ));
                }
            }
            return over;
        }
        false
    }

    /// The world's exit status when it failed before the swarm was ready (nothing ran): it
    /// died or failed, or it said `Done` and then exited with an error (its wait for every
    /// agent's hello ran out). Asked once the children are reaped.
    pub fn start_failure(&self, kids: &Children) -> Option<String> {
        if self.ready {
            return None;
        }
        let status = kids.get(Role::World).and_then(|p| p.status);
        match (&self.world_failed, status) {
            (Some(f), _) => Some(f.clone()),
            (None, Some(s)) if !s.success() => Some(describe(Some(s))),
            _ => None,
        }
    }

    fn send_control<T: Transport>(&mut self, t: &mut T, msg: &ToWorld) -> Result<()> {
        encode_frame(self.run_id, msg, &mut self.buf)?;
        t.send(self.control_link, &self.buf, true)
            .context("sending to the world")
    }

    fn request_stop<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        self.stop_sent = true;
        self.send_control(t, &ToWorld::Stop)
    }

    /// Consensus: the world stops patrolling, settles, then says `Done`.
    fn request_finish<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        self.stop_sent = true;
        self.send_control(t, &ToWorld::Finish)
    }

    fn drain<T: Transport>(
        &mut self,
        t: &mut T,
        collector: &mut Collector,
        trace: &mut dyn TraceSink,
    ) -> Result<()> {
        let mut frames: Vec<Vec<u8>> = Vec::new();
        t.receive(&mut |r: Received<'_>| frames.push(r.bytes.to_vec()))
            .context("receiving reports")?;
        let mut ack = None;
        for bytes in &frames {
            match decode_frame::<ToCoordinator<'_>>(bytes, self.run_id) {
                Ok(ToCoordinator::Ready { .. }) => self.ready = true,
                Ok(ToCoordinator::Step(rec)) => {
                    collector.on_record(&rec, trace)?;
                    self.processed += 1;
                    if self.processed.is_multiple_of(ACK_EVERY) && self.done.is_none() {
                        // At once, not after the batch: a batch paced by the live view takes
                        // seconds, and the world times a process fault from our progress.
                        self.send_control(t, &ToWorld::Ack { step: rec.step })?;
                        self.watchdog.heard();
                    }
                    ack = Some(rec.step);
                }
                Ok(ToCoordinator::Final { agent, stats }) => {
                    if let Some(f) = self.finals.get_mut(usize::from(agent)) {
                        *f = Some(stats);
                    }
                }
                Ok(ToCoordinator::Done(summary)) => self.done = Some(*summary),
                Ok(ToCoordinator::FinalTelemetry { agent, telemetry }) => {
                    match (
                        self.final_telemetry.get_mut(usize::from(agent)),
                        Telemetry::decode(telemetry.0),
                    ) {
                        (Some(slot), Ok(t)) => *slot = Some(t),
                        _ => self.frames_dropped += 1,
                    }
                }
                Ok(ToCoordinator::Table {
                    agent,
                    offset,
                    total,
                    counts,
                }) => {
                    let a = usize::from(agent);
                    if let Some(t) = self.chunks.get_mut(a)
                        && t.add(offset, total, &counts)
                        && let Some(whole) = t.complete()
                    {
                        self.tables[a] = Some(whole.to_vec());
                    }
                }
                Ok(ToCoordinator::Control {
                    step,
                    agent,
                    request,
                }) => self.commands.push(AgentCommand {
                    step,
                    agent,
                    request,
                }),
                Err(_) => self.frames_dropped += 1,
            }
        }
        // Ack what was processed (the last record of the batch, so the world never waits on a
        // partially drained buffer).
        if let Some(step) = ack.or_else(|| {
            (!frames.is_empty())
                .then_some(collector.last_step())
                .flatten()
        }) && self.done.is_none()
        {
            self.send_control(t, &ToWorld::Ack { step })?;
        }
        if !frames.is_empty() {
            // Heard, and everything it sent is acknowledged: its silence counts from now.
            self.watchdog.heard();
        }
        Ok(())
    }
}
