//! The [`SignalField`] trait: ground truth at each patrol node, whatever produced it.
//!
//! The paper's synthetic Beta field is one implementation ([`super::BetaField`]); an RSSI field
//! (path loss + shadowing, in dBm) or a field replayed from recorded data plug in behind the
//! same trait. The trait is object-safe so a run can hold a `Box<dyn SignalField>` chosen from
//! config at runtime.

use serde::{Deserialize, Serialize};
use swarmrank_agent::map::NodeId;

/// What a field's numbers mean. Estimators do not care, but figures and logs label axes by it,
/// and noise levels are only comparable between fields of the same units.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Units {
    /// Dimensionless severity in `[0, 1]` (the paper's synthetic field).
    Severity,
    /// Received signal strength in dBm.
    Dbm,
}

/// Ground-truth signal at every patrol node. Values are fixed for the life of the field (the
/// paper's signal is static over a run).
pub trait SignalField: Send + Sync {
    /// True value at `node`.
    ///
    /// # Panics
    /// If `node >= self.node_count()`: node ids come from the same graph the field was built
    /// for, so an out-of-range id is a programming error rather than bad input.
    fn true_value(&self, node: NodeId) -> f64;

    /// Number of nodes the field covers (the patrol graph's node count).
    fn node_count(&self) -> usize;

    /// Units of [`Self::true_value`].
    fn units(&self) -> Units;

    /// All true values, indexed by node id. Metrics compare estimates against this vector.
    fn ground_truth(&self) -> Vec<f64> {
        (0..self.node_count()).map(|n| self.true_value(n)).collect()
    }
}

/// Node ids from highest to lowest true value, ties broken by ascending node id so the
/// reference ranking is deterministic even for fields with repeated values.
pub fn true_ranking(field: &dyn SignalField) -> Vec<NodeId> {
    let truth = field.ground_truth();
    let mut order: Vec<NodeId> = (0..truth.len()).collect();
    order.sort_by(|&a, &b| truth[b].total_cmp(&truth[a]).then(a.cmp(&b)));
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Fixed(Vec<f64>);
    impl SignalField for Fixed {
        fn true_value(&self, node: NodeId) -> f64 {
            self.0[node]
        }
        fn node_count(&self) -> usize {
            self.0.len()
        }
        fn units(&self) -> Units {
            Units::Dbm
        }
    }

    #[test]
    fn ranking_is_descending_with_id_tie_break() {
        let f: Box<dyn SignalField> = Box::new(Fixed(vec![0.2, 0.9, 0.2, 0.5]));
        assert_eq!(true_ranking(f.as_ref()), vec![1, 3, 0, 2]);
        assert_eq!(f.ground_truth(), vec![0.2, 0.9, 0.2, 0.5]);
    }
}
