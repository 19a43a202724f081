//! One robot's share of the factor graph: the variables it owns, the edge factors it holds,
//! and the messages on every factor–variable edge that touches either, with GBP's update
//! rules on the cut edges (the same formulas as [`crate::estimate::gbp`], docs/model.md
//! §4–§5, written once in [`crate::estimate::gbp_message`]) and an exact solve of the patch
//! inside ([`super::patch_solve`]).
//!
//! An edge touching an owned node is kept here whatever holds its factor. On a *cut* edge
//! (one end owned here, the other elsewhere) its messages are each either *computed here*
//! (the factor's outputs when the factor is here; the owned end's variable → factor message,
//! the cavity of its patch marginal) or *received* (the rest, from the robot that computes
//! them, latest stamp wins). An edge with both ends here is an exact coupling of the patch
//! system and carries no message. A local iteration takes the received copies as they stand,
//! solves the patch exactly, and recomputes what is computed here, so every message a robot
//! handles brings its whole patch to equilibrium with its boundary. At the fixed point of
//! every patch the means are the exact solve of the whole graph (see [`super::patch_solve`]
//! for why; walk-summable, so asynchronous schedules with stale messages converge).

use super::Stamp;
use super::patch_solve::PatchSolve;
use crate::estimate::gbp_message::{cavity, damped, through_edge};
use crate::estimate::model::{GbpParams, ModelError};
use crate::map::{NodeId, PatrolGraph};

/// One robot's measurement factor at an owned node, as last heard (or recorded, for the
/// robot itself).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct UnaryRow {
    pub robot: u16,
    pub count: u32,
    pub prec: f64,
    pub sum: f64,
}

/// An edge touching an owned node. End index 0 is `a`, 1 is `b`.
#[derive(Debug, Clone)]
pub(super) struct EdgeState {
    pub edge: u32,
    pub w: f64,
    pub ends: [u32; 2],
    pub factor_here: bool,
    /// Which ends this robot owns.
    pub end_here: [bool; 2],
    /// Factor → end messages `[η, Λ]`.
    pub to_end: [[f64; 2]; 2],
    /// End → factor messages `[η, Λ]`.
    pub from_end: [[f64; 2]; 2],
    /// Stamps of the received copies of `to_end` and `from_end`.
    pub to_stamp: [Option<Stamp>; 2],
    pub from_stamp: [Option<Stamp>; 2],
}

/// An owned variable.
#[derive(Debug, Clone)]
pub(super) struct Variable {
    pub node: u32,
    /// Measurement factors by robot id ascending (the fixed summation order).
    pub rows: Vec<UnaryRow>,
    /// Incident edges as (local edge index, this node's end), in neighbour order.
    pub incident: Vec<(u32, u8)>,
    pub belief: [f64; 2],
}

#[derive(Debug, Clone)]
pub(super) struct LocalGraph {
    pub vars: Vec<Variable>,
    pub edges: Vec<EdgeState>,
    /// Local variable index of every node (`u32::MAX`: not owned).
    pub var_of: Vec<u32>,
    /// Local edge index of every graph edge (`u32::MAX`: touches no owned node).
    pub edge_of: Vec<u32>,
    damping: f64,
    patch: PatchSolve,
    /// Each variable's `[Σ η, Σ Λ]` of measurement factors and incoming cut-edge messages
    /// as of the last patch solve (its input).
    unary: Vec<[f64; 2]>,
    /// That solve's output (empty before the first).
    solved: Vec<[f64; 2]>,
}

#[inline]
fn change(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).abs().max((a[1] - b[1]).abs())
}

impl LocalGraph {
    /// The patch of robot `me` under `owner` (one owner per node), all messages zero.
    pub fn new(
        graph: &PatrolGraph,
        params: GbpParams,
        owner: impl Fn(NodeId) -> u16,
        me: u16,
    ) -> Result<LocalGraph, ModelError> {
        let weights = params.edge_weights(graph)?;
        let n = graph.node_count();
        let mut var_of = vec![u32::MAX; n];
        let mut vars = Vec::new();
        for i in (0..n).filter(|&i| owner(i) == me) {
            var_of[i] = vars.len() as u32;
            vars.push(Variable {
                node: i as u32,
                rows: Vec::new(),
                incident: Vec::new(),
                belief: [0.0; 2],
            });
        }
        let mut edge_of = vec![u32::MAX; graph.edge_count()];
        let mut edges = Vec::new();
        for (id, e) in graph.edges().iter().enumerate() {
            let end_here = [owner(e.a) == me, owner(e.b) == me];
            if e.a == e.b || !(end_here[0] || end_here[1]) {
                continue;
            }
            edge_of[id] = edges.len() as u32;
            edges.push(EdgeState {
                edge: id as u32,
                w: weights[id],
                ends: [e.a as u32, e.b as u32],
                factor_here: end_here[0],
                end_here,
                to_end: [[0.0; 2]; 2],
                from_end: [[0.0; 2]; 2],
                to_stamp: [None; 2],
                from_stamp: [None; 2],
            });
        }
        for v in &mut vars {
            for nb in graph.neighbours(v.node as usize) {
                let le = edge_of[nb.edge];
                if le == u32::MAX {
                    continue; // a self-loop
                }
                let end = u8::from(edges[le as usize].ends[0] != v.node);
                v.incident.push((le, end));
            }
        }
        let internal: Vec<(u32, u32, f64)> = edges
            .iter()
            .filter(|e| e.end_here == [true, true])
            .map(|e| (var_of[e.ends[0] as usize], var_of[e.ends[1] as usize], e.w))
            .collect();
        Ok(LocalGraph {
            patch: PatchSolve::new(vars.len(), &internal),
            unary: vec![[0.0; 2]; vars.len()],
            solved: Vec::new(),
            vars,
            edges,
            var_of,
            edge_of,
            damping: params.damping,
        })
    }

    /// A patch of nothing (a placeholder while a new patch is built).
    pub fn empty() -> LocalGraph {
        LocalGraph {
            vars: Vec::new(),
            edges: Vec::new(),
            var_of: Vec::new(),
            edge_of: Vec::new(),
            damping: 0.0,
            patch: PatchSolve::default(),
            unary: Vec::new(),
            solved: Vec::new(),
        }
    }

    /// Sets `robot`'s measurement factor at owned variable `var` (kept in robot order). The
    /// beliefs move at the next [`LocalGraph::iterate`].
    pub fn set_row(&mut self, var: usize, row: UnaryRow) {
        let rows = &mut self.vars[var].rows;
        match rows.binary_search_by_key(&row.robot, |r| r.robot) {
            Ok(k) => rows[k] = row,
            Err(k) => rows.insert(k, row),
        }
    }

    pub fn row(&self, var: usize, robot: u16) -> Option<&UnaryRow> {
        let rows = &self.vars[var].rows;
        rows.binary_search_by_key(&robot, |r| r.robot)
            .ok()
            .map(|k| &rows[k])
    }

    /// One local iteration: every held cut factor's message into the patch from the remote
    /// end's received variable → factor message (damped with α on the old message), the
    /// exact patch solve for the beliefs, then every owned cut end's cavity and every held
    /// cut factor's message out of the patch (damped). Returns the undamped residual of what
    /// it computed.
    pub fn iterate(&mut self) -> f64 {
        let alpha = self.damping;
        let mut residual = 0.0f64;
        for e in self.edges.iter_mut().filter(|e| e.factor_here) {
            if e.end_here[1] {
                continue; // internal
            }
            let fresh = through_edge(e.w, e.from_end[1]);
            residual = residual.max(change(fresh, e.to_end[0]));
            e.to_end[0] = damped(fresh, e.to_end[0], alpha);
        }
        self.solve_patch();
        for e in &mut self.edges {
            if e.end_here == [true, true] {
                continue;
            }
            let end = usize::from(e.end_here[1]);
            let bel = self.vars[self.var_of[e.ends[end] as usize] as usize].belief;
            let fresh = cavity(bel, e.to_end[end]);
            residual = residual.max(change(fresh, e.from_end[end]));
            e.from_end[end] = fresh;
            if e.factor_here {
                let out = through_edge(e.w, fresh);
                residual = residual.max(change(out, e.to_end[1]));
                e.to_end[1] = damped(out, e.to_end[1], alpha);
            }
        }
        residual
    }

    /// Every owned variable's belief from the factors and messages held as they stand (no
    /// message recomputed): the patch solve, run even if its input looks unchanged (after a
    /// patch was rebuilt around new nodes).
    pub fn recompute_beliefs(&mut self) {
        self.solved.clear();
        self.solve_patch();
    }

    /// The beliefs of every owned variable: the exact marginals of the patch given its
    /// measurement factors and the incoming cut-edge messages. Skipped when those are what
    /// the last solve had (the beliefs are then already its output).
    fn solve_patch(&mut self) {
        let mut same = self.solved.len() == self.vars.len();
        for (u, v) in self.unary.iter_mut().zip(&self.vars) {
            let mut b = [0.0; 2];
            for r in &v.rows {
                b[0] += r.sum;
                b[1] += r.prec;
            }
            for &(le, end) in &v.incident {
                let e = &self.edges[le as usize];
                if e.end_here != [true, true] {
                    let m = e.to_end[usize::from(end)];
                    b[0] += m[0];
                    b[1] += m[1];
                }
            }
            same &= *u == b;
            *u = b;
        }
        if same {
            return;
        }
        self.solved.resize(self.vars.len(), [0.0; 2]);
        self.patch.solve(&self.unary, &mut self.solved);
        for (v, b) in self.vars.iter_mut().zip(&self.solved) {
            v.belief = *b;
        }
    }

    /// Approximate heap bytes held (capacities, not lengths).
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        self.vars.capacity() * size_of::<Variable>()
            + self
                .vars
                .iter()
                .map(|v| {
                    v.rows.capacity() * size_of::<UnaryRow>()
                        + v.incident.capacity() * size_of::<(u32, u8)>()
                })
                .sum::<usize>()
            + self.edges.capacity() * size_of::<EdgeState>()
            + (self.var_of.capacity() + self.edge_of.capacity()) * size_of::<u32>()
            + (self.unary.capacity() + self.solved.capacity()) * size_of::<[f64; 2]>()
            + self.patch.heap_bytes()
    }
}
