//! RAND: at every vertex, go to a uniformly random neighbour (one draw per decision; a
//! parallel edge counts as its own entry, as in patrolling_sim's neighbour lists). No
//! communication, no memory.

use std::sync::Arc;

use rand::RngExt;

use super::context::PatrolContext;
use super::{PatrolKind, PatrolStrategy};
use crate::map::NodeId;
use crate::rng::SimRng;

#[derive(Debug, Clone)]
pub struct RandomWalk {
    ctx: Arc<PatrolContext>,
}

impl RandomWalk {
    pub fn new(ctx: Arc<PatrolContext>) -> Self {
        RandomWalk { ctx }
    }

    fn pick(&self, at: NodeId, rng: &mut SimRng) -> NodeId {
        let nbs = self.ctx.neighbours(at);
        match nbs.len() {
            0 => at,
            1 => nbs[0].node,
            k => nbs[rng.random_range(0..k)].node,
        }
    }
}

impl PatrolStrategy for RandomWalk {
    fn kind(&self) -> PatrolKind {
        PatrolKind::Rand
    }
    fn first_target(&mut self, start: NodeId, _step: u64, rng: &mut SimRng) -> NodeId {
        self.pick(start, rng)
    }
    fn on_arrival(&mut self, node: NodeId, _step: u64, rng: &mut SimRng) -> NodeId {
        self.pick(node, rng)
    }
    fn on_peer_visit(&mut self, _peer: u32, _node: NodeId, _next: NodeId, _step: u64) {}
}
