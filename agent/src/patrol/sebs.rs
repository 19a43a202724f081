//! SEBS (State Exchange Bayesian Strategy, Portugal & Rocha) and GBS (the same without the
//! intention term), as in patrolling_sim (docs/patrolling.md), with time in steps.
//!
//! At a vertex the robot scores each adjacent vertex u reached over an edge of cost c steps:
//! gain `g = idleness[u] / max(c, edge_min)`; posterior `P = G1 · exp(ln(1/G1) · g / G2)` for
//! `g < G2`, else 1; SEBS then multiplies P by `2^(N − n_u) / (2^N − 1)` when `n_u > 0` other
//! robots last announced u as their next vertex. The largest P wins; exact ties are broken by the
//! robot's seeded RNG; a vertex with a single neighbour returns it without scoring.
//!
//! The idleness table is the robot's own, in steps: its own visits and every peer's "vertex
//! reached" report set `last_visit`; its start vertex counts as visited slightly after step 0
//! ([`START_VISIT_OFFSET`](super::local_idleness::START_VISIT_OFFSET)). Own messages, if a
//! transport echoes them, are ignored. G2 comes from [`G2Rule`](super::G2Rule) (default: auto).

use std::sync::Arc;

use super::choice::argmax_random_ties;
use super::context::{PatrolContext, SebsParams};
use super::error::PatrolError;
use super::local_idleness::LocalIdleness;
use super::{PatrolKind, PatrolStrategy};
use crate::map::NodeId;
use crate::rng::SimRng;

/// The SEBS posterior for gain `g` before the intention term.
pub fn gain_posterior(g: f64, g1: f64, g2: f64) -> f64 {
    if g < g2 {
        g1 * ((1.0 / g1).ln() * g / g2).exp()
    } else {
        1.0
    }
}

/// The SEBS intention factor `2^(N − n) / (2^N − 1)` for `n > 0` announcing robots in a team of
/// `team_size`, computed as `2^−n / (1 − 2^−N)` so large teams do not overflow; 1 for `n == 0`.
pub fn intention_factor(n: usize, team_size: usize) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let to_i32 = |x: usize| i32::try_from(x).unwrap_or(i32::MAX);
    0.5f64.powi(to_i32(n)) / (1.0 - 0.5f64.powi(to_i32(team_size)))
}

/// One robot running SEBS (or GBS when `use_intentions` is false).
#[derive(Debug, Clone)]
pub struct SebsStrategy {
    ctx: Arc<PatrolContext>,
    agent: u32,
    use_intentions: bool,
    g1: f64,
    g2: f64,
    edge_min: f64,
    idleness: LocalIdleness,
    /// `intention[r]`: the next vertex robot r last announced (`None` before its first message).
    intention: Vec<Option<NodeId>>,
}

impl SebsStrategy {
    /// # Errors
    /// Invalid parameters or an agent index outside the team.
    pub fn new(
        ctx: Arc<PatrolContext>,
        agent: u32,
        params: &SebsParams,
        use_intentions: bool,
    ) -> Result<Self, PatrolError> {
        params.validate()?;
        if agent as usize >= ctx.team_size() {
            return Err(PatrolError::AgentOutOfTeam {
                agent,
                team_size: ctx.team_size(),
            });
        }
        let g2 = ctx.resolve_g2(params);
        Ok(SebsStrategy {
            agent,
            use_intentions,
            g1: params.g1,
            g2,
            edge_min: params.edge_min_steps,
            idleness: LocalIdleness::new(ctx.node_count()),
            intention: vec![None; ctx.team_size()],
            ctx,
        })
    }

    /// The G2 actually used (after resolving `auto`).
    pub fn g2(&self) -> f64 {
        self.g2
    }
    pub fn idleness(&self) -> &LocalIdleness {
        &self.idleness
    }
    /// Mutable idleness table (tests and state restore).
    pub fn idleness_mut(&mut self) -> &mut LocalIdleness {
        &mut self.idleness
    }
    pub fn intentions(&self) -> &[Option<NodeId>] {
        &self.intention
    }
    /// Sets what peer `peer` announced (tests and state restore); own index and out-of-team
    /// peers are ignored, as for messages.
    pub fn set_intention(&mut self, peer: u32, next: Option<NodeId>) {
        if peer != self.agent
            && let Some(slot) = self.intention.get_mut(peer as usize)
        {
            *slot = next;
        }
    }

    /// Number of other robots whose announced next vertex is `u`.
    fn announced(&self, u: NodeId) -> usize {
        self.intention
            .iter()
            .enumerate()
            .filter(|&(r, i)| r != self.agent as usize && *i == Some(u))
            .count()
    }

    /// The score of neighbour `u` over an edge of `cost` steps at step `now`.
    pub fn score(&self, u: NodeId, cost: f64, now: u64) -> f64 {
        let g = self.idleness.idleness(u, now) / cost.max(self.edge_min);
        let p = gain_posterior(g, self.g1, self.g2);
        if self.use_intentions {
            p * intention_factor(self.announced(u), self.ctx.team_size())
        } else {
            p
        }
    }

    /// The decision at vertex `at` at step `now`.
    pub fn decide(&self, at: NodeId, now: u64, rng: &mut SimRng) -> NodeId {
        let nbs = self.ctx.neighbours(at);
        match nbs {
            [] => at,
            [only] => only.node,
            _ => argmax_random_ties(
                nbs.iter()
                    .map(|nb| (nb.node, self.score(nb.node, nb.cost_steps, now))),
                rng,
            )
            .unwrap_or(at),
        }
    }
}

impl PatrolStrategy for SebsStrategy {
    fn kind(&self) -> PatrolKind {
        if self.use_intentions {
            PatrolKind::Sebs
        } else {
            PatrolKind::Gbs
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

    fn on_peer_visit(&mut self, peer: u32, node: NodeId, next: NodeId, step: u64) {
        let in_team = (peer as usize) < self.ctx.team_size();
        if peer == self.agent || !in_team || node >= self.ctx.node_count() {
            return;
        }
        self.idleness.visit(node, step);
        if self.use_intentions && next < self.ctx.node_count() {
            self.set_intention(peer, Some(next));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn posterior_endpoints() {
        assert!((gain_posterior(0.0, 0.1, 10.0) - 0.1).abs() < 1e-12);
        assert!((gain_posterior(10.0 - 1e-12, 0.1, 10.0) - 1.0).abs() < 1e-9);
        assert_eq!(gain_posterior(25.0, 0.1, 10.0), 1.0);
        assert!(gain_posterior(3.0, 0.1, 10.0) < gain_posterior(4.0, 0.1, 10.0));
    }

    #[test]
    fn intention_factor_matches_reference_for_eight() {
        // Reference: N = 8 gives x0.502, x0.251, x0.125 for one, two, three robots.
        assert!((intention_factor(1, 8) - 128.0 / 255.0).abs() < 1e-12);
        assert!((intention_factor(2, 8) - 64.0 / 255.0).abs() < 1e-12);
        assert!((intention_factor(3, 8) - 32.0 / 255.0).abs() < 1e-12);
        assert_eq!(intention_factor(0, 8), 1.0);
        assert!(intention_factor(1, 200) > 0.49);
    }
}
