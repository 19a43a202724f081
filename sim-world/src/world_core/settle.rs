//! The settle phase: after the patrol, tell "lost" from "not yet arrived".
//!
//! When the patrol stops, measurements may still be on their way (in flight on a lossy
//! channel, or waiting for an anti-entropy round to be resent). Settling, robots stay put and
//! measure nothing; each step every live, unpaused agent gets a settle frame — the envelopes
//! the relay delivers, then anti-entropy only (digests when due, resends owed) — and answers
//! with its messages and its table's row sums. The channel stays what it was at the stop
//! (loss, range, partitions). It ends when every surviving table holds every measurement of
//! the ledger (row sums equal: a table never counts more than the world handed out), when a
//! step times out (an agent that does not answer cannot catch up), or after
//! `settle_max_steps`.
//!
//! The first settle step is a census with no deliveries: the agents answer with their tables
//! as the patrol left them, so `pending_at_stop` counts what was still propagating at the
//! stop — by the ledger check's rule (per entry, the largest shortfall over the survivors that
//! answered), so it is comparable with the check's `measurements_lost` after settling.
//! Settle steps continue the world's step numbers; they make no records and change no figure
//! of the run (those are the stop's).

use super::io::{Reply, SettleReport};
use super::{AgentInput, Batch, OpenStep, Output, Phase, WorldCore};

/// The settle phase's state.
#[derive(Debug, Clone, Default)]
pub(super) struct Settling {
    /// Each agent's latest row sums.
    pub rows: Vec<Option<Vec<u64>>>,
    /// Each agent's table counts at the stop (the census).
    pub census: Vec<Option<Vec<u32>>>,
    pub report: SettleReport,
    pub done: bool,
    /// Settle steps in a row that closed at their deadline with an answer missing.
    pub timeouts_in_a_row: u64,
}

/// Settle steps in a row that may close at their deadline before the phase gives up: a
/// stalled or stopped agent must not hold the run for `settle_max_steps` deadlines, but one
/// slow answer on a loaded machine must not end the phase early either (the in-process run
/// never times out, and the two must agree).
pub const SETTLE_TIMEOUTS_IN_A_ROW: u64 = 3;

impl WorldCore {
    /// Starts the settle phase after the patrol's last closed step (a census step opens at
    /// once); with `settle_max_steps = 0` it is over before it starts.
    pub fn begin_settle(&mut self, now: u64) {
        debug_assert!(self.is_closed(), "settle before the step closed");
        let mut s = Settling {
            rows: vec![None; self.n],
            census: vec![None; self.n],
            ..Settling::default()
        };
        s.done = self.cfg.settle_max_steps == 0;
        self.settling = Some(s);
        if !self.settle_done() {
            self.step += 1;
            let batches = vec![Batch::empty(); self.n];
            self.open_settle(now, batches);
        }
    }

    /// True while the settle phase runs (begun, not done).
    pub fn is_settling(&self) -> bool {
        self.settling.as_ref().is_some_and(|s| !s.done)
    }

    /// True once the settle phase ended (or was never wanted).
    pub fn settle_done(&self) -> bool {
        self.settling.as_ref().is_some_and(|s| s.done)
    }

    /// What the settle phase did (`None` before it began).
    pub fn settle_report(&self) -> Option<SettleReport> {
        self.settling.as_ref().map(|s| s.report)
    }

    /// Agent `a`'s answer to the settle frame of `step` (`counts`: its table, to the census).
    pub fn handle_settled(
        &mut self,
        a: usize,
        step: u64,
        out: Reply,
        rows: Vec<u64>,
        counts: Option<Vec<u32>>,
    ) {
        if a >= self.n || self.phase != Phase::Replies {
            return;
        }
        let Some(open) = self.open.as_mut() else {
            return;
        };
        if open.step != step || !open.contacted[a] || open.replies[a].is_some() {
            return;
        }
        open.replies[a] = Some(out);
        if let Some(s) = self.settling.as_mut() {
            s.rows[a] = Some(rows);
            if counts.is_some() {
                s.census[a] = counts;
            }
        }
        self.try_close();
    }

    /// The next settle step: this step's deliveries, no movement.
    pub(super) fn advance_settle(&mut self, now: u64) {
        self.step += 1;
        let batches = self.relay.take(self.step, self.n);
        self.open_settle(now, batches);
    }

    fn open_settle(&mut self, now: u64, batches: Vec<Batch>) {
        let census = self.settling.as_ref().is_some_and(|s| s.report.steps == 0);
        let mut contacted = vec![false; self.n];
        for (a, batch) in batches.into_iter().enumerate() {
            let Some(batch) = self.batch_for(a, batch) else {
                continue;
            };
            contacted[a] = true;
            self.out.push_back(Output::Agent(AgentInput {
                agent: a,
                step: self.step,
                batch,
                visit: None,
                settle: true,
                census,
            }));
        }
        self.open = Some(OpenStep {
            step: self.step,
            awaited: contacted.clone(),
            contacted,
            visits: vec![None; self.n],
            held: Vec::new(),
            replies: vec![None; self.n],
            deadline: now.saturating_add(self.cfg.settle_timeout_ns),
        });
        self.phase = Phase::Replies;
        self.try_close();
    }

    /// After a settle step closed (`timed_out`: some agent did not answer).
    pub(super) fn settle_step_closed(&mut self, timed_out: bool) {
        let ledger_counts = self.ledger_counts();
        // Measurements handed out per robot (the ledger's rows).
        let nodes = self.world.truth().len().max(1);
        let ledger: Vec<u64> = ledger_counts
            .chunks(nodes)
            .map(|row| row.iter().map(|&c| u64::from(c)).sum())
            .collect();
        let survivors: Vec<usize> = (0..self.n).filter(|&a| self.exists(a)).collect();
        let max = self.cfg.settle_max_steps;
        let Some(s) = self.settling.as_mut() else {
            return;
        };
        s.report.steps += 1;
        if s.report.steps == 1 {
            s.report.pending_at_stop = Some(entry_shortfall(&ledger_counts, &survivors, &s.census));
        }
        // A table never counts more than the world handed out: equal row sums, whole table.
        s.report.complete = survivors
            .iter()
            .all(|&a| s.rows[a].as_deref() == Some(ledger.as_slice()));
        s.timeouts_in_a_row = if timed_out {
            s.timeouts_in_a_row + 1
        } else {
            0
        };
        s.done = s.report.complete
            || s.timeouts_in_a_row >= SETTLE_TIMEOUTS_IN_A_ROW
            || s.report.steps >= max;
    }
}

/// Measurements of `ledger` (robot-major counts) absent from at least one of the `survivors`'
/// tables that are known: per entry, the largest shortfall (the ledger check's rule).
fn entry_shortfall(ledger: &[u32], survivors: &[usize], tables: &[Option<Vec<u32>>]) -> u64 {
    ledger
        .iter()
        .enumerate()
        .map(|(i, &n)| {
            survivors
                .iter()
                .filter_map(|&a| tables[a].as_ref())
                .map(|t| n.saturating_sub(t.get(i).copied().unwrap_or(0)))
                .max()
                .map_or(0, u64::from)
        })
        .sum()
}
