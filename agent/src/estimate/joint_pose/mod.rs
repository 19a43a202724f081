//! The joint model of pose and field (`attribution = "joint"`, docs/model.md §18): every
//! reading's pose offset is a variable, tied along its robot's trajectory by the localiser's
//! AR(1), and every reading is a factor between its node's level and its offset.
//!
//! A reading at node `n` by a robot whose believed position is off by `e` is of the field at
//! `p_n − e`: `z ≈ x_n − ∇f_n · e + ε`, linearised through the field's gradient at the node
//! ([`gradient`], from GBP's current means, re-estimated at every pass: nonlinear GBP by
//! relinearisation). Offsets are one per visit (a reading is taken at one stop; the AR(1)
//! is exact at any spacing of the stops, so nothing is lost by not binning in time windows),
//! held per robot as a chain of unit variables `u_k` with `e_k = √v_k u_k` ([`chain`]).
//!
//! The solver is GBP on the joint factor graph, in this schedule per pass:
//! 1. each reading factor sends its offset the message from its node's cavity (GBP's belief
//!    of the node without that reading): `g · e` observed as `μ_cav − z` with variance
//!    `σ² + v_cav`;
//! 2. each robot's chain is solved exactly (forward–backward), giving every offset's cavity;
//! 3. each reading factor sends its node `N(z + h · m, σ² + hᵀ S h)` (`h = √v ∇f_n`, `m, S`
//!    the offset's cavity): these are the node's unary factor, and the patrol graph's GBP runs
//!    on them as it always does.
//!
//! At a fixed linearisation the fixed point's means are those of the joint linear system
//! (Gaussian BP's means are exact where it converges; tested against a dense solve). With
//! no pose variance `h = 0` and every message is the reading's own `(p z, p)`.

pub mod chain;
pub mod gradient;
#[cfg(test)]
mod tests;

use chain::{Info2, Sym2, cavities, coefficient};

use super::gbp::GbpState;
use super::stats_table::RobotId;
use crate::map::{NodeId, PatrolGraph};

/// One reading and the messages of its factor.
#[derive(Debug, Clone, PartialEq)]
struct Visit {
    node: u32,
    value: f64,
    /// The configured precision (before the robot's learned noise scale).
    precision: f64,
    /// `√v`: the per-axis pose std the robot reported.
    pose_sd: f64,
    /// Time since the robot's previous visit (`None`: unknown, taken as independent).
    dt: Option<f64>,
    /// The message to the node, `(P, S)` as a unary factor.
    to_node: (f64, f64),
    /// The message to the offset variable.
    to_offset: Info2,
    /// The offset's cavity (its chain without this reading).
    cavity: Info2,
}

/// The joint model's offsets and messages, for every robot whose readings it was given.
#[derive(Debug, Clone, PartialEq)]
pub struct JointPose {
    /// Correlation time of the localiser's error, in the callers' time unit.
    tau: f64,
    robots: Vec<Vec<Visit>>,
    /// The time of each robot's last visit.
    last_t: Vec<Option<f64>>,
    /// `(robot, visit index)` of every reading at each node, in arrival order.
    at_node: Vec<Vec<(u32, u32)>>,
    grad: Vec<[f64; 2]>,
    /// Whether the gradients stay as set ([`JointPose::freeze_gradients`]).
    frozen: bool,
    scratch_readings: Vec<Info2>,
    scratch_a: Vec<f64>,
    scratch_cav: Vec<Info2>,
}

impl JointPose {
    /// An empty model for `robots` robots on `nodes` nodes, error correlation time `tau` (> 0).
    pub fn new(robots: usize, nodes: usize, tau: f64) -> Self {
        JointPose {
            tau,
            robots: vec![Vec::new(); robots],
            last_t: vec![None; robots],
            at_node: vec![Vec::new(); nodes],
            grad: vec![[0.0; 2]; nodes],
            frozen: false,
            scratch_readings: Vec::new(),
            scratch_a: Vec::new(),
            scratch_cav: Vec::new(),
        }
    }

    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// Readings held.
    pub fn len(&self) -> usize {
        self.robots.iter().map(Vec::len).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Adds `robot`'s reading of `value` at `node` (configured `precision`, per-axis pose
    /// variance `pose_var`) taken at time `t` (`None`: unknown). Its first message to the
    /// node assumes the offset's prior and the current gradient (`noise_scale`: the robot's
    /// learned scale of the measurement variance). The caller has validated the reading.
    pub fn push(
        &mut self,
        robot: RobotId,
        node: NodeId,
        (value, precision, pose_var): (f64, f64, f64),
        t: Option<f64>,
        noise_scale: f64,
    ) {
        let dt = match (self.last_t[robot], t) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        };
        self.last_t[robot] = t;
        let mut v = Visit {
            node: node as u32,
            value,
            precision,
            pose_sd: pose_var.sqrt(),
            dt,
            to_node: (0.0, 0.0),
            to_offset: Info2::ZERO,
            cavity: Info2 {
                lam: Sym2::scaled_identity(1.0),
                eta: [0.0; 2],
            },
        };
        v.to_node = node_message(&v, self.grad[node], noise_scale);
        let k = self.robots[robot].len() as u32;
        self.robots[robot].push(v);
        self.at_node[node].push((robot as u32, k));
    }

    /// Sets the linearisation point and keeps it (tests of the linear problem).
    pub fn freeze_gradients(&mut self, grad: Vec<[f64; 2]>) {
        self.grad = grad;
        self.frozen = true;
    }

    pub fn gradients(&self) -> &[[f64; 2]] {
        &self.grad
    }

    /// `robot`'s factor at `node`: the sum of its readings' messages there, in arrival order,
    /// or `None` when the model holds fewer than `count` of its readings there (a row it
    /// did not see reading by reading stays the row it is).
    pub fn row(&self, robot: RobotId, node: NodeId, count: u32) -> Option<(f64, f64)> {
        let (mut p, mut s, mut k) = (0.0, 0.0, 0u32);
        for &(r, i) in &self.at_node[node] {
            if r as usize == robot {
                let (mp, ms) = self.robots[robot][i as usize].to_node;
                p += mp;
                s += ms;
                k += 1;
            }
        }
        (k == count && count > 0).then_some((p, s))
    }

    /// One pass of the schedule in the module header against GBP's current state: the
    /// gradients (unless frozen), the messages to the offsets, the chains, the messages to
    /// the nodes. `noise_scale[r]`: robot `r`'s learned variance scale. Returns the largest
    /// change of a node message's mean `S / P` (0 without readings).
    pub fn pass(&mut self, graph: &PatrolGraph, gbp: &GbpState, noise_scale: &[f64]) -> f64 {
        if !self.frozen {
            gradient::gradients_into(graph, gbp, &mut self.grad);
        }
        let mut change: f64 = 0.0;
        for (r, visits) in self.robots.iter_mut().enumerate() {
            let scale = noise_scale.get(r).copied().unwrap_or(1.0);
            self.scratch_readings.clear();
            self.scratch_a.clear();
            for (k, v) in visits.iter_mut().enumerate() {
                let n = v.node as usize;
                let (flow_eta, flow_lam) = gbp.inflow(n);
                let (up, us) = gbp.unary(n);
                let cav = (flow_lam + up - v.to_node.0, flow_eta + us - v.to_node.1);
                v.to_offset = offset_message(v, self.grad[n], scale, cav);
                self.scratch_readings.push(v.to_offset);
                if k > 0 {
                    self.scratch_a.push(coefficient(v.dt, self.tau));
                }
            }
            cavities(
                &self.scratch_readings,
                &self.scratch_a,
                &mut self.scratch_cav,
            );
            for (v, c) in visits.iter_mut().zip(&self.scratch_cav) {
                v.cavity = *c;
                let old = v.to_node;
                v.to_node = node_message(v, self.grad[v.node as usize], scale);
                if old.0 > 0.0 && v.to_node.0 > 0.0 {
                    change = change.max((old.1 / old.0 - v.to_node.1 / v.to_node.0).abs());
                }
            }
        }
        change
    }

    /// The posterior mean of each of `robot`'s offsets `e_k` (believed minus true position,
    /// metres), in visit order.
    pub fn offsets(&self, robot: RobotId) -> Vec<[f64; 2]> {
        self.robots[robot]
            .iter()
            .map(|v| {
                let (m, _) = v.cavity.plus(v.to_offset).moments();
                [v.pose_sd * m[0], v.pose_sd * m[1]]
            })
            .collect()
    }

    /// Bytes the model holds (readings, messages, scratch).
    pub fn heap_bytes(&self) -> usize {
        let visits: usize = self.robots.iter().map(Vec::capacity).sum();
        let index: usize = self.at_node.iter().map(Vec::capacity).sum();
        visits * std::mem::size_of::<Visit>()
            + index * std::mem::size_of::<(u32, u32)>()
            + self.grad.capacity() * std::mem::size_of::<[f64; 2]>()
            + (self.scratch_readings.capacity() + self.scratch_cav.capacity())
                * std::mem::size_of::<Info2>()
            + self.scratch_a.capacity() * std::mem::size_of::<f64>()
    }
}

/// The reading factor's message to its node from the offset's cavity `(m, S)`:
/// `N(z + h·m, σ² + hᵀ S h)` with `h = √v ∇f`, as `(P, P · mean)`. With `h = 0` it is
/// `(p, p z)` exactly.
fn node_message(v: &Visit, grad: [f64; 2], scale: f64) -> (f64, f64) {
    let p = v.precision / scale;
    let h = [v.pose_sd * grad[0], v.pose_sd * grad[1]];
    if h == [0.0, 0.0] {
        return (p, p * v.value);
    }
    let (m, s) = v.cavity.moments();
    let p_eff = p / (1.0 + p * s.quad(h));
    (p_eff, p_eff * (v.value + h[0] * m[0] + h[1] * m[1]))
}

/// The reading factor's message to its offset from the node's cavity `(Λ, η)`: `h · u`
/// observed as `μ_cav − z` with precision `p Λ / (p + Λ)` (none from a node the rest of the
/// model knows nothing about).
fn offset_message(v: &Visit, grad: [f64; 2], scale: f64, (lam, eta): (f64, f64)) -> Info2 {
    let p = v.precision / scale;
    let h = [v.pose_sd * grad[0], v.pose_sd * grad[1]];
    if h == [0.0, 0.0] || lam.is_nan() || lam <= 0.0 {
        return Info2::ZERO;
    }
    let w = p * lam / (p + lam);
    let r = eta / lam - v.value;
    Info2 {
        lam: Sym2::outer(h, w),
        eta: [w * r * h[0], w * r * h[1]],
    }
}
