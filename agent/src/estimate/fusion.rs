//! One replica's fusion state: its statistics table, the model it learned from that table,
//! and GBP on that model, kept consistent. Every change to the table goes through here, so
//! the unary factors GBP holds are always the model's (with a plain model: the table's
//! totals), and a refit hands GBP the new κ and unaries together.
//!
//! Shared by the agents (their replica) and by `swarmrank estimate` / `replay` (a table fed
//! recorded measurements), so a trial replays through the same steps a robot took.

use super::gbp::{ConvergenceReport, GbpState, Schedule};
use super::model::{GbpParams, ModelError};
use super::model_fit::{FitSettings, ModelFit};
use super::reading::Reading;
use super::stats_table::{Entry, MergeStats, RobotId, StatsError, StatsTable};
use super::value::Estimate;
use crate::map::{NodeId, PatrolGraph};

#[derive(Debug, Clone)]
pub struct Fusion {
    table: StatsTable,
    fit: ModelFit,
    gbp: GbpState,
}

impl Fusion {
    /// An empty model over `table` (which may already hold data: its nodes are loaded).
    pub fn new(
        graph: &PatrolGraph,
        table: StatsTable,
        params: GbpParams,
        settings: FitSettings,
    ) -> Result<Self, ModelError> {
        let gbp = GbpState::new(graph, params)?;
        let fit = ModelFit::new(settings, params, table.robots(), table.nodes());
        let mut f = Fusion { table, fit, gbp };
        for i in 0..f.table.nodes().min(f.gbp.node_count()) {
            f.refresh(i);
        }
        Ok(f)
    }

    pub fn table(&self) -> &StatsTable {
        &self.table
    }
    pub fn fit(&self) -> &ModelFit {
        &self.fit
    }
    pub fn gbp(&self) -> &GbpState {
        &self.gbp
    }

    /// Adds one of `robot`'s measurements and updates its node's factor (GBP does not run:
    /// see [`Fusion::update`]).
    pub fn record_own(
        &mut self,
        robot: RobotId,
        node: NodeId,
        value: f64,
        precision: f64,
    ) -> Result<(), StatsError> {
        self.record_reading(robot, node, Reading::exact(value), precision)
    }

    /// [`Fusion::record_own`] of a reading with its pose variance.
    pub fn record_reading(
        &mut self,
        robot: RobotId,
        node: NodeId,
        reading: Reading,
        precision: f64,
    ) -> Result<(), StatsError> {
        self.table
            .record_reading(robot, node, reading.value, precision, reading.pose_var)?;
        self.refresh(node);
        Ok(())
    }

    /// Merges a peer's entry; a node that learned something gets its factor updated.
    pub fn merge_one(
        &mut self,
        robot: RobotId,
        node: NodeId,
        entry: &Entry,
    ) -> Result<MergeStats, StatsError> {
        let stats = self.table.merge_one(robot, node, entry)?;
        if stats.new_measurements > 0 {
            self.refresh(node);
        }
        Ok(stats)
    }

    /// Re-weighs the rows at `node` (robust kernels) and hands GBP its new factor.
    fn refresh(&mut self, node: NodeId) {
        if !self.fit.is_plain() {
            self.fit
                .reweight_node(&self.table, node, self.gbp.inflow(node));
        }
        let (p, s) = self.fit.unary(&self.table, node);
        // The table only holds validated entries, so its factors are valid unaries.
        let _ = self.gbp.set_unary(node, p, s);
    }

    /// Refits the model if the table has grown enough, then runs `schedule`.
    pub fn update(&mut self, graph: &PatrolGraph, schedule: Schedule) -> ConvergenceReport {
        if self.fit.refit_due(&self.table) {
            // κ is validated by the refit and the edges were when GBP was built, so neither
            // call fails in practice; the unaries are handed over whatever happened to κ.
            if self.fit.refit(graph, &self.table, &self.gbp).is_ok() {
                let _ = self.gbp.set_params(graph, self.fit.params());
            }
            let unaries = self.fit.unaries(&self.table);
            let _ = self.gbp.set_unaries(&unaries);
        }
        self.gbp.run(schedule)
    }

    /// Node `node`'s factor `(P, S)` under the current model: the one GBP holds, which every
    /// change to the table or the model keeps equal to [`ModelFit::unary`] (see the module
    /// header). Reading it back is O(1); recomputing it is O(robots), and a replica asked for
    /// every node's factor at every step (telemetry, the exact solve) made that O(robots ×
    /// nodes) per robot per step: at 512 robots half a run's time.
    pub fn unary(&self, node: NodeId) -> (f64, f64) {
        self.gbp.unary(node)
    }

    /// Every node's factor, into `out` (no allocation).
    pub fn model_unaries_into(&self, out: &mut [(f64, f64)]) {
        for (i, o) in out.iter_mut().enumerate().take(self.gbp.node_count()) {
            *o = self.gbp.unary(i);
        }
    }

    /// Every node's factor: with [`ModelFit::params`], the model whose exact solve is GBP's
    /// oracle.
    pub fn model_unaries(&self) -> Vec<(f64, f64)> {
        (0..self.gbp.node_count())
            .map(|i| self.gbp.unary(i))
            .collect()
    }

    /// The exact posterior of the current model.
    pub fn exact(&self, graph: &PatrolGraph) -> Result<Vec<Estimate>, ModelError> {
        super::exact::exact_solve(graph, &self.fit.params(), &self.model_unaries())
    }
}
