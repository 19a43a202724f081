//! Patrol metrics, as patrolling_sim's monitor defines them (docs/patrolling.md), in steps.
//!
//! The monitor records every visit (node, step, robot). A node's *first* visit only starts its
//! clock: time before it is never counted. Each later visit closes one inter-visit interval (the
//! node's instantaneous idleness at that moment). From these:
//! * per node: average, population std and largest interval;
//! * graph level (over nodes): mean of the per-node averages (`graph_avg`), their maximum
//!   (`graph_worst_avg`), median and population std, and the mean of per-node stds;
//! * global (all intervals pooled): min, average, std and max — the global average weights
//!   often-visited nodes more, so it differs from the graph average, and the global max is the
//!   largest single gap observed;
//! * total visits, visits per robot, and complete patrol cycles.
//!
//! Deviations from patrolling_sim, all deliberate: a node visited fewer than twice has no
//! average (`None`) and is left out of the graph statistics (patrolling_sim averages an
//! uninitialised or zero value in) but counted in `nodes_without_interval`; the median is the
//! usual one (mean of the two middle values for an even count); `total_visits` counts every
//! visit including first ones (patrolling_sim sums visits − 1). `complete_cycles` is
//! patrolling_sim's: the minimum over nodes of the interval count (its `number_of_visits`
//! starts at −1), shown as 0 while some node has no interval.

use serde::{Deserialize, Serialize};

use super::error::PatrolError;
use crate::map::NodeId;

#[derive(Debug, Clone, Default, PartialEq)]
struct NodeStats {
    visits: u64,
    last: Option<u64>,
    intervals: u64,
    sum: u128,
    sum_sq: u128,
    max: u64,
}

/// Records visits and computes [`PatrolMetrics`].
#[derive(Debug, Clone, PartialEq)]
pub struct IdlenessMonitor {
    nodes: Vec<NodeStats>,
    visits_per_robot: Vec<u64>,
    total_visits: u64,
    unvisited: usize,
    first_coverage_step: Option<u64>,
    global_min: Option<u64>,
    global_max: Option<u64>,
    global_n: u64,
    global_sum: u128,
    global_sum_sq: u128,
}

impl IdlenessMonitor {
    pub fn new(node_count: usize) -> Self {
        IdlenessMonitor {
            nodes: vec![NodeStats::default(); node_count],
            visits_per_robot: Vec::new(),
            total_visits: 0,
            unvisited: node_count,
            first_coverage_step: None,
            global_min: None,
            global_max: None,
            global_n: 0,
            global_sum: 0,
            global_sum_sq: 0,
        }
    }

    /// Records that `robot` reached `node` at `step`. Returns the interval since the node's
    /// previous visit (the instantaneous idleness, for `_idleness.csv`), or `None` for a first
    /// visit. Visits must come in non-decreasing step order per node; an earlier step than the
    /// previous visit counts as an interval of 0.
    ///
    /// # Errors
    /// `node` outside the graph.
    pub fn record_visit(
        &mut self,
        node: NodeId,
        step: u64,
        robot: u32,
    ) -> Result<Option<u64>, PatrolError> {
        let node_count = self.nodes.len();
        let s = self
            .nodes
            .get_mut(node)
            .ok_or(PatrolError::UnknownNode { node, node_count })?;
        let r = robot as usize;
        if r >= self.visits_per_robot.len() {
            self.visits_per_robot.resize(r + 1, 0);
        }
        self.visits_per_robot[r] += 1;
        self.total_visits += 1;
        s.visits += 1;
        let interval = s.last.map(|prev| step.saturating_sub(prev));
        s.last = Some(step);
        match interval {
            None => {
                self.unvisited -= 1;
                if self.unvisited == 0 {
                    self.first_coverage_step = Some(step);
                }
            }
            Some(i) => {
                s.intervals += 1;
                s.sum += u128::from(i);
                s.sum_sq += u128::from(i) * u128::from(i);
                s.max = s.max.max(i);
                self.global_n += 1;
                self.global_sum += u128::from(i);
                self.global_sum_sq += u128::from(i) * u128::from(i);
                self.global_min = Some(self.global_min.map_or(i, |m| m.min(i)));
                self.global_max = Some(self.global_max.map_or(i, |m| m.max(i)));
            }
        }
        Ok(interval)
    }

    /// Visits recorded so far at `node` (0 for an unknown node).
    pub fn visits_of(&self, node: NodeId) -> u64 {
        self.nodes.get(node).map_or(0, |s| s.visits)
    }

    /// Step of the last visit to `node`, if any.
    pub fn last_visit(&self, node: NodeId) -> Option<u64> {
        self.nodes.get(node).and_then(|s| s.last)
    }

    pub fn total_visits(&self) -> u64 {
        self.total_visits
    }

    /// All statistics so far.
    pub fn metrics(&self) -> PatrolMetrics {
        let per_node: Vec<NodeIdleness> = self
            .nodes
            .iter()
            .enumerate()
            .map(|(node, s)| {
                let (avg, std) = mean_std(u128::from(s.intervals), s.sum, s.sum_sq).unzip();
                NodeIdleness {
                    node,
                    visits: s.visits,
                    intervals: s.intervals,
                    avg,
                    std,
                    max: (s.intervals > 0).then_some(s.max),
                }
            })
            .collect();
        let avgs: Vec<f64> = per_node.iter().filter_map(|n| n.avg).collect();
        let stds: Vec<f64> = per_node.iter().filter_map(|n| n.std).collect();
        let graph = GraphStats::of(&avgs);
        let (global_avg, global_std) = mean_std(
            u128::from(self.global_n),
            self.global_sum,
            self.global_sum_sq,
        )
        .unzip();
        let n = self.nodes.len();
        PatrolMetrics {
            unit: "steps".to_string(),
            node_count: n,
            total_visits: self.total_visits,
            avg_visits_per_node: if n > 0 {
                self.total_visits as f64 / n as f64
            } else {
                0.0
            },
            visits_per_robot: self.visits_per_robot.clone(),
            complete_cycles: self.nodes.iter().map(|s| s.intervals).min().unwrap_or(0),
            intervals: self.global_n,
            nodes_with_interval: avgs.len(),
            nodes_without_interval: n - avgs.len(),
            nodes_never_visited: self.unvisited,
            first_coverage_step: self.first_coverage_step,
            graph_avg_idleness: graph.map(|g| g.mean),
            graph_worst_avg_idleness: graph.map(|g| g.max),
            graph_median_idleness: graph.map(|g| g.median),
            graph_std_idleness: graph.map(|g| g.std),
            graph_avg_std_idleness: (!stds.is_empty())
                .then(|| stds.iter().sum::<f64>() / stds.len() as f64),
            global_min_idleness: self.global_min,
            global_avg_idleness: global_avg,
            global_std_idleness: global_std,
            global_max_idleness: self.global_max,
            per_node,
        }
    }
}

/// Mean and population std from exact integer sums; `None` for no samples.
fn mean_std(n: u128, sum: u128, sum_sq: u128) -> Option<(f64, f64)> {
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    let mean = sum as f64 / nf;
    // n·Σx² − (Σx)² is exact in integers (and never negative), so no cancellation error.
    let var_num = (n * sum_sq).saturating_sub(sum * sum) as f64;
    Some((mean, var_num.sqrt() / nf))
}

#[derive(Debug, Clone, Copy)]
struct GraphStats {
    mean: f64,
    max: f64,
    median: f64,
    std: f64,
}

impl GraphStats {
    fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let m = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 {
            sorted[m]
        } else {
            0.5 * (sorted[m - 1] + sorted[m])
        };
        Some(GraphStats {
            mean,
            max: sorted[sorted.len() - 1],
            median,
            std: var.sqrt(),
        })
    }
}

/// One node's idleness statistics (steps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeIdleness {
    pub node: NodeId,
    pub visits: u64,
    /// Completed inter-visit intervals (`visits − 1`, or 0).
    pub intervals: u64,
    /// Mean interval; `None` if the node was visited fewer than twice.
    pub avg: Option<f64>,
    /// Population std of the intervals.
    pub std: Option<f64>,
    pub max: Option<u64>,
}

/// Patrol performance of a run, in steps (see the module doc for the definitions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PatrolMetrics {
    /// Time unit of every idleness figure: always `"steps"`.
    pub unit: String,
    pub node_count: usize,
    pub total_visits: u64,
    pub avg_visits_per_node: f64,
    pub visits_per_robot: Vec<u64>,
    /// Min over nodes of the interval count (patrolling_sim's "complete patrol cycles").
    pub complete_cycles: u64,
    /// Number of intervals pooled in the global statistics.
    pub intervals: u64,
    pub nodes_with_interval: usize,
    /// Nodes visited fewer than twice: no average, left out of the graph statistics.
    pub nodes_without_interval: usize,
    pub nodes_never_visited: usize,
    /// Step at which the last node got its first visit.
    pub first_coverage_step: Option<u64>,
    /// Mean over nodes of the per-node average interval.
    pub graph_avg_idleness: Option<f64>,
    /// Max over nodes of the per-node average interval.
    pub graph_worst_avg_idleness: Option<f64>,
    pub graph_median_idleness: Option<f64>,
    /// Population std over nodes of the per-node averages.
    pub graph_std_idleness: Option<f64>,
    /// Mean over nodes of the per-node interval std.
    pub graph_avg_std_idleness: Option<f64>,
    pub global_min_idleness: Option<u64>,
    /// Mean of all intervals pooled (weights often-visited nodes more than the graph average).
    pub global_avg_idleness: Option<f64>,
    pub global_std_idleness: Option<f64>,
    /// The largest single interval observed.
    pub global_max_idleness: Option<u64>,
    pub per_node: Vec<NodeIdleness>,
}
