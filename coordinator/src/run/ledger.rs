//! The "lose nothing" check: the world's ledger of every measurement it handed out against
//! the statistics tables of the agents alive at the end.
//!
//! Each (robot, node) entry of a table counts the measurements robot took at node, and a
//! robot's row has one writer, so a replica that holds `c` of the ledger's `n` measurements of
//! that entry is missing exactly `n − c`. A measurement is *missing* when at least one
//! surviving agent lacks it: the summary takes, per entry, the largest shortfall over the
//! survivors. Identical counts mean identical tables (one writer per row, max-count merge).

use serde::Serialize;
use swarmrank_sim_world::world_core::SettleReport;

pub use swarmrank_sim_world::world_core::Holders;

#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LedgerReport {
    /// Measurements the world handed out.
    pub measurements_taken: u64,
    /// Ledger measurements absent from the table of at least one surviving agent at the end
    /// (after the settle phase; messages still in flight count as arriving).
    pub measurements_lost: u64,
    /// Measurements not yet in every surviving table when the patrol stopped (`None`: no
    /// settle phase ran).
    pub measurements_pending_at_stop: Option<u64>,
    /// Surviving agents whose tables the census at the stop did not see (paused then, or
    /// silent): `measurements_pending_at_stop` does not count what they lacked.
    pub pending_unchecked_agents: Vec<u16>,
    /// Steps of the settle phase (0: none).
    pub settle_steps: u64,
    /// Every surviving agent holds exactly the same table.
    pub tables_identical: bool,
    /// The agents whose tables were checked (alive at the end), by id.
    pub surviving_agents: Vec<usize>,
}

impl LedgerReport {
    /// `ledger` and every table are robot-major counts (`robot * nodes + node`) of the same
    /// length; `tables` holds (agent id, counts) of the agents alive at the end. A table of
    /// the wrong length counts as holding nothing (and not identical).
    pub fn check(ledger: &[u32], tables: &[(usize, Vec<u32>)]) -> LedgerReport {
        Self::check_held(ledger, tables, &Holders::Everyone)
    }

    /// [`LedgerReport::check`] where an entry is missing only from agents that must hold it
    /// (with the agents of `tables` as the survivors: in fusion mode `gbp` who owns and who
    /// backs up a patch follows who is alive).
    pub fn check_held(
        ledger: &[u32],
        tables: &[(usize, Vec<u32>)],
        holders: &Holders,
    ) -> LedgerReport {
        let holders = &holders.with_survivors(tables.iter().map(|(a, _)| *a));
        let taken = ledger.iter().map(|&c| u64::from(c)).sum();
        let missing = ledger
            .iter()
            .enumerate()
            .map(|(i, &n)| {
                tables
                    .iter()
                    .filter(|(a, _)| holders.must_hold(*a, i))
                    .map(|(_, t)| n.saturating_sub(t.get(i).copied().unwrap_or(0)))
                    .max()
                    .map_or(0, u64::from)
            })
            .sum();
        let identical = tables
            .windows(2)
            .all(|w| w[0].1 == w[1].1 && w[0].1.len() == ledger.len());
        LedgerReport {
            measurements_taken: taken,
            measurements_lost: missing,
            measurements_pending_at_stop: None,
            pending_unchecked_agents: Vec::new(),
            settle_steps: 0,
            tables_identical: identical && tables.iter().all(|(_, t)| t.len() == ledger.len()),
            surviving_agents: tables.iter().map(|(a, _)| *a).collect(),
        }
    }

    /// The figures of the settle phase that ran before the check (if one did).
    pub fn with_settle(mut self, settle: Option<SettleReport>) -> LedgerReport {
        if let Some(s) = settle {
            self.settle_steps = s.steps;
            self.measurements_pending_at_stop = s.pending_at_stop;
            self.pending_unchecked_agents = s.unchecked_at_stop;
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn complete_tables_miss_nothing() {
        let ledger = vec![2, 0, 1, 3];
        let r = LedgerReport::check(&ledger, &[(0, ledger.clone()), (3, ledger.clone())]);
        assert_eq!(r.measurements_taken, 6);
        assert_eq!(r.measurements_lost, 0);
        assert!(r.tables_identical);
        assert_eq!(r.surviving_agents, vec![0, 3]);
    }

    #[test]
    fn the_largest_shortfall_per_entry_counts() {
        let ledger = vec![2, 0, 1, 3];
        let a = vec![2, 0, 0, 1]; // misses 1 + 2
        let b = vec![1, 0, 1, 3]; // misses 1
        let r = LedgerReport::check(&ledger, &[(0, a), (1, b)]);
        // Entry 0: max(0, 1) = 1; entry 2: max(1, 0) = 1; entry 3: max(2, 0) = 2.
        assert_eq!(r.measurements_lost, 4);
        assert!(!r.tables_identical);
    }

    #[test]
    fn in_gbp_mode_only_the_measurer_and_the_owner_must_hold_an_entry() {
        // 2 robots × 2 nodes; robot 0 owns node 0, robot 1 node 1.
        let ledger = vec![1, 1, 0, 2];
        let holders = Holders::MeasurerAndOwner { owner: vec![0, 1] };
        // Agent 0 holds its row and robot 1's factor at node 0 (none); agent 1 its row and
        // robot 0's factor at node 1.
        let a = vec![1, 1, 0, 0];
        let b = vec![0, 1, 0, 2];
        let r = LedgerReport::check_held(&ledger, &[(0, a.clone()), (1, b)], &holders);
        assert_eq!(r.measurements_lost, 0);
        // Agent 1 missing one of robot 0's readings at node 1 (its own node) is a loss.
        let short = vec![0, 0, 0, 2];
        let r = LedgerReport::check_held(&ledger, &[(0, a), (1, short)], &holders);
        assert_eq!(r.measurements_lost, 1);
    }

    #[test]
    fn a_malformed_table_holds_nothing() {
        let ledger = vec![1, 1];
        let r = LedgerReport::check(&ledger, &[(0, vec![1])]);
        assert_eq!(r.measurements_lost, 1);
        assert!(!r.tables_identical);
    }
}
