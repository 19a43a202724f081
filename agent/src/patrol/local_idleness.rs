//! One robot's idleness table: when it believes each node was last visited, in steps.
//!
//! CR and HCR feed it only with the robot's own visits; SEBS and GBS also with peers' reports.

use crate::map::NodeId;

/// How far in the past (in steps) a robot's own start vertex counts as visited: patrolling_sim
/// sets it 0.1 s more recent than every other vertex so the robot does not head straight back.
pub const START_VISIT_OFFSET: f64 = 0.1;

/// One robot's view of when each node was last visited, in steps.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalIdleness {
    last_visit: Vec<f64>,
}

impl LocalIdleness {
    /// All nodes last visited at step 0.
    pub fn new(node_count: usize) -> Self {
        LocalIdleness {
            last_visit: vec![0.0; node_count],
        }
    }
    /// The robot starts on `node` at `step`: mark it as the most recently visited node.
    pub fn mark_start(&mut self, node: NodeId, step: u64) {
        self.last_visit[node] = step as f64 + START_VISIT_OFFSET;
    }
    /// `node` was visited at `step` (by this robot or, for shared tables, a peer). Never moves
    /// a node's last visit backwards, so a late message cannot make a node look staler.
    pub fn visit(&mut self, node: NodeId, step: u64) {
        let s = step as f64;
        if s > self.last_visit[node] {
            self.last_visit[node] = s;
        }
    }
    /// Idleness of `node` at step `now`, in steps (slightly negative for the start vertex).
    pub fn idleness(&self, node: NodeId, now: u64) -> f64 {
        now as f64 - self.last_visit[node]
    }
    pub fn last_visits(&self) -> &[f64] {
        &self.last_visit
    }
    /// Overwrites the last-visit step of a node (tests and state restore).
    pub fn set_last_visit(&mut self, node: NodeId, step: f64) {
        self.last_visit[node] = step;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_idleness_start_offset_and_monotone_visits() {
        let mut t = LocalIdleness::new(3);
        t.mark_start(1, 0);
        assert!(t.idleness(1, 10) < t.idleness(0, 10));
        t.visit(2, 7);
        t.visit(2, 5); // stale report
        assert_eq!(t.idleness(2, 10), 3.0);
    }
}
