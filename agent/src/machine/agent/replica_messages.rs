//! The agent's messages in fusion mode `replica`: the entries it announces and relays, what
//! it merges from a peer's, and anti-entropy (digests and the resends they ask for). A child
//! of `agent` so it sees the agent's fields; each function does nothing in mode `gbp`, whose
//! messages are [`super::gbp_messages`]'.

use super::{Agent, Held};
use crate::estimate::{Entry, StatsTable};
use crate::machine::anti_entropy::RESEND_ENTRIES_PER_MESSAGE;
use crate::map::NodeId;
use crate::wire::{Envelope, Payload, WireEntry};

/// Entry `(robot, node)` of `table` as sent on the wire.
fn wire_entry(table: &StatsTable, robot: u16, node: u16) -> WireEntry {
    let e = table.entry(usize::from(robot), usize::from(node));
    WireEntry {
        robot,
        node,
        count: e.count,
        prec_sum: e.prec_sum,
        weighted_sum: e.weighted_sum,
        sq_sum: e.sq_sum,
        pose_var_sum: e.pose_var_sum,
        stamp: e.stamp,
    }
}

impl Agent {
    pub(super) fn merge_entries(&mut self, entries: &[WireEntry]) {
        let mut learned = 0u64;
        for w in entries {
            let (robot, node) = (usize::from(w.robot), usize::from(w.node));
            if robot == usize::from(self.params.id) {
                // Our own row: we are its only writer, so an echo carries nothing new.
                continue;
            }
            let entry = Entry {
                count: w.count,
                prec_sum: w.prec_sum,
                weighted_sum: w.weighted_sum,
                sq_sum: w.sq_sum,
                pose_var_sum: w.pose_var_sum,
                stamp: w.stamp,
            };
            let Held::Replica(fusion) = &mut self.held else {
                return;
            };
            match fusion.merge_one(robot, node, &entry) {
                Ok(stats) if stats.new_measurements > 0 => {
                    learned += stats.new_measurements;
                    self.refresh_baselines(node);
                    self.queue_relay(w.robot, w.node);
                }
                Ok(_) => {}
                Err(_) => self.counters.entries_refused += 1,
            }
        }
        if learned > 0 {
            self.counters.measurements_learned += learned;
            self.run_gbp(learned);
        }
    }

    /// A peer's anti-entropy digest (its row sums).
    pub(super) fn on_digest(&mut self, rows: &[u64]) {
        let Held::Replica(fusion) = &self.held else {
            return;
        };
        if rows.len() == self.params.team_size {
            self.counters.digests_received += 1;
            self.anti_entropy.on_digest(fusion.table(), rows);
        } else {
            self.counters.entries_refused += 1;
        }
    }

    fn queue_relay(&mut self, robot: u16, node: u16) {
        if !self.params.relay {
            return;
        }
        let k = usize::from(robot) * self.node_count() + usize::from(node);
        if !self.relay_queued[k] {
            self.relay_queued[k] = true;
            self.relay_queue.push((robot, node));
        }
    }

    /// Queues "(node reached, next)" and, after a measurement, the robot's new entry plus the
    /// relayed entries ("upon new data"); in mode `gbp`, the GBP messages due instead.
    pub(super) fn announce(
        &mut self,
        step: u64,
        node: NodeId,
        next: NodeId,
        measured: bool,
        out: &mut Vec<Envelope>,
    ) {
        // Node ids fit u16: checked in `new`.
        let visit = Payload::Visit {
            node: node as u16,
            next: next as u16,
        };
        self.send(step, visit, out);
        let Held::Replica(fusion) = &self.held else {
            self.send_gbp(step, out);
            return;
        };
        if !measured {
            return;
        }
        let table = fusion.table();
        let mut entries = Vec::with_capacity(1 + self.relay_queue.len().min(self.params.relay_cap));
        entries.push(wire_entry(table, self.params.id, node as u16));
        let take = self.relay_queue.len().min(self.params.relay_cap);
        let nodes = table.nodes();
        for i in 0..take {
            let (r, n) = self.relay_queue[i];
            entries.push(wire_entry(table, r, n));
            self.relay_queued[usize::from(r) * nodes + usize::from(n)] = false;
        }
        self.relay_queue.drain(..take);
        self.send(step, Payload::Stats { entries }, out);
    }

    /// After an announcement's normal messages: a digest when due, then resends of rows
    /// peers' digests showed them behind on, chunked to fit the wire bound. Nothing when
    /// anti-entropy is off (always in mode `gbp`), so those runs send exactly what they did
    /// before it existed.
    pub(super) fn anti_entropy_messages(
        &mut self,
        step: u64,
        at_start: bool,
        out: &mut Vec<Envelope>,
    ) {
        let Held::Replica(fusion) = &self.held else {
            return;
        };
        let digest = self
            .anti_entropy
            .digest_due(step, at_start)
            .then(|| fusion.table().row_sums());
        if let Some(rows) = digest {
            self.send(step, Payload::Digest { rows }, out);
            self.anti_entropy.digest_sent(step);
            self.counters.digests_sent += 1;
        }
        let Held::Replica(fusion) = &self.held else {
            return;
        };
        let keys = self.anti_entropy.take_resend(fusion.table());
        let messages: Vec<Vec<WireEntry>> = keys
            .chunks(RESEND_ENTRIES_PER_MESSAGE)
            .map(|chunk| {
                chunk
                    .iter()
                    .map(|&(r, n)| wire_entry(fusion.table(), r, n))
                    .collect()
            })
            .collect();
        for entries in messages {
            self.counters.entries_resent += entries.len() as u64;
            self.send(step, Payload::Stats { entries }, out);
        }
    }
}
