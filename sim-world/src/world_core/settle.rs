//! The settle phase: after the patrol, tell "lost" from "not yet arrived".
//!
//! When the patrol stops, measurements may still be on their way (in flight on a lossy
//! channel, or waiting for an anti-entropy round to be resent). Settling, robots stay put and
//! measure nothing; each step every live, unpaused agent gets a settle frame — the envelopes
//! the relay delivers, then anti-entropy only (digests when due, resends owed) — and answers
//! with its messages, its table's row sums and whether it is quiet (had no news to send).
//! The channel stays what it was at the stop (loss, range, partitions). It ends when every
//! surviving table holds every measurement of the ledger it must hold (row sums equal to the
//! ledger's over those entries, [`Holders::expected_rows`]: a table never counts more than
//! the world handed out), when a step times out (an agent that does not answer cannot catch
//! up), or after `settle_max_steps`.
//!
//! In fusion mode `gbp` ([`SettleRule::quiet`]) a whole table is not enough: the GBP messages
//! must also have stopped changing anything. An agent is quiet at a settle step when, after
//! the step's deliveries, none of its outgoing items moved since it last sent them (it sends
//! only the round-robin refresh). The phase is complete once every surviving agent held its
//! entries and every answer was quiet for the quiet window (1 + latency + jitter steps, the
//! longest a message travels): then every item that did change was delivered and changed
//! nothing more. On an ideal channel that is GBP's fixed point; on a lossy one an item lost in
//! that window is repaired by the refresh later, so "quiet" there means "nobody learned
//! anything for a window", not convergence.
//!
//! The first settle step is a census with no deliveries: the agents answer with their tables
//! as the patrol left them, so `pending_at_stop` counts what was still propagating at the
//! stop — by the ledger check's rule (per entry, the largest shortfall over the survivors that
//! answered), so it is comparable with the check's `measurements_lost` after settling. A
//! surviving agent that gave no census (paused at the stop, or silent) is named in
//! `unchecked_at_stop`: what its table lacked is not in that count.
//! Settle steps continue the world's step numbers; they make no records and change no figure
//! of the run (those are the stop's).

use super::holders::Holders;
use super::io::{Reply, SettleReport, SettledAnswer};
use super::{Batch, Phase, WorldCore};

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
    /// Per agent, the row sums of the ledger entries it must hold (the ledger does not change
    /// while settling; computed at the first settle step).
    pub expected: Option<Vec<Vec<u64>>>,
    /// The last settle step at which some agent was not quiet (the census counts as one).
    pub last_loud: u64,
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
            last_loud: self.step + 1,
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
        self.settling.as_ref().map(|s| s.report.clone())
    }

    /// Agent `a`'s answer to the settle frame of `step` (`counts`: its table, to the census;
    /// `quiet`: it had no news to send, see the module header).
    pub fn handle_settled(&mut self, a: usize, step: u64, out: Reply, answer: SettledAnswer) {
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
            s.rows[a] = Some(answer.rows);
            if !answer.quiet {
                s.last_loud = s.last_loud.max(step);
            }
            if answer.counts.is_some() {
                s.census[a] = answer.counts;
            }
        }
        self.try_close();
    }

    /// The next settle step: this step's deliveries, no movement.
    pub(super) fn advance_settle(&mut self, now: u64) {
        self.step += 1;
        let batches = self.relay.take(self.radio_time(self.step), self.n);
        self.open_settle(now, batches);
    }

    fn open_settle(&mut self, now: u64, batches: Vec<Batch>) {
        let census = self.settling.as_ref().is_some_and(|s| s.report.steps == 0);
        let deadline = now.saturating_add(self.cfg.settle_timeout_ns);
        self.open_visitless(batches, true, census, deadline);
    }

    /// After a settle step closed (`timed_out`: some agent did not answer).
    pub(super) fn settle_step_closed(&mut self, timed_out: bool) {
        let nodes = self.world.truth().len().max(1);
        let survivors: Vec<usize> = (0..self.n).filter(|&a| self.exists(a)).collect();
        let max = self.cfg.settle_max_steps;
        let (step, window) = (self.step, self.quiet_window);
        let needs_quiet = self.settle_rule.quiet;
        let ledger_counts = match self.settling.as_ref() {
            Some(s) if s.expected.is_some() => Vec::new(),
            _ => self.ledger_counts(),
        };
        // Who owns and backs up what follows who survived (fusion mode `gbp`); only the
        // first settle step reads it (the census, and the rows each table must reach).
        let holders = &if ledger_counts.is_empty() {
            self.settle_rule.holders.clone()
        } else {
            self.settle_rule
                .holders
                .with_survivors(survivors.iter().copied())
        };
        let n = self.n;
        let Some(s) = self.settling.as_mut() else {
            return;
        };
        s.report.steps += 1;
        if s.report.steps == 1 {
            s.report.pending_at_stop = Some(entry_shortfall(
                &ledger_counts,
                &survivors,
                &s.census,
                holders,
            ));
            s.report.unchecked_at_stop = survivors
                .iter()
                .filter(|&&a| s.census[a].is_none())
                .map(|&a| a as u16)
                .collect();
        }
        let expected = s
            .expected
            .get_or_insert_with(|| holders.expected_rows(&ledger_counts, n, nodes));
        // A table never counts more than the world handed out: equal row sums over the
        // entries it must hold, every one of them held.
        let whole = survivors
            .iter()
            .all(|&a| s.rows[a].as_deref() == Some(expected[a].as_slice()));
        let quiet = !needs_quiet || step.saturating_sub(s.last_loud) >= window;
        s.report.complete = whole && quiet;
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
/// known tables that must hold them: per entry, the largest shortfall (the ledger check's
/// rule).
fn entry_shortfall(
    ledger: &[u32],
    survivors: &[usize],
    tables: &[Option<Vec<u32>>],
    holders: &Holders,
) -> u64 {
    ledger
        .iter()
        .enumerate()
        .map(|(i, &n)| {
            survivors
                .iter()
                .filter(|&&a| holders.must_hold(a, i))
                .filter_map(|&a| tables[a].as_ref())
                .map(|t| n.saturating_sub(t.get(i).copied().unwrap_or(0)))
                .max()
                .map_or(0, u64::from)
        })
        .sum()
}
