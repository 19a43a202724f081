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
//! ([`ToCoordinator::Control`](swarmrank_protocol::frames::ToCoordinator::Control)); the coordinator SIGKILLs (and cleans the dead node),
//! respawns with the same spec, prefix and state directory (the agent replays its journal),
//! SIGSTOPs or SIGCONTs, then answers
//! [`ToWorld::ControlDone`](swarmrank_protocol::frames::ToWorld::ControlDone). See [`faults`].

mod assemble;
pub mod children;
pub mod collector;
pub mod faults;
pub mod janitor;
mod prepare;
pub mod problems;
mod progress;
pub mod report;
mod supervisor;
pub mod watchdog;
pub mod world_plan;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use swarmrank_protocol::launch_spec::ClockMode;
use swarmrank_protocol::transport::iox::quiet_logs;
use swarmrank_protocol::transport::supervise as transport_supervise;

use crate::config::RunConfig;
use crate::exit::{Exit, RunEnded};
use crate::observe::{ObservedTrace, WatchOptions, finish_observers};
use crate::output::{CsvTrace, ResultDir};
use crate::run::RunReport;
use crate::run::setup::SetupSummary;
use assemble::{Assembly, Started};
use collector::Collector;
use progress::Progress;
use report::{LaunchInfo, LaunchStop};
use swarmrank_record::WriterPriority;

/// How a launch runs.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    pub clock: ClockMode,
    /// iceoryx2 prefix; `None`: a fresh `swarmrank_<pid>_<n>_`.
    pub prefix: Option<String>,
    /// Where `swarmrank-agent` and `swarmrank-world` are (see [`children::locate`]).
    pub bin_dir: Option<PathBuf>,
    /// Live progress on stderr (a bar on a terminal, plain lines otherwise).
    pub progress: bool,
    /// Steps the world may run ahead of the coordinator.
    pub report_window: u64,
    /// A recording, the live view.
    pub watch: WatchOptions,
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
            watch: WatchOptions::default(),
        }
    }
}

pub struct LaunchOutcome {
    pub setup: SetupSummary,
    pub report: RunReport,
    pub info: LaunchInfo,
}

/// Runs `cfg` as processes and writes every output file into `out`: prepare (spec, services,
/// children), supervise (until the world is done), assemble (report and files). The folder
/// appears whole at the end (see [`ResultDir`]), also for a run that was interrupted or whose
/// world failed (its run.json says so; the latter then returns the error).
pub fn launch(
    cfg: &RunConfig,
    opts: &LaunchOptions,
    out: &Path,
    picture: bool,
) -> Result<LaunchOutcome> {
    let started = Started {
        at: Instant::now(),
        cpu: transport_supervise::resource_usage(),
    };
    quiet_logs();
    opts.watch.check(out)?;
    let dir = ResultDir::begin(out)?;
    let outcome = launch_into(cfg, opts, &dir, picture, started)?;
    dir.commit()?;
    if let Some(f) = &outcome.info.world.failed {
        let how = if outcome.info.stop == LaunchStop::WorldDied {
            "died"
        } else {
            "failed"
        };
        return Err(RunEnded {
            exit: Exit::WorldFailed,
            summary: format!(
                "the world process {how} ({f}) at step {}; the agents were stopped and {} \
                 holds what was collected",
                outcome.report.steps_run,
                out.display()
            ),
        }
        .into());
    }
    Ok(outcome)
}

fn launch_into(
    cfg: &RunConfig,
    opts: &LaunchOptions,
    dir: &ResultDir,
    picture: bool,
    started: Started,
) -> Result<LaunchOutcome> {
    let out = dir.path();
    let mut prepared = prepare::prepare(cfg, opts, out)?;
    let mut csv = CsvTrace::create(out, cfg.agents)?;
    let mut observers = opts.watch.start(&prepared.run, WriterPriority::Low)?;
    let mut trace = ObservedTrace::new(&mut csv, &mut observers);
    let mut collector = Collector::new(&prepared.run);
    let progress = Progress::new(opts.progress, cfg.steps);
    let supervised = supervisor::supervise(&mut prepared, &progress, &mut collector, &mut trace)?;
    drop(trace);
    if let Some(status) = supervised.start_failure(&prepared.kids) {
        // Nothing ran: an error like any other failed start (exit 1, `--out` untouched), not
        // a run that ended with its world.
        janitor::release_prefix(
            &prepared.prefix,
            &mut prepared.ep,
            prepared.kids.all_reaped(),
        );
        let limit = transport_supervise::open_files_limit().map_or(String::new(), |l| {
            format!(
                " (the open-file limit is {l} and a swarm of {} agents holds many: if the \
                 error says it ran out, raise it with `ulimit -n`, e.g. `ulimit -n 65536`)",
                cfg.agents
            )
        });
        anyhow::bail!(
            "the world process failed while starting ({status}; its error is above): nothing \
             ran and {} was left as it was{limit}",
            dir.out().display()
        );
    }
    let assembly = Assembly {
        cfg,
        out,
        picture,
        clock: opts.clock,
        started,
        rosbridge: observers.finish_ros(),
    };
    let outcome = assembly.finish(prepared, supervised, collector, csv)?;
    finish_observers(&mut observers, out)?;
    Ok(outcome)
}
