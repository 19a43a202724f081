//! The lockstep world's stop at consensus: the world stops the patrol after exactly the step
//! at which every estimator reached consensus, the step `swarmrank run` stops at, so the two
//! runs hand out the same measurements and their ledgers agree.
//!
//! The world forwards every agent's telemetry to the coordinator; here it also reads it, in
//! record order, into the same [`SwarmView`] and [`SwarmConsensus`] the coordinator's figures
//! use. Knowing step S's answer before opening step S + 1 means waiting for S's record to be
//! complete, which costs the pipelining of batch-only agents. The world only waits when
//! consensus was possible at S: while some node has never been measured by anyone (the
//! world's own ledger through S), the simple and weighted means are Unknown there for every
//! agent and cannot agree.

use swarmrank_agent::machine::EstimatorKind;
use swarmrank_agent::metrics::{ConsensusParams, SwarmConsensus, SwarmView};
use swarmrank_agent::transport::frames::Telemetry;
use swarmrank_sim_world::world::Measurement;

pub struct ConsensusStop {
    view: SwarmView,
    consensus: SwarmConsensus,
    /// Nodes some robot has measured, and how much of the ledger was read for it.
    covered: Vec<bool>,
    uncovered: usize,
    ledger_read: usize,
    /// The step every estimator had reached consensus at (the stop).
    reached: Option<u64>,
    /// Steps before which the world waited for every record (the cost of the exact stop).
    pub waits: u64,
}

impl ConsensusStop {
    pub fn new(agents: usize, nodes: usize, params: ConsensusParams) -> ConsensusStop {
        ConsensusStop {
            view: SwarmView::new(agents),
            consensus: SwarmConsensus::new(params),
            covered: vec![false; nodes],
            uncovered: nodes,
            ledger_read: 0,
            reached: None,
            waits: 0,
        }
    }

    /// One step's record as the coordinator gets it: its telemetry, then (from step 1) every
    /// estimator checked over the live agents, as the coordinator's collector does.
    pub fn observe_record<'a>(
        &mut self,
        step: u64,
        telemetry: impl Iterator<Item = (usize, &'a [u8])>,
    ) {
        for (a, bytes) in telemetry {
            if let Ok(t) = Telemetry::decode(bytes) {
                self.view.take(a, step, t);
            }
        }
        if step == 0 || self.reached.is_some() {
            return;
        }
        for kind in EstimatorKind::ALL {
            let views = self.view.views(step, kind);
            self.consensus.observe(kind, step, &views);
        }
        if self.consensus.all_reached() {
            self.reached = Some(step);
        }
    }

    /// A planned kill at `step` (the coordinator leaves the agent out from then on).
    pub fn killed(&mut self, agent: usize, step: u64) {
        self.view.mark_dead_from(agent, step);
    }

    /// A restart carried out at `step`.
    pub fn restarted(&mut self, agent: usize, step: u64) {
        self.view.revive(agent, step);
    }

    /// Reads the measurements the ledger gained since the last call.
    pub fn read_ledger(&mut self, ledger: &[Measurement]) {
        for m in ledger.get(self.ledger_read..).unwrap_or_default() {
            if let Some(c) = self.covered.get_mut(m.node)
                && !*c
            {
                *c = true;
                self.uncovered -= 1;
            }
        }
        self.ledger_read = ledger.len();
    }

    /// Whether the last closed step (the ledger read through it) may have reached
    /// consensus, so the world must know its answer before opening the next one. Ask only
    /// while not [`Self::reached`].
    pub fn possible(&self) -> bool {
        let means_pending = [EstimatorKind::Simple, EstimatorKind::Weighted]
            .iter()
            .any(|&k| self.consensus.first(k).is_none());
        !(means_pending && self.uncovered > 0)
    }

    pub fn reached(&self) -> Option<u64> {
        self.reached
    }
}
