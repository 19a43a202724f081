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
//! ```

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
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
}

fn parse_args() -> Result<Args> {
    let mut spec = None;
    let mut id = None;
    let mut prefix = None;
    let mut parent = None;
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--spec" => spec = Some(PathBuf::from(value()?)),
            "--id" => id = Some(value()?.parse().context("--id")?),
            "--prefix" => prefix = Some(value()?),
            "--parent" => parent = Some(value()?.parse().context("--parent")?),
            "--help" | "-h" => {
                println!("swarmrank-agent --spec FILE --id N --prefix PREFIX [--parent PID]");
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
    })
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
