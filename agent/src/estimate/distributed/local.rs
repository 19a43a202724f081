//! One robot's share of the factor graph: the variables it owns, the edge factors it holds,
//! and the messages on every factor–variable edge that touches either, with GBP's update
//! rules on them (the same formulas as [`crate::estimate::gbp`], docs/model.md §4–§5, written
//! once in [`crate::estimate::gbp_message`]).
//!
//! An edge touching an owned node is kept here whatever holds its factor. Its four messages
//! (factor → a, factor → b, a → factor, b → factor) are each either *computed here* (the
//! factor's outputs when the factor is here; an owned end's variable → factor message) or
//! *received* (the rest, from the robot that computes them, latest stamp wins). A local
//! iteration recomputes only what is computed here, from the beliefs and the received copies
//! as they stand, so between radio rounds a robot can iterate its own patch to its local fixed
//! point. At the fixed point of every robot's patch the messages are those of centralised GBP
//! on the whole graph, hence the exact means (Weiss and Freeman; walk-summable, so any
//! asynchronous schedule with stale messages converges, docs/model.md §7).

use super::Stamp;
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
    /// Robust weight of each row (aligned with `rows`; 1 without a kernel).
    pub weights: Vec<f64>,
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
    /// Learned precision factor of each robot's rows, by robot id (`1 / s²_r`, the learned
    /// noise scale; [`super::epoch`]). Empty: every row as measured (a fixed model), which
    /// keeps the fixed model's arithmetic exactly what it was.
    pub row_factor: Vec<f64>,
    /// Rows enter the beliefs through `row_factor` and `weights` (a learned model or a
    /// robust kernel); `false`: as measured.
    pub weighted: bool,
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
                weights: Vec::new(),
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
        Ok(LocalGraph {
            vars,
            edges,
            var_of,
            edge_of,
            damping: params.damping,
            row_factor: Vec::new(),
            weighted: false,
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
            row_factor: Vec::new(),
            weighted: false,
        }
    }

    /// Sets `robot`'s measurement factor at owned variable `var` (kept in robot order).
    pub fn set_row(&mut self, var: usize, row: UnaryRow) {
        let v = &mut self.vars[var];
        match v.rows.binary_search_by_key(&row.robot, |r| r.robot) {
            Ok(k) => v.rows[k] = row,
            Err(k) => {
                v.rows.insert(k, row);
                v.weights.insert(k, 1.0);
            }
        }
        self.recompute_belief(var);
    }

    pub fn row(&self, var: usize, robot: u16) -> Option<&UnaryRow> {
        let rows = &self.vars[var].rows;
        rows.binary_search_by_key(&robot, |r| r.robot)
            .ok()
            .map(|k| &rows[k])
    }

    /// The precision factor of `robot`'s rows under the learned model (1 for a fixed one).
    pub fn factor_of(&self, robot: u16) -> f64 {
        self.row_factor
            .get(usize::from(robot))
            .copied()
            .unwrap_or(1.0)
    }

    /// Owned variable `var`'s unary factor `[S, P]` under the model: its rows as measured,
    /// or each at its robot's factor times its robust weight.
    pub fn unary_of(&self, var: usize) -> [f64; 2] {
        let v = &self.vars[var];
        let mut b = [0.0; 2];
        if self.weighted {
            for (r, w) in v.rows.iter().zip(&v.weights) {
                let f = self.factor_of(r.robot) * w;
                b[0] += f * r.sum;
                b[1] += f * r.prec;
            }
        } else {
            for r in &v.rows {
                b[0] += r.sum;
                b[1] += r.prec;
            }
        }
        b
    }

    /// The messages flowing into owned variable `var` from its edge factors, `[η, Λ]`.
    pub fn inflow(&self, var: usize) -> [f64; 2] {
        let mut b = [0.0; 2];
        for &(le, end) in &self.vars[var].incident {
            let m = self.edges[le as usize].to_end[usize::from(end)];
            b[0] += m[0];
            b[1] += m[1];
        }
        b
    }

    pub fn recompute_belief(&mut self, var: usize) {
        let mut b = self.unary_of(var);
        for &(le, end) in &self.vars[var].incident {
            let m = self.edges[le as usize].to_end[usize::from(end)];
            b[0] += m[0];
            b[1] += m[1];
        }
        self.vars[var].belief = b;
    }

    pub fn recompute_beliefs(&mut self) {
        for v in 0..self.vars.len() {
            self.recompute_belief(v);
        }
    }

    /// A new κ (a learned model's epoch): every edge's precision from `weights` (by graph
    /// edge id). The messages stay as they are, a warm start for the new fixed point.
    pub fn set_weights(&mut self, weights: &[f64]) {
        for e in &mut self.edges {
            e.w = weights[e.edge as usize];
        }
    }

    /// One synchronous local iteration: every variable → factor message of an owned end from
    /// the current beliefs, then every held factor's outputs from its inputs (damped with α on
    /// the old message), then the beliefs. Returns the undamped residual of what it computed.
    pub fn iterate(&mut self) -> f64 {
        let alpha = self.damping;
        let mut residual = 0.0f64;
        for e in &mut self.edges {
            for end in 0..2 {
                if !e.end_here[end] {
                    continue;
                }
                let v = self.var_of[e.ends[end] as usize] as usize;
                let bel = self.vars[v].belief;
                let fresh = cavity(bel, e.to_end[end]);
                residual = residual.max(change(fresh, e.from_end[end]));
                e.from_end[end] = fresh;
            }
        }
        for e in self.edges.iter_mut().filter(|e| e.factor_here) {
            for end in 0..2 {
                let fresh = through_edge(e.w, e.from_end[1 - end]);
                let old = e.to_end[end];
                residual = residual.max(change(fresh, old));
                e.to_end[end] = damped(fresh, old, alpha);
            }
        }
        self.recompute_beliefs();
        residual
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
                        + v.weights.capacity() * size_of::<f64>()
                        + v.incident.capacity() * size_of::<(u32, u8)>()
                })
                .sum::<usize>()
            + self.edges.capacity() * size_of::<EdgeState>()
            + (self.var_of.capacity() + self.edge_of.capacity()) * size_of::<u32>()
    }
}
