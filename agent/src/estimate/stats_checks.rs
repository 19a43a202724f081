//! The input rules of the statistics tables: robot and node ids in range, a reading's value,
//! precision and pose variance, a peer's entry. The replica's dense table
//! ([`super::StatsTable`]) and mode `gbp`'s sparse one ([`super::sparse_stats::SparseStats`])
//! both apply these, so the two refuse exactly the same input.

use super::stats_table::{Entry, RobotId, StatsError};
use crate::map::NodeId;

/// `robot` is a row of a table of `robots` robots.
pub(super) fn robot_in_range(robots: usize, robot: RobotId) -> Result<(), StatsError> {
    if robot < robots {
        Ok(())
    } else {
        Err(StatsError::RobotOutOfRange { robot, robots })
    }
}

/// `node` is a column of a table of `nodes` nodes.
pub(super) fn node_in_range(nodes: usize, node: NodeId) -> Result<(), StatsError> {
    if node < nodes {
        Ok(())
    } else {
        Err(StatsError::NodeOutOfRange { node, nodes })
    }
}

/// A reading a robot may record: a finite value, a finite positive precision and a finite,
/// non-negative pose variance (m²).
pub(super) fn reading(value: f64, precision: f64, pose_var: f64) -> Result<(), StatsError> {
    if !(value.is_finite() && precision.is_finite() && precision > 0.0) {
        return Err(StatsError::BadMeasurement { value, precision });
    }
    if !(pose_var.is_finite() && pose_var >= 0.0) {
        return Err(StatsError::BadPoseVariance { pose_var });
    }
    Ok(())
}

/// A peer's entry of robot `robot` at `node` that a `robots` × `nodes` table may merge.
pub(super) fn peer_entry(
    robots: usize,
    nodes: usize,
    robot: RobotId,
    node: NodeId,
    incoming: &Entry,
) -> Result<(), StatsError> {
    robot_in_range(robots, robot)?;
    node_in_range(nodes, node)?;
    if !incoming.is_valid() {
        return Err(StatsError::BadEntry { robot, node });
    }
    Ok(())
}
