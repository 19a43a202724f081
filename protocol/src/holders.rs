//! Who must hold each measurement of the ledger, by fusion mode: the rule the settle phase
//! ends on and the ledger check counts losses by (one definition for both, so the settle
//! phase stops exactly when the check would find nothing lost).
//!
//! The ledger is robot-major counts (`robot * nodes + node`). In the replica every surviving
//! table must hold every entry. In fusion mode `gbp` a robot keeps its own readings (its
//! measurement factors) and, at the nodes it owns, every robot's factor; the backup of a
//! patch keeps the owner's own factors there, so an entry must be held by its measurer, its
//! node's owner and, when the measurer is that owner, the patch's backup. Owner and backup
//! are functions of who is alive ([`Holders::with_survivors`]: the agents whose tables are
//! checked), as the robots' own views settle on once they hear each other.

use serde::{Deserialize, Serialize};
use swarmrank_agent::estimate::distributed::rendezvous;

/// Which surviving agents must hold each ledger entry.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Holders {
    /// Every one (the replica: every table is the whole table).
    #[default]
    Everyone,
    /// Fusion mode `gbp` with fixed owners: the robot that took the measurement and the owner
    /// of its node (`owner[node]`); nobody else keeps other robots' factors.
    MeasurerAndOwner { owner: Vec<u16> },
    /// Fusion mode `gbp`: the measurer, the owner of the node, and the backup of the node's
    /// patch for the owner's own factors, under the live set last given to
    /// [`Holders::with_survivors`] (`owner` and `backup` per node; all alive at first).
    MeasurerOwnerBackup {
        /// The patch of every node (its owner with everyone alive).
        patch: Vec<u16>,
        team: usize,
        owner: Vec<u16>,
        backup: Vec<Option<u16>>,
    },
}

impl Holders {
    /// Fusion mode `gbp`'s holders for a team of `team` whose patches are `patch[node]`
    /// (everyone alive).
    pub fn rendezvous(patch: Vec<u16>, team: usize) -> Holders {
        Holders::MeasurerOwnerBackup {
            patch,
            team,
            owner: Vec::new(),
            backup: Vec::new(),
        }
        .with_survivors(0..team)
    }

    /// The holders once only `survivors` are alive (the replica's and fixed owners' are the
    /// same whoever survives).
    pub fn with_survivors(&self, survivors: impl IntoIterator<Item = usize>) -> Holders {
        let Holders::MeasurerOwnerBackup { patch, team, .. } = self else {
            return self.clone();
        };
        let mut live = vec![false; *team];
        for a in survivors {
            if let Some(l) = live.get_mut(a) {
                *l = true;
            }
        }
        let per_patch: Vec<(u16, Option<u16>)> = (0..*team)
            .map(|p| {
                let p = p as u16;
                let owner = rendezvous::owner(p, &live).unwrap_or(p);
                (owner, rendezvous::backup(p, &live))
            })
            .collect();
        Holders::MeasurerOwnerBackup {
            patch: patch.clone(),
            team: *team,
            owner: patch.iter().map(|&p| per_patch[usize::from(p)].0).collect(),
            backup: patch.iter().map(|&p| per_patch[usize::from(p)].1).collect(),
        }
    }

    /// Whether `agent` must hold entry `index` (`robot * nodes + node`).
    pub fn must_hold(&self, agent: usize, index: usize) -> bool {
        match self {
            Holders::Everyone => true,
            Holders::MeasurerAndOwner { owner } => {
                let nodes = owner.len().max(1);
                let (robot, node) = (index / nodes, index % nodes);
                robot == agent || owner.get(node).is_some_and(|&o| usize::from(o) == agent)
            }
            Holders::MeasurerOwnerBackup { owner, backup, .. } => {
                let nodes = owner.len().max(1);
                let (robot, node) = (index / nodes, index % nodes);
                let Some(&o) = owner.get(node) else {
                    return robot == agent;
                };
                let o = usize::from(o);
                robot == agent
                    || o == agent
                    || (robot == o && backup[node].is_some_and(|b| usize::from(b) == agent))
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
                Holders::MeasurerOwnerBackup { owner, backup, .. } => {
                    rows[robot][robot] += u64::from(c);
                    let Some(&o) = owner.get(node) else { continue };
                    let o = usize::from(o);
                    if o != robot && o < agents {
                        rows[o][robot] += u64::from(c);
                    }
                    if let Some(b) = backup[node].map(usize::from)
                        && o == robot
                        && b != robot
                        && b < agents
                    {
                        rows[b][robot] += u64::from(c);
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
            Holders::rendezvous(vec![0, 2], 3),
            Holders::rendezvous(vec![0, 2], 3).with_survivors([0, 1]),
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

    #[test]
    fn the_backup_holds_the_owners_own_readings_and_takes_over_its_patch() {
        // 3 robots × 2 nodes; node 0 is patch 0, node 1 patch 2.
        let h = Holders::rendezvous(vec![0, 2], 3);
        let Holders::MeasurerOwnerBackup { backup, .. } = &h else {
            panic!("{h:?}");
        };
        let b = usize::from(backup[0].expect("a backup"));
        assert_ne!(b, 0);
        // Robot 0's own reading at node 0 (entry 0): robot 0 and its backup; robot 2's
        // reading at node 0 (entry 4): robot 2 and robot 0 only.
        let holders0: Vec<usize> = (0..3).filter(|&a| h.must_hold(a, 0)).collect();
        assert_eq!(holders0, if b == 1 { vec![0, 1] } else { vec![0, 2] });
        let holders4: Vec<usize> = (0..3).filter(|&a| h.must_hold(a, 4)).collect();
        assert_eq!(holders4, vec![0, 2]);
        // Robot 0 dies: its backup owns node 0 and holds every survivor's reading there.
        let after = h.with_survivors([1, 2]);
        assert!(after.must_hold(b, 0) && after.must_hold(b, 4) && after.must_hold(b, 2));
    }
}
