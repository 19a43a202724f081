//! Errors of the grid world: rasterising, snapping patrol nodes, placing and driving agents.

use swarmrank_agent::map::NodeId;

use super::cell::Cell;

/// A coordinate or size for a message: millimetres, or scientific notation where that would
/// print hundreds of digits (a map with a coordinate of 1e300) or only zeros (a 1e-300 m cell
/// once showed as `0.000`).
fn metres(v: f64) -> String {
    if v == 0.0 || (1e-3..1e9).contains(&v.abs()) || !v.is_finite() {
        format!("{v:.3}")
    } else {
        format!("{v:.3e}")
    }
}

/// A cell count for a message: whole, or scientific notation when it is huge or infinite.
fn count(v: f64) -> String {
    if v.is_finite() && v < 1e12 {
        format!("{v:.0}")
    } else {
        format!("{v:.3e}")
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    #[error("cell size must be a positive finite number of metres, got {}", metres(*.0))]
    InvalidCellSize(f64),
    #[error("invalid map metadata: {0}")]
    InvalidMeta(String),
    #[error("grid of {width} x {height} cells is empty or too large")]
    BadDimensions { width: u64, height: u64 },
    /// A cell size so small that the map would need more cells than a grid may hold.
    #[error(
        "a {} m cell would make a grid of {} x {} cells, more than the {max} a grid may hold: \
         give a larger `cell_size`",
        metres(*cell_m),
        count(*width),
        count(*height)
    )]
    TooManyCells {
        cell_m: f64,
        width: f64,
        height: f64,
        max: u64,
    },
    /// A cell larger than the whole map: every node would share it.
    #[error(
        "a {} m cell is larger than the whole map ({} x {} m)",
        metres(*cell_m),
        metres(*width_m),
        metres(*height_m)
    )]
    CellLargerThanMap {
        cell_m: f64,
        width_m: f64,
        height_m: f64,
    },
    #[error("row {line} of the ASCII grid: {reason}")]
    BadAscii { line: usize, reason: String },
    #[error("the patrol graph has no nodes")]
    NoNodes,
    #[error("node {node} at ({}, {}) m lies outside the grid", metres(*x), metres(*y))]
    NodeOutsideGrid { node: NodeId, x: f64, y: f64 },
    #[error(
        "node {node}: no free cell within {max_snap_m} m of ({}, {}) m",
        metres(*x),
        metres(*y)
    )]
    NoFreeCellNear {
        node: NodeId,
        x: f64,
        y: f64,
        max_snap_m: f64,
    },
    #[error("nodes {a} and {b} fall on the same cell {cell} (cell size too coarse)")]
    NodesShareCell { a: NodeId, b: NodeId, cell: Cell },
    #[error("nodes {unreachable:?} cannot be reached on the grid from node {from}")]
    Unreachable {
        from: NodeId,
        unreachable: Vec<NodeId>,
    },
    #[error("a grid distance exceeds {max} steps")]
    DistanceOverflow { max: u32 },
    #[error("no cell size among {tried:?} m works for this map; last error: {last}")]
    NoWorkingCellSize {
        tried: Vec<f64>,
        last: Box<GridError>,
    },
    #[error("unknown node {node} (graph has {count})")]
    UnknownNode { node: NodeId, count: usize },
    #[error("unknown agent {agent} ({count} placed)")]
    UnknownAgent { agent: usize, count: usize },
    #[error("{cells} agent cells but {targets} targets")]
    AgentCountMismatch { cells: usize, targets: usize },
    #[error("cannot place agent {agent}: no free unoccupied cell reachable from node {node}")]
    NoRoomForAgent { agent: usize, node: NodeId },
}
