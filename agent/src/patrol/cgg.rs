//! CGG (cyclic patrol): one closed walk covering every node, identical for every robot, which
//! each robot follows forever from its own starting point.
//!
//! # Construction (variant [`CggWalk::VARIANT`])
//! patrolling_sim builds its walk with a randomised Hamiltonian / longest-path heuristic plus
//! detours (807 m out-and-back on Cumberland). swarmrank builds the *shortest* closed covering
//! walk it can find instead (module `tour`):
//! 1. the trees hanging off the graph's 2-core are walked depth first (each of their edges is a
//!    bridge, crossed exactly twice, which is optimal);
//! 2. on the 2-core, all-pairs shortest paths (Floyd–Warshall on the edge weights) give the
//!    metric closure, and a TSP tour of it is found by nearest-neighbour tours from every node,
//!    each improved by 2-opt and Or-opt (segments of 1–3 nodes, either orientation), then an
//!    iterated local search (double-bridge kicks from a fixed-seed generator, fixed budget);
//! 3. the tour is expanded back into graph edges (each closure hop becomes its shortest path)
//!    and the hanging-tree excursions are spliced in at their attachment nodes, so consecutive
//!    walk nodes are adjacent and the walk is exactly as long as tour plus excursions.
//!
//! On Cumberland this gives 387.075 m (70 edges): 2 × 144.675 m of hanging trees plus the
//! Held–Karp optimum of the 14-node core (97.725 m), i.e. the shortest covering walk; compare
//! 412.5 m for a depth-first tour of the minimum spanning tree and patrolling_sim's 807 m.
//!
//! The walk visits nodes in tour order and passes through others on the way; every visit counts.
//! It is a pure function of the graph and the weights, so every robot computes the same walk.
//! On small graphs the tour equals the exact (Held–Karp) optimum; see the tests.
//!
//! # Conventions
//! [`CggWalk::nodes`] is closed (first == last); positions along the walk are indices into the
//! open cycle [`CggWalk::cycle`] (`0..period()`), and after the last index the robot continues
//! with index 0. Arc positions are in the unit of the weights the walk was built with (metres
//! for [`CggWalk::build`], steps for the run's [`PatrolContext::cgg_walk`](super::PatrolContext)).

use std::sync::Arc;

use serde::Serialize;

use super::context::validate_costs;
use super::error::PatrolError;
use super::tour::covering_walk;
use super::{PatrolKind, PatrolStrategy};
use crate::map::{EdgeId, NodeId, PatrolGraph};
use crate::rng::SimRng;

/// A closed walk through the patrol graph that covers every node. Serialises its fields for run
/// metadata (`closed` is the walk, `cost` and `length_m` one lap).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CggWalk {
    /// Closed form: `closed[0] == closed[len - 1]`.
    closed: Vec<NodeId>,
    /// `edges[i]` joins `closed[i]` and `closed[i + 1]` (the lightest parallel edge).
    edges: Vec<EdgeId>,
    /// `arc[i]`: weight travelled from index 0 to index i; `arc[period] == cost`.
    arc: Vec<f64>,
    cost: f64,
    length_m: f64,
    covers_all: bool,
}

impl CggWalk {
    /// Name of the construction, for run metadata.
    pub const VARIANT: &'static str = "tsp-closure-2opt-oropt-ils";

    /// The shortest covering walk by corridor length in metres.
    ///
    /// # Errors
    /// Empty or disconnected graph.
    pub fn build(graph: &PatrolGraph) -> Result<Self, PatrolError> {
        let w: Vec<f64> = graph.edges().iter().map(|e| e.length_m).collect();
        Self::build_with_costs(graph, &w)
    }

    /// The shortest covering walk for arbitrary per-edge weights (e.g. travel time in steps).
    ///
    /// # Errors
    /// Empty or disconnected graph, or a weight table that does not fit the graph.
    pub fn build_with_costs(graph: &PatrolGraph, weights: &[f64]) -> Result<Self, PatrolError> {
        if graph.node_count() == 0 {
            return Err(PatrolError::EmptyGraph);
        }
        if !graph.is_connected() {
            return Err(PatrolError::Disconnected);
        }
        validate_costs(graph, weights)?;
        Ok(Self::build_validated(graph, weights))
    }

    /// As [`Self::build_with_costs`] for inputs already validated (non-empty, connected, one
    /// finite non-negative weight per edge).
    pub(crate) fn build_validated(graph: &PatrolGraph, weights: &[f64]) -> Self {
        let n = graph.node_count();
        let weighted: Vec<(usize, usize, f64)> = graph
            .edges()
            .iter()
            .zip(weights)
            .map(|(e, &w)| (e.a, e.b, w))
            .collect();
        Self::from_cycle_validated(graph, weights, covering_walk(n, &weighted))
    }

    /// The walk along `cycle` (an open cycle as [`Self::cycle`] gives it), for a walk built
    /// elsewhere: a process of a launch takes the coordinator's instead of searching for it
    /// again (the search is the bulk of an agent's start-up on a big map). Equal to the walk
    /// [`Self::build_with_costs`] gives when `cycle` is that walk's cycle.
    ///
    /// # Errors
    /// A weight table that does not fit the graph, or a cycle that is empty, names a node
    /// outside the graph, or steps between two nodes no edge joins.
    pub fn from_cycle(
        graph: &PatrolGraph,
        weights: &[f64],
        cycle: &[NodeId],
    ) -> Result<Self, PatrolError> {
        validate_costs(graph, weights)?;
        let n = graph.node_count();
        let bad = |node: NodeId| PatrolError::UnknownNode {
            node,
            node_count: n,
        };
        let (&first, _) = cycle.split_first().ok_or(PatrolError::EmptyGraph)?;
        if let Some(&v) = cycle.iter().find(|&&v| v >= n) {
            return Err(bad(v));
        }
        if n > 1 {
            for (i, &u) in cycle.iter().enumerate() {
                let v = cycle.get(i + 1).copied().unwrap_or(first);
                if lightest_edge(graph, weights, u, v) == usize::MAX {
                    return Err(PatrolError::BadParameter {
                        name: "cgg walk",
                        value: format!("no edge joins nodes {u} and {v}"),
                    });
                }
            }
        }
        Ok(Self::from_cycle_validated(graph, weights, cycle.to_vec()))
    }

    fn from_cycle_validated(graph: &PatrolGraph, weights: &[f64], cycle: Vec<NodeId>) -> Self {
        let n = graph.node_count();
        let period = cycle.len();
        let mut edges = Vec::with_capacity(period);
        let mut arc = Vec::with_capacity(period + 1);
        arc.push(0.0);
        let (mut cost, mut length_m) = (0.0, 0.0);
        if n > 1 {
            for i in 0..period {
                let (u, v) = (cycle[i], cycle[(i + 1) % period]);
                let e = lightest_edge(graph, weights, u, v);
                edges.push(e);
                cost += weights[e];
                length_m += graph.edge(e).length_m;
                arc.push(cost);
            }
        } else {
            arc.push(0.0);
        }
        let mut seen = vec![false; n];
        for &v in &cycle {
            seen[v] = true;
        }
        let mut closed = cycle;
        closed.push(closed[0]);
        CggWalk {
            closed,
            edges,
            arc,
            cost,
            length_m,
            covers_all: seen.iter().all(|&s| s),
        }
    }

    /// The closed walk: first == last.
    pub fn nodes(&self) -> &[NodeId] {
        &self.closed
    }
    /// The open cycle (closed walk without its repeated last node); index positions refer here.
    pub fn cycle(&self) -> &[NodeId] {
        &self.closed[..self.period()]
    }
    /// Number of positions in one lap (walk edges, or 1 for a single-node graph).
    pub fn period(&self) -> usize {
        (self.closed.len() - 1).max(1)
    }
    /// Edge ids along the walk: `edges()[i]` joins positions i and i+1.
    pub fn edges(&self) -> &[EdgeId] {
        &self.edges
    }
    /// Total weight of one lap, in the build weight unit.
    pub fn cost(&self) -> f64 {
        self.cost
    }
    /// Total corridor length of one lap in metres.
    pub fn length_m(&self) -> f64 {
        self.length_m
    }
    /// Whether every node of the graph occurs in the walk (always true for a connected graph).
    pub fn covers_all(&self) -> bool {
        self.covers_all
    }
    /// Weight travelled from position 0 to position `index` (`index <= period()`).
    pub fn arc_at(&self, index: usize) -> f64 {
        self.arc[index]
    }
    /// The first position of `node` in the cycle (patrolling_sim's joining rule).
    pub fn first_index_of(&self, node: NodeId) -> Option<usize> {
        self.cycle().iter().position(|&v| v == node)
    }
    /// The next position of `node` strictly after `index`, going round the cycle.
    pub fn next_index_of(&self, node: NodeId, index: usize) -> Option<usize> {
        let p = self.period();
        (1..=p)
            .map(|k| (index + k) % p)
            .find(|&i| self.closed[i] == node)
    }

    /// Starting points for `n_agents` robots spread evenly along the walk: robot k takes the
    /// position whose arc is nearest (round the cycle) to `k · cost / n_agents`, among positions
    /// on nodes no earlier robot took (the grid holds one robot per cell). Only when there are
    /// more robots than nodes are nodes shared (distinct positions first, then any).
    /// Returns `(node, position)` per robot.
    pub fn start_positions(&self, n_agents: usize) -> Vec<(NodeId, usize)> {
        let p = self.period();
        let n_nodes = self.closed.iter().copied().max().map_or(0, |m| m + 1);
        let mut node_taken = vec![false; n_nodes];
        let mut pos_taken = vec![false; p];
        let mut out = Vec::with_capacity(n_agents);
        for k in 0..n_agents {
            let target = self.cost * k as f64 / n_agents as f64;
            let circ = |i: usize| {
                let d = (self.arc[i] - target).abs();
                d.min(self.cost - d)
            };
            let nearest = |ok: &dyn Fn(usize) -> bool| {
                (0..p)
                    .filter(|&i| ok(i))
                    .min_by(|&a, &b| circ(a).total_cmp(&circ(b)).then(a.cmp(&b)))
            };
            let pick = nearest(&|i| !node_taken[self.closed[i]] && !pos_taken[i])
                .or_else(|| nearest(&|i| !pos_taken[i]))
                .or_else(|| nearest(&|_| true))
                .unwrap_or(0);
            node_taken[self.closed[pick]] = true;
            pos_taken[pick] = true;
            out.push((self.closed[pick], pick));
        }
        out
    }
}

/// The lightest edge joining `u` and `v` (ties to the lower edge id).
fn lightest_edge(graph: &PatrolGraph, weights: &[f64], u: NodeId, v: NodeId) -> EdgeId {
    graph
        .neighbours(u)
        .iter()
        .filter(|nb| nb.node == v)
        .map(|nb| nb.edge)
        .min_by(|&a, &b| weights[a].total_cmp(&weights[b]).then(a.cmp(&b)))
        .unwrap_or(usize::MAX)
}

/// A robot following a [`CggWalk`].
#[derive(Debug, Clone)]
pub struct CggStrategy {
    walk: Arc<CggWalk>,
    /// The position the robot was assigned (even spacing), used if it starts on that node.
    preferred: Option<usize>,
    pos: usize,
}

impl CggStrategy {
    /// `preferred` is the robot's assigned position (from [`CggWalk::start_positions`]) or
    /// `None` to join at the first occurrence of its start node.
    pub fn new(walk: Arc<CggWalk>, preferred: Option<usize>) -> Self {
        CggStrategy {
            walk,
            preferred,
            pos: 0,
        }
    }
    /// Current position in the walk (the index of the node last reached).
    pub fn position(&self) -> usize {
        self.pos
    }
    pub fn walk(&self) -> &Arc<CggWalk> {
        &self.walk
    }
    fn next_target(&self) -> NodeId {
        self.walk.closed[(self.pos + 1) % self.walk.period()]
    }
}

impl PatrolStrategy for CggStrategy {
    fn kind(&self) -> PatrolKind {
        PatrolKind::Cgg
    }

    fn first_target(&mut self, start: NodeId, _step: u64, _rng: &mut SimRng) -> NodeId {
        self.pos = match self.preferred {
            Some(p) if p < self.walk.period() && self.walk.closed[p] == start => p,
            _ => match self.walk.first_index_of(start) {
                Some(p) => p,
                None => return start, // not a node of the graph: stay
            },
        };
        self.next_target()
    }

    /// Advances along the walk. If the robot reached a node other than the expected one (a
    /// world fallback after a failed goal), it rejoins at that node's next occurrence.
    fn on_arrival(&mut self, node: NodeId, _step: u64, _rng: &mut SimRng) -> NodeId {
        let expected = (self.pos + 1) % self.walk.period();
        if self.walk.closed[expected] == node {
            self.pos = expected;
        } else if let Some(p) = self.walk.next_index_of(node, self.pos) {
            self.pos = p;
        } else {
            return node;
        }
        self.next_target()
    }

    fn on_peer_visit(&mut self, _peer: u32, _node: NodeId, _next: NodeId, _step: u64) {}
}
