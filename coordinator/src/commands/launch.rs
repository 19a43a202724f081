//! `swarmrank launch`: the swarm as real processes (world + one process per agent).

use anyhow::{Context, Result, bail};
use std::path::PathBuf;

use super::run::{SwarmFlags, WatchFlags, print_summary};
use crate::exit::RunEnded;
use crate::launch::{LaunchOptions, launch, problems};
use swarmrank_protocol::frames::ControlRequest;
use swarmrank_protocol::launch_spec::ClockMode;
use swarmrank_protocol::transport::supervise;
use swarmrank_sim_world::faults::{FaultAction, as_flags};

#[derive(clap::Args, Debug)]
pub struct LaunchArgs {
    #[command(flatten)]
    pub swarm: SwarmFlags,
    /// Output folder: created, or replaced as a whole once the run is complete (it may hold
    /// only a run's files; a folder in use by a live run is refused).
    #[arg(long, default_value = "out/launch")]
    pub out: PathBuf,
    /// Do not draw map.png.
    #[arg(long)]
    pub no_picture: bool,
    /// The world advances when every live agent answered (deterministic; the default).
    #[arg(long, conflicts_with = "realtime")]
    pub lockstep: bool,
    /// The world ticks at HZ steps per second and agents run free (what rovers experience);
    /// with `[comms]`, --loss, --range or faults, their messages go through the world's
    /// channel model at its clock (`launch.clock = "realtime-relayed"`).
    #[arg(long, value_name = "HZ")]
    pub realtime: Option<f64>,
    /// Lockstep only: at most HZ steps per second (to watch a run; results unchanged).
    #[arg(long, value_name = "HZ", conflicts_with = "realtime")]
    pub pace: Option<f64>,
    /// Lockstep: close a step once no awaited reply came for this long (default: 2000, or
    /// 150 per agent in bigger swarms: hundreds of agents sharing a few cores all finish a
    /// heavy step at about the same time, long after it opened).
    #[arg(long, value_name = "MS")]
    pub step_timeout_ms: Option<u64>,
    /// iceoryx2 prefix of this run (default: a fresh `swarmrank_<pid>_<n>_`).
    #[arg(long)]
    pub iox_prefix: Option<String>,
    /// Directory of `swarmrank-agent` and `swarmrank-world` (default: `$SWARMRANK_BIN_DIR`,
    /// else next to this executable).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    #[command(flatten)]
    pub watch: WatchFlags,
}

pub fn run(args: LaunchArgs) -> Result<()> {
    let cfg = args.swarm.to_config()?;
    if let Some(p) = &args.iox_prefix
        && let Some(why) = swarmrank_protocol::transport::prefix_problem(p)
    {
        bail!("`--iox-prefix` {p:?}: {why}");
    }
    if args.step_timeout_ms == Some(0) {
        bail!("`--step-timeout-ms` must be at least 1 (milliseconds), got 0");
    }
    if let Some(p) = args.pace
        && !(p.is_finite() && p > 0.0)
    {
        bail!("--pace needs a positive number of steps per second, got {p}");
    }
    // With a channel model or faults, realtime relays the messages through the world (its
    // channel and its fault clock); on the ideal channel the agents broadcast directly.
    let relayed = !(cfg.comms.is_ideal() && cfg.faults.is_empty());
    let clock = match args.realtime {
        Some(hz) if hz > 0.0 && hz.is_finite() && relayed => ClockMode::RealtimeRelayed { hz },
        Some(hz) if hz > 0.0 && hz.is_finite() => ClockMode::Realtime { hz },
        Some(hz) => bail!("--realtime needs a positive rate, got {hz}"),
        None => ClockMode::Lockstep {
            step_timeout_ms: args
                .step_timeout_ms
                .unwrap_or_else(|| default_step_timeout_ms(cfg.agents)),
            pace_hz: args.pace,
        },
    };
    supervise::install_stop_handler().context("installing signal handlers")?;
    let view = args.watch.start_view()?;
    let opts = LaunchOptions {
        clock,
        prefix: args.iox_prefix,
        bin_dir: args.bin_dir,
        watch: args.watch.options(view.as_ref()),
        ..LaunchOptions::default()
    };
    let outcome = launch(&cfg, &opts, &args.out, !args.no_picture)?;
    print_summary(&outcome.setup, &outcome.report, &cfg);
    let info = &outcome.info;
    let dropped = outcome.report.messages_dropped
        + info.world.summary.as_ref().map_or(0, |s| s.frames_dropped)
        + info
            .agents
            .iter()
            .filter_map(|a| a.stats)
            .map(|s| s.frames_dropped)
            .sum::<u64>();
    println!(
        "processes: world + {} agents ({}), stop: {}, {} dead, {} messages/frames dropped{}",
        info.agents.len(),
        info.clock,
        info.stop,
        info.dead_agents.len(),
        dropped,
        info.steps_per_s
            // Slow swarms (1 024 agents step at 0.1/s) would print "0 steps/s".
            .map(|s| if s < 10.0 {
                format!(", {s:.2} steps/s")
            } else {
                format!(", {s:.0} steps/s")
            })
            .unwrap_or_default()
    );
    if let Some(line) = fault_line(info) {
        println!("{line}");
    }
    for p in &info.problems {
        println!("problem: {p}");
    }
    println!(
        "wall time {:.2} s; wrote {}",
        info.wall_s,
        args.out.display()
    );
    if let Some(m) = &opts.watch.mcap {
        println!("recorded {}", m.display());
    }
    if let Some(v) = view {
        v.hold();
    }
    match problems::exit_of(info) {
        None => Ok(()),
        Some(exit) => Err(RunEnded {
            exit,
            summary: format!(
                "the run ended {} ({} problem{}; exit code {}): see {}",
                info.stop,
                info.problems.len(),
                if info.problems.len() == 1 { "" } else { "s" },
                exit as u8,
                args.out.join("run.json").display()
            ),
        }
        .into()),
    }
}

/// One line about the process faults and late answers, if there were any.
fn fault_line(info: &crate::launch::report::LaunchInfo) -> Option<String> {
    let mut carried = Vec::new();
    let mut failed = 0;
    for a in &info.agents {
        for f in &a.faults {
            if f.ok {
                carried.push((f.step, process_action(f.request, usize::from(a.id))));
            } else {
                failed += 1;
            }
        }
    }
    // One agent's pauses never overlap, so a pause pairs with the agent's next resume.
    carried.sort_by_key(|&(step, _)| step);
    let done = as_flags(carried.iter().map(|(step, action)| (*step, 0, action)));
    let s = info.world.summary.as_ref();
    let late = s.map_or(0, |s| s.late_replies_applied);
    let resends = s.map_or(0, |s| s.resends);
    if done.is_empty() && failed == 0 && late == 0 && resends == 0 {
        return None;
    }
    Some(format!(
        "process faults: {}{}; late replies applied {late}, arrivals re-sent {resends}",
        if done.is_empty() {
            "none".to_string()
        } else {
            done.join(", ")
        },
        if failed > 0 {
            format!(" ({failed} not carried out)")
        } else {
            String::new()
        },
    ))
}

/// The fault action a process fault carried out.
fn process_action(request: ControlRequest, agent: usize) -> FaultAction {
    match request {
        ControlRequest::Kill => FaultAction::Kill { agent },
        ControlRequest::Restart => FaultAction::Restart { agent },
        ControlRequest::Pause => FaultAction::Pause { agent },
        ControlRequest::Resume => FaultAction::Resume { agent },
    }
}

/// The lockstep step timeout when none is given: a liveness guard (an agent that died is
/// detected by its exit, not by this), so generous in big swarms.
pub fn default_step_timeout_ms(agents: usize) -> u64 {
    (150 * agents as u64).max(2000)
}
