//! `swarmrank launch`: the swarm as real processes.
//!
//! The coordinator resolves the configuration exactly as `swarmrank run` does, writes a launch
//! spec, creates every iceoryx2 service with QoS sized for the swarm, spawns `swarmrank-world`
//! and N `swarmrank-agent` processes, and then only listens: the world reports each step
//! (visits, positions, the telemetry of every agent that acted), the [`collector`] feeds the
//! same [`crate::run::MetricsTracker`] and trace writers as the in-process run, and the same
//! output files are written. In lockstep mode the outputs are byte-identical to `swarmrank run`
//! (except `runtime` and the `launch` section of run.json).
//!
//! Supervision: children are watched (`try_wait`) every poll; an agent that dies is reported
//! to the world (which stops waiting for it), its dead iceoryx2 node is cleaned at once, and it
//! is left out of the metrics from then on. SIGINT/SIGTERM stop the world and every agent
//! within a second, then the outputs are written from what was collected. A world that dies
//! ends the run: the agents are stopped, what was collected is written (`stop` =
//! `world-died`) and the launch fails.
//!
//! Faults: the world carries out the plan (it is the clock) and asks for the process faults
//! ([`ToCoordinator::Control`]); the coordinator SIGKILLs (and cleans the dead node),
//! respawns with the same spec, prefix and state directory (the agent replays its journal),
//! SIGSTOPs or SIGCONTs, then answers [`ToWorld::ControlDone`]. See [`faults`].

pub mod children;
pub mod collector;
pub mod faults;
pub mod janitor;
mod progress;
pub mod report;
pub mod world_plan;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use swarmrank_agent::transport::frames::{
    ControlRequest, ProcessStats, StopReason, ToCoordinator, ToWorld, WorldSummary, decode_frame,
    encode_frame,
};
use swarmrank_agent::transport::iox::{
    IoxEndpoint, SwarmQos, cleanup_dead_nodes, make_config, names, quiet_logs,
};
use swarmrank_agent::transport::memory::LinkRole;
use swarmrank_agent::transport::spec::{ClockMode, LaunchSpec, WorldSpec};
use swarmrank_agent::transport::{Received, Transport, Wake, supervise};

use crate::config::RunConfig;
use crate::output::{CsvTrace, RunFiles, Runtime};
use crate::run::setup::{ResolvedRun, SetupSummary};
use crate::run::tracking::consensus_params;
use crate::run::{RunReport, resolve};
use children::{Children, Role, describe, locate};
use collector::{Collector, Finish};
use faults::{AgentCommand, ProcessFault};
use progress::Progress;
use report::{AgentProcess, LaunchInfo, LaunchStop, WorldProcess};
use world_plan::WorldPlan;

/// How a launch runs.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    pub clock: ClockMode,
    /// iceoryx2 prefix; `None`: a fresh `swarmrank_<pid>_<n>_`.
    pub prefix: Option<String>,
    /// Where `swarmrank-agent` and `swarmrank-world` are (see [`children::locate`]).
    pub bin_dir: Option<PathBuf>,
    /// Live progress on stderr (only if it is a terminal).
    pub progress: bool,
    /// Steps the world may run ahead of the coordinator.
    pub report_window: u64,
}

impl Default for LaunchOptions {
    fn default() -> Self {
        LaunchOptions {
            clock: ClockMode::Lockstep {
                step_timeout_ms: 2000,
                pace_hz: None,
            },
            prefix: None,
            bin_dir: None,
            progress: true,
            report_window: 128,
        }
    }
}

pub struct LaunchOutcome {
    pub setup: SetupSummary,
    pub report: RunReport,
    pub info: LaunchInfo,
}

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
/// Start-up: every agent must have said hello by then.
const READY_TIMEOUT: Duration = Duration::from_secs(60);

fn spec_for(run: &ResolvedRun, clock: ClockMode, report_window: u64) -> LaunchSpec {
    let cfg = &run.config;
    LaunchSpec {
        run_id: run.run_id,
        map: cfg.map.clone(),
        agents: cfg.agents,
        steps: cfg.steps,
        trace_every: cfg.trace_every,
        clock,
        edge_cost_steps: run.world.edge_cost_steps(&run.bundle.graph),
        world: WorldSpec {
            cell_size_m: cfg.cell_size,
            seed: cfg.seed,
            sigma: run.sigma,
            field_alpha: cfg.field.alpha,
            field_beta: cfg.field.beta,
            field_centre: cfg.field.centre,
            start_nodes: run.start_nodes.clone(),
            truth: run.world.truth().to_vec(),
        },
        agent_params: run.agent_params.clone(),
        report_window,
    }
}

/// Removes the per-run directory (the spec) on every path out of [`launch`].
struct RunDir(PathBuf);

impl Drop for RunDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs `cfg` as processes and writes every output file into `out`.
pub fn launch(
    cfg: &RunConfig,
    opts: &LaunchOptions,
    out: &Path,
    picture: bool,
) -> Result<LaunchOutcome> {
    let started = Instant::now();
    let cpu_started = supervise::resource_usage();
    quiet_logs();
    let run = resolve(cfg)?;
    let setup = run.summary();
    let n = cfg.agents;
    let world_bin = locate("swarmrank-world", opts.bin_dir.as_deref())?;
    let agent_bin = locate("swarmrank-agent", opts.bin_dir.as_deref())?;
    let prefix = opts.prefix.clone().unwrap_or_else(janitor::fresh_prefix);
    let cleanup = janitor::clean_stale(&prefix).context("cleaning stale iceoryx2 resources")?;

    let run_dir = RunDir(std::env::temp_dir().join(format!("{prefix}run")));
    std::fs::create_dir_all(&run_dir.0)
        .with_context(|| format!("creating {}", run_dir.0.display()))?;
    let spec = spec_for(&run, opts.clock, opts.report_window);
    let spec_path = run_dir.0.join("launch.spec");
    std::fs::write(&spec_path, spec.to_bytes()?)
        .with_context(|| format!("writing {}", spec_path.display()))?;
    let plan = WorldPlan {
        comms: cfg.comms.clone(),
        faults: run.plan.clone(),
        settle_max_steps: cfg.settle_max_steps,
        stop_at_consensus: cfg
            .consensus
            .stop_at_consensus
            .then(|| consensus_params(&cfg.consensus)),
    };
    let plan_path = run_dir.0.join(world_plan::FILE_NAME);
    std::fs::write(
        &plan_path,
        plan.to_bytes(run.run_id).map_err(anyhow::Error::msg)?,
    )
    .with_context(|| format!("writing {}", plan_path.display()))?;

    // Create every service first, with the final QoS; children open them with the same values.
    let iox_cfg = make_config(&prefix)?;
    let qos = SwarmQos::for_swarm(
        n,
        run.bundle.graph.node_count(),
        opts.report_window as usize,
    );
    let mut ep = IoxEndpoint::new(&iox_cfg, "coordinator")?;
    for a in 0..n {
        ep.add_link(&names::down(a), LinkRole::Hold, &qos.down)?;
    }
    ep.add_link(names::UP, LinkRole::Hold, &qos.up)?;
    if spec.realtime() {
        ep.add_link(names::GBP, LinkRole::Hold, &qos.gbp)?;
    }
    ep.add_link(names::REPORT, LinkRole::Receive, &qos.report)?;
    let control_link = ep.add_link(names::CONTROL, LinkRole::Send, &qos.control)?;

    let mut kids = Children::default();
    let me = std::process::id().to_string();
    let common = |extra: &[String]| -> Vec<String> {
        let mut v = vec![
            "--spec".to_string(),
            spec_path.display().to_string(),
            "--prefix".to_string(),
            prefix.clone(),
            "--parent".to_string(),
            me.clone(),
        ];
        v.extend_from_slice(extra);
        v
    };
    // Agents that may be restarted journal their measurements (and replay them on restart).
    let state_dir = faults::needs_journal(&run.plan).then(|| out.join("state"));
    if let Some(d) = &state_dir {
        // A journal left by an earlier launch into the same folder belongs to another run:
        // a fresh run starts with empty journals (only a restart within the run replays).
        if d.exists() {
            std::fs::remove_dir_all(d).with_context(|| format!("clearing {}", d.display()))?;
        }
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    // `--id` last: tests find an agent's process by its command line's end.
    let agent_args = |a: usize| -> Vec<String> {
        let mut extra = Vec::new();
        if let Some(d) = &state_dir {
            extra.extend([
                "--state-dir".to_string(),
                d.display().to_string(),
                "--fsync".to_string(),
                faults::FSYNC_POLICY.to_string(),
            ]);
        }
        extra.extend(["--id".to_string(), a.to_string()]);
        common(&extra)
    };
    kids.spawn(Role::World, &world_bin, &common(&[]))?;
    for a in 0..n {
        kids.spawn(Role::Agent(a as u16), &agent_bin, &agent_args(a))?;
    }

    let mut trace = CsvTrace::create(out, n)?;
    let mut collector = Collector::new(&run);
    let progress = Progress::new(opts.progress, cfg.steps);
    let mut t = ep.transport()?;
    let mut state = Supervisor {
        run_id: run.run_id,
        control_link,
        buf: Vec::new(),
        ready: false,
        done: None,
        finals: vec![None; n],
        tables: vec![None; n],
        died: vec![None; n],
        commands: Vec::new(),
        process_faults: vec![Vec::new(); n],
        stop_sent: false,
        stop_reason: None,
        world_failed: None,
        processed: 0,
        frames_dropped: 0,
        wakeups: 0,
    };
    let mut stop_deadline: Option<Instant> = None;
    let spawn_time = Instant::now();
    let mut ready_at: Option<Instant> = None;
    let mut last_draw = Instant::now();
    loop {
        match t.wait(POLL)? {
            Wake::Stop => {
                if !state.stop_sent {
                    state.stop_reason.get_or_insert(LaunchStop::Interrupted);
                    state.request_stop(&mut t)?;
                }
            }
            Wake::Activity => state.wakeups += 1,
            Wake::Timeout => {}
        }
        if supervise::stop_requested() && !state.stop_sent {
            state.stop_reason.get_or_insert(LaunchStop::Interrupted);
            state.request_stop(&mut t)?;
        }
        state.drain(&mut t, &mut collector, &mut trace)?;
        for cmd in std::mem::take(&mut state.commands) {
            let ok = faults::carry_out(&cmd, &mut kids, &agent_bin, &agent_args, &mut collector);
            if cmd.request == ControlRequest::Kill {
                // The killed node's resources go at once (the services are lossy, but its
                // slots must be free for a restart).
                let _ = t.node().try_cleanup_dead_nodes();
            }
            let a = usize::from(cmd.agent);
            if let Some(list) = state.process_faults.get_mut(a) {
                list.push(ProcessFault {
                    step: cmd.step,
                    request: cmd.request,
                    ok,
                });
            }
            state.send_control(
                &mut t,
                &ToWorld::ControlDone {
                    step: cmd.step,
                    agent: cmd.agent,
                    request: cmd.request,
                    ok,
                },
            )?;
        }
        if state.ready && ready_at.is_none() {
            ready_at = Some(Instant::now());
        }
        if let Some(f) = collector.finished()
            && !state.stop_sent
        {
            if let Finish::Consensus(_) = f {
                state.stop_reason.get_or_insert(LaunchStop::Consensus);
                state.request_finish(&mut t)?;
            } else {
                state.stop_reason.get_or_insert(LaunchStop::StepLimit);
                state.stop_sent = true; // the world stops by itself at its step limit
            }
        }
        // Supervision.
        for role in kids.poll(state.done.is_some() || state.stop_sent) {
            match role {
                Role::Agent(a) => {
                    let a = usize::from(a);
                    // A clean exit is an agent the world told to stop (the end of the run
                    // can reach an agent before its last record reaches us): not a death.
                    let clean = kids
                        .get(Role::Agent(a as u16))
                        .and_then(|p| p.status)
                        .is_some_and(|s| s.success());
                    if state.done.is_none() && !clean {
                        state.died[a] = collector.last_step().or(Some(0));
                        collector.mark_dead(a);
                        state.send_control(&mut t, &ToWorld::AgentDead { agent: a as u16 })?;
                        // Clean the dead node now: the services are lossy, but its slots and
                        // shared memory should not linger.
                        let _ = t.node().try_cleanup_dead_nodes();
                    }
                }
                Role::World => {
                    // It may have said `Done` and exited since the last drain: what it sent
                    // before exiting is still readable.
                    if state.done.is_none() {
                        state.drain(&mut t, &mut collector, &mut trace)?;
                    }
                    if state.done.is_none() {
                        let status = kids.get(Role::World).and_then(|p| p.status);
                        state.world_failed = Some(describe(status));
                        // Killed by a signal: it died; an error exit: it failed.
                        let died = status.is_some_and(|s| s.code().is_none());
                        state.stop_reason.get_or_insert(if died {
                            LaunchStop::WorldDied
                        } else {
                            LaunchStop::WorldFailed
                        });
                    }
                }
            }
        }
        if state.world_failed.is_some() {
            break;
        }
        if state.done.is_some() {
            break;
        }
        if !state.ready && spawn_time.elapsed() > READY_TIMEOUT {
            state.stop_reason.get_or_insert(LaunchStop::StartTimeout);
            break;
        }
        if state.stop_sent && state.stop_reason != Some(LaunchStop::StepLimit) {
            // A finishing world settles first (bounded by `settle_max_steps` and the step
            // timeout); an interrupted one only stops.
            let grace = if state.stop_reason == Some(LaunchStop::Consensus) {
                FINISH_GRACE
            } else {
                STOP_GRACE
            };
            let d = *stop_deadline.get_or_insert_with(|| Instant::now() + grace);
            if Instant::now() > d {
                break;
            }
        }
        if last_draw.elapsed() > Duration::from_millis(200) {
            progress.draw(&collector);
            last_draw = Instant::now();
        }
    }
    progress.finish();
    if state.done.as_ref().map(|d| d.reason) == Some(StopReason::Consensus) {
        state.stop_reason.get_or_insert(LaunchStop::Consensus);
    }
    // Whatever is still in the report buffer (records, finals, done) is taken in.
    state.drain(&mut t, &mut collector, &mut trace)?;
    kids.stop_all(EXIT_GRACE);
    state.drain(&mut t, &mut collector, &mut trace)?;
    drop(t);
    let _ = cleanup_dead_nodes(&iox_cfg);
    drop(ep);
    let _ = cleanup_dead_nodes(&iox_cfg);
    let leftover: Vec<String> = supervise::shm_files(&prefix)
        .into_iter()
        .filter(|f| !supervise::is_management_file(f))
        .collect();

    let mut report = collector.report(&run);
    let alive_at_end: Vec<bool> = (0..n)
        .map(|a| state.died[a].is_none() && !collector.dead_now(a))
        .collect();
    report.ledger = state
        .done
        .as_ref()
        .and_then(|d| faults::ledger(d, &state.tables, &alive_at_end));
    if let Some(d) = &state.done {
        report.faults = faults::applied(&run.plan, &d.faults);
    }
    let paths = trace.finish()?;
    let wall = started.elapsed().as_secs_f64();
    let stepping_s = ready_at.map(|r| r.elapsed().as_secs_f64());
    let mut coordinator = supervise::resource_usage();
    coordinator.user_cpu_s -= cpu_started.user_cpu_s;
    coordinator.sys_cpu_s -= cpu_started.sys_cpu_s;
    coordinator.wall_s = wall;
    coordinator.wakeups = state.wakeups;
    coordinator.frames_dropped = state.frames_dropped;
    let info = LaunchInfo {
        clock: report::clock_name(&opts.clock),
        clock_mode: opts.clock,
        iox_prefix: prefix.clone(),
        stop: state.stop_reason.unwrap_or(LaunchStop::Unknown),
        wall_s: wall,
        steps_per_s: stepping_s
            .filter(|s| *s > 0.0)
            .map(|s| report.steps_run as f64 / s),
        world: WorldProcess {
            pid: kids.get(Role::World).map_or(0, |p| p.pid),
            exit: describe(kids.get(Role::World).and_then(|p| p.status)),
            failed: state.world_failed.clone(),
            summary: state.done.clone(),
        },
        agents: (0..n)
            .map(|a| {
                let p = kids.get(Role::Agent(a as u16));
                AgentProcess {
                    id: a as u16,
                    pid: p.map_or(0, |p| p.pid),
                    exit: describe(p.and_then(|p| p.status)),
                    earlier_pids: kids.earlier_pids(Role::Agent(a as u16)),
                    died_after_step: state.died[a],
                    faults: state.process_faults[a].clone(),
                    alive_at_end: alive_at_end[a],
                    stats: state.finals[a],
                    counters: collector.counters(a),
                }
            })
            .collect(),
        dead_agents: (0..n)
            .filter(|&a| state.died[a].is_some())
            .map(|a| a as u16)
            .collect(),
        coordinator,
        records_missing: collector.records_missing,
        telemetry_malformed: collector.telemetry_malformed,
        steps_with_missing_replies: collector.steps_with_missing_replies,
        cleanup,
        leftover_shm_files: leftover,
    };
    RunFiles {
        runtime: Runtime::MultiProcess,
        cfg,
        run: &run,
        setup: &setup,
        report: &report,
        extra: Some(&report::LaunchSection { launch: &info }),
        paths: &paths,
        picture,
    }
    .write(out)?;
    if let Some(f) = &state.world_failed {
        bail!(
            "the world process {} ({f}) at step {}; the agents were stopped and the outputs \
             hold what was collected",
            if state.stop_reason == Some(LaunchStop::WorldDied) {
                "died"
            } else {
                "failed"
            },
            collector.last_step().unwrap_or(0)
        );
    }
    Ok(LaunchOutcome {
        setup,
        report,
        info,
    })
}

/// The coordinator's side of the protocol.
struct Supervisor {
    run_id: u64,
    control_link: swarmrank_agent::transport::LinkId,
    buf: Vec<u8>,
    ready: bool,
    done: Option<WorldSummary>,
    finals: Vec<Option<ProcessStats>>,
    /// Each agent's table counts at the end, settled with what was travelling to it.
    tables: Vec<Option<Vec<u32>>>,
    died: Vec<Option<u64>>,
    /// Process faults the world asked for, not carried out yet.
    commands: Vec<AgentCommand>,
    process_faults: Vec<Vec<ProcessFault>>,
    stop_sent: bool,
    stop_reason: Option<LaunchStop>,
    world_failed: Option<String>,
    processed: u64,
    frames_dropped: u64,
    wakeups: u64,
}

impl Supervisor {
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
        trace: &mut CsvTrace,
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
                    if self.processed.is_multiple_of(ACK_EVERY) {
                        ack = Some(rec.step);
                    }
                }
                Ok(ToCoordinator::Final { agent, stats }) => {
                    if let Some(f) = self.finals.get_mut(usize::from(agent)) {
                        *f = Some(stats);
                    }
                }
                Ok(ToCoordinator::Done(summary)) => self.done = Some(summary),
                Ok(ToCoordinator::Table { agent, counts }) => {
                    if let Some(t) = self.tables.get_mut(usize::from(agent)) {
                        *t = Some(counts);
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
        Ok(())
    }
}
