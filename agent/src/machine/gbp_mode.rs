//! The agent's side of fusion mode `gbp`: its [`DistributedGbp`] state, what it sends at an
//! announcement (the items due plus a small refresh, chunked into bounded messages) and what
//! it does with a peer's GBP message; and, beside the fusion state, the statistics it holds
//! ([`SparseStats`]: its own entries, and the entries at the nodes it owns, for the baselines
//! and the ledger) and its model (fixed, or learned by the swarm's epochs).

use crate::estimate::distributed::{DistributedError, DistributedGbp, ItemTally, Stamp};
use crate::estimate::{Estimate, FitSettings, GbpParams, ModelFit, Schedule, SparseStats};
use crate::map::PatrolGraph;
use crate::wire::{GBP_ITEMS_PER_MESSAGE, GbpItem, chunk_items};

/// GBP messages one announcement may send at most (each up to [`GBP_ITEMS_PER_MESSAGE`]).
pub const GBP_MESSAGES_PER_ANNOUNCEMENT: usize = 2;

/// Items resent round-robin at each announcement whatever their state: what repairs loss
/// (there is no acknowledgement). A robot's own slots number about `nodes / team` beliefs
/// plus its cut edges and visited nodes, so on cumberland with 8 robots every slot is
/// refreshed within a few announcements.
pub const GBP_REFRESH_PER_ANNOUNCEMENT: usize = 16;

/// Exchange rounds per world step in fusion mode `gbp` (the world core's
/// `with_rounds_per_step`): every round each robot sends the GBP items that moved since it
/// last sent them (`GbpMode::outgoing_due`), so a change crosses this many patches per step
/// while the robots move once (the radio is faster than the robots). Each round costs at
/// most [`GBP_MESSAGES_PER_ANNOUNCEMENT`] messages per robot, and nothing once its items are
/// still.
pub const GBP_ROUNDS_PER_STEP: u32 = 4;

/// Items resent round-robin in each exchange round besides those that moved: on a lossy
/// channel a changed belief a receiver missed is otherwise stale until it moves again or
/// the robot's next visit; with a patch's few dozen slots every one is resent within a few
/// steps.
pub const GBP_REFRESH_PER_ROUND: usize = 4;

#[derive(Debug, Clone)]
pub(crate) struct GbpMode {
    pub state: DistributedGbp,
    /// The non-empty entries this robot holds (not fusion state: bookkeeping).
    pub stats: SparseStats,
    /// The model: κ and σ as configured, or as the swarm's current epoch learned them
    /// ([`crate::estimate::distributed::epoch`]; only κ and the noise scale are read).
    pub fit: ModelFit,
    pub items_sent: u64,
    pub tally: ItemTally,
}

impl GbpMode {
    pub fn new(
        graph: &PatrolGraph,
        me: u16,
        team: usize,
        params: GbpParams,
        fit: FitSettings,
        stats: SparseStats,
    ) -> Result<GbpMode, DistributedError> {
        Ok(GbpMode {
            state: DistributedGbp::new(graph, me, team, params, fit)?,
            stats,
            fit: ModelFit::fixed(fit, params),
            items_sent: 0,
            tally: ItemTally::default(),
        })
    }

    /// Advances the distributed state's clock to `now`; when its view of who owns what
    /// changed, drops the statistics this robot no longer holds under it (the ledger's rule:
    /// its own, everyone's at the nodes it owns, the owner's own where it is the backup).
    /// Returns whether the view changed (every baseline may have moved).
    pub fn tick(&mut self, graph: &PatrolGraph, now: u64) -> bool {
        if !self.state.tick(graph, now) {
            return false;
        }
        let state = &mut self.state;
        self.stats
            .retain(|robot, node| state.must_hold(robot as u16, node));
        true
    }

    /// The messages of one announcement, as `(hello, items)` per message (hello on the first).
    pub fn outgoing(&mut self) -> Vec<(bool, Vec<GbpItem>)> {
        let cap = GBP_MESSAGES_PER_ANNOUNCEMENT * GBP_ITEMS_PER_MESSAGE;
        let (hello, items) = self.state.take_items(
            cap - GBP_REFRESH_PER_ANNOUNCEMENT,
            GBP_REFRESH_PER_ANNOUNCEMENT,
        );
        self.items_sent += items.len() as u64;
        self.sync_fit();
        let mut out: Vec<(bool, Vec<GbpItem>)> = chunk_items(&items)
            .into_iter()
            .map(|c| (false, c))
            .collect();
        match out.first_mut() {
            Some(first) => first.0 = hello,
            None if hello => out.push((true, Vec::new())),
            None => {}
        }
        out
    }

    /// The messages of a round without a visit: the items that moved since they were last
    /// sent and a small refresh ([`GBP_REFRESH_PER_ROUND`]); no carried state (the
    /// announcements at visits and in the settle phase carry it).
    pub fn outgoing_due(&mut self) -> Vec<(bool, Vec<GbpItem>)> {
        let cap = GBP_MESSAGES_PER_ANNOUNCEMENT * GBP_ITEMS_PER_MESSAGE;
        let items = self
            .state
            .take_due_items(cap - GBP_REFRESH_PER_ROUND, GBP_REFRESH_PER_ROUND);
        self.items_sent += items.len() as u64;
        chunk_items(&items)
            .into_iter()
            .map(|c| (false, c))
            .collect()
    }

    /// A peer's GBP message: applied, then this robot's patch iterated under `schedule`
    /// (when anything changed). Returns the tally and the iterations run.
    pub fn on_message(
        &mut self,
        graph: &PatrolGraph,
        sender: u16,
        stamp: Stamp,
        hello: bool,
        items: &[GbpItem],
        schedule: Schedule,
    ) -> (ItemTally, u32) {
        let tally = self.state.on_items(graph, sender, stamp, hello, items);
        self.tally.add(tally);
        self.sync_fit();
        // Carried beliefs, heartbeats and digests change no factor: nothing to iterate.
        let iterations = if tally.accepted > 0 {
            self.state.update(schedule).iterations
        } else {
            0
        };
        (tally, iterations)
    }

    /// The learned model's current κ and noise scale into [`GbpMode::fit`] (what the agent
    /// reports); nothing for a fixed model.
    fn sync_fit(&mut self) {
        if let Some(l) = self.state.learner() {
            let m = l.model();
            self.fit.adopt(m.kappa, m.noise);
        }
    }

    /// The unary factors of this robot's model, one `(P, S)` per node: the held entries'
    /// sums for a plain model, else what the patch's beliefs add (each row at its robot's
    /// noise scale and robust weight), so the exact solve of these is GBP's oracle.
    pub fn model_unaries_into(&self, out: &mut [(f64, f64)]) {
        if self.state.is_plain() {
            self.stats.unaries_into(out);
            return;
        }
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.state.model_unary(i);
        }
    }

    /// Brings `out`, the agent's GBP estimates, up to date (see
    /// [`DistributedGbp::refresh_estimates`]; only this call may write them).
    pub fn estimates_into(&mut self, out: &mut [Estimate]) {
        self.state.refresh_estimates(out);
    }
}
