//! The shared data of the swarm: per-(robot, node) sufficient statistics as a state-based
//! CRDT (docs/model.md §10, option (b)).
//!
//! Every robot holds a replica of an R × N table. Entry `T[r][i]` summarises the measurements
//! robot `r` itself took at node `i`: their count, `P = Σ p`, `S = Σ p z` and `Σ p z²`.
//!
//! * **Only-writer rows.** Robot `r` is the only writer of row `r` ([`StatsTable::record_own`]);
//!   its entries only grow. Other rows change only by merge.
//! * **Max-count merge.** Merging keeps, per (r, i), the entry with the larger count; on equal
//!   counts the existing entry stays. Because row `r` has a single writer, two entries with the
//!   same count are the same entry (same measurements, same content), so "keep existing" loses
//!   nothing and the merge is a join-semilattice: idempotent, commutative, associative. Loss,
//!   duplication and reordering of row messages are harmless; relaying rows of robots one never
//!   met spreads information transitively.
//! * **No double counting.** Nothing is ever *added* across robots except in
//!   [`StatsTable::node_totals`], which builds the node's unary factor `(P_i, S_i) = Σ_r (P_ri,
//!   S_ri)` in robot-id order (so replicas holding equal tables get bit-identical totals).
//!   A robot's own row holds only its own raw measurements; re-merging one's own state or a
//!   peer's echo of one's row never changes it.
//!
//! **Versions and deltas.** `row_version(r)` is the sum of the counts in row `r`: the number of
//! measurements of robot `r` this replica knows, which only grows. Each entry carries a
//! `stamp`: the owner's row version right after that entry last changed. A replica that holds
//! the owner's row as of version `v` can be brought to version `V` with only the entries whose
//! stamp is in `(v, V]` ([`StatsTable::row_delta`] / [`StatsTable::apply_delta`]).
//!
//! Single entries ([`StatsTable::merge_one`], the agents' "new data" messages) are joins too,
//! but they can leave a row that is *not* a prefix of the owner's history (a later entry known,
//! an earlier one not). [`StatsTable::delta_base`] is therefore the row version only when the
//! row is a prefix — its sum of counts equals its newest stamp, which happens exactly then —
//! and 0 otherwise. Peers should advertise [`StatsTable::delta_bases`]; a delta whose `since` is
//! above the receiver's delta base is refused ([`StatsError::DeltaGap`]), because applying it
//! would leave a hole that later deltas would never fill. A full row (`since = 0`) always
//! applies and heals a non-prefix row.
//!
//! **Restarts.** The single-writer guarantee assumes a robot never reuses counts: a robot that
//! lost its state must first recover its own row from peers (a merge with a higher count than
//! its own row is accepted for exactly this reason) or join under a new robot id.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::stats_checks;
use crate::map::NodeId;

/// Index of a robot, `0..R`.
pub type RobotId = usize;

/// One robot's sufficient statistics at one node.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Entry {
    /// Number of measurements.
    pub count: u32,
    /// `Σ p_k`, the total precision.
    pub prec_sum: f64,
    /// `Σ p_k z_k`.
    pub weighted_sum: f64,
    /// `Σ p_k z_k²`, for residual (chi-square) checks.
    pub sq_sum: f64,
    /// `Σ v_k`: the per-axis pose variances (m²) the robot's localiser reported for its
    /// readings. 0 when the robot knew where it stood (every reading in the paper's setting);
    /// a pose-aware model inflates the row's variance by the field's local gradient times the
    /// mean of these (see the model fit).
    #[serde(default)]
    pub pose_var_sum: f64,
    /// The owner's row version right after this entry last changed; 0 for an empty entry.
    pub stamp: u64,
}

impl Entry {
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The precision-weighted mean of this robot's data at this node, `S / P`.
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0 && self.prec_sum > 0.0).then(|| self.weighted_sum / self.prec_sum)
    }

    /// Weighted sum of squared residuals about the entry's own mean, `Σ p (z - z̄)²`
    /// (chi-square with `count - 1` degrees of freedom when `p = 1/σ²` is right). Clamped at 0
    /// against rounding.
    pub fn residual_ss(&self) -> Option<f64> {
        self.mean()
            .map(|m| (self.sq_sum - m * self.weighted_sum).max(0.0))
    }

    /// Whether an entry received from elsewhere is internally consistent.
    pub(crate) fn is_valid(&self) -> bool {
        if self.count == 0 {
            return self.prec_sum == 0.0
                && self.weighted_sum == 0.0
                && self.sq_sum == 0.0
                && self.pose_var_sum == 0.0
                && self.stamp == 0;
        }
        self.prec_sum > 0.0
            && self.prec_sum <= MAX_PEER_SUM
            && self.weighted_sum.abs() <= MAX_PEER_SUM
            && self.sq_sum >= 0.0
            && self.sq_sum <= MAX_PEER_SUM
            && self.pose_var_sum >= 0.0
            && self.pose_var_sum <= MAX_PEER_SUM
            && self.stamp >= u64::from(self.count)
    }
}

/// Largest magnitude of a sum accepted from a peer. Real sums are many orders below it (with
/// the inverse-variance precision and σ ≥ 1e-3, u32::MAX measurements sum to < 1e16); finite
/// sums near f64::MAX overflowed in GBP's message passing and left NaN messages behind for good.
pub const MAX_PEER_SUM: f64 = 1e200;

/// Sum over all robots of one node's entries: the node's unary factor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NodeTotals {
    pub count: u64,
    /// `P_i`
    pub prec_sum: f64,
    /// `S_i`
    pub weighted_sum: f64,
    pub sq_sum: f64,
}

/// Some entries of one row, as sent between robots. `since = 0` means a full row (all
/// non-empty entries).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RowDelta {
    pub robot: u32,
    /// The receiver must know at least this version of the row for the delta to apply.
    pub since: u64,
    /// The sender's version of the row.
    pub version: u64,
    /// `(node, entry)` pairs with `entry.stamp > since`, by ascending node.
    pub entries: Vec<(u32, Entry)>,
}

/// What a merge changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MergeStats {
    /// Entries replaced by a newer one.
    pub entries_changed: usize,
    /// Measurements this replica did not know before (sum of count increases).
    pub new_measurements: u64,
}

impl MergeStats {
    fn add(&mut self, o: MergeStats) {
        self.entries_changed += o.entries_changed;
        self.new_measurements += o.new_measurements;
    }
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum StatsError {
    #[error("robot {robot} out of range (table has {robots} robots)")]
    RobotOutOfRange { robot: usize, robots: usize },
    #[error("node {node} out of range (table has {nodes} nodes)")]
    NodeOutOfRange { node: usize, nodes: usize },
    #[error("robot {me} may not write row of owner {owner}")]
    NotOwner { me: RobotId, owner: RobotId },
    #[error("measurement rejected: value {value} / precision {precision} (need finite, p > 0)")]
    BadMeasurement { value: f64, precision: f64 },
    #[error("measurement rejected: pose variance {pose_var} m² (need finite, ≥ 0)")]
    BadPoseVariance { pose_var: f64 },
    #[error("row of robot {robot} has {got} entries, expected {expected}")]
    RowLength {
        robot: RobotId,
        got: usize,
        expected: usize,
    },
    #[error("inconsistent entry for robot {robot} node {node}")]
    BadEntry { robot: RobotId, node: usize },
    #[error("tables differ in shape: {0}x{1} vs {2}x{3}")]
    Shape(usize, usize, usize, usize),
    #[error(
        "delta for robot {robot} starts at version {since} but this replica's delta base is {have}"
    )]
    DeltaGap {
        robot: RobotId,
        since: u64,
        have: u64,
    },
    #[error("measurement count overflow at robot {robot} node {node}")]
    CountOverflow { robot: RobotId, node: usize },
}

/// A replica of the R × N statistics table (dense, robot-major).
#[derive(Debug, Clone, PartialEq)]
pub struct StatsTable {
    robots: usize,
    nodes: usize,
    owner: Option<RobotId>,
    entries: Vec<Entry>,
    versions: Vec<u64>,
    /// Newest entry stamp per row (the row is a prefix of its owner's history iff this equals
    /// `versions[r]`).
    max_stamp: Vec<u64>,
    /// Whether any entry has a pose variance (entries only grow, so this never goes back).
    pose_seen: bool,
}

impl StatsTable {
    /// A table with no owner: any row may be written with [`StatsTable::record_own`] (for a
    /// runner's global view or tests). Robots use [`StatsTable::for_robot`].
    pub fn new(robots: usize, nodes: usize) -> Self {
        StatsTable {
            robots,
            nodes,
            owner: None,
            entries: vec![Entry::default(); robots * nodes],
            versions: vec![0; robots],
            max_stamp: vec![0; robots],
            pose_seen: false,
        }
    }

    /// Robot `me`'s replica: only row `me` accepts local measurements.
    pub fn for_robot(robots: usize, nodes: usize, me: RobotId) -> Result<Self, StatsError> {
        if me >= robots {
            return Err(StatsError::RobotOutOfRange { robot: me, robots });
        }
        let mut t = Self::new(robots, nodes);
        t.owner = Some(me);
        Ok(t)
    }

    /// Approximate heap bytes held (capacities).
    pub fn heap_bytes(&self) -> usize {
        self.entries.capacity() * std::mem::size_of::<Entry>()
            + (self.versions.capacity() + self.max_stamp.capacity()) * std::mem::size_of::<u64>()
    }

    pub fn robots(&self) -> usize {
        self.robots
    }
    pub fn nodes(&self) -> usize {
        self.nodes
    }
    pub fn owner(&self) -> Option<RobotId> {
        self.owner
    }
    /// Whether any reading in the replica came with pose uncertainty.
    pub fn has_pose_variance(&self) -> bool {
        self.pose_seen
    }

    fn check_robot(&self, robot: RobotId) -> Result<(), StatsError> {
        stats_checks::robot_in_range(self.robots, robot)
    }

    fn check_node(&self, node: usize) -> Result<(), StatsError> {
        stats_checks::node_in_range(self.nodes, node)
    }

    /// Adds one of robot `me`'s own measurements (value `z`, precision `p`) at `node`, taken
    /// where the robot knew its pose (pose variance 0).
    pub fn record_own(
        &mut self,
        me: RobotId,
        node: NodeId,
        value: f64,
        precision: f64,
    ) -> Result<(), StatsError> {
        self.record_reading(me, node, value, precision, 0.0)
    }

    /// Adds one of robot `me`'s own measurements, taken with per-axis pose variance
    /// `pose_var` (m²) at the moment it was attributed to `node`.
    pub fn record_reading(
        &mut self,
        me: RobotId,
        node: NodeId,
        value: f64,
        precision: f64,
        pose_var: f64,
    ) -> Result<(), StatsError> {
        self.check_robot(me)?;
        self.check_node(node)?;
        if let Some(owner) = self.owner
            && owner != me
        {
            return Err(StatsError::NotOwner { me, owner });
        }
        stats_checks::reading(value, precision, pose_var)?;
        let version = self.versions[me] + 1;
        let e = &mut self.entries[me * self.nodes + node];
        e.count = e
            .count
            .checked_add(1)
            .ok_or(StatsError::CountOverflow { robot: me, node })?;
        e.prec_sum += precision;
        e.weighted_sum += precision * value;
        e.sq_sum += precision * value * value;
        e.pose_var_sum += pose_var;
        e.stamp = version;
        self.pose_seen |= pose_var > 0.0;
        self.versions[me] = version;
        self.max_stamp[me] = self.max_stamp[me].max(version);
        Ok(())
    }

    /// Entry (robot, node). Panics on out-of-range indices (programming error).
    pub fn entry(&self, robot: RobotId, node: NodeId) -> &Entry {
        assert!(robot < self.robots && node < self.nodes);
        &self.entries[robot * self.nodes + node]
    }

    /// Row `robot`, one entry per node. Panics if `robot` is out of range.
    pub fn row(&self, robot: RobotId) -> &[Entry] {
        &self.entries[robot * self.nodes..(robot + 1) * self.nodes]
    }

    /// Number of robot `robot`'s measurements this replica knows (sum of the row's counts).
    pub fn row_version(&self, robot: RobotId) -> u64 {
        self.versions[robot]
    }

    /// The version vector: `row_version` of every robot, by robot id.
    pub fn versions(&self) -> &[u64] {
        &self.versions
    }

    /// Sum of the counts of every row, by robot id (the same numbers as [`Self::versions`],
    /// owned): what an anti-entropy digest carries.
    pub fn row_sums(&self) -> Vec<u64> {
        self.versions.clone()
    }

    /// Every entry's count, robot-major (`robot * nodes + node`): the shape a ledger of who
    /// knows what compares against.
    pub fn counts(&self) -> Vec<u32> {
        self.entries.iter().map(|e| e.count).collect()
    }

    /// The version from which this replica can take deltas of row `robot`: its row version if
    /// the row is a prefix of the owner's history, else 0 (only a full row is safe).
    pub fn delta_base(&self, robot: RobotId) -> u64 {
        if self.versions[robot] == self.max_stamp[robot] {
            self.versions[robot]
        } else {
            0
        }
    }

    /// `delta_base` of every robot: the vector to advertise in an anti-entropy exchange.
    pub fn delta_bases(&self) -> Vec<u64> {
        (0..self.robots).map(|r| self.delta_base(r)).collect()
    }

    /// Robots whose rows this replica knows better than a peer advertising `peer_versions`
    /// (what to send in an anti-entropy exchange, as `row_delta(r, peer_versions[r])`; the
    /// peer should advertise its [`StatsTable::delta_bases`]). Robots missing from
    /// `peer_versions` count as version 0.
    pub fn rows_ahead_of<'a>(
        &'a self,
        peer_versions: &'a [u64],
    ) -> impl Iterator<Item = RobotId> + 'a {
        (0..self.robots)
            .filter(move |&r| self.versions[r] > peer_versions.get(r).copied().unwrap_or(0))
    }

    /// Node `node`'s totals over all robots, summed in robot-id order.
    pub fn node_totals(&self, node: NodeId) -> NodeTotals {
        let mut t = NodeTotals::default();
        for r in 0..self.robots {
            let e = &self.entries[r * self.nodes + node];
            t.count += u64::from(e.count);
            t.prec_sum += e.prec_sum;
            t.weighted_sum += e.weighted_sum;
            t.sq_sum += e.sq_sum;
        }
        t
    }

    /// Writes `(P_i, S_i)` of every node into `out` (length N), robot-id summation order.
    pub fn unaries_into(&self, out: &mut [(f64, f64)]) {
        for (i, o) in out.iter_mut().enumerate().take(self.nodes) {
            let t = self.node_totals(i);
            *o = (t.prec_sum, t.weighted_sum);
        }
    }

    /// `(P_i, S_i)` of every node.
    pub fn unaries(&self) -> Vec<(f64, f64)> {
        let mut v = vec![(0.0, 0.0); self.nodes];
        self.unaries_into(&mut v);
        v
    }

    /// Max-count merge of one entry, already validated.
    fn merge_entry(&mut self, robot: RobotId, node: usize, incoming: &Entry) -> MergeStats {
        let slot = &mut self.entries[robot * self.nodes + node];
        if incoming.count > slot.count {
            let gained = u64::from(incoming.count - slot.count);
            *slot = *incoming;
            self.pose_seen |= incoming.pose_var_sum > 0.0;
            self.versions[robot] += gained;
            self.max_stamp[robot] = self.max_stamp[robot].max(incoming.stamp);
            MergeStats {
                entries_changed: 1,
                new_measurements: gained,
            }
        } else {
            MergeStats::default()
        }
    }

    /// Merges one entry of robot `robot` at `node` received from a peer (validated first):
    /// the unit the agents' "upon new data" messages carry.
    pub fn merge_one(
        &mut self,
        robot: RobotId,
        node: NodeId,
        incoming: &Entry,
    ) -> Result<MergeStats, StatsError> {
        stats_checks::peer_entry(self.robots, self.nodes, robot, node, incoming)?;
        Ok(self.merge_entry(robot, node, incoming))
    }

    /// Merges a full row of robot `robot` (one entry per node) received from a peer. The whole
    /// row is validated before anything changes.
    pub fn merge_row(&mut self, robot: RobotId, row: &[Entry]) -> Result<MergeStats, StatsError> {
        self.check_robot(robot)?;
        if row.len() != self.nodes {
            return Err(StatsError::RowLength {
                robot,
                got: row.len(),
                expected: self.nodes,
            });
        }
        if let Some(node) = row.iter().position(|e| !e.is_valid()) {
            return Err(StatsError::BadEntry { robot, node });
        }
        let mut stats = MergeStats::default();
        for (node, e) in row.iter().enumerate() {
            stats.add(self.merge_entry(robot, node, e));
        }
        Ok(stats)
    }

    /// Merges every row of another replica of the same shape.
    pub fn merge(&mut self, other: &StatsTable) -> Result<MergeStats, StatsError> {
        if other.robots != self.robots || other.nodes != self.nodes {
            return Err(StatsError::Shape(
                self.robots,
                self.nodes,
                other.robots,
                other.nodes,
            ));
        }
        let mut stats = MergeStats::default();
        for r in 0..self.robots {
            stats.add(self.merge_row(r, other.row(r))?);
        }
        Ok(stats)
    }

    /// The entries of row `robot` that changed after version `since` (a full row for 0).
    pub fn row_delta(&self, robot: RobotId, since: u64) -> RowDelta {
        let entries = self
            .row(robot)
            .iter()
            .enumerate()
            .filter(|(_, e)| e.stamp > since)
            .map(|(i, e)| (i as u32, *e))
            .collect();
        RowDelta {
            robot: robot as u32,
            since,
            version: self.versions[robot],
            entries,
        }
    }

    /// Applies a delta from a peer. Refused with [`StatsError::DeltaGap`] if this replica's
    /// [`StatsTable::delta_base`] of the row is below `delta.since`; validated completely
    /// before any change.
    pub fn apply_delta(&mut self, delta: &RowDelta) -> Result<MergeStats, StatsError> {
        let robot = delta.robot as usize;
        self.check_robot(robot)?;
        let have = self.delta_base(robot);
        if have < delta.since {
            return Err(StatsError::DeltaGap {
                robot,
                since: delta.since,
                have,
            });
        }
        for &(node, ref e) in &delta.entries {
            self.check_node(node as usize)?;
            if !e.is_valid() {
                return Err(StatsError::BadEntry {
                    robot,
                    node: node as usize,
                });
            }
        }
        let mut stats = MergeStats::default();
        for &(node, ref e) in &delta.entries {
            stats.add(self.merge_entry(robot, node as usize, e));
        }
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_and_totals() {
        let mut t = StatsTable::for_robot(2, 3, 1).unwrap();
        t.record_own(1, 2, 0.5, 4.0).unwrap();
        t.record_own(1, 2, 1.0, 4.0).unwrap();
        assert!(matches!(
            t.record_own(0, 2, 0.5, 4.0),
            Err(StatsError::NotOwner { .. })
        ));
        assert!(t.record_own(1, 2, f64::NAN, 4.0).is_err());
        assert!(t.record_own(1, 3, 0.5, 4.0).is_err());
        let e = t.entry(1, 2);
        assert_eq!(
            (e.count, e.prec_sum, e.weighted_sum, e.stamp),
            (2, 8.0, 6.0, 2)
        );
        assert_eq!(e.mean(), Some(0.75));
        // Σp(z - z̄)² = 4·0.0625 · 2 = 0.5
        assert!((e.residual_ss().unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(t.row_version(1), 2);
        let n = t.node_totals(2);
        assert_eq!((n.count, n.prec_sum, n.weighted_sum), (2, 8.0, 6.0));
        assert_eq!(t.unaries(), vec![(0.0, 0.0), (0.0, 0.0), (8.0, 6.0)]);
    }

    #[test]
    fn delta_gap_is_refused() {
        let mut a = StatsTable::for_robot(1, 3, 0).unwrap();
        for node in 0..3 {
            a.record_own(0, node, 0.1, 1.0).unwrap();
        }
        let mut b = StatsTable::new(1, 3);
        let d = a.row_delta(0, 2);
        assert_eq!(d.entries.len(), 1);
        assert!(matches!(
            b.apply_delta(&d),
            Err(StatsError::DeltaGap { .. })
        ));
        b.apply_delta(&a.row_delta(0, 0)).unwrap();
        assert_eq!(b, {
            let mut c = a.clone();
            c.owner = None;
            c
        });
    }

    #[test]
    fn invalid_entries_are_rejected_whole() {
        let mut t = StatsTable::new(1, 2);
        let bad = Entry {
            pose_var_sum: 0.0,
            count: 1,
            prec_sum: f64::NAN,
            weighted_sum: 0.0,
            sq_sum: 0.0,
            stamp: 1,
        };
        let good = Entry {
            pose_var_sum: 0.0,
            count: 1,
            prec_sum: 1.0,
            weighted_sum: 0.5,
            sq_sum: 0.25,
            stamp: 1,
        };
        assert!(t.merge_row(0, &[good, bad]).is_err());
        assert_eq!(t.row_version(0), 0);
        assert!(t.merge_row(0, &[good]).is_err());
        assert_eq!(
            t.merge_row(0, &[good, Entry::default()])
                .unwrap()
                .new_measurements,
            1
        );
    }
}
