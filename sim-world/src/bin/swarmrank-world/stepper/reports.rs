//! What goes to the coordinator: each step's record, in step order, once every contacted
//! agent answered (or the deadline passed), and at the end the forwarded final accounts and
//! tables and the world's own account ([`WorldSummary`]).

use std::time::Instant;

use anyhow::Result;
use swarmrank_agent::transport::frames::{
    Bytes, StepRecord, StopReason, ToAgent, ToCoordinator, WorldSummary, encode_frame,
};
use swarmrank_agent::transport::{Transport, monotonic_ns, supervise};
use swarmrank_agent::wire::{Envelope, decode, fold_counts};

use super::{Closed, FINAL_TIMEOUT, NOTIFY_EVERY, POLL, Pending, Stepper, wire_stats};

impl Stepper {
    /// Sends the oldest records while they are closed and answered (or past their deadline).
    pub(super) fn emit_ready<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        let now = Instant::now();
        while let Some(p) = self.pending.front() {
            let done = p.closed.is_some() && (self.answered(p, true) || now >= p.deadline);
            if !done {
                return Ok(());
            }
            let Some(p) = self.pending.pop_front() else {
                return Ok(());
            };
            self.send_record(t, p)?;
        }
        Ok(())
    }

    pub(super) fn send_record<T: Transport>(&mut self, t: &mut T, p: Pending) -> Result<()> {
        let missing: Vec<u16> = (0..self.n)
            .filter(|&a| p.contacted[a] && self.awaited(a) && p.replies[a].is_none())
            .map(|a| a as u16)
            .collect();
        if !missing.is_empty() {
            self.step_timeouts += 1;
        }
        let late: Vec<Option<Vec<u8>>> = (0..self.n)
            .map(|a| {
                let due = p.replies[a].is_none()
                    && self.late_telemetry[a]
                        .as_ref()
                        .is_some_and(|(step, _)| *step <= p.step);
                if due {
                    self.late_telemetry[a].take().map(|(_, tel)| tel)
                } else {
                    None
                }
            })
            .collect();
        let closed = p.closed.unwrap_or(Closed {
            visits: Vec::new(),
            positions: Vec::new(),
            channel: None,
        });
        let record = StepRecord {
            step: p.step,
            visits: closed.visits,
            positions: closed.positions,
            telemetry: (0..self.n)
                .filter_map(|a| {
                    let bytes = p.replies[a]
                        .as_ref()
                        .map(|r| &r.telemetry)
                        .or(late[a].as_ref());
                    bytes.map(|b| (a as u16, Bytes(b)))
                })
                .collect(),
            missing,
            channel: closed.channel,
        };
        let wake = p.step.is_multiple_of(NOTIFY_EVERY) || p.step == self.spec.steps;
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
            if self.live[a] {
                // Best effort: a dead agent's link may be gone.
                let _ = t.send(self.links.down[a], &self.buf, true);
            }
        }
        let deadline = Instant::now() + FINAL_TIMEOUT;
        loop {
            // A second signal must not cut the final accounts short: ignore `stop` here.
            let _ = self.drain(t);
            if (0..self.n).all(|a| !self.awaited(a) || self.finals[a].is_some()) {
                break;
            }
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            let _ = t.wait((deadline - now).min(POLL));
        }
        let nodes = self.spec.world.truth.len();
        // Replies that came in for steps still open (the run stopped while the world ran
        // ahead): their envelopes were on their way to everyone too.
        let late: Vec<Envelope> = self
            .pending
            .iter()
            .flat_map(|p| p.replies.iter().flatten())
            .flat_map(|r| r.out.iter())
            .filter_map(|b| decode(b, self.spec.run_id).ok())
            .collect();
        for a in 0..self.n {
            if let Some(mut counts) = self.tables[a].take() {
                self.relay.settle(a, nodes, &mut counts);
                for env in &late {
                    fold_counts(env, a, nodes, &mut counts);
                }
                let _ = self.send_coordinator(
                    t,
                    &ToCoordinator::Table {
                        agent: a as u16,
                        counts,
                    },
                    false,
                );
            }
            if let Some(stats) = self.finals[a] {
                let _ = self.send_coordinator(
                    t,
                    &ToCoordinator::Final {
                        agent: a as u16,
                        stats,
                    },
                    false,
                );
            }
        }
        let mut stats = supervise::resource_usage();
        stats.wall_s = monotonic_ns().saturating_sub(self.started_ns) as f64 / 1e9;
        stats.wakeups = self.wakeups;
        stats.frames_dropped = self.frames_dropped;
        let summary = WorldSummary {
            last_step: last,
            reason,
            frames_dropped: self.frames_dropped,
            late_replies: self.late_replies,
            late_replies_applied: self.late_replies_applied,
            resends: self.resends,
            step_timeouts: self.step_timeouts,
            channel: self.relay.stats().map(wire_stats),
            envelopes_undecodable: self.relay.undecodable(),
            envelopes_deferred: self.relay.deferred(),
            ledger: self
                .world
                .ledger_counts(self.n, self.spec.world.truth.len()),
            faults: self.faults.applied().to_vec(),
            stats,
        };
        self.send_coordinator(t, &ToCoordinator::Done(summary), true)
    }
}
