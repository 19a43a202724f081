//! The statistics a robot holds in fusion mode `gbp` besides its distributed-GBP state: its
//! own readings at every node it visited and, at the nodes it owns, the factors the other
//! robots sent it. Read by the simple and visit-weighted baselines, the model unaries the run
//! reports, and the ledger check (who holds which measurement).
//!
//! Holds only non-empty entries, so its memory follows what the robot knows, not the team
//! size times the map: the replica's dense R × N [`StatsTable`] at 128 robots on a
//! 10 000-node map is 61 MB per robot, nearly all of it empty in this mode.
//!
//! **Same figures as the dense table it replaces.** Its writes follow [`StatsTable`]'s rules
//! exactly — the same validation of readings and peer entries, max-count merge, counts that
//! refuse to overflow — and every sum over robots runs over the non-empty entries in
//! robot-id order. The dense table adds the empty entries' `+0.0` as well, which changes no
//! bit: a sum that starts at `+0.0` never becomes `-0.0` in round-to-nearest, and `x + 0.0 ==
//! x` for every other `x`. It keeps no `Σ p z²`, pose variances or stamps: mode `gbp` learns
//! no model from them and has no anti-entropy deltas (the peers' factors it merges carry
//! none either).
//!
//! [`StatsTable`]: super::stats_table::StatsTable

use super::stats_checks;
use super::stats_table::{Entry, MergeStats, RobotId, StatsError};
use crate::map::NodeId;

/// One robot's statistics at one node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldEntry {
    /// `node << 16 | robot`: entries sort by node, then robot.
    key: u32,
    pub count: u32,
    /// `Σ p_k`
    pub prec_sum: f64,
    /// `Σ p_k z_k`
    pub weighted_sum: f64,
}

impl HeldEntry {
    pub fn robot(&self) -> RobotId {
        (self.key & 0xFFFF) as RobotId
    }
    pub fn node(&self) -> NodeId {
        (self.key >> 16) as NodeId
    }
}

/// The non-empty `(robot, node)` entries one robot holds, sorted by node then robot.
#[derive(Debug, Clone, PartialEq)]
pub struct SparseStats {
    robots: usize,
    nodes: usize,
    owner: RobotId,
    entries: Vec<HeldEntry>,
    /// Sum of the counts held of each robot, by robot id (the dense table's row versions).
    versions: Vec<u64>,
}

impl SparseStats {
    /// Robot `me`'s statistics in a team of `robots` on `nodes` nodes (ids must fit 16 bits,
    /// as the wire protocol's do).
    pub fn for_robot(robots: usize, nodes: usize, me: RobotId) -> Result<Self, StatsError> {
        if me >= robots || robots > 1 << 16 {
            return Err(StatsError::RobotOutOfRange { robot: me, robots });
        }
        if nodes > 1 << 16 {
            return Err(StatsError::NodeOutOfRange {
                node: nodes - 1,
                nodes: 1 << 16,
            });
        }
        Ok(SparseStats {
            robots,
            nodes,
            owner: me,
            entries: Vec::new(),
            versions: vec![0; robots],
        })
    }

    pub fn robots(&self) -> usize {
        self.robots
    }
    pub fn nodes(&self) -> usize {
        self.nodes
    }
    /// Number of non-empty entries held.
    pub fn len(&self) -> usize {
        self.entries.len()
    }
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Approximate heap bytes held (capacities).
    pub fn heap_bytes(&self) -> usize {
        self.entries.capacity() * std::mem::size_of::<HeldEntry>()
            + self.versions.capacity() * std::mem::size_of::<u64>()
    }

    fn key(robot: RobotId, node: NodeId) -> u32 {
        ((node as u32) << 16) | robot as u32
    }

    /// Where entry `(robot, node)` is, or where it would go.
    fn find(&self, robot: RobotId, node: NodeId) -> Result<usize, usize> {
        let key = Self::key(robot, node);
        self.entries.binary_search_by_key(&key, |e| e.key)
    }

    /// Entry `(robot, node)`'s count (0 when none is held).
    pub fn count(&self, robot: RobotId, node: NodeId) -> u32 {
        self.find(robot, node).map_or(0, |i| self.entries[i].count)
    }

    /// Adds one of this robot's own readings (value `z`, precision `p`, pose variance
    /// `pose_var`) at `node`, validated as [`super::StatsTable::record_reading`] validates it.
    pub fn record_reading(
        &mut self,
        node: NodeId,
        value: f64,
        precision: f64,
        pose_var: f64,
    ) -> Result<(), StatsError> {
        let me = self.owner;
        stats_checks::robot_in_range(self.robots, me)?;
        stats_checks::node_in_range(self.nodes, node)?;
        stats_checks::reading(value, precision, pose_var)?;
        let i = match self.find(me, node) {
            Ok(i) => i,
            Err(i) => {
                let empty = HeldEntry {
                    key: Self::key(me, node),
                    count: 0,
                    prec_sum: 0.0,
                    weighted_sum: 0.0,
                };
                self.entries.insert(i, empty);
                i
            }
        };
        let e = &mut self.entries[i];
        let Some(count) = e.count.checked_add(1) else {
            return Err(StatsError::CountOverflow { robot: me, node });
        };
        e.count = count;
        e.prec_sum += precision;
        e.weighted_sum += precision * value;
        self.versions[me] += 1;
        Ok(())
    }

    /// Max-count merge of a peer's entry of robot `robot` at `node`, refused exactly when
    /// [`super::StatsTable::merge_one`] refuses it (only its count and sums are kept).
    pub fn merge_one(
        &mut self,
        robot: RobotId,
        node: NodeId,
        incoming: &Entry,
    ) -> Result<MergeStats, StatsError> {
        stats_checks::peer_entry(self.robots, self.nodes, robot, node, incoming)?;
        if incoming.count == 0 {
            return Ok(MergeStats::default());
        }
        let held = HeldEntry {
            key: Self::key(robot, node),
            count: incoming.count,
            prec_sum: incoming.prec_sum,
            weighted_sum: incoming.weighted_sum,
        };
        let gained = match self.find(robot, node) {
            Ok(i) if incoming.count > self.entries[i].count => {
                let gained = incoming.count - self.entries[i].count;
                self.entries[i] = held;
                gained
            }
            Ok(_) => return Ok(MergeStats::default()),
            Err(i) => {
                self.entries.insert(i, held);
                incoming.count
            }
        };
        self.versions[robot] += u64::from(gained);
        Ok(MergeStats {
            entries_changed: 1,
            new_measurements: u64::from(gained),
        })
    }

    /// Keeps only the entries `keep(robot, node)` says this robot must still hold (fusion
    /// mode `gbp` after its view of who owns what changed), recounting the row sums.
    pub fn retain(&mut self, mut keep: impl FnMut(RobotId, NodeId) -> bool) {
        self.entries.retain(|e| keep(e.robot(), e.node()));
        self.versions.fill(0);
        for e in &self.entries {
            self.versions[e.robot()] += u64::from(e.count);
        }
    }

    /// The entries held at `node`, by ascending robot id.
    pub fn at(&self, node: NodeId) -> &[HeldEntry] {
        let lo = self.entries.partition_point(|e| e.key < Self::key(0, node));
        let hi = self
            .entries
            .partition_point(|e| e.key < Self::key(0, node + 1));
        &self.entries[lo..hi]
    }

    /// Node `node`'s `(P, S)` summed over the robots held, in robot-id order.
    pub fn unary(&self, node: NodeId) -> (f64, f64) {
        let (mut p, mut s) = (0.0, 0.0);
        for e in self.at(node) {
            p += e.prec_sum;
            s += e.weighted_sum;
        }
        (p, s)
    }

    /// Every node's `(P, S)` into `out` (one per node), in one pass over the entries.
    pub fn unaries_into(&self, out: &mut [(f64, f64)]) {
        out.fill((0.0, 0.0));
        for e in &self.entries {
            if let Some(o) = out.get_mut(e.node()) {
                o.0 += e.prec_sum;
                o.1 += e.weighted_sum;
            }
        }
    }

    /// The version vector: the counts held of every robot, by robot id.
    pub fn row_sums(&self) -> Vec<u64> {
        self.versions.clone()
    }

    /// Every entry's count, robot-major (`robot * nodes + node`), zeros included: the shape
    /// the ledger compares against. Allocated per call (R × N, for the ledger and the
    /// settle census, never kept).
    pub fn counts(&self) -> Vec<u32> {
        let mut c = vec![0; self.robots * self.nodes];
        for e in &self.entries {
            c[e.robot() * self.nodes + e.node()] = e.count;
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::StatsTable;

    /// The same writes into both: the same counts, versions, node sums and refusals, bit
    /// for bit.
    #[test]
    fn agrees_with_the_dense_table() {
        let (robots, nodes, me) = (5, 7, 2);
        let mut dense = StatsTable::for_robot(robots, nodes, me).unwrap();
        let mut sparse = SparseStats::for_robot(robots, nodes, me).unwrap();
        let mut x = 0x9e37_79b9_u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for k in 0..60 {
            let node = (next() % nodes as u64) as usize;
            let value = (next() % 1000) as f64 / 7.0 - 60.0;
            if k % 3 == 0 {
                let a = dense.record_reading(me, node, value, 0.25, 0.0);
                let b = sparse.record_reading(node, value, 0.25, 0.0);
                assert_eq!(a, b);
                continue;
            }
            let robot = (next() % (robots as u64 + 1)) as usize;
            let count = (next() % 6) as u32;
            let prec = if k % 17 == 0 { -1.0 } else { f64::from(count) };
            let e = Entry {
                count,
                prec_sum: prec,
                weighted_sum: prec * value,
                sq_sum: 0.0,
                pose_var_sum: 0.0,
                stamp: u64::from(count),
            };
            if robot == me {
                continue;
            }
            assert_eq!(
                dense.merge_one(robot, node, &e),
                sparse.merge_one(robot, node, &e)
            );
        }
        assert_eq!(dense.counts(), sparse.counts());
        assert_eq!(dense.row_sums(), sparse.row_sums());
        let mut all = vec![(0.0, 0.0); nodes];
        sparse.unaries_into(&mut all);
        for (i, u) in all.iter().enumerate() {
            let t = dense.node_totals(i);
            let bits = |(p, s): (f64, f64)| (p.to_bits(), s.to_bits());
            assert_eq!(bits(sparse.unary(i)), bits((t.prec_sum, t.weighted_sum)));
            assert_eq!(bits(*u), bits(sparse.unary(i)));
        }
        let held = dense.counts().iter().filter(|&&c| c > 0).count();
        assert_eq!(sparse.len(), held);
        assert!(sparse.record_reading(0, f64::NAN, 1.0, 0.0).is_err());
        assert!(sparse.record_reading(0, 1.0, 1.0, -1.0).is_err());
        assert!(sparse.record_reading(nodes, 1.0, 1.0, 0.0).is_err());
    }
}
