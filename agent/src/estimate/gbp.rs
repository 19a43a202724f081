//! Scalar Gaussian belief propagation on the patrol graph (docs/model.md §2–§6, §9).
//!
//! * **Factors.** One unary factor per node in canonical form `(η, Λ) = (S_i, P_i)` (all of
//!   the node's measurements already added, zero-precision prior), one pairwise smoothness
//!   factor per edge with `Λ_f = w [[1, -1], [-1, 1]]`, `w` from [`GbpParams`].
//! * **Messages** are kept in canonical form, one per directed edge (factor → variable), in
//!   flat arrays: the messages *into* node `i` occupy a contiguous CSR block in the order of
//!   [`PatrolGraph::neighbours`]. Belief: `Λ_i = P_i + Σ Λ_in`, `η_i = S_i + Σ η_in`, summed in
//!   that fixed order, so equal state gives bit-identical beliefs on every robot.
//! * **Factor → variable** (edge (i, j), towards j): `λ_in = Λ_i − λ_{f→i}` (clamped: if
//!   `λ_in ≤ 0` the message is exactly (0, 0)), `k = w / (w + λ_in)`, message
//!   `(k η_in, k λ_in)`. `w > 0` so the division is safe.
//! * **Damping** α (weight on the OLD message, both η and Λ, every update including the first
//!   one from a zero message): `stored ← (1 − α) fresh + α stored`. Damping changes the speed,
//!   not the fixed point.
//! * **Residual**: max over directed messages of `|fresh − stored|` (η and Λ) before mixing,
//!   i.e. undamped, so damping cannot make a run look converged early. It is absolute, in the
//!   units of η and Λ (Λ ~ P, up to ~10³ with `p = 1/σ²`).
//! * **Schedules.** [`GbpState::iterate`] is synchronous (Jacobi): every message is computed
//!   from the same beliefs, one hop per iteration. [`GbpState::iterate_sequential`] updates one
//!   directed message at a time (Gauss–Seidel like) and [`GbpState::iterate_lossy`] drops
//!   chosen messages (the receiver keeps the old one); all reach the same fixed point because
//!   the model is attractive and diagonally dominant (walk-summable, docs/model.md §7).
//!
//! Measurement precision is not GBP's business: it arrives inside `(P, S)`. The caller picks
//! the model ([`super::precision::MeasurementPrecision`]): `p = 1/σ²` (default, data dominate
//! at visited nodes) or a constant such as `p = 1` (much stronger relative smoothing).
//!
//! A node whose belief has zero precision (no measurement within reach, or not yet reached
//! by enough iterations) is [`Estimate::Unknown`].

use super::gbp_message::{cavity, damped, through_edge};
use serde::{Deserialize, Serialize};

use super::model::{GbpParams, ModelError, check_unary};
use super::stats_table::StatsTable;
use super::value::Estimate;
use crate::map::{NodeId, PatrolGraph};

/// How many iterations to run after new data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Schedule {
    /// Paper mode: exactly `k` synchronous iterations after each new measurement, messages kept
    /// between measurements (warm start).
    PerMeasurement(u32),
    /// Synchronous iterations until the undamped residual is below `tol`, at most `max_iters`.
    UntilConverged { tol: f64, max_iters: u32 },
}

impl Default for Schedule {
    fn default() -> Self {
        Schedule::PerMeasurement(3)
    }
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// The residual fell below the tolerance.
    Tolerance,
    /// `max_iters` was reached first.
    IterationCap,
    /// A fixed budget (paper mode) was spent; convergence was not tested.
    Budget,
}

/// Outcome of a run of iterations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConvergenceReport {
    pub iterations: u32,
    /// Undamped residual of the last iteration (∞ if none ran).
    pub residual: f64,
    pub stopped_by: StopReason,
}

impl ConvergenceReport {
    pub fn converged(&self) -> bool {
        self.stopped_by == StopReason::Tolerance
    }
}

/// One undirected edge as GBP sees it.
#[derive(Debug, Clone, Copy)]
struct EdgeRec {
    /// Id of the graph edge (for [`GbpState::set_params`]).
    edge: u32,
    w: f64,
    /// End nodes.
    a: u32,
    b: u32,
    /// Slots of the messages into `a` and into `b`.
    slot_a: u32,
    slot_b: u32,
}

/// GBP messages, beliefs and unary factors for one patrol graph.
#[derive(Debug, Clone)]
pub struct GbpState {
    damping: f64,
    edges: Vec<EdgeRec>,
    /// Messages into node i: `msg[node_start[i]..node_start[i + 1]]`, each `[η, Λ]`.
    node_start: Vec<u32>,
    msg: Vec<[f64; 2]>,
    /// Unary factor per node, `[S, P]` (η first, like everything else).
    unary: Vec<[f64; 2]>,
    /// Belief per node, `[η, Λ]`, always equal to unary + messages summed in slot order.
    belief: Vec<[f64; 2]>,
}

/// The fresh message out of a node with belief `bel` along an edge whose message into that
/// node is `back`, for edge precision `w`.
#[inline(always)]
fn fresh_message(w: f64, bel: [f64; 2], back: [f64; 2]) -> [f64; 2] {
    through_edge(w, cavity(bel, back))
}

/// `max` without NaN handling (a single `maxsd`): inputs are validated finite, and the
/// NaN-aware `f64::max` made the residual a long serial dependency chain in the hot loop.
#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

#[inline(always)]
fn diff(a: [f64; 2], b: [f64; 2]) -> f64 {
    fmax((a[0] - b[0]).abs(), (a[1] - b[1]).abs())
}

impl GbpState {
    /// All messages zero, all unaries zero (every node Unknown).
    pub fn new(graph: &PatrolGraph, params: GbpParams) -> Result<Self, ModelError> {
        let weights = params.edge_weights(graph)?;
        let n = graph.node_count();
        let mut node_start = Vec::with_capacity(n + 1);
        let mut slot_of = vec![[u32::MAX; 2]; graph.edge_count()];
        let mut slot = 0u32;
        for i in 0..n {
            node_start.push(slot);
            for nb in graph.neighbours(i) {
                let e = graph.edge(nb.edge);
                slot_of[nb.edge][usize::from(i != e.a)] = slot;
                slot += 1;
            }
        }
        node_start.push(slot);
        let edges = graph
            .edges()
            .iter()
            .zip(&weights)
            .zip(&slot_of)
            .enumerate()
            .filter(|(_, ((e, _), _))| e.a != e.b)
            .map(|(id, ((e, &w), s))| EdgeRec {
                edge: id as u32,
                w,
                a: e.a as u32,
                b: e.b as u32,
                slot_a: s[0],
                slot_b: s[1],
            })
            .collect();
        Ok(GbpState {
            damping: params.damping,
            edges,
            node_start,
            msg: vec![[0.0; 2]; slot as usize],
            unary: vec![[0.0; 2]; n],
            belief: vec![[0.0; 2]; n],
        })
    }

    /// Approximate heap bytes held (capacities).
    pub fn heap_bytes(&self) -> usize {
        self.edges.capacity() * std::mem::size_of::<EdgeRec>()
            + self.node_start.capacity() * std::mem::size_of::<u32>()
            + (self.msg.capacity() + self.unary.capacity() + self.belief.capacity())
                * std::mem::size_of::<[f64; 2]>()
    }

    pub fn node_count(&self) -> usize {
        self.unary.len()
    }

    /// Number of directed messages, `2 × (edges without self-loops)`. Directed message `2e`
    /// flows from `a` to `b` of the e-th such edge, `2e + 1` from `b` to `a`.
    pub fn directed_count(&self) -> usize {
        2 * self.edges.len()
    }

    fn recompute_belief(&mut self, i: usize) {
        let (s, e) = (self.node_start[i] as usize, self.node_start[i + 1] as usize);
        let mut b = self.unary[i];
        for m in &self.msg[s..e] {
            b[0] += m[0];
            b[1] += m[1];
        }
        self.belief[i] = b;
    }

    fn recompute_beliefs(&mut self) {
        for i in 0..self.unary.len() {
            self.recompute_belief(i);
        }
    }

    /// Replaces node `node`'s unary factor by `(P, S)` = (total precision, Σ p z).
    pub fn set_unary(&mut self, node: NodeId, prec: f64, sum: f64) -> Result<(), ModelError> {
        if node >= self.unary.len() {
            return Err(ModelError::NodeOutOfRange {
                node,
                nodes: self.unary.len(),
            });
        }
        check_unary(node, prec, sum)?;
        self.unary[node] = [sum, prec];
        self.recompute_belief(node);
        Ok(())
    }

    /// Replaces every unary factor; `unaries[i] = (P_i, S_i)`. Checked before any change.
    pub fn set_unaries(&mut self, unaries: &[(f64, f64)]) -> Result<(), ModelError> {
        if unaries.len() != self.unary.len() {
            return Err(ModelError::UnaryLength {
                expected: self.unary.len(),
                got: unaries.len(),
            });
        }
        for (i, &(p, s)) in unaries.iter().enumerate() {
            check_unary(i, p, s)?;
        }
        for (u, &(p, s)) in self.unary.iter_mut().zip(unaries) {
            *u = [s, p];
        }
        self.recompute_beliefs();
        Ok(())
    }

    /// Loads every node's totals from a statistics table (robot-id summation order).
    pub fn set_unaries_from_table(&mut self, table: &StatsTable) -> Result<(), ModelError> {
        if table.nodes() != self.unary.len() {
            return Err(ModelError::UnaryLength {
                expected: self.unary.len(),
                got: table.nodes(),
            });
        }
        for i in 0..table.nodes() {
            let t = table.node_totals(i);
            check_unary(i, t.prec_sum, t.weighted_sum)?;
        }
        for i in 0..table.nodes() {
            let t = table.node_totals(i);
            self.unary[i] = [t.weighted_sum, t.prec_sum];
        }
        self.recompute_beliefs();
        Ok(())
    }

    /// Changes the model's parameters (κ, damping, edge model) and keeps the messages: the
    /// next iterations start from the old fixed point (warm start) and move to the new one.
    /// Edge weights are computed exactly as [`GbpState::new`] computes them, so a state
    /// retuned to κ converges to the same fixed point as one built with κ.
    pub fn set_params(&mut self, graph: &PatrolGraph, params: GbpParams) -> Result<(), ModelError> {
        let weights = params.edge_weights(graph)?;
        for r in &mut self.edges {
            r.w = weights[r.edge as usize];
        }
        self.damping = params.damping;
        Ok(())
    }

    /// Current unary factor of `node` as `(P, S)`.
    pub fn unary(&self, node: NodeId) -> (f64, f64) {
        let u = self.unary[node];
        (u[1], u[0])
    }

    /// Sets every message back to zero (cold start); unaries are kept.
    pub fn reset_messages(&mut self) {
        self.msg.fill([0.0; 2]);
        self.recompute_beliefs();
    }

    /// One synchronous iteration where directed message `d` is delivered only if
    /// `deliver(d)`; returns the undamped residual over all messages (delivered or not).
    #[inline(always)]
    fn sync_step(&mut self, mut deliver: impl FnMut(usize) -> bool) -> f64 {
        let alpha = self.damping;
        let mut residual = 0.0f64;
        for (e, r) in self.edges.iter().enumerate() {
            let (ia, ib) = (r.slot_a as usize, r.slot_b as usize);
            let (old_a, old_b) = (self.msg[ia], self.msg[ib]);
            let to_b = fresh_message(r.w, self.belief[r.a as usize], old_a);
            let to_a = fresh_message(r.w, self.belief[r.b as usize], old_b);
            residual = fmax(residual, fmax(diff(to_b, old_b), diff(to_a, old_a)));
            if deliver(2 * e) {
                self.msg[ib] = damped(to_b, old_b, alpha);
            }
            if deliver(2 * e + 1) {
                self.msg[ia] = damped(to_a, old_a, alpha);
            }
        }
        self.recompute_beliefs();
        residual
    }

    /// `n` synchronous iterations; returns the undamped residual of the last one (0 for
    /// `n = 0`). No allocation.
    pub fn iterate(&mut self, n: u32) -> f64 {
        let mut residual = 0.0;
        for _ in 0..n {
            residual = self.sync_step(|_| true);
        }
        residual
    }

    /// One synchronous iteration in which directed message `d` is lost (the receiver keeps
    /// the stored one) when `lost(d)` is true. Returns the undamped residual over all
    /// messages.
    pub fn iterate_lossy(&mut self, mut lost: impl FnMut(usize) -> bool) -> f64 {
        self.sync_step(|d| !lost(d))
    }

    /// Sequential schedule: updates the directed messages in `order` (indices below
    /// [`GbpState::directed_count`]; others are ignored) one at a time, each from the current
    /// beliefs, updating the receiver's belief immediately. Returns the largest undamped
    /// change. Beliefs are recomputed from scratch at the end to stay a function of the state.
    pub fn iterate_sequential(&mut self, order: &[usize]) -> f64 {
        let alpha = self.damping;
        let mut residual = 0.0f64;
        for &d in order {
            let Some(r) = self.edges.get(d / 2).copied() else {
                continue;
            };
            let (from, back, to, slot) = if d % 2 == 0 {
                (r.a, r.slot_a, r.b, r.slot_b)
            } else {
                (r.b, r.slot_b, r.a, r.slot_a)
            };
            let fresh = fresh_message(r.w, self.belief[from as usize], self.msg[back as usize]);
            let old = self.msg[slot as usize];
            residual = fmax(residual, diff(fresh, old));
            let new = damped(fresh, old, alpha);
            self.msg[slot as usize] = new;
            let b = &mut self.belief[to as usize];
            b[0] += new[0] - old[0];
            b[1] += new[1] - old[1];
        }
        self.recompute_beliefs();
        residual
    }

    /// Synchronous iterations until the residual is below `tol` or `max_iters` ran.
    pub fn run_until_converged(&mut self, tol: f64, max_iters: u32) -> ConvergenceReport {
        let mut residual = f64::INFINITY;
        for it in 1..=max_iters {
            residual = self.sync_step(|_| true);
            if residual < tol {
                return ConvergenceReport {
                    iterations: it,
                    residual,
                    stopped_by: StopReason::Tolerance,
                };
            }
        }
        ConvergenceReport {
            iterations: max_iters,
            residual,
            stopped_by: StopReason::IterationCap,
        }
    }

    /// Runs `schedule` once (call it after each new measurement in paper mode).
    pub fn run(&mut self, schedule: Schedule) -> ConvergenceReport {
        match schedule {
            Schedule::PerMeasurement(k) => ConvergenceReport {
                iterations: k,
                residual: if k == 0 {
                    f64::INFINITY
                } else {
                    self.iterate(k)
                },
                stopped_by: StopReason::Budget,
            },
            Schedule::UntilConverged { tol, max_iters } => self.run_until_converged(tol, max_iters),
        }
    }

    /// Belief of `node` in canonical form `(η, Λ)`.
    pub fn belief(&self, node: NodeId) -> (f64, f64) {
        let b = self.belief[node];
        (b[0], b[1])
    }

    /// Sum of the messages flowing into `node`, `(η, Λ)`: its belief without its own unary
    /// factor (the cavity a robust kernel tests a measurement against).
    pub fn inflow(&self, node: NodeId) -> (f64, f64) {
        let (s, e) = (
            self.node_start[node] as usize,
            self.node_start[node + 1] as usize,
        );
        let mut b = [0.0; 2];
        for m in &self.msg[s..e] {
            b[0] += m[0];
            b[1] += m[1];
        }
        (b[0], b[1])
    }

    /// Current marginal estimate of `node`.
    pub fn estimate(&self, node: NodeId) -> Estimate {
        let b = self.belief[node];
        Estimate::from_information(b[0], b[1])
    }

    /// Writes every node's estimate into `out` (no allocation).
    pub fn estimates_into(&self, out: &mut [Estimate]) {
        for (o, b) in out.iter_mut().zip(&self.belief) {
            *o = Estimate::from_information(b[0], b[1]);
        }
    }

    /// Every node's estimate.
    pub fn estimates(&self) -> Vec<Estimate> {
        let mut v = vec![Estimate::Unknown; self.belief.len()];
        self.estimates_into(&mut v);
        v
    }
}
