//! Turns a [`RunConfig`] into everything a run needs: the map, the world, the patrol context,
//! start nodes and the agents' parameters. Shared by the in-process runner and the launcher.

use std::sync::Arc;

use anyhow::{Context, Result, bail};
use serde::Serialize;
use swarmrank_agent::error_text::number;
use swarmrank_agent::machine::AgentParams;
use swarmrank_agent::machine::params::TeamSettings;
use swarmrank_agent::map::{MapBundle, NodeId, files};
use swarmrank_agent::patrol::{
    CggStart, G2Rule, PatrolContext, PatrolKind, PatrolParams, SebsParams,
};
use swarmrank_agent::rng::{Stream, rng_for};
use swarmrank_sim_world::faults::FaultPlan;
use swarmrank_sim_world::field::{BetaFieldParams, Calibration, Centre, MisorderDefinition};
use swarmrank_sim_world::grid::GridConfig;
use swarmrank_sim_world::world::{World, WorldParams};

use crate::config::{RunConfig, StartPlacement};

/// Monte Carlo draws behind a mis-ordering → σ conversion. The calibration uses its own fixed
/// seed, so σ depends only on (node count, α, β, level), never on the run seed: every seed of a
/// condition sees the same noise level.
pub const CALIBRATION_DRAWS: usize = 2000;
pub const CALIBRATION_SEED: u64 = 0x5157_4152_4d52_4e4b;
/// Smallest σ used for the inverse-variance precision (see [`resolve_with_sigma`]).
pub const SIGMA_FLOOR: f64 = 1e-3;

/// A run ready to start.
pub struct ResolvedRun {
    pub config: RunConfig,
    pub bundle: MapBundle,
    pub patrol: PatrolKind,
    pub sigma: f64,
    pub world: World,
    pub ctx: Arc<PatrolContext>,
    pub start_nodes: Vec<NodeId>,
    pub start_rule: &'static str,
    pub agent_params: Vec<AgentParams>,
    pub run_id: u64,
    /// The fault plan's timeline (empty without faults).
    pub plan: FaultPlan,
    /// What was adjusted or looked wrong in the input (the map loader's cross-checks, a cell
    /// size that did not fit): logged at `warn` when resolved, and in run.json.
    pub warnings: Vec<String>,
}

/// What a run reports about how it was set up (goes into run.json).
#[derive(Debug, Clone, Serialize)]
pub struct SetupSummary {
    pub map: String,
    pub nodes: usize,
    pub edges: usize,
    pub cell_size_m: f64,
    pub grid_width: u32,
    pub grid_height: u32,
    pub sigma: f64,
    pub misorder: Option<f64>,
    pub measurement_precision: f64,
    pub start_rule: &'static str,
    pub start_nodes: Vec<NodeId>,
    pub cgg_walk_length_m: Option<f64>,
    pub sebs_g2: Option<f64>,
    pub field_centre: [f64; 2],
    pub truth: Vec<f64>,
    /// See [`ResolvedRun::warnings`].
    pub warnings: Vec<String>,
}

/// Nodes per Monte Carlo field of the mis-ordering calibration at most: broughton's 163, the
/// largest shipped map (whose σ stays what it was). The calibration keeps every pair gap of
/// every field (`draws · n(n−1)/2`, 211 MB at 163 nodes), so a 10 000-node map would need
/// 800 GB; and each pair is two independent Beta values whatever the field's size, so the
/// mean pair probability does not depend on the node count — fewer nodes per field only
/// means fewer samples.
pub const CALIBRATION_MAX_FIELD_NODES: usize = 163;

/// σ for a mis-ordering level on a graph of `n_nodes` nodes (Bayes-error definition).
pub fn sigma_for_misorder(n_nodes: usize, alpha: f64, beta: f64, misorder: f64) -> Result<f64> {
    if misorder == 0.0 {
        return Ok(0.0);
    }
    let mut rng = rng_for(CALIBRATION_SEED, Stream::Calibration);
    let cal = Calibration::new(
        n_nodes.min(CALIBRATION_MAX_FIELD_NODES),
        alpha,
        beta,
        CALIBRATION_DRAWS,
        MisorderDefinition::default(),
        &mut rng,
    )?;
    Ok(cal.sigma_for(misorder)?)
}

pub fn resolve(config: &RunConfig) -> Result<ResolvedRun> {
    resolve_with_sigma(config, None)
}

/// Like [`resolve`], with σ supplied by a caller that already calibrated (the sweep).
pub fn resolve_with_sigma(config: &RunConfig, sigma: Option<f64>) -> Result<ResolvedRun> {
    config.validate()?;
    let bundle =
        files::resolve(&config.map).with_context(|| format!("loading map `{}`", config.map))?;
    let nodes = bundle.graph.node_count();
    if nodes == 0 {
        bail!(
            "`map` = `{}`: the map has no nodes (a patrol graph needs at least one vertex)",
            config.map
        );
    }
    if config.consensus.top_k > nodes {
        bail!(
            "`consensus.top_k` ({}) is more than the {nodes} nodes of `{}`",
            config.consensus.top_k,
            bundle.name
        );
    }
    check_pose_error(config, &bundle)?;
    let patrol: PatrolKind = config
        .patrol
        .parse()
        .with_context(|| "in `patrol`".to_string())?;
    let graph = &bundle.graph;
    let sigma = match (sigma, config.noise.sigma, config.noise.misorder) {
        (Some(s), _, _) => s,
        (None, Some(s), _) => s,
        (None, None, Some(m)) => {
            sigma_for_misorder(graph.node_count(), config.field.alpha, config.field.beta, m)?
        }
        (None, None, None) => bail!("no noise level given"),
    };
    let precision = config.estimators.measurement_precision;
    // σ = 0 (0 % mis-ordering) would give infinite precision: exact readings are weighted as
    // readings with σ = SIGMA_FLOOR instead, which changes no mean (all readings are equal).
    let p = precision.precision(sigma.max(SIGMA_FLOOR)).with_context(|| {
        format!(
            "measurement precision 1/σ² is undefined for σ = {}; set `estimators.measurement_precision` to a number",
            number(sigma)
        )
    })?;
    let field = BetaFieldParams {
        alpha: config.field.alpha,
        beta: config.field.beta,
        centre: match config.field.centre {
            Some([x, y]) => Centre::At { x, y },
            None => Centre::UniformInBounds,
        },
    };
    let mut world = World::new(
        &bundle,
        WorldParams {
            cell_size_m: config.cell_size,
            agents: config.agents,
            seed: config.seed,
            sigma,
            field,
            pose: config.pose,
        },
    )?;
    let ctx = PatrolContext::new(graph, &world.edge_cost_steps(graph), config.agents)?;
    let (start_nodes, start_rule, cgg_start) = choose_starts(config, &bundle, &ctx, patrol)?;
    world.place_agents(&start_nodes)?;
    let run_id = run_id(config);
    let patrol_params = PatrolParams {
        sebs: SebsParams {
            g2: config.sebs_g2.map_or(G2Rule::Auto, G2Rule::Fixed),
            ..SebsParams::default()
        },
        cgg_start,
    };
    let team = TeamSettings {
        team_size: config.agents,
        run_id,
        seed: config.seed,
        patrol,
        patrol_params,
        measurement_precision: p,
        anti_entropy_every: config.anti_entropy_period(),
        schedule: config.estimators.schedule(),
    };
    let agent_params = (0..config.agents)
        .map(|id| AgentParams::for_team(id as u16, &team, &config.estimators))
        .collect();
    let mut warnings = bundle.warnings.clone();
    for snap in world.grid().snaps() {
        if let Some(first) = snap.displaced_by {
            warnings.push(format!(
                "vertices {first} and {} of `{}` are at one position: vertex {} was moved {} \
                 cell(s) to the nearest free cell",
                snap.node, bundle.name, snap.node, snap.moved_cells
            ));
        }
    }
    let used = world.grid().cell_m();
    let asked = config.cell_size.unwrap_or(GridConfig::DEFAULT_CELL_M);
    if used != asked {
        warnings.push(format!(
            "a {} m cell does not fit `{}` (a doorway closes, or nodes share or lack a \
             free cell): the grid uses {used} m cells",
            number(asked),
            bundle.name
        ));
    }
    for w in &warnings {
        tracing::warn!("{w}");
    }
    Ok(ResolvedRun {
        warnings,
        config: config.clone(),
        bundle,
        patrol,
        sigma,
        world,
        ctx,
        start_nodes,
        start_rule,
        agent_params,
        run_id,
        plan: config.fault_plan()?,
    })
}

/// A localisation error larger than the whole map attributes every reading to a node the
/// robot may be nowhere near: refused, naming `pose.sigma_m` (`--pose-sigma-m`).
fn check_pose_error(config: &RunConfig, bundle: &MapBundle) -> Result<()> {
    let nodes = bundle.graph.nodes();
    let span = |f: fn(&swarmrank_agent::map::Node) -> f64| {
        let lo = nodes.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi = nodes.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        hi - lo
    };
    let extent = span(|n| n.x).hypot(span(|n| n.y));
    let sigma = config.pose.sigma_m;
    if extent > 0.0 && sigma > extent {
        bail!(
            "`pose.sigma_m` = {} m is more than the whole map `{}` ({extent:.1} m corner to \
             corner): every reading would be attributed to a node the robot may be nowhere near",
            number(sigma),
            bundle.name
        );
    }
    Ok(())
}

fn choose_starts(
    config: &RunConfig,
    bundle: &MapBundle,
    ctx: &Arc<PatrolContext>,
    patrol: PatrolKind,
) -> Result<(Vec<NodeId>, &'static str, CggStart)> {
    let n = config.agents;
    let poses =
        || swarmrank_agent::map::initial_poses::start_vertices(&bundle.name, n, &bundle.graph);
    let even = || -> Vec<NodeId> {
        if patrol == PatrolKind::Cgg {
            ctx.cgg_walk()
                .start_positions(n)
                .into_iter()
                .map(|(node, _)| node)
                .collect()
        } else {
            spread_nodes(&bundle.graph, n)
        }
    };
    Ok(match (config.start, patrol) {
        (StartPlacement::Poses, _) => match poses() {
            Some(v) => (v, "initial_poses", CggStart::FirstOccurrence),
            None => bail!(
                "initial_poses.txt has no entry `{}_{}`; use `start = \"even\"`",
                bundle.name,
                n
            ),
        },
        (StartPlacement::Even, _) | (StartPlacement::Auto, PatrolKind::Cgg) => {
            (even(), "even", CggStart::EvenSpacing)
        }
        (StartPlacement::Auto, _) => match poses() {
            Some(v) => (v, "initial_poses", CggStart::FirstOccurrence),
            None => (even(), "even", CggStart::EvenSpacing),
        },
    })
}

/// Farthest-point sampling of `n` nodes (Euclidean), from node 0; nodes repeat once every
/// node is taken, and the world then places extra robots on the nearest free cells.
pub fn spread_nodes(graph: &swarmrank_agent::map::PatrolGraph, n: usize) -> Vec<NodeId> {
    let count = graph.node_count();
    let mut out = Vec::with_capacity(n);
    let mut dist = vec![f64::INFINITY; count];
    let mut next = 0;
    while out.len() < n {
        out.push(next);
        for (v, d) in dist.iter_mut().enumerate() {
            *d = d.min(graph.distance_m(next, v));
        }
        next = (0..count)
            .max_by(|&a, &b| dist[a].total_cmp(&dist[b]).then(b.cmp(&a)))
            .unwrap_or(0);
    }
    out
}

/// A run identity derived from the config, so equal configs have equal ids (determinism) and
/// runs of different seeds or conditions never accept each other's messages.
fn run_id(config: &RunConfig) -> u64 {
    let text = toml::to_string(config).unwrap_or_default();
    swarmrank_agent::run_id::fnv1a64(text.bytes())
}

impl ResolvedRun {
    pub fn summary(&self) -> SetupSummary {
        let grid = self.world.grid();
        let (cx, cy) = self.world.field().centre();
        SetupSummary {
            map: self.bundle.name.clone(),
            nodes: self.bundle.graph.node_count(),
            edges: self.bundle.graph.edge_count(),
            cell_size_m: grid.cell_m(),
            grid_width: grid.grid().width(),
            grid_height: grid.grid().height(),
            sigma: self.sigma,
            misorder: if self.config.noise.sigma.is_some() {
                None
            } else {
                self.config.noise.misorder
            },
            measurement_precision: self
                .agent_params
                .first()
                .map_or(0.0, |p| p.measurement_precision),
            start_rule: self.start_rule,
            start_nodes: self.start_nodes.clone(),
            cgg_walk_length_m: (self.patrol == PatrolKind::Cgg)
                .then(|| self.ctx.cgg_walk().length_m()),
            sebs_g2: matches!(self.patrol, PatrolKind::Sebs | PatrolKind::Gbs).then(|| {
                self.ctx
                    .resolve_g2(&self.agent_params[0].patrol_params.sebs)
            }),
            field_centre: [cx, cy],
            truth: self.world.truth().to_vec(),
            warnings: self.warnings.clone(),
        }
    }
}
