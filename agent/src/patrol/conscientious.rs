//! CR (Conscientious Reactive) and HCR (Heuristic Conscientious Reactive): greedy choices on
//! the robot's *own* idleness table, with no communication (patrolling_sim's definitions).
//!
//! * CR: the neighbour with the highest own idleness; exact ties broken by the seeded RNG.
//! * HCR: the neighbour maximising `(c_max − c)/c_max + idl/idl_max`, both maxima over the
//!   current vertex's neighbours (each term 0 when its maximum is 0); ties random.
//!
//! Idleness is in steps; the start vertex counts as visited just after the start step.

use std::sync::Arc;

use super::choice::argmax_random_ties;
use super::context::PatrolContext;
use super::local_idleness::LocalIdleness;
use super::{PatrolKind, PatrolStrategy};
use crate::map::NodeId;
use crate::rng::SimRng;

#[derive(Debug, Clone)]
pub struct Conscientious {
    ctx: Arc<PatrolContext>,
    heuristic: bool,
    idleness: LocalIdleness,
}

impl Conscientious {
    /// CR when `heuristic` is false, HCR when true.
    pub fn new(ctx: Arc<PatrolContext>, heuristic: bool) -> Self {
        let idleness = LocalIdleness::new(ctx.node_count());
        Conscientious {
            ctx,
            heuristic,
            idleness,
        }
    }
    pub fn idleness(&self) -> &LocalIdleness {
        &self.idleness
    }
    /// Mutable idleness table (tests and state restore).
    pub fn idleness_mut(&mut self) -> &mut LocalIdleness {
        &mut self.idleness
    }

    /// The decision at vertex `at` at step `now`.
    pub fn decide(&self, at: NodeId, now: u64, rng: &mut SimRng) -> NodeId {
        let nbs = self.ctx.neighbours(at);
        match nbs {
            [] => return at,
            [only] => return only.node,
            _ => {}
        }
        let idl = |v: NodeId| self.idleness.idleness(v, now);
        let pick = if self.heuristic {
            let c_max = nbs.iter().map(|nb| nb.cost_steps).fold(0.0, f64::max);
            let i_max = nbs.iter().map(|nb| idl(nb.node)).fold(f64::MIN, f64::max);
            let score = |cost: f64, i: f64| {
                let near = if c_max > 0.0 {
                    (c_max - cost) / c_max
                } else {
                    0.0
                };
                let idle = if i_max > 0.0 { i / i_max } else { 0.0 };
                near + idle
            };
            argmax_random_ties(
                nbs.iter()
                    .map(|nb| (nb.node, score(nb.cost_steps, idl(nb.node)))),
                rng,
            )
        } else {
            argmax_random_ties(nbs.iter().map(|nb| (nb.node, idl(nb.node))), rng)
        };
        pick.unwrap_or(at)
    }
}

impl PatrolStrategy for Conscientious {
    fn kind(&self) -> PatrolKind {
        if self.heuristic {
            PatrolKind::Hcr
        } else {
            PatrolKind::Cr
        }
    }
    fn first_target(&mut self, start: NodeId, step: u64, rng: &mut SimRng) -> NodeId {
        self.idleness.mark_start(start, step);
        self.decide(start, step, rng)
    }
    fn on_arrival(&mut self, node: NodeId, step: u64, rng: &mut SimRng) -> NodeId {
        self.idleness.visit(node, step);
        self.decide(node, step, rng)
    }
    fn on_peer_visit(&mut self, _peer: u32, _node: NodeId, _next: NodeId, _step: u64) {}
}
