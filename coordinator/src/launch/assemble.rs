//! Launch phase 3, assemble: release the run's iceoryx2 resources, build the report from
//! what the collector and the supervisor saw (the same [`RunReport`] as `swarmrank run`, with
//! the ledger check and the applied faults from the world's account) plus the `launch`
//! section, and write the result files with the one writer both runtimes use.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use swarmrank_protocol::frames::{ProcessStats, Telemetry};
use swarmrank_protocol::launch_spec::ClockMode;
use swarmrank_protocol::transport::supervise;

use super::LaunchOutcome;
use super::children::{Role, describe};
use super::collector::Collector;
use super::faults;
use super::janitor;
use super::prepare::Prepared;
use super::problems::problems;
use super::report::{self, AgentProcess, LaunchInfo, LaunchSection, LaunchStop, WorldProcess};
use super::supervisor::Supervisor;
use crate::config::RunConfig;
use crate::observe::RosSummary;
use crate::output::{CsvTrace, RunFiles, Runtime};
use crate::run::RunReport;

/// When the launch started, for its wall time and the coordinator's own CPU.
pub struct Started {
    pub at: Instant,
    pub cpu: ProcessStats,
}

/// What the run's files are written from.
pub struct Assembly<'a> {
    pub cfg: &'a RunConfig,
    pub out: &'a Path,
    pub picture: bool,
    pub clock: ClockMode,
    pub started: Started,
    /// What `--rosbridge` published (run.json's `rosbridge` section).
    pub rosbridge: Option<RosSummary>,
}

impl Assembly<'_> {
    pub fn finish(
        self,
        mut p: Prepared,
        s: Supervisor,
        collector: Collector,
        trace: CsvTrace,
    ) -> Result<LaunchOutcome> {
        let leftover = janitor::release_prefix(&p.prefix, &mut p.ep, p.kids.all_reaped());
        let mut report = collector.report(&p.run);
        let n = self.cfg.agents;
        // An agent that died outside the plan and was restarted by it counts again (the
        // collector revived it); one that stayed dead does not.
        let alive_at_end: Vec<bool> = (0..n).map(|a| !collector.dead_now(a)).collect();
        // Without a ledger (a table missing, the world dead) the visits.csv rows still count
        // what was handed out.
        let mut handed = collector.visits_handed;
        if let Some(d) = &s.done {
            let holders = crate::run::swarm::ledger_holders(&p.run);
            let ledger = faults::ledger(d, &s.tables, &alive_at_end, &holders);
            if let Some(l) = &ledger {
                handed = l.measurements_taken;
            }
            report.set_ledger(ledger, handed);
            let finals: Vec<(usize, Telemetry)> = (0..n)
                .filter(|&a| alive_at_end[a])
                .filter_map(|a| Some((a, s.final_telemetry[a].clone()?)))
                .collect();
            report.fusion_after_settle = Some(collector.after_settle(&p.run, &finals));
            report.faults = faults::applied(&p.run.plan, &d.faults);
        } else {
            // The world died before its account: its records still told what it carried out.
            report.faults = faults::applied(&p.run.plan, collector.faults());
            report.set_ledger(None, handed);
        }
        let paths = trace.finish()?;
        let mut info = self.info(&p, &s, &collector, &report, &alive_at_end, leftover);
        info.problems = problems(&info, &report);
        RunFiles {
            runtime: Runtime::MultiProcess,
            cfg: self.cfg,
            run: &p.run,
            setup: &p.setup,
            report: &report,
            extra: Some(&LaunchSection {
                launch: &info,
                rosbridge: self.rosbridge.as_ref(),
            }),
            paths: &paths,
            picture: self.picture,
        }
        .write(self.out)?;
        Ok(LaunchOutcome {
            setup: p.setup,
            report,
            info,
        })
    }

    fn info(
        &self,
        p: &Prepared,
        s: &Supervisor,
        collector: &Collector,
        report: &RunReport,
        alive_at_end: &[bool],
        leftover_shm_files: Vec<String>,
    ) -> LaunchInfo {
        let wall = self.started.at.elapsed().as_secs_f64();
        let stepping_s = s.ready_at.map(|r| r.elapsed().as_secs_f64());
        let mut coordinator = supervise::resource_usage();
        coordinator.user_cpu_s -= self.started.cpu.user_cpu_s;
        coordinator.sys_cpu_s -= self.started.cpu.sys_cpu_s;
        coordinator.wall_s = wall;
        coordinator.wakeups = s.wakeups;
        coordinator.frames_dropped = s.frames_dropped;
        let clock = self.clock;
        let n = self.cfg.agents;
        LaunchInfo {
            clock: report::clock_name(&clock),
            clock_mode: clock,
            iox_prefix: p.prefix.clone(),
            stop: s.stop_reason.unwrap_or(LaunchStop::Unknown),
            problems: Vec::new(),
            wall_s: wall,
            startup_s: stepping_s.map(|s| (wall - s).max(0.0)),
            steps_per_s: stepping_s
                .filter(|s| *s > 0.0)
                .map(|s| report.steps_run as f64 / s),
            world: WorldProcess {
                pid: p.kids.get(Role::World).map_or(0, |c| c.pid),
                exit: describe(p.kids.get(Role::World).and_then(|c| c.status)),
                failed: s.world_failed.clone(),
                summary: s.done.clone(),
            },
            agents: (0..n)
                .map(|a| agent_process(p, s, collector, alive_at_end, a))
                .collect(),
            dead_agents: (0..n)
                .filter(|&a| s.died[a].is_some())
                .map(|a| a as u16)
                .collect(),
            coordinator,
            records_missing: collector.records_missing,
            telemetry_malformed: collector.telemetry_malformed,
            steps_with_missing_replies: collector.steps_with_missing_replies,
            cleanup: p.cleanup.clone(),
            leftover_shm_files,
        }
    }
}

fn agent_process(
    p: &Prepared,
    s: &Supervisor,
    collector: &Collector,
    alive_at_end: &[bool],
    a: usize,
) -> AgentProcess {
    let role = Role::Agent(a as u16);
    let c = p.kids.get(role);
    AgentProcess {
        id: a as u16,
        pid: c.map_or(0, |c| c.pid),
        exit: describe(c.and_then(|c| c.status)),
        earlier_pids: p.kids.earlier_pids(role),
        died_after_step: s.died[a],
        faults: s.process_faults[a].clone(),
        alive_at_end: alive_at_end[a],
        stats: s.finals[a],
        counters: collector.counters(a),
    }
}
