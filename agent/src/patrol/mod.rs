//! Patrol strategies (where a robot goes next) and patrol metrics (how well the team covers the
//! graph), with no I/O and time in integer steps.
//!
//! A robot's state machine owns one [`PatrolStrategy`]. The world moves the robot along a grid
//! path to the node the strategy chose; on reaching that node's cell the machine calls
//! [`PatrolStrategy::on_arrival`] and sends the answer back as the next target. Robots broadcast
//! "(vertex reached, next vertex)" after every decision, including the first one; peers pass it
//! to [`PatrolStrategy::on_peer_visit`] (SEBS and GBS use it, the others ignore it). All
//! randomness comes from the `&mut SimRng` the caller passes, one per robot
//! (`rng_for(seed, Stream::Patrol { agent })`).
//!
//! Strategies: [`cgg`] (one shared shortest covering walk), [`sebs`] (SEBS and GBS),
//! [`random_walk`] (RAND), [`conscientious`] (CR, HCR). Metrics: [`idleness`].

pub mod cgg;
mod choice;
pub mod conscientious;
mod context;
mod error;
pub mod idleness;
pub mod local_idleness;
pub mod random_walk;
pub mod sebs;
mod tour;

use std::fmt;
use std::str::FromStr;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::map::NodeId;
use crate::rng::SimRng;

pub use cgg::{CggStrategy, CggWalk};
pub use conscientious::Conscientious;
pub use context::{CggStart, CostedNeighbour, G2Rule, PatrolContext, PatrolParams, SebsParams};
pub use error::PatrolError;
pub use idleness::{IdlenessMonitor, NodeIdleness, PatrolMetrics};
pub use local_idleness::LocalIdleness;
pub use random_walk::RandomWalk;
pub use sebs::SebsStrategy;

/// The decision logic of one patrolling robot.
///
/// Steps are the world's integer time. Node arguments must be nodes of the context's graph.
pub trait PatrolStrategy: Send + fmt::Debug {
    fn kind(&self) -> PatrolKind;

    /// Short lowercase name, as accepted by [`PatrolKind::from_str`].
    fn name(&self) -> &'static str {
        self.kind().as_str()
    }

    /// The robot stands on `start` at `step` before its first move: returns its first target.
    /// Corresponds to patrolling_sim's first goal-complete event: `start` is marked as visited
    /// just after `step` in the robot's own table, and the robot should broadcast
    /// `(start, returned target)` like after any arrival (the monitor counts it as a visit).
    fn first_target(&mut self, start: NodeId, step: u64, rng: &mut SimRng) -> NodeId;

    /// The robot reached `node` at `step` (a visit): returns the next target, a neighbour of
    /// `node` for every strategy here (or `node` itself on an isolated node).
    fn on_arrival(&mut self, node: NodeId, step: u64, rng: &mut SimRng) -> NodeId;

    /// Robot `peer` reported reaching `node` and heading to `next`; `step` is when the report
    /// arrived (patrolling_sim stamps peer visits with the receive time). Own reports, peers
    /// outside the team and unknown nodes are ignored.
    fn on_peer_visit(&mut self, peer: u32, node: NodeId, next: NodeId, step: u64);
}

/// The strategies swarmrank implements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PatrolKind {
    /// Cyclic: every robot follows the same shortest covering walk.
    Cgg,
    /// State Exchange Bayesian Strategy (shares visits and intentions).
    Sebs,
    /// Greedy Bayesian Strategy: SEBS without the intention term.
    Gbs,
    /// Uniformly random neighbour.
    Rand,
    /// Conscientious Reactive: highest own idleness.
    Cr,
    /// Heuristic Conscientious Reactive: own idleness plus closeness.
    Hcr,
}

impl PatrolKind {
    pub const ALL: [PatrolKind; 6] = [
        PatrolKind::Cgg,
        PatrolKind::Sebs,
        PatrolKind::Gbs,
        PatrolKind::Rand,
        PatrolKind::Cr,
        PatrolKind::Hcr,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            PatrolKind::Cgg => "cgg",
            PatrolKind::Sebs => "sebs",
            PatrolKind::Gbs => "gbs",
            PatrolKind::Rand => "rand",
            PatrolKind::Cr => "cr",
            PatrolKind::Hcr => "hcr",
        }
    }

    /// Whether the strategy reads peers' visit reports.
    pub fn uses_peer_messages(self) -> bool {
        matches!(self, PatrolKind::Sebs | PatrolKind::Gbs)
    }
}

impl fmt::Display for PatrolKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for PatrolKind {
    type Err = PatrolError;
    /// Case-insensitive; `random` is accepted for `rand`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim().to_ascii_lowercase();
        if t == "random" {
            return Ok(PatrolKind::Rand);
        }
        PatrolKind::ALL
            .into_iter()
            .find(|k| k.as_str() == t)
            .ok_or_else(|| PatrolError::UnknownKind(s.to_string()))
    }
}

/// The strategy `kind` for robot `agent` of the context's team.
///
/// For CGG with [`CggStart::EvenSpacing`], the robot's assigned position is
/// `ctx.cgg_walk().start_positions(team_size)[agent]`; place the robot on that node.
///
/// # Errors
/// `agent` outside the team, or invalid SEBS parameters (for SEBS and GBS).
pub fn make_strategy(
    kind: PatrolKind,
    ctx: &Arc<PatrolContext>,
    agent: u32,
    params: &PatrolParams,
) -> Result<Box<dyn PatrolStrategy>, PatrolError> {
    let team_size = ctx.team_size();
    if agent as usize >= team_size {
        return Err(PatrolError::AgentOutOfTeam { agent, team_size });
    }
    Ok(match kind {
        PatrolKind::Cgg => {
            let walk = Arc::clone(ctx.cgg_walk());
            let preferred = match params.cgg_start {
                CggStart::EvenSpacing => walk
                    .start_positions(team_size)
                    .get(agent as usize)
                    .map(|&(_, i)| i),
                CggStart::FirstOccurrence => None,
            };
            Box::new(CggStrategy::new(walk, preferred))
        }
        PatrolKind::Sebs => Box::new(SebsStrategy::new(
            Arc::clone(ctx),
            agent,
            &params.sebs,
            true,
        )?),
        PatrolKind::Gbs => Box::new(SebsStrategy::new(
            Arc::clone(ctx),
            agent,
            &params.sebs,
            false,
        )?),
        PatrolKind::Rand => Box::new(RandomWalk::new(Arc::clone(ctx))),
        PatrolKind::Cr => Box::new(Conscientious::new(Arc::clone(ctx), false)),
        PatrolKind::Hcr => Box::new(Conscientious::new(Arc::clone(ctx), true)),
    })
}
