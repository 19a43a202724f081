//! Who must hold each measurement of the ledger, by fusion mode: the rule the settle phase
//! ends on and the ledger check counts losses by (one definition for both, so the settle
//! phase stops exactly when the check would find nothing lost).
//!
//! The ledger is robot-major counts (`robot * nodes + node`). In the replica every surviving
//! table must hold every entry. In fusion mode `gbp` a robot keeps its own readings (its
//! measurement factors) and, at the nodes it owns, every robot's factor; nobody else holds
//! another robot's factor, so an entry must be held by its measurer and its node's owner.

use serde::{Deserialize, Serialize};

/// Which surviving agents must hold each ledger entry.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Holders {
    /// Every one (the replica: every table is the whole table).
    #[default]
    Everyone,
    /// Fusion mode `gbp`: the robot that took the measurement and the owner of its node
    /// (`owner[node]`); nobody else keeps other robots' factors.
    MeasurerAndOwner { owner: Vec<u16> },
}

impl Holders {
    /// Whether `agent` must hold entry `index` (`robot * nodes + node`).
    pub fn must_hold(&self, agent: usize, index: usize) -> bool {
        match self {
            Holders::Everyone => true,
            Holders::MeasurerAndOwner { owner } => {
                let nodes = owner.len().max(1);
                let (robot, node) = (index / nodes, index % nodes);
                robot == agent || owner.get(node).is_some_and(|&o| usize::from(o) == agent)
            }
        }
    }

    /// Per agent `0..agents`, the row sums (measurements per robot) of the ledger entries it
    /// must hold: what a complete table of that agent sums to. One pass over the ledger.
    pub fn expected_rows(&self, ledger: &[u32], agents: usize, nodes: usize) -> Vec<Vec<u64>> {
        let nodes = nodes.max(1);
        let mut rows = vec![vec![0u64; agents]; agents];
        for (index, &c) in ledger.iter().enumerate() {
            let (robot, node) = (index / nodes, index % nodes);
            if robot >= agents || c == 0 {
                continue;
            }
            match self {
                Holders::Everyone => {
                    for r in rows.iter_mut() {
                        r[robot] += u64::from(c);
                    }
                }
                Holders::MeasurerAndOwner { owner } => {
                    rows[robot][robot] += u64::from(c);
                    if let Some(&o) = owner.get(node) {
                        let o = usize::from(o);
                        if o != robot && o < agents {
                            rows[o][robot] += u64::from(c);
                        }
                    }
                }
            }
        }
        rows
    }
}

/// When the settle phase is over, besides the agents' own limits (see the core's settle
/// phase): every surviving agent holds what `holders` says it must and, with `quiet`, no
/// agent had news to send for as long as a message can travel.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SettleRule {
    pub holders: Holders,
    /// Fusion mode `gbp`: the phase also waits until the GBP messages stopped changing
    /// anything (every agent answered "quiet" for the world core's quiet window).
    pub quiet: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expected_rows_follow_must_hold() {
        // 3 robots × 2 nodes; robot 0 owns node 0, robot 2 node 1.
        let ledger = vec![1, 2, 3, 4, 5, 6];
        for holders in [
            Holders::Everyone,
            Holders::MeasurerAndOwner { owner: vec![0, 2] },
        ] {
            let rows = holders.expected_rows(&ledger, 3, 2);
            for (a, row) in rows.iter().enumerate() {
                for (r, &sum) in row.iter().enumerate() {
                    let want: u64 = (0..2)
                        .filter(|&i| holders.must_hold(a, r * 2 + i))
                        .map(|i| u64::from(ledger[r * 2 + i]))
                        .sum();
                    assert_eq!(sum, want, "{holders:?}: agent {a}, robot {r}");
                }
            }
        }
        let gbp = Holders::MeasurerAndOwner { owner: vec![0, 2] };
        // Agent 1 owns nothing: it holds its own row only.
        assert_eq!(gbp.expected_rows(&ledger, 3, 2)[1], vec![0, 7, 0]);
    }
}
