//! Errors of the patrol layer: bad graphs, cost tables, parameters and names.

use thiserror::Error;

use crate::map::NodeId;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum PatrolError {
    #[error("the patrol graph has no nodes")]
    EmptyGraph,
    #[error("the patrol graph is not connected, so no walk can cover it")]
    Disconnected,
    #[error("edge cost table has {got} entries, the graph has {expected} edges")]
    CostTableLength { expected: usize, got: usize },
    #[error("edge {edge} has cost {cost}; costs must be finite and non-negative")]
    BadCost { edge: usize, cost: f64 },
    #[error("a patrol team needs at least one robot")]
    EmptyTeam,
    #[error("agent {agent} is outside a team of {team_size}")]
    AgentOutOfTeam { agent: u32, team_size: usize },
    #[error("node {node} is not in a graph of {node_count} nodes")]
    UnknownNode { node: NodeId, node_count: usize },
    #[error("unknown patrol strategy {0:?} (expected one of cgg, sebs, gbs, rand, cr, hcr)")]
    UnknownKind(String),
    #[error("bad value {value:?} for patrol parameter {name}")]
    BadParameter { name: &'static str, value: String },
}
