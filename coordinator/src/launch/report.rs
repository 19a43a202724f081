//! The `launch` section of a multi-process run.json: how the processes ran and ended.

use serde::{Deserialize, Serialize};
use swarmrank_agent::machine::AgentCounters;
use swarmrank_protocol::frames::{ProcessStats, WorldSummary};
use swarmrank_protocol::launch_spec::ClockMode;

use super::faults::ProcessFault;
use super::janitor::CleanupReport;

#[derive(Debug, Clone, Serialize)]
pub struct WorldProcess {
    pub pid: u32,
    /// `exit 0`, `signal 9`, ...
    pub exit: String,
    /// Set when the world exited before reporting `Done`.
    pub failed: Option<String>,
    /// The world's own account (frames dropped, late replies, step timeouts, resources).
    pub summary: Option<WorldSummary>,
}

#[derive(Debug, Clone, Serialize)]
pub struct AgentProcess {
    pub id: u16,
    /// The latest process (a restarted agent's new one).
    pub pid: u32,
    pub exit: String,
    /// Processes of this agent before the latest (killed by the plan), oldest first.
    pub earlier_pids: Vec<u32>,
    /// Set when the process died during the run: the last step processed before the death
    /// was noticed; the agent is left out of the metrics after it.
    pub died_after_step: Option<u64>,
    /// Process faults of the plan carried out on it (kill, restart, pause, resume).
    pub faults: Vec<ProcessFault>,
    /// Whether it counted at the end (not killed or dead): its table was checked.
    pub alive_at_end: bool,
    /// The agent's final account (missing if it died).
    pub stats: Option<ProcessStats>,
    /// Its last known counters (messages dropped by reason included).
    pub counters: Option<AgentCounters>,
}

/// Why a launch ended (run.json's `launch.stop`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LaunchStop {
    /// Every step ran.
    StepLimit,
    /// Every estimator reached consensus (`stop_at_consensus`).
    Consensus,
    /// SIGINT / SIGTERM.
    Interrupted,
    /// Every agent was dead (the world stopped early).
    AllAgentsDead,
    /// The world process was killed by a signal.
    WorldDied,
    /// The world process exited with an error.
    WorldFailed,
    /// Not every process was ready in time.
    StartTimeout,
    /// None of the above was seen (e.g. the world said `Done` unasked).
    Unknown,
}

impl LaunchStop {
    pub fn as_str(self) -> &'static str {
        match self {
            LaunchStop::StepLimit => "step-limit",
            LaunchStop::Consensus => "consensus",
            LaunchStop::Interrupted => "interrupted",
            LaunchStop::AllAgentsDead => "all-agents-dead",
            LaunchStop::WorldDied => "world-died",
            LaunchStop::WorldFailed => "world-failed",
            LaunchStop::StartTimeout => "start-timeout",
            LaunchStop::Unknown => "unknown",
        }
    }
}

impl std::fmt::Display for LaunchStop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct LaunchInfo {
    /// `lockstep` or `realtime`.
    pub clock: String,
    pub clock_mode: ClockMode,
    pub iox_prefix: String,
    pub stop: LaunchStop,
    /// What went wrong outside the plan (empty: a clean run); see `problems.rs`.
    pub problems: Vec<String>,
    pub wall_s: f64,
    /// From the launch's start until every process was ready (spawning and connecting the
    /// swarm: most of a big swarm's wall time); `None` if it never was.
    pub startup_s: Option<f64>,
    /// Steps per second from the world's start of stepping to the end.
    pub steps_per_s: Option<f64>,
    pub world: WorldProcess,
    pub agents: Vec<AgentProcess>,
    pub dead_agents: Vec<u16>,
    pub coordinator: ProcessStats,
    pub records_missing: u64,
    pub telemetry_malformed: u64,
    pub steps_with_missing_replies: u64,
    pub cleanup: CleanupReport,
    /// Shared-memory files of this run's prefix that iceoryx2's dead-node cleanup left behind,
    /// besides its per-prefix management file (should be empty; a process killed while it
    /// created or dropped a port leaves one). The coordinator removes them, with the
    /// management file, once every process of the run is reaped.
    pub leftover_shm_files: Vec<String>,
}

pub fn clock_name(c: &ClockMode) -> String {
    match c {
        ClockMode::Lockstep { .. } => "lockstep".into(),
        ClockMode::Realtime { .. } => "realtime".into(),
        ClockMode::RealtimeRelayed { .. } => "realtime-relayed".into(),
    }
}

/// The section `launch` adds to run.json (flattened after `swarmrank run`'s document).
#[derive(Serialize)]
pub struct LaunchSection<'a> {
    pub launch: &'a LaunchInfo,
    /// `--rosbridge` (`swarmrank run`'s section of the same name).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rosbridge: Option<&'a crate::observe::RosSummary>,
}
