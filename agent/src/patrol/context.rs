//! What every patrol strategy of one run shares: the graph's adjacency with edge costs in steps,
//! the team size, the CGG walk (built once, on first use) and the strategy parameters.
//!
//! Strategies hold an `Arc<PatrolContext>`, so a team of N robots keeps one copy of the graph
//! and one walk, and each strategy stays `Send` and cheap to create.

use std::fmt;
use std::str::FromStr;
use std::sync::{Arc, OnceLock};

use serde::{Deserialize, Serialize};

use super::cgg::CggWalk;
use super::error::PatrolError;
use crate::map::{NodeId, PatrolGraph};

/// A neighbour as a strategy sees it: the node across the edge and the edge's cost in steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostedNeighbour {
    pub node: NodeId,
    pub edge: usize,
    pub cost_steps: f64,
}

/// The shared, immutable patrol setting of one run.
#[derive(Debug)]
pub struct PatrolContext {
    graph: PatrolGraph,
    edge_cost_steps: Vec<f64>,
    team_size: usize,
    /// CSR adjacency in the graph's neighbour order (ascending neighbour id).
    adj_start: Vec<usize>,
    adj: Vec<CostedNeighbour>,
    cgg: OnceLock<Arc<CggWalk>>,
}

impl PatrolContext {
    /// Validates and builds the shared context. `edge_cost_steps[e]` is the travel time of edge
    /// `e` in steps (the world's grid path length between the two node cells).
    ///
    /// # Errors
    /// Empty or disconnected graph, a cost table of the wrong length or with a negative or
    /// non-finite cost, or a team of zero robots.
    pub fn new(
        graph: &PatrolGraph,
        edge_cost_steps: &[f64],
        team_size: usize,
    ) -> Result<Arc<Self>, PatrolError> {
        validate_graph(graph)?;
        validate_costs(graph, edge_cost_steps)?;
        if team_size == 0 {
            return Err(PatrolError::EmptyTeam);
        }
        let mut adj_start = Vec::with_capacity(graph.node_count() + 1);
        let mut adj = Vec::with_capacity(2 * graph.edge_count());
        adj_start.push(0);
        for v in 0..graph.node_count() {
            adj.extend(graph.neighbours(v).iter().map(|nb| CostedNeighbour {
                node: nb.node,
                edge: nb.edge,
                cost_steps: edge_cost_steps[nb.edge],
            }));
            adj_start.push(adj.len());
        }
        Ok(Arc::new(PatrolContext {
            graph: graph.clone(),
            edge_cost_steps: edge_cost_steps.to_vec(),
            team_size,
            adj_start,
            adj,
            cgg: OnceLock::new(),
        }))
    }

    pub fn graph(&self) -> &PatrolGraph {
        &self.graph
    }
    pub fn node_count(&self) -> usize {
        self.graph.node_count()
    }
    pub fn team_size(&self) -> usize {
        self.team_size
    }
    pub fn edge_cost_steps(&self) -> &[f64] {
        &self.edge_cost_steps
    }
    /// Neighbours of `v` with their edge costs, by ascending neighbour id.
    ///
    /// # Panics
    /// If `v` is not a node of the graph (a programming error).
    pub fn neighbours(&self, v: NodeId) -> &[CostedNeighbour] {
        &self.adj[self.adj_start[v]..self.adj_start[v + 1]]
    }

    /// The run's CGG walk, minimising travel time in steps (the cost table), built on first use
    /// and then shared by every robot.
    pub fn cgg_walk(&self) -> &Arc<CggWalk> {
        self.cgg
            .get_or_init(|| Arc::new(CggWalk::build_validated(&self.graph, &self.edge_cost_steps)))
    }

    /// Uses `walk` as the run's CGG walk instead of building it on first use (a launch's
    /// agents take the coordinator's: every process would otherwise search for the same
    /// walk). False if the walk was built or given already (it is left as it was).
    pub fn give_cgg_walk(&self, walk: CggWalk) -> bool {
        self.cgg.set(Arc::new(walk)).is_ok()
    }

    /// The run's CGG walk if it was built or given already (never builds it).
    pub fn cgg_walk_if_built(&self) -> Option<&Arc<CggWalk>> {
        self.cgg.get()
    }

    /// Mean edge cost in steps with every edge floored at `edge_min` (the SEBS weight).
    pub fn mean_edge_weight(&self, edge_min: f64) -> f64 {
        if self.edge_cost_steps.is_empty() {
            return edge_min.max(1.0);
        }
        let sum: f64 = self.edge_cost_steps.iter().map(|&c| c.max(edge_min)).sum();
        sum / self.edge_cost_steps.len() as f64
    }

    /// The SEBS/GBS saturation gain G2 that `params` asks for in this context.
    pub fn resolve_g2(&self, params: &SebsParams) -> f64 {
        match params.g2 {
            G2Rule::Fixed(v) => v,
            G2Rule::Auto => {
                let period = self.cgg_walk().cost() / self.team_size as f64;
                (period / self.mean_edge_weight(params.edge_min_steps)).max(1.0)
            }
        }
    }
}

fn validate_graph(graph: &PatrolGraph) -> Result<(), PatrolError> {
    if graph.node_count() == 0 {
        return Err(PatrolError::EmptyGraph);
    }
    if !graph.is_connected() {
        return Err(PatrolError::Disconnected);
    }
    Ok(())
}

/// Checks a per-edge weight table against `graph`.
pub(crate) fn validate_costs(graph: &PatrolGraph, costs: &[f64]) -> Result<(), PatrolError> {
    if costs.len() != graph.edge_count() {
        return Err(PatrolError::CostTableLength {
            expected: graph.edge_count(),
            got: costs.len(),
        });
    }
    if let Some((edge, &cost)) = costs
        .iter()
        .enumerate()
        .find(|(_, c)| !c.is_finite() || **c < 0.0)
    {
        return Err(PatrolError::BadCost { edge, cost });
    }
    Ok(())
}

/// How the SEBS/GBS saturation gain G2 is chosen.
///
/// `Auto` (the default) makes G2 dimensionless and map-independent: it is the gain of a node that
/// has been idle for one *ideal patrol period* `T = C / N` (C = the CGG walk's travel time in
/// steps, the shortest closed walk covering all nodes; N = team size), seen across an edge of
/// mean weight `w̄` (edge costs floored at `edge_min`): `G2 = T / w̄`, never below 1. Below that
/// idleness the posterior rises exponentially from G1, so neighbours idle for different fractions
/// of a period get clearly different P; nodes left idle for longer than an evenly spread team
/// would allow saturate at P = 1 and are then separated only by the intention term and the
/// seeded tie-break. patrolling_sim's G2 = 100 (seconds over pixels) lies far above its gains,
/// which leaves P nearly flat; the auto rule keeps the exponential in the range the gains use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum G2Rule {
    #[default]
    Auto,
    Fixed(f64),
}

impl fmt::Display for G2Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            G2Rule::Auto => f.write_str("auto"),
            G2Rule::Fixed(v) => write!(f, "{v}"),
        }
    }
}

impl FromStr for G2Rule {
    type Err = PatrolError;
    /// `"auto"` or a positive number.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        if t.eq_ignore_ascii_case("auto") {
            return Ok(G2Rule::Auto);
        }
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 => Ok(G2Rule::Fixed(v)),
            _ => Err(PatrolError::BadParameter {
                name: "g2",
                value: s.to_string(),
            }),
        }
    }
}

/// SEBS / GBS constants (docs/patrolling.md), costs and idleness in steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SebsParams {
    /// Posterior at zero gain, in (0, 1). patrolling_sim: 0.1.
    pub g1: f64,
    pub g2: G2Rule,
    /// Floor on the edge weight in steps (patrolling_sim HEAD: 1).
    pub edge_min_steps: f64,
}

impl Default for SebsParams {
    fn default() -> Self {
        SebsParams {
            g1: 0.1,
            g2: G2Rule::Auto,
            edge_min_steps: 1.0,
        }
    }
}

impl SebsParams {
    pub(crate) fn validate(&self) -> Result<(), PatrolError> {
        if !(self.g1 > 0.0 && self.g1 < 1.0) {
            return Err(PatrolError::BadParameter {
                name: "g1",
                value: self.g1.to_string(),
            });
        }
        if let G2Rule::Fixed(v) = self.g2
            && !(v.is_finite() && v > 0.0)
        {
            return Err(PatrolError::BadParameter {
                name: "g2",
                value: v.to_string(),
            });
        }
        if !(self.edge_min_steps.is_finite() && self.edge_min_steps > 0.0) {
            return Err(PatrolError::BadParameter {
                name: "edge_min",
                value: self.edge_min_steps.to_string(),
            });
        }
        Ok(())
    }
}

/// Where a CGG robot joins the walk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CggStart {
    /// Robot k of N takes `walk.start_positions(N)[k]` (evenly spaced by travel time); the world
    /// should place it on that node. If it starts elsewhere, `FirstOccurrence` applies.
    #[default]
    EvenSpacing,
    /// Join at the first occurrence of the start node in the walk (patrolling_sim), for starts
    /// from `initial_poses.txt`.
    FirstOccurrence,
}

/// Parameters of every strategy; each strategy reads its own part.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct PatrolParams {
    pub sebs: SebsParams,
    pub cgg_start: CggStart,
}
