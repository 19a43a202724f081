//! `swarmrank run`: one swarm in this process.

use anyhow::Result;
use std::path::PathBuf;

use crate::config::overrides::{Override, apply_all};
use crate::config::{
    Attribution, FusionMode, GbpIterations, KappaSetting, Preset, RobustName, RunConfig,
    StartPlacement,
};
use crate::observe::{
    FrameCadence, ObservedTrace, RosSettings, RosSummary, WatchOptions, finish_observers,
};
use crate::output::{CsvTrace, ResultDir, RunFiles, Runtime};
use crate::progress::{Progress, consensus_note};
use crate::run::setup::SetupSummary;
use crate::run::{RunReport, Swarm, resolve};
use crate::view::{ViewSession, ViewSettings};
use swarmrank_hardware::rosbridge::RosDistro;
use swarmrank_record::{ChunkCompression, TimeOrigin, WriterPriority};
use swarmrank_sim_world::faults::{FaultSpec, as_flags, parse_fault_flag};

/// Flags shared by `run` and `launch`: each overrides the same key of the TOML file (the
/// flag is named after the key, `--smoothness-kappa` for `estimators.smoothness_kappa`; see
/// [`crate::config::overrides`]). Numbers may be negative on the command line, so that
/// `--steps -1` is refused naming the flag instead of being taken for an unknown flag `-1`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SwarmFlags {
    /// TOML file with the run configuration (flags override it).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Embedded map name (see `swarmrank maps`) or a path to a .graph file or map folder.
    #[arg(long)]
    pub map: Option<String>,
    /// Number of robots (agents) in the swarm.
    #[arg(long, allow_negative_numbers = true)]
    pub agents: Option<usize>,
    /// Patrol strategy: cgg, sebs, gbs, rand, cr, hcr.
    #[arg(long)]
    pub patrol: Option<String>,
    /// Mis-ordering level as a fraction (0.35 is 35 %); calibrated to σ.
    #[arg(long, allow_negative_numbers = true, conflicts_with = "sigma")]
    pub misorder: Option<f64>,
    /// Sensor noise standard deviation (severity units).
    #[arg(long, allow_negative_numbers = true)]
    pub sigma: Option<f64>,
    /// Seed of every random draw of the run (placement, noise, channel, random faults): the
    /// same seed gives the same run, byte for byte.
    #[arg(long, allow_negative_numbers = true)]
    pub seed: Option<u64>,
    /// Step limit.
    #[arg(long, allow_negative_numbers = true)]
    pub steps: Option<u64>,
    /// Grid cell size in metres.
    #[arg(long, allow_negative_numbers = true)]
    pub cell_size: Option<f64>,
    /// Start placement: auto, even, poses.
    #[arg(long, value_parser = parse_start)]
    pub start: Option<StartPlacement>,
    /// Settings group applied after the TOML file and before the other flags: `paper` is
    /// the paper's literal model (κ = 1 fixed, plain factors).
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// κ of the smoothness factors (w = κ / d, d in metres), or `auto` (the default: each
    /// agent learns κ and σ from its data).
    #[arg(long, allow_negative_numbers = true)]
    pub smoothness_kappa: Option<KappaSetting>,
    /// How robots share what they measured: replica (default) or gbp (GBP messages; κ and
    /// σ learned by epochs, kernels at each node's owner).
    #[arg(long)]
    pub fusion: Option<FusionMode>,
    /// Robust kernel on measurement rows: none, huber or dcs.
    #[arg(long)]
    pub robust: Option<RobustName>,
    /// Threshold of the robust kernel on the normalised residual (default 1.345).
    #[arg(long, allow_negative_numbers = true)]
    pub robust_threshold: Option<f64>,
    /// Per-axis std (m) of the robots' localisation error (`pose.sigma_m`, default 0): a
    /// robot reads the field where it really is and attributes the reading to the node it
    /// believes it is at.
    #[arg(long, allow_negative_numbers = true)]
    pub pose_sigma_m: Option<f64>,
    /// Correlation time of the localisation error in steps (`pose.tau_steps`, default 20).
    #[arg(long, allow_negative_numbers = true)]
    pub pose_tau_steps: Option<f64>,
    /// How readings with pose uncertainty enter the model: pose-aware (default) or naive.
    #[arg(long)]
    pub attribution: Option<Attribution>,
    /// GBP iterations per new measurement, or `until-converged`.
    #[arg(long)]
    pub gbp_iterations: Option<GbpIterations>,
    /// Consensus threshold ε on the across-agent standard deviation.
    #[arg(long, allow_negative_numbers = true)]
    pub epsilon: Option<f64>,
    /// Keep running to the step limit after consensus.
    #[arg(long)]
    pub no_stop_at_consensus: bool,
    /// After the patrol, at most this many settle steps before the ledger check (0: none).
    #[arg(long, allow_negative_numbers = true)]
    pub settle_max_steps: Option<u64>,
    /// Probability that a message to one receiver is lost (`comms.loss`).
    #[arg(long, allow_negative_numbers = true)]
    pub loss: Option<f64>,
    /// Communication range in metres (`comms.range_m`).
    #[arg(long, allow_negative_numbers = true)]
    pub range: Option<f64>,
    /// A fault, added to the config's `[[faults]]` (repeatable): kill:K@T, restart:K@T,
    /// pause:K@T1..T2, partition:0,1,2|3,4@T1..T2, loss:P@T, range:M@T, range:global@T,
    /// stuck:K=V@T1..T2, bias:K=B@T1..T2, noise:K=F@T1..T2, outliers:K=R@T1..T2[+sigmas:S],
    /// random-kill:N@T1..T2[+restart:D], random-pause:N@T1..T2+D.
    #[arg(long = "fault", value_name = "FAULT", value_parser = parse_fault)]
    pub faults: Vec<FaultSpec>,
}

fn parse_fault(s: &str) -> Result<FaultSpec, String> {
    parse_fault_flag(s)
}

fn parse_start(s: &str) -> Result<StartPlacement, String> {
    match s {
        "auto" => Ok(StartPlacement::Auto),
        "even" => Ok(StartPlacement::Even),
        "poses" => Ok(StartPlacement::Poses),
        _ => Err(format!("expected auto, even or poses, got `{s}`")),
    }
}

impl SwarmFlags {
    /// The settings these flags give, each an [`Override`] of the key it is named after.
    pub fn overrides(&self) -> Vec<Override> {
        let mut o = Vec::new();
        let mut add = |v: Option<Override>| o.extend(v);
        add(self.map.clone().map(Override::Map));
        add(self.agents.map(Override::Agents));
        add(self.patrol.clone().map(Override::Patrol));
        add(self.misorder.map(Override::Misorder));
        add(self.sigma.map(Override::Sigma));
        add(self.seed.map(Override::Seed));
        add(self.steps.map(Override::Steps));
        add(self.cell_size.map(Override::CellSize));
        add(self.start.map(Override::Start));
        add(self.smoothness_kappa.map(Override::SmoothnessKappa));
        add(self.robust.map(Override::Robust));
        add(self.fusion.map(Override::Fusion));
        add(self.robust_threshold.map(Override::RobustThreshold));
        add(self.pose_sigma_m.map(Override::PoseSigmaM));
        add(self.pose_tau_steps.map(Override::PoseTauSteps));
        add(self.attribution.map(Override::Attribution));
        add(self.gbp_iterations.map(Override::GbpIterations));
        add(self.epsilon.map(Override::Epsilon));
        add(self
            .no_stop_at_consensus
            .then_some(Override::StopAtConsensus(false)));
        add(self.settle_max_steps.map(Override::SettleMaxSteps));
        add(self.loss.map(Override::Loss));
        add(self.range.map(|m| Override::Range(Some(m))));
        o
    }

    /// The TOML file (if any) with these flags applied on top.
    pub fn to_config(&self) -> Result<RunConfig> {
        let mut c = match &self.config {
            Some(p) => RunConfig::from_toml_file(p)?,
            None => RunConfig::default(),
        };
        // The preset only sets κ and the kernel, which no earlier flag touches: applied
        // first, the flags after it win as before.
        if let Some(p) = self.preset {
            p.apply(&mut c.estimators);
        }
        apply_all(&mut c, &self.overrides());
        c.faults.extend(self.faults.iter().cloned());
        c.validate()?;
        Ok(c)
    }
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub swarm: SwarmFlags,
    /// Output folder: created, or replaced as a whole once the run is complete (it may hold
    /// only a run's files; a folder in use by a live run is refused).
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Do not draw map.png.
    #[arg(long)]
    pub no_picture: bool,
    #[command(flatten)]
    pub watch: WatchFlags,
}

/// How to watch a run (`run` and `launch`).
#[derive(clap::Args, Debug, Clone)]
pub struct WatchFlags {
    /// Record the run as MCAP (Foxglove's schemas) into FILE, outside the result folder.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Every robot's own estimates go into the recording every N steps (0: never; the
    /// collective estimate and the ranking are in every step). At every step they would be
    /// most of the file and of the time spent recording.
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub mcap_robot_every: u64,
    /// How the recording's chunks are compressed: lz4, zstd (smallest, slowest) or none
    /// (cheapest, about 4× the bytes of lz4).
    #[arg(long, value_name = "lz4|zstd|none", default_value_t = ChunkCompression::Lz4)]
    pub mcap_compression: ChunkCompression,
    /// What the recording's log time 0 is (and the Foxglove feed's): fixed (step 0 at
    /// 1970-01-01T00:00:00Z; the same seed gives the same bytes) or wall-clock (step 0 is the
    /// start, on the wall clock, to line up with other logs). Steps stay one second each.
    #[arg(long, value_name = "fixed|wall-clock", default_value_t = TimeOrigin::Fixed)]
    pub time_origin: TimeOrigin,
    /// Watch the run in a browser: serves a page on 127.0.0.1 (the URL is printed) with play,
    /// pause and speed; the run starts at --view-speed.
    #[arg(long)]
    pub view: bool,
    /// The view's port (0: any free port).
    #[arg(long, value_name = "PORT", default_value_t = 8765)]
    pub view_port: u16,
    /// Serve the run live to the Foxglove app (Foxglove's WebSocket protocol on 127.0.0.1, the
    /// URL is printed): the channels and schemas of an `--mcap` recording; a client that
    /// connects late gets every channel's latest message. The run is paced at --view-speed.
    #[arg(long)]
    pub foxglove: bool,
    /// The Foxglove server's port (0: any free port).
    #[arg(long, value_name = "PORT", default_value_t = 8766)]
    pub foxglove_port: u16,
    /// Steps per second a watched run (--view, --foxglove) starts at (`max`: as fast as it
    /// goes).
    #[arg(long, value_name = "HZ|max", default_value = "20", value_parser = parse_speed)]
    pub view_speed: Speed,
    /// After the run, keep serving the view and the Foxglove server this many seconds
    /// (default: until Ctrl-C).
    #[arg(long, value_name = "SECONDS")]
    pub view_hold: Option<f64>,
    /// Publish the run to ROS through a rosbridge v2 server (`ws://HOST:PORT`, rosbridge's
    /// port is 9090): the ranking, the estimates as markers, the robots' poses, paths and TF
    /// frames (see docs/ros.md). An unreachable server does not stop the run: messages are
    /// dropped and counted in run.json.
    #[arg(long, value_name = "ws://HOST:PORT")]
    pub rosbridge: Option<String>,
    /// Publish rounds per second of wall time at most (0 < HZ <= 10), plus the last step's.
    #[arg(
        long,
        value_name = "HZ",
        default_value_t = 2.0,
        allow_negative_numbers = true
    )]
    pub rosbridge_rate_hz: f64,
    /// ROS message type names and time stamps: ros2 (`geometry_msgs/msg/PoseArray`,
    /// `sec`/`nanosec`) or ros1 (`geometry_msgs/PoseArray`, `secs`/`nsecs`).
    #[arg(long, value_name = "ros2|ros1", default_value = "ros2", value_parser = parse_ros_types)]
    pub ros_types: RosDistro,
}

fn parse_ros_types(s: &str) -> Result<RosDistro, String> {
    match s {
        "ros2" => Ok(RosDistro::Ros2),
        "ros1" => Ok(RosDistro::Ros1),
        _ => Err(format!("expected ros2 or ros1, got `{s}`")),
    }
}

/// Steps per second, or as fast as possible.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Speed(pub Option<f64>);

pub fn parse_speed(s: &str) -> Result<Speed, String> {
    if s == "max" {
        return Ok(Speed(None));
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(Speed(Some(v))),
        _ => Err(format!(
            "a positive number of steps per second or `max`, got {s:?}"
        )),
    }
}

impl WatchFlags {
    /// The view session, when `--view` or `--foxglove` was given (started now: the URLs are
    /// printed).
    pub fn start_view(&self) -> Result<Option<ViewSession>> {
        if !self.view && !self.foxglove {
            return Ok(None);
        }
        let hold = match self.view_hold {
            Some(h) if h.is_finite() && h >= 0.0 => Some(std::time::Duration::from_secs_f64(h)),
            Some(h) => anyhow::bail!("--view-hold needs a number of seconds ≥ 0, got {h}"),
            None => None,
        };
        ViewSession::start(ViewSettings {
            page_port: self.view.then_some(self.view_port),
            foxglove_port: self.foxglove.then_some(self.foxglove_port),
            speed_hz: self.view_speed.0,
            hold,
        })
        .map(Some)
    }

    pub fn options(&self, view: Option<&ViewSession>) -> WatchOptions {
        WatchOptions {
            mcap: self.mcap.clone(),
            compression: self.mcap_compression,
            cadence: FrameCadence {
                robot_estimates_every: self.mcap_robot_every,
            },
            view: view.map(|v| std::sync::Arc::clone(&v.hub)),
            foxglove: view.and_then(|v| v.foxglove.clone()),
            rosbridge: self.rosbridge.as_ref().map(|url| RosSettings {
                url: url.clone(),
                rate_hz: self.rosbridge_rate_hz,
                distro: self.ros_types,
            }),
            time_origin: self.time_origin,
        }
    }
}

pub fn run(args: RunArgs) -> Result<()> {
    let cfg = args.swarm.to_config()?;
    let started = std::time::Instant::now();
    let view = args.watch.start_view()?;
    let watch = args.watch.options(view.as_ref());
    let outcome = run_watched(&cfg, &args.out, !args.no_picture, &watch)?;
    if let Some(m) = &watch.mcap {
        println!("recorded {}", m.display());
    }
    if let Some(v) = view {
        v.hold();
    }
    print_summary(&outcome.setup, &outcome.report, &cfg);
    println!(
        "wall time {:.2} s; wrote {}",
        started.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}

pub struct RunOutcome {
    pub setup: SetupSummary,
    pub report: RunReport,
}

/// Runs `cfg` in this process and writes every output file into `out`, which appears whole
/// at the end (see [`ResultDir`]).
pub fn run_in_process(cfg: &RunConfig, out: &std::path::Path, picture: bool) -> Result<RunOutcome> {
    run_watched(cfg, out, picture, &WatchOptions::default())
}

/// [`run_in_process`], watched as `watch` says (a recording, the live view).
pub fn run_watched(
    cfg: &RunConfig,
    out: &std::path::Path,
    picture: bool,
    watch: &WatchOptions,
) -> Result<RunOutcome> {
    watch.check(out)?;
    let dir = ResultDir::begin(out)?;
    let outcome = run_into(cfg, dir.path(), picture, watch)?;
    dir.commit()?;
    Ok(outcome)
}

fn run_into(
    cfg: &RunConfig,
    out: &std::path::Path,
    picture: bool,
    watch: &WatchOptions,
) -> Result<RunOutcome> {
    let resolved = resolve(cfg)?;
    let setup = resolved.summary();
    let mut observers = watch.start(&resolved, WriterPriority::Normal)?;
    let mut swarm = Swarm::new(resolved)?;
    let mut csv = CsvTrace::create(out, cfg.agents)?;
    let mut trace = ObservedTrace::new(&mut csv, &mut observers);
    let progress = Progress::new("run", "steps", cfg.steps, true);
    let report = swarm.run_to_end(&mut trace, |s| {
        let step = s.step();
        if step % 256 == 0 {
            progress.set(step, &consensus_note(&s.consensus_status()))
        }
    })?;
    progress.finish_at(report.steps_run);
    drop(trace);
    let paths = csv.finish()?;
    let ros = RosSection {
        rosbridge: observers.finish_ros(),
    };
    RunFiles {
        runtime: Runtime::InProcess,
        cfg,
        run: &swarm.run,
        setup: &setup,
        report: &report,
        extra: Some(&ros),
        paths: &paths,
        picture,
    }
    .write(out)?;
    finish_observers(&mut observers, out)?;
    Ok(RunOutcome { setup, report })
}

/// run.json's `rosbridge` section (none without `--rosbridge`).
#[derive(serde::Serialize)]
pub struct RosSection {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rosbridge: Option<RosSummary>,
}

pub fn print_summary(setup: &SetupSummary, report: &RunReport, cfg: &RunConfig) {
    println!(
        "{} · {} agents · {} · σ = {:.4}{} · seed {} · {} steps run",
        setup.map,
        cfg.agents,
        cfg.patrol,
        setup.sigma,
        setup
            .misorder
            .map(|m| format!(" (mis-ordering {:.0} %)", m * 100.0))
            .unwrap_or_default(),
        cfg.seed,
        report.steps_run
    );
    println!(
        "{:<9} {:>10} {:>10} {:>9} {:>9} {:>6}",
        "estimator", "consensus", "MSE sum", "spearman", "kendall", "top-k"
    );
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    // An estimator that knows no node has no error to sum: "-", not a perfect 0.
    for e in &report.estimators {
        let mse = e
            .mse_sum
            .map_or_else(|| "-".to_owned(), |m| format!("{m:.4}"));
        println!(
            "{:<9} {:>10} {:>10} {:>9} {:>9} {:>6}",
            e.estimator,
            e.consensus_step.map_or_else(
                || if e.estimator == "exact" {
                    "n/a".into()
                } else {
                    "censored".into()
                },
                |s| s.to_string()
            ),
            mse,
            opt(e.spearman),
            opt(e.kendall),
            opt(e.topk_precision)
        );
    }
    if report.estimators.iter().any(|e| e.mse_sum.is_none()) {
        println!(
            "(MSE sum -: that estimator knows none of the {} nodes, there is nothing to score)",
            setup.nodes
        );
    }
    println!(
        "patrol: {} visits, graph avg idleness {} steps, worst {} steps",
        report.patrol.total_visits,
        opt(report.patrol.graph_avg_idleness),
        opt(report.patrol.graph_worst_avg_idleness)
    );
    if let Some(l) = &report.ledger {
        println!(
            "ledger: {} measurements taken, {} missing from surviving tables ({} agents, tables {})",
            l.measurements_taken,
            l.measurements_lost,
            l.surviving_agents.len(),
            if l.tables_identical {
                "identical"
            } else {
                "differ"
            }
        );
        if report.measurements_unreported > 0 {
            println!(
                "  of those, {} went to agents that died before reporting them (the agents count {})",
                report.measurements_unreported, report.measurements_taken
            );
        }
    }
    if !report.faults.is_empty() {
        let flags = as_flags(report.faults.iter().map(|f| (f.step, f.spec, &f.action)));
        println!("faults: {}", flags.join(", "));
    }
}
