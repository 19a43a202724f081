//! The agent's GBP messages in fusion mode `gbp` (see [`super::super::gbp_mode`]): what it
//! sends at an announcement and what it does with a peer's, whether it had news at a settle
//! step, and the sizes it reports (fusion state, and the statistics it keeps outside it). A
//! child of `agent` so it sees the agent's fields; kept apart so the replica's path reads as
//! it did.

use super::{Agent, Held};
use crate::estimate::distributed::Stamp;
use crate::estimate::{Entry, Estimate, means};
use crate::machine::gbp_mode::GbpMode;
use crate::wire::{Envelope, GbpItem, Header, Payload};

impl Agent {
    /// A peer's GBP message (mode `gbp`): applied to the distributed state, which iterates
    /// its patch; the measurement factors of owned nodes also go into the held statistics
    /// (the baselines and the ledger read them).
    pub(super) fn on_gbp(&mut self, step: u64, header: &Header, hello: bool, items: &[GbpItem]) {
        let Held::Gbp(g) = &mut self.held else {
            return;
        };
        let stamp = Stamp {
            step: header.step,
            seq: header.seq,
        };
        let view_changed = g.tick(self.ctx.graph(), step);
        let (tally, iterations) = g.on_message(
            self.ctx.graph(),
            header.sender,
            stamp,
            hello,
            items,
            self.params.schedule,
        );
        self.counters.entries_refused += tally.refused;
        self.counters.gbp_iterations += u64::from(iterations);
        if iterations > 0 || tally.carried > 0 || view_changed {
            g.estimates_into(&mut self.gbp_estimates);
        }
        let me = self.params.id;
        let nodes = g.stats.nodes();
        let mut baselines = Vec::new();
        for item in items {
            let Some(f) = item.measurement_factor(header.sender) else {
                continue;
            };
            let (robot, node) = (f.robot, usize::from(f.node));
            if robot == me
                || node >= nodes
                || usize::from(robot) >= g.stats.robots()
                || !g.state.must_hold(robot, node)
            {
                continue;
            }
            let entry = Entry {
                count: f.count,
                prec_sum: f.prec,
                weighted_sum: f.sum,
                sq_sum: 0.0,
                pose_var_sum: 0.0,
                stamp: u64::from(f.count),
            };
            // Refused entries were counted by the tally already.
            if let Ok(m) = g.stats.merge_one(usize::from(robot), node, &entry)
                && m.new_measurements > 0
            {
                self.counters.measurements_learned += m.new_measurements;
                baselines.push(node);
            }
        }
        if view_changed {
            baselines.extend(0..nodes);
        }
        g.state.take_baseline_changes(|node| baselines.push(node));
        for node in baselines {
            self.refresh_baselines(node);
        }
        self.note_fusion_size();
    }

    /// Mode `gbp`: the baselines at `node` are the owner's, carried with its belief (the
    /// swarm's, as in the replica); where this robot owns the node, or carries no baseline
    /// there, they are computed from the factors it holds.
    pub(super) fn gbp_baselines(g: &GbpMode, node: usize) -> (Estimate, Estimate) {
        g.state.carried_baselines(node).unwrap_or_else(|| {
            (
                means::simple_mean_held(&g.stats, node),
                means::visit_weighted_mean_held(&g.stats, node),
            )
        })
    }

    /// Mode `gbp`: bytes of what it holds outside its fusion state — the sparse statistics
    /// the ledger check and the baselines read (its own entries and those at the nodes it
    /// owns, plus one count per robot). 0 in replica mode (the table is its fusion state).
    pub fn table_bytes(&self) -> usize {
        match &self.held {
            Held::Gbp(g) => g.stats.heap_bytes(),
            Held::Replica(_) => 0,
        }
    }

    /// Whether the last settle frame had no news to send: in fusion mode `gbp`, no GBP item
    /// had moved since it was last sent (only the refresh went out); the replica's settle
    /// is judged by its table alone, so always true there.
    pub fn settle_quiet(&self) -> bool {
        match &self.held {
            Held::Gbp(g) => g.state.quiet(),
            Held::Replica(_) => true,
        }
    }

    pub(super) fn note_fusion_size(&mut self) {
        let b = self.fusion_state_bytes() as u64;
        self.counters.peak_fusion_bytes = self.counters.peak_fusion_bytes.max(b);
        let t = self.table_bytes() as u64;
        self.counters.peak_table_bytes = self.counters.peak_table_bytes.max(t);
    }

    /// Mode `gbp`: the GBP messages of an announcement (nothing in replica mode).
    pub(super) fn send_gbp(&mut self, step: u64, out: &mut Vec<Envelope>) {
        self.send_gbp_items(step, false, out);
    }

    /// Mode `gbp`, an exchange round without a visit: the GBP items that moved since last
    /// sent, if any (nothing in replica mode).
    pub(super) fn send_gbp_due(&mut self, step: u64, out: &mut Vec<Envelope>) {
        self.send_gbp_items(step, true, out);
    }

    fn send_gbp_items(&mut self, step: u64, due_only: bool, out: &mut Vec<Envelope>) {
        let Held::Gbp(g) = &mut self.held else {
            return;
        };
        if g.tick(self.ctx.graph(), step) {
            g.estimates_into(&mut self.gbp_estimates);
            for node in 0..self.simple.len() {
                self.refresh_baselines(node);
            }
        }
        let Held::Gbp(g) = &mut self.held else {
            return;
        };
        let before = g.items_sent;
        let messages = if due_only {
            g.outgoing_due()
        } else {
            g.outgoing()
        };
        self.counters.gbp_items_sent += g.items_sent - before;
        for (hello, items) in messages {
            self.send(step, Payload::Gbp { hello, items }, out);
        }
    }
}
