//! `swarmrank-world`: the grid world and signal field as their own process.
//!
//! It owns ground truth, the robots' positions, the measurements, and (in lockstep) the channel
//! between agents: every envelope an agent sends during step t−1 comes to the world inside the
//! agent's reply and goes out to every agent at the start of step t, in global send order
//! (agent id, then sequence number). Per step it reports visits, positions and the agents'
//! telemetry to the coordinator, which computes the metrics and writes the outputs.
//!
//! ```text
//! swarmrank-world --spec <run dir>/launch.spec --prefix <iceoryx2 prefix> [--parent <pid>]
//! ```
//! Started by `swarmrank launch`. The step order, faults, channel and ledger are the world
//! core's (`swarmrank_sim_world::world_core`, the same code `swarmrank run` drives);
//! `stepper.rs` moves its inputs and outputs over iceoryx2. The channel model and the fault
//! plan come from `world-plan.bin` next to the spec (absent: ideal channel, no faults).

mod stepper;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Parser;
use swarmrank_agent::map::files;
use swarmrank_protocol::launch_spec::{ClockMode, LaunchSpec};
use swarmrank_protocol::transport::iox::{
    IoxEndpoint, LinkQos, SwarmQos, make_swarm_config, names, quiet_logs,
};
use swarmrank_protocol::transport::memory::LinkRole;
use swarmrank_protocol::transport::supervise;
use swarmrank_sim_world::field::{BetaFieldParams, Centre};
use swarmrank_sim_world::pose_error::PoseErrorParams;
use swarmrank_sim_world::world::{World, WorldParams};
use swarmrank_sim_world::world_core::plan::{self, WorldPlan};
use swarmrank_sim_world::world_core::{CoreConfig, StepDeadline, WorldCore};

use stepper::{Stepper, WorldLinks};

/// The world process of a `swarmrank launch` (started by the coordinator).
#[derive(Debug, Parser)]
#[command(name = "swarmrank-world", version)]
struct Args {
    /// The launch spec the coordinator wrote (`world-plan.bin` is read next to it).
    #[arg(long)]
    spec: PathBuf,
    /// The run's iceoryx2 prefix.
    #[arg(long)]
    prefix: String,
    /// The coordinator's pid (default: the parent process): the world exits with it.
    #[arg(long)]
    parent: Option<u32>,
}

/// Rebuilds the coordinator's world from the spec and checks it agrees on ground truth.
fn build_world(spec: &LaunchSpec) -> Result<World> {
    let bundle =
        files::resolve(&spec.map).with_context(|| format!("loading map `{}`", spec.map))?;
    let w = &spec.world;
    let mut world = World::new(
        &bundle,
        WorldParams {
            cell_size_m: w.cell_size_m,
            agents: spec.agents,
            seed: w.seed,
            sigma: w.sigma,
            field: BetaFieldParams {
                alpha: w.field_alpha,
                beta: w.field_beta,
                centre: match w.field_centre {
                    Some([x, y]) => Centre::At { x, y },
                    None => Centre::UniformInBounds,
                },
            },
            pose: PoseErrorParams {
                sigma_m: w.pose_sigma_m,
                tau_steps: w.pose_tau_steps,
            },
        },
    )
    .context("building the world")?;
    world
        .place_agents(&w.start_nodes)
        .context("placing the robots")?;
    if world.truth() != w.truth.as_slice() {
        bail!("this world's ground truth differs from the coordinator's: refusing to run");
    }
    Ok(world)
}

/// The world's links: one `down` per agent, `up`, `report` and `control`. A failed open says
/// whether the world ran out of file descriptors, asked before the links opened so far are
/// dropped (after, the count says nothing).
fn open_links(ep: &mut IoxEndpoint, agents: usize, qos: &SwarmQos) -> Result<WorldLinks> {
    let mut fds = supervise::FdWatch::start();
    let mut open = |name: &str, role: LinkRole, q: &LinkQos| {
        let link = ep.add_link(name, role, q).map_err(|e| {
            let e = anyhow::Error::from(e);
            match fds.out_of_files_note() {
                Some(note) => e.context(format!("opening the links to {agents} agents: {note}")),
                None => e.context(format!("opening the links to {agents} agents")),
            }
        })?;
        fds.opened();
        Ok::<_, anyhow::Error>(link)
    };
    let mut down = Vec::with_capacity(agents);
    for a in 0..agents {
        down.push(open(&names::down(a), LinkRole::Send, &qos.down)?);
    }
    Ok(WorldLinks {
        down,
        up: open(names::UP, LinkRole::Receive, &qos.up)?,
        report: open(names::REPORT, LinkRole::Send, &qos.report)?,
        control: open(names::CONTROL, LinkRole::Receive, &qos.control)?,
    })
}

fn run() -> Result<()> {
    let args = Args::parse();
    supervise::install_stop_handler().context("installing signal handlers")?;
    let parent = args
        .parent
        .unwrap_or_else(std::os::unix::process::parent_id);
    if !supervise::die_with_parent(parent) {
        bail!("parent gone before start");
    }
    quiet_logs();
    let spec = LaunchSpec::read(&args.spec)?;
    let plan_path = args.spec.with_file_name(plan::FILE_NAME);
    let plan = if plan_path.exists() {
        WorldPlan::read(&plan_path, spec.run_id).map_err(anyhow::Error::msg)?
    } else {
        WorldPlan::default()
    };
    plan.comms
        .validate(spec.agents)
        .map_err(anyhow::Error::msg)
        .context("in the world plan")?;
    let world = build_world(&spec)?;
    let nodes = spec.world.truth.len();

    let cfg = make_swarm_config(&args.prefix, spec.agents)?;
    let qos = SwarmQos::for_swarm(spec.agents, nodes, spec.report_window as usize);
    let mut ep = IoxEndpoint::new(&cfg, "world")?;
    let links = open_links(&mut ep, spec.agents, &qos)?;
    let mut transport = ep.transport()?;
    let timeout_ms = match spec.clock {
        ClockMode::Lockstep {
            step_timeout_ms, ..
        } => step_timeout_ms,
        ClockMode::Realtime { hz } => ((2000.0 / hz).max(50.0)) as u64,
        ClockMode::RealtimeRelayed { hz } => ((1000.0 / hz).max(1.0)) as u64,
    };
    // Lockstep waits for agents that are alive and busy; realtime steps last their tick.
    let deadline = match spec.clock {
        ClockMode::Lockstep { .. } => StepDeadline::Liveness,
        ClockMode::Realtime { .. } | ClockMode::RealtimeRelayed { .. } => StepDeadline::Fixed,
    };
    let cfg = CoreConfig {
        steps: spec.steps,
        trace_every: spec.trace_every,
        step_timeout_ns: timeout_ms.saturating_mul(1_000_000),
        deadline,
        start_timeout_ns: timeout_ms.max(5_000).saturating_mul(1_000_000),
        settle_timeout_ns: timeout_ms.max(1_000).saturating_mul(1_000_000),
        settle_max_steps: plan.settle_max_steps,
    };
    let core = WorldCore::new(
        world,
        cfg,
        &plan.comms,
        plan.faults,
        spec.world.seed,
        spec.agents,
    )
    .with_settle_rule(plan.settle_rule)
    .with_rounds_per_step(plan.rounds_per_step);
    let mut stepper = Stepper::new(spec, core, links, parent, plan.stop_at_consensus);
    stepper.run(&mut transport)
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!(
                "swarmrank-world: error: {}",
                swarmrank_agent::error_text::describe(e.as_ref())
            );
            ExitCode::FAILURE
        }
    }
}
