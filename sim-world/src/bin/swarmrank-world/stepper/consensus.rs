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

use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::machine::EstimatorKind;
use swarmrank_agent::metrics::{ConsensusParams, SwarmConsensus};
use swarmrank_protocol::frames::Telemetry;
use swarmrank_protocol::swarm_view::SwarmView;
use swarmrank_sim_world::world::Measurement;

pub struct ConsensusStop {
    view: SwarmView,
    /// Per agent: its newest telemetry not decoded into `view` yet, with its step. Decoding
    /// is most of the cost, so it waits for a check that needs it.
    raw: Vec<Option<(u64, Vec<u8>)>>,
    consensus: SwarmConsensus,
    /// Nodes some robot has measured, and how much of the ledger was read for it.
    covered: Vec<bool>,
    uncovered: usize,
    ledger_read: usize,
    /// The step from which every node has been measured.
    covered_from: Option<u64>,
    /// The step every estimator had reached consensus at (the stop).
    reached: Option<u64>,
    /// Steps before which the world waited for every record (the cost of the exact stop).
    pub waits: u64,
}

impl ConsensusStop {
    pub fn new(agents: usize, nodes: usize, params: ConsensusParams) -> ConsensusStop {
        ConsensusStop {
            view: SwarmView::new(agents),
            raw: vec![None; agents],
            consensus: SwarmConsensus::new(params),
            covered: vec![false; nodes],
            uncovered: nodes,
            ledger_read: 0,
            covered_from: None,
            reached: None,
            waits: 0,
        }
    }

    /// One step's record as the coordinator gets it: its telemetry, then (from step 1) every
    /// estimator not latched yet checked over the live agents, as the coordinator's collector
    /// does. Read the ledger through `step` first. A check that cannot hold (a mean while a
    /// node is unmeasured) is recorded as failed without decoding anything.
    pub fn observe_record<'a>(
        &mut self,
        step: u64,
        telemetry: impl Iterator<Item = (usize, &'a [u8])>,
    ) {
        for (a, bytes) in telemetry {
            if let Some(r) = self.raw.get_mut(a) {
                *r = Some((step, bytes.to_vec()));
            }
        }
        if step == 0 || self.reached.is_some() {
            return;
        }
        let covered = self.covered_from.is_some_and(|c| step >= c);
        for kind in EstimatorKind::ALL {
            if self.consensus.first(kind).is_some() {
                continue;
            }
            if kind != EstimatorKind::Gbp && !covered {
                self.consensus.observe::<&[Estimate]>(kind, step, &[]);
                continue;
            }
            self.decode_pending();
            let views = self.view.views(step, kind);
            self.consensus.observe(kind, step, &views);
        }
        if self.consensus.all_reached() {
            self.reached = Some(step);
        }
    }

    fn decode_pending(&mut self) {
        for (a, r) in self.raw.iter_mut().enumerate() {
            if let Some((step, bytes)) = r.take()
                && let Ok(t) = Telemetry::decode(&bytes)
            {
                self.view.take(a, step, t);
            }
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
                if self.uncovered == 0 {
                    self.covered_from = Some(m.step);
                }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn telemetry(mean: f64) -> Vec<u8> {
        let known = [Estimate::Known { mean, var: 1.0 }; 2];
        let t = swarmrank_protocol::frames::TelemetryRef {
            simple: &known,
            weighted: &known,
            gbp: &known,
            unaries: &[],
            kappa: 1.0,
            sigma: 0.1,
            reliability: &[],
            counters: Default::default(),
        };
        t.encode_into(Vec::new())
    }

    fn measured(step: u64, node: usize) -> Measurement {
        Measurement {
            step,
            agent: 0,
            node,
            value: 0.5,
        }
    }

    #[test]
    fn waits_only_once_every_node_was_measured_and_stops_at_the_agreeing_step() {
        let params = ConsensusParams {
            epsilon: 0.01,
            hold: 1,
        };
        let mut c = ConsensusStop::new(2, 2, params);
        let mut ledger = vec![measured(0, 0)];
        c.read_ledger(&ledger);
        assert!(
            !c.possible(),
            "node 1 never measured: the means cannot agree"
        );
        ledger.push(measured(3, 1));
        c.read_ledger(&ledger);
        assert!(c.possible());
        let (a, b) = (telemetry(0.5), telemetry(0.7));
        c.observe_record(3, [(0, a.as_slice()), (1, b.as_slice())].into_iter());
        assert_eq!(c.reached(), None, "they disagree");
        // Agent 1 is killed at 4: the one left agrees with itself.
        c.killed(1, 4);
        c.observe_record(4, std::iter::empty());
        assert_eq!(c.reached(), Some(4));
    }
}
