//! What goes to the coordinator: each step's record, in step order, once the core closed the
//! step and every contacted agent's telemetry is in (or the record's deadline passed), and at
//! the end the forwarded final accounts and tables and the world's own account
//! ([`WorldSummary`]).

use std::time::Instant;

use anyhow::Result;
use swarmrank_protocol::frames::{
    AppliedFault, Bytes, StepRecord, StopReason, ToAgent, ToCoordinator, WorldSummary, encode_frame,
};
use swarmrank_protocol::table_chunks::{chunks, report_chunk_len};
use swarmrank_protocol::transport::{Transport, monotonic_ns, supervise};

use super::{FINAL_TIMEOUT, NOTIFY_EVERY, POLL, Record, Stepper};
use swarmrank_protocol::frames::FINAL_WAIT_PER_AGENT;
use swarmrank_sim_world::world_core::EventOutcome;

impl Stepper {
    /// True when every contacted agent the world waits for has sent its telemetry.
    fn complete(&self, r: &Record) -> bool {
        let Some(closed) = &r.closed else {
            return false;
        };
        (0..self.n).all(|a| !closed.contacted[a] || !self.awaited(a) || r.telemetry[a].is_some())
    }

    /// Sends the oldest records while they are complete (or past their deadline).
    pub(super) fn emit_ready<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        let now = Instant::now();
        while let Some(r) = self.records.front() {
            let done = r.closed.is_some() && (self.complete(r) || now >= r.deadline);
            if !done {
                return Ok(());
            }
            let Some(r) = self.records.pop_front() else {
                return Ok(());
            };
            self.send_record(t, r)?;
        }
        Ok(())
    }

    /// The plan events of `step` (carried out when it opened, before its record goes).
    fn step_faults(&self, step: u64) -> Vec<AppliedFault> {
        let outcomes = self.core.outcomes().iter();
        outcomes
            .filter(|o| o.step == step)
            .map(wire_fault)
            .collect()
    }

    fn send_record<T: Transport>(&mut self, t: &mut T, r: Record) -> Result<()> {
        let Some(closed) = r.closed else {
            return Ok(());
        };
        let missing: Vec<u16> = (0..self.n)
            .filter(|&a| closed.contacted[a] && self.awaited(a) && r.telemetry[a].is_none())
            .map(|a| a as u16)
            .collect();
        let late: Vec<Option<Vec<u8>>> = (0..self.n)
            .map(|a| {
                let due = r.telemetry[a].is_none()
                    && self.late_telemetry[a]
                        .as_ref()
                        .is_some_and(|(step, _)| *step <= r.step);
                if due {
                    self.late_telemetry[a].take().map(|(_, tel)| tel)
                } else {
                    None
                }
            })
            .collect();
        let record = StepRecord {
            step: r.step,
            visits: closed.visits,
            positions: closed.positions,
            telemetry: (0..self.n)
                .filter_map(|a| {
                    let bytes = r.telemetry[a].as_ref().or(late[a].as_ref());
                    bytes.map(|b| (a as u16, Bytes(b)))
                })
                .collect(),
            missing,
            channel: closed.channel,
            faults: self.step_faults(r.step),
        };
        if let Some(c) = &mut self.consensus_stop {
            c.read_ledger(self.core.world().ledger());
            let tel = record.telemetry.iter().map(|(a, b)| (usize::from(*a), b.0));
            c.observe_record(r.step, tel);
        }
        let wake = r.step.is_multiple_of(NOTIFY_EVERY) || r.step == self.spec.steps;
        self.send_coordinator(t, &ToCoordinator::Step(record), wake)
    }

    /// Tells every live agent to stop, forwards their final accounts, reports `Done`.
    pub(super) fn shutdown<T: Transport>(
        &mut self,
        t: &mut T,
        reason: StopReason,
        last: u64,
    ) -> Result<()> {
        encode_frame(self.spec.run_id, &ToAgent::Stop, &mut self.buf)?;
        for a in 0..self.n {
            if self.core.exists(a) {
                // Best effort: a dead agent's link may be gone.
                let _ = t.send(self.links.down[a], &self.buf, true);
            }
        }
        // Until every awaited account is in, or none came for FINAL_TIMEOUT (a loaded machine
        // stops hundreds of agents slowly; the wait follows their progress), at most
        // FINAL_WAIT_PER_AGENT per agent in all.
        let start = Instant::now();
        let cap = start + FINAL_TIMEOUT + FINAL_WAIT_PER_AGENT * self.n as u32;
        let mut deadline = start + FINAL_TIMEOUT;
        let mut got = 0;
        loop {
            // A second signal must not cut the final accounts short: ignore `stop` here.
            let _ = self.drain(t);
            if (0..self.n).all(|a| !self.awaited(a) || self.finals[a].is_some()) {
                break;
            }
            self.release_reported(t);
            let now = Instant::now();
            let have = self.finals.iter().flatten().count();
            if have > got {
                got = have;
                deadline = (now + FINAL_TIMEOUT).min(cap);
            }
            if now >= deadline {
                break;
            }
            let _ = t.wait((deadline - now).min(POLL));
        }
        self.release_reported(t);
        let nodes = self.spec.world.truth.len();
        for a in 0..self.n {
            if let Some(bytes) = self.final_telemetry[a].take() {
                let last = ToCoordinator::FinalTelemetry {
                    agent: a as u16,
                    telemetry: Bytes(&bytes),
                };
                let _ = self.send_coordinator(t, &last, false);
            }
            if let Some(mut counts) = self.tables[a].take() {
                self.core.fold_in_flight(a, nodes, &mut counts);
                for (offset, part) in chunks(&counts, report_chunk_len(self.n, nodes)) {
                    let table = ToCoordinator::Table {
                        agent: a as u16,
                        offset,
                        total: counts.len() as u32,
                        counts: part.to_vec(),
                    };
                    let _ = self.send_coordinator(t, &table, false);
                }
            }
            if let Some(stats) = self.finals[a] {
                let fin = ToCoordinator::Final {
                    agent: a as u16,
                    stats,
                };
                let _ = self.send_coordinator(t, &fin, false);
            }
        }
        let summary = self.summary(reason, last);
        self.send_coordinator(t, &ToCoordinator::Done(Box::new(summary)), true)
    }

    /// Lets every agent whose final account is in exit ([`ToAgent::Release`]), once.
    fn release_reported<T: Transport>(&mut self, t: &mut T) {
        let mut buf = Vec::new();
        if encode_frame(self.spec.run_id, &ToAgent::Release, &mut buf).is_err() {
            return;
        }
        for a in 0..self.n {
            if self.finals[a].is_some() && !self.released[a] {
                self.released[a] = true;
                let _ = t.send(self.links.down[a], &buf, true);
            }
        }
    }

    fn summary(&self, reason: StopReason, last: u64) -> WorldSummary {
        let counters = *self.core.counters();
        let frames_dropped = self.frames_dropped + counters.targets_refused;
        let mut stats = supervise::resource_usage();
        stats.wall_s = monotonic_ns().saturating_sub(self.started_ns) as f64 / 1e9;
        stats.wakeups = self.wakeups;
        stats.frames_dropped = frames_dropped;
        // No settle phase: 0 steps, no census (the default report).
        let settle = self.core.settle_report().unwrap_or_default();
        WorldSummary {
            last_step: last,
            reason,
            frames_dropped,
            late_replies: self.late_replies,
            late_replies_applied: counters.late_replies_applied,
            resends: counters.resends,
            step_timeouts: counters.step_timeouts,
            channel: self.core.relay().stats(),
            envelopes_undecodable: self.envelopes_undecodable,
            envelopes_deferred: self.core.relay().deferred(),
            ledger: self.core.ledger_counts(),
            consensus_waits: self.consensus_stop.as_ref().map_or(0, |c| c.waits),
            faults: self.core.outcomes().iter().map(wire_fault).collect(),
            stats,
            settle_steps: settle.steps,
            measurements_pending_at_stop: settle.pending_at_stop,
            pending_unchecked_agents: settle.unchecked_at_stop,
        }
    }
}

/// One outcome as the frames carry it.
fn wire_fault(o: &EventOutcome) -> AppliedFault {
    AppliedFault {
        step: o.step,
        event: o.event as u32,
        ok: o.ok,
    }
}
