//! Launch phase 1, prepare: resolve the run as `swarmrank run` does, write the launch spec
//! and the world plan, create every iceoryx2 service with QoS sized for the swarm, and spawn
//! `swarmrank-world` and the agents. What it returns owns every resource the run made, so
//! each is released on every path out of the launch.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use swarmrank_agent::patrol::{G2Rule, PatrolKind};
use swarmrank_protocol::launch_spec::{ClockMode, LaunchSpec, WorldSpec};
use swarmrank_protocol::transport::iox::{IoxEndpoint, SwarmQos, make_swarm_config, names};
use swarmrank_protocol::transport::memory::LinkRole;
use swarmrank_protocol::transport::{LinkId, supervise};

use super::LaunchOptions;
use super::children::{Children, Role, locate};
use super::faults;
use super::janitor::{self, CleanupReport};
use super::world_plan::{self, WorldPlan};
use crate::config::RunConfig;
use crate::exit::{Exit, RunEnded};
use crate::run::resolve;
use crate::run::setup::{ResolvedRun, SetupSummary};
use crate::run::tracking::consensus_params;

/// Removes the per-run directory (the spec) on every path out of the launch.
struct RunDir(PathBuf);

impl Drop for RunDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The command lines of the children (an agent restarted by the plan gets the same one).
pub struct ChildArgs {
    spec_path: PathBuf,
    prefix: String,
    parent: String,
    /// Agents that may be restarted journal here (and replay on restart).
    state_dir: Option<PathBuf>,
}

impl ChildArgs {
    fn common(&self, extra: &[String]) -> Vec<String> {
        let mut v = vec![
            "--spec".to_string(),
            self.spec_path.display().to_string(),
            "--prefix".to_string(),
            self.prefix.clone(),
            "--parent".to_string(),
            self.parent.clone(),
        ];
        v.extend_from_slice(extra);
        v
    }

    pub fn world(&self) -> Vec<String> {
        self.common(&[])
    }

    /// `--id` last: tests find an agent's process by its command line's end.
    pub fn agent(&self, a: usize) -> Vec<String> {
        let mut extra = Vec::new();
        if let Some(d) = &self.state_dir {
            extra.extend([
                "--state-dir".to_string(),
                d.display().to_string(),
                "--fsync".to_string(),
                faults::FSYNC_POLICY.to_string(),
            ]);
        }
        extra.extend(["--id".to_string(), a.to_string()]);
        self.common(&extra)
    }
}

/// A swarm whose processes are started.
pub struct Prepared {
    pub run: ResolvedRun,
    pub setup: SetupSummary,
    pub prefix: String,
    pub cleanup: CleanupReport,
    /// The coordinator's endpoint (`None` once released, at the end).
    pub ep: Option<IoxEndpoint>,
    pub control_link: LinkId,
    pub kids: Children,
    pub agent_bin: PathBuf,
    pub args: ChildArgs,
    /// The world's clock (the watchdog's bound follows it).
    pub clock: ClockMode,
    /// The spec's directory, removed when the launch ends.
    _run_dir: RunDir,
}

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
            pose_sigma_m: cfg.pose.sigma_m,
            pose_tau_steps: cfg.pose.tau_steps,
            start_nodes: run.start_nodes.clone(),
            truth: run.world.truth().to_vec(),
        },
        agent_params: run.agent_params.clone(),
        report_window,
        cgg_cycle: cgg_cycle(run),
    }
}

/// The run's CGG walk for the agents, if any of them follows it or derives its G2 from it
/// (see [`LaunchSpec::cgg_cycle`]); never built for a patrol that does not use it (a big
/// grid's walk search is costly).
fn cgg_cycle(run: &ResolvedRun) -> Option<Vec<u32>> {
    let uses_walk = run.agent_params.iter().any(|p| match p.patrol {
        PatrolKind::Cgg => true,
        PatrolKind::Sebs | PatrolKind::Gbs => p.patrol_params.sebs.g2 == G2Rule::Auto,
        _ => false,
    });
    uses_walk.then(|| {
        run.ctx
            .cgg_walk()
            .cycle()
            .iter()
            .map(|&v| v as u32)
            .collect()
    })
}

fn world_plan(cfg: &RunConfig, run: &ResolvedRun) -> WorldPlan {
    WorldPlan {
        comms: cfg.comms.clone(),
        faults: run.plan.clone(),
        settle_max_steps: cfg.settle_max_steps,
        stop_at_consensus: cfg
            .consensus
            .stop_at_consensus
            .then(|| consensus_params(&cfg.consensus)),
        settle_rule: crate::run::swarm::settle_rule(run),
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// A journal left by an earlier launch into the same folder belongs to another run: a fresh
/// run starts with empty journals (only a restart within the run replays).
fn fresh_state_dir(out: &Path) -> Result<PathBuf> {
    let d = out.join("state");
    if d.exists() {
        std::fs::remove_dir_all(&d).with_context(|| format!("clearing {}", d.display()))?;
    }
    std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    Ok(d)
}

/// Every service of the swarm, with QoS sized for it; returns the endpoint and the control
/// link.
fn create_services(
    prefix: &str,
    n: usize,
    run: &ResolvedRun,
    opts: &LaunchOptions,
    realtime: bool,
) -> Result<(IoxEndpoint, LinkId)> {
    let iox_cfg = make_swarm_config(prefix, n)?;
    let nodes = run.bundle.graph.node_count();
    let qos = SwarmQos::for_swarm(n, nodes, opts.report_window as usize);
    let mut ep = IoxEndpoint::new(&iox_cfg, "coordinator")?;
    for a in 0..n {
        ep.add_link(&names::down(a), LinkRole::Hold, &qos.down)?;
    }
    ep.add_link(names::UP, LinkRole::Hold, &qos.up)?;
    if realtime {
        ep.add_link(names::GBP, LinkRole::Hold, &qos.gbp)?;
    }
    ep.add_link(names::REPORT, LinkRole::Receive, &qos.report)?;
    let control_link = ep.add_link(names::CONTROL, LinkRole::Send, &qos.control)?;
    Ok((ep, control_link))
}

/// Context for a failure that running out of file descriptors can cause (iceoryx2 then says
/// only `EventCreateError(InternalFailure)`): every agent holds several.
fn fd_hint(agents: usize, what: &str) -> String {
    match supervise::open_files_limit() {
        Some(limit) => format!(
            "{what} for {agents} agents (the open-file limit is {limit}: if that is too few, \
             raise it with `ulimit -n`, e.g. `ulimit -n 65536`)"
        ),
        None => format!("{what} for {agents} agents"),
    }
}

/// How long children started before a failed or interrupted start get to exit (they are
/// SIGTERMed, then SIGKILLed: see [`Children::stop_all`]).
const ABANDON_GRACE: Duration = Duration::from_millis(200);

/// Resolves `cfg`, writes the spec and plan, creates the services and spawns the children.
///
/// A start that fails (no file descriptors left, a binary that will not run) or is
/// interrupted by SIGINT/SIGTERM (checked before each child is spawned: 1 024 of them take
/// a minute) stops whatever it had started and removes its prefix from `/dev/shm`, the
/// management file included; an interrupted one ends with [`Exit::Interrupted`].
pub fn prepare(cfg: &RunConfig, opts: &LaunchOptions, out: &Path) -> Result<Prepared> {
    let run = resolve(cfg)?;
    let prefix = opts.prefix.clone().unwrap_or_else(janitor::fresh_prefix);
    let cleanup = janitor::clean_stale(&prefix).context("cleaning stale iceoryx2 resources")?;
    let mut ep = None;
    let mut kids = Children::default();
    match start(cfg, opts, out, &run, &prefix, &mut ep, &mut kids) {
        Ok(started) => Ok(Prepared {
            setup: run.summary(),
            run,
            prefix,
            cleanup,
            ep,
            control_link: started.control_link,
            kids,
            agent_bin: started.agent_bin,
            args: started.args,
            clock: opts.clock,
            _run_dir: started.run_dir,
        }),
        Err(e) => {
            kids.stop_all(ABANDON_GRACE);
            janitor::release_prefix(&prefix, &mut ep, kids.all_reaped());
            Err(e)
        }
    }
}

/// What [`start`] made besides the endpoint and the children.
struct Started {
    control_link: LinkId,
    agent_bin: PathBuf,
    args: ChildArgs,
    run_dir: RunDir,
}

/// The spec, the plan, the services (into `ep`) and the children (into `kids`), so that the
/// caller can release them whichever step fails.
fn start(
    cfg: &RunConfig,
    opts: &LaunchOptions,
    out: &Path,
    run: &ResolvedRun,
    prefix: &str,
    ep: &mut Option<IoxEndpoint>,
    kids: &mut Children,
) -> Result<Started> {
    let n = cfg.agents;
    let world_bin = locate("swarmrank-world", opts.bin_dir.as_deref())?;
    let agent_bin = locate("swarmrank-agent", opts.bin_dir.as_deref())?;
    let run_dir = RunDir(janitor::run_dir(&std::env::temp_dir(), prefix));
    std::fs::create_dir_all(&run_dir.0)
        .with_context(|| format!("creating {}", run_dir.0.display()))?;
    let spec = spec_for(run, opts.clock, opts.report_window);
    let spec_path = run_dir.0.join(janitor::SPEC_FILE);
    write(&spec_path, &spec.to_bytes()?)?;
    let plan = world_plan(cfg, run).to_bytes(run.run_id);
    write(
        &run_dir.0.join(world_plan::FILE_NAME),
        &plan.map_err(anyhow::Error::msg)?,
    )?;

    // Every service first, with the final QoS; children open them with the same values.
    let (endpoint, control_link) = create_services(prefix, n, run, opts, spec.realtime())
        .with_context(|| fd_hint(n, "creating the iceoryx2 services"))?;
    *ep = Some(endpoint);

    let state_dir = faults::needs_journal(&run.plan)
        .then(|| fresh_state_dir(out))
        .transpose()?;
    let args = ChildArgs {
        spec_path,
        prefix: prefix.to_string(),
        parent: std::process::id().to_string(),
        state_dir,
    };
    interrupted_at(0, n)?;
    kids.spawn(Role::World, &world_bin, &args.world())
        .with_context(|| fd_hint(n, "starting the world"))?;
    for a in 0..n {
        interrupted_at(a, n)?;
        kids.spawn(Role::Agent(a as u16), &agent_bin, &args.agent(a))
            .with_context(|| fd_hint(n, "starting the agents"))?;
    }
    Ok(Started {
        control_link,
        agent_bin,
        args,
        run_dir,
    })
}

/// An error if SIGINT/SIGTERM arrived while `started` of `n` agents were running.
fn interrupted_at(started: usize, n: usize) -> Result<()> {
    if !supervise::stop_requested() {
        return Ok(());
    }
    Err(RunEnded {
        exit: Exit::Interrupted,
        summary: format!(
            "interrupted while starting the swarm ({started} of {n} agents started): they \
             were stopped, nothing ran and no result was written"
        ),
    }
    .into())
}
