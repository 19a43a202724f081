//! `swarmrank-agent`: one robot as its own process.
//!
//! A thin shell around the sans-IO [`Agent`]: it reads the coordinator's launch spec, opens its
//! iceoryx2 links (`down/<id>` from the world, `up` to the world, `gbp` to its peers in realtime
//! mode) in the run's prefix, and hands every frame to [`AgentShell`]. Started by
//! `swarmrank launch`; exits when the world says stop, on SIGINT/SIGTERM, or when its parent
//! (the coordinator) dies (parent-death signal plus a periodic parent check).
//!
//! ```text
//! swarmrank-agent --spec <run dir>/launch.spec --id 3 --prefix <iceoryx2 prefix> [--parent <pid>]
//!                 [--state-dir DIR] [--fsync always|every:N|never]
//! ```
//!
//! With `--state-dir` the robot's own measurements are journaled to `DIR/agent-<id>.journal`
//! before it acts on them, and a restarted process replays that journal first, so a crash
//! loses none of them (see [`swarmrank_agent::journal`]).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use swarmrank_agent::journal::{FsyncPolicy, Journal, Recovery};
use swarmrank_agent::machine::Agent;
use swarmrank_agent::map::files;
use swarmrank_agent::patrol::PatrolContext;
use swarmrank_agent::transport::iox::{IoxEndpoint, SwarmQos, make_config, names, quiet_logs};
use swarmrank_agent::transport::memory::LinkRole;
use swarmrank_agent::transport::shell::{AgentShell, ShellExit, ShellLinks, ShellOptions};
use swarmrank_agent::transport::spec::LaunchSpec;
use swarmrank_agent::transport::supervise;

struct Args {
    spec: PathBuf,
    id: usize,
    prefix: String,
    parent: Option<u32>,
    state_dir: Option<PathBuf>,
    fsync: FsyncPolicy,
}

const USAGE: &str = "\
swarmrank-agent --spec FILE --id N --prefix PREFIX [--parent PID]
                [--state-dir DIR] [--fsync always|every:N|never]

  --state-dir DIR  journal this robot's measurements to DIR/agent-<id>.journal and replay
                   it at start-up (default: no journal)
  --fsync POLICY   when journal appends are synced to disk: always (default: a measurement
                   the world saw answered survives a power cut), every:N (every N-th
                   record), never (left to the OS; survives a process crash only)";

fn parse_args() -> Result<Args> {
    let mut spec = None;
    let mut id = None;
    let mut prefix = None;
    let mut parent = None;
    let mut state_dir = None;
    let mut fsync = FsyncPolicy::Always;
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--spec" => spec = Some(PathBuf::from(value()?)),
            "--id" => id = Some(value()?.parse().context("--id")?),
            "--prefix" => prefix = Some(value()?),
            "--parent" => parent = Some(value()?.parse().context("--parent")?),
            "--state-dir" => state_dir = Some(PathBuf::from(value()?)),
            "--fsync" => fsync = value()?.parse().context("--fsync")?,
            "--help" | "-h" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            other => bail!("unknown argument `{other}`"),
        }
    }
    Ok(Args {
        spec: spec.context("--spec is required")?,
        id: id.context("--id is required")?,
        prefix: prefix.context("--prefix is required")?,
        parent,
        state_dir,
        fsync,
    })
}

/// Opens (or starts) this robot's journal in `dir`, logging what recovery found.
fn open_journal(
    dir: &std::path::Path,
    run_id: u64,
    id: u16,
    fsync: FsyncPolicy,
) -> Result<(Journal, Recovery)> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating the state directory {}", dir.display()))?;
    let path = dir.join(format!("agent-{id}.journal"));
    let (journal, rec) = Journal::open(&path, run_id, id, fsync)
        .with_context(|| format!("opening the journal {}", path.display()))?;
    if let Some(stale) = &rec.stale {
        tracing::warn!(
            agent = id,
            "journal {} set aside as {} ({}); starting a new one",
            path.display(),
            stale.display(),
            rec.stale_reason.as_deref().unwrap_or("unreadable"),
        );
    }
    if let Some(d) = &rec.damage {
        tracing::warn!(
            agent = id,
            truncated_bytes = rec.truncated_bytes,
            "journal {}: {d}; cut back to the last whole record",
            path.display()
        );
    }
    tracing::info!(
        agent = id,
        records = rec.records.len(),
        created = rec.created,
        fsync = %fsync,
        "journal {}",
        path.display()
    );
    Ok((journal, rec))
}

fn run() -> Result<ShellExit> {
    let args = parse_args()?;
    supervise::install_stop_handler().context("installing signal handlers")?;
    let parent = args
        .parent
        .unwrap_or_else(std::os::unix::process::parent_id);
    if !supervise::die_with_parent(parent) {
        return Ok(ShellExit::ParentGone);
    }
    quiet_logs();
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
    let spec = LaunchSpec::read(&args.spec)?;
    let params = spec
        .agent_params
        .get(args.id)
        .with_context(|| format!("agent {} is not in a team of {}", args.id, spec.agents))?
        .clone();
    let bundle =
        files::resolve(&spec.map).with_context(|| format!("loading map `{}`", spec.map))?;
    let graph = &bundle.graph;
    let ctx = PatrolContext::new(graph, &spec.edge_cost_steps, spec.agents)
        .context("building the patrol context")?;
    let agent = Agent::new(&ctx, params).context("creating the agent")?;

    let cfg = make_config(&args.prefix)?;
    let qos = SwarmQos::for_swarm(spec.agents, graph.node_count(), spec.report_window as usize);
    let mut ep = IoxEndpoint::new(&cfg, &format!("agent-{}", args.id))?;
    let down = ep.add_link(&names::down(args.id), LinkRole::Receive, &qos.down)?;
    let up = ep.add_link(names::UP, LinkRole::Send, &qos.up)?;
    let gbp = if spec.realtime() {
        Some(ep.add_link(names::GBP, LinkRole::Both, &qos.gbp)?)
    } else {
        None
    };
    let mut transport = ep.transport()?;
    let mut shell = AgentShell::new(
        agent,
        ShellLinks { down, up, gbp },
        ShellOptions {
            run_id: spec.run_id,
            poll: Duration::from_millis(200),
        },
    );
    if let Some(dir) = &args.state_dir {
        let id = shell.agent().id();
        let (journal, rec) = open_journal(dir, spec.run_id, id, args.fsync)?;
        shell = shell.with_journal(journal, &rec.records);
        let replayed = shell.agent().counters().measurements_replayed;
        if !rec.records.is_empty() {
            tracing::info!(
                agent = id,
                replayed,
                refused = rec.records.len() as u64 - replayed,
                "own measurements replayed from the journal"
            );
        }
    }
    let exit = shell.run(
        &mut transport,
        &mut || supervise::parent_alive(parent),
        &mut supervise::resource_usage,
    )?;
    Ok(exit)
}

fn main() -> ExitCode {
    match run() {
        Ok(ShellExit::Stopped | ShellExit::Signal) => ExitCode::SUCCESS,
        Ok(ShellExit::ParentGone) => {
            eprintln!("swarmrank-agent: parent gone, exiting");
            ExitCode::from(3)
        }
        Err(e) => {
            eprintln!("swarmrank-agent: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
