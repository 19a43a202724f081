//! One replica's fusion state: its statistics table, the model it learned from that table,
//! and GBP on that model, kept consistent. Every change to the table goes through here, so
//! the unary factors GBP holds are always the model's (with a plain model: the table's
//! totals), and a refit hands GBP the new κ and unaries together.
//!
//! Shared by the agents (their replica) and by `swarmrank estimate` / `replay` (a table fed
//! recorded measurements), so a trial replays through the same steps a robot took.
//!
//! With `attribution = "joint"` the replica also holds the joint model of pose offsets
//! ([`JointPose`], docs/model.md §18) for the readings it was given one by one
//! ([`Fusion::record_reading_at`]); a row with pose variance whose every reading it holds
//! takes its factor from the joint model, every other row (no pose variance, or merged from a
//! peer as sums) stays the row the fitted model makes of it. Without pose variance nothing
//! changes, bit for bit.

use super::gbp::{ConvergenceReport, GbpState, Schedule};
use super::joint_pose::JointPose;
use super::model::{GbpParams, ModelError};
use super::model_fit::{FitSettings, ModelFit};
use super::pose::Attribution;
use super::reading::Reading;
use super::stats_table::{Entry, MergeStats, RobotId, StatsError, StatsTable};
use super::value::Estimate;
use crate::map::{NodeId, PatrolGraph};

#[derive(Debug, Clone)]
pub struct Fusion {
    table: StatsTable,
    fit: ModelFit,
    gbp: GbpState,
    joint: Option<JointPose>,
}

/// The joint model's error correlation time when the caller gives none
/// ([`Fusion::set_pose_tau`]), in the unit of the readings' times.
pub const DEFAULT_POSE_TAU: f64 = 1.0;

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
        let joint = (settings.attribution == Attribution::Joint)
            .then(|| JointPose::new(table.robots(), table.nodes(), DEFAULT_POSE_TAU));
        let mut f = Fusion {
            table,
            fit,
            gbp,
            joint,
        };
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
    /// The joint model of pose offsets (`attribution = "joint"` only).
    pub fn joint(&self) -> Option<&JointPose> {
        self.joint.as_ref()
    }

    /// Fixes the joint model's linearisation at `grad` (one per node) for good: the linear
    /// problem its exactness is tested on. No-op without joint.
    pub fn freeze_joint_gradients(&mut self, grad: Vec<[f64; 2]>) {
        if let Some(j) = &mut self.joint {
            j.freeze_gradients(grad);
        }
    }

    /// The joint model's error correlation time `tau` (> 0), in the unit of the times given
    /// to [`Fusion::record_reading_at`]; set before the first reading. No-op without joint.
    pub fn set_pose_tau(&mut self, tau: f64) {
        if let Some(j) = &mut self.joint
            && j.is_empty()
        {
            *j = JointPose::new(self.table.robots(), self.table.nodes(), tau);
        }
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
        self.record_reading_at(robot, node, reading, precision, None)
    }

    /// [`Fusion::record_reading`] of a reading taken at time `t` (the joint model's AR(1)
    /// ties it to the robot's previous reading by the time between them; `None`: unknown,
    /// independent).
    pub fn record_reading_at(
        &mut self,
        robot: RobotId,
        node: NodeId,
        reading: Reading,
        precision: f64,
        t: Option<f64>,
    ) -> Result<(), StatsError> {
        self.table
            .record_reading(robot, node, reading.value, precision, reading.pose_var)?;
        if let Some(j) = &mut self.joint {
            let scale = self.fit.robot_noise_scales()[robot];
            j.push(
                robot,
                node,
                (reading.value, precision, reading.pose_var),
                t,
                scale,
            );
        }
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
        let (p, s) = self.model_unary(node);
        // The table only holds validated entries, so its factors are valid unaries.
        let _ = self.gbp.set_unary(node, p, s);
    }

    /// Whether the joint model gives some rows their factors (joint, with pose variance).
    fn joint_engaged(&self) -> bool {
        self.joint.is_some() && self.table.has_pose_variance()
    }

    /// Node `node`'s factor under the model: the fitted model's, with the joint model's rows
    /// where it holds them (see the module header).
    fn model_unary(&self, node: NodeId) -> (f64, f64) {
        match &self.joint {
            Some(j) if self.joint_engaged() => self.fit.unary_with(&self.table, node, |r| {
                let e = self.table.entry(r, node);
                if e.pose_var_sum > 0.0 {
                    j.row(r, node, e.count)
                } else {
                    None
                }
            }),
            _ => self.fit.unary(&self.table, node),
        }
    }

    fn model_unaries_now(&self) -> Vec<(f64, f64)> {
        (0..self.table.nodes())
            .map(|i| self.model_unary(i))
            .collect()
    }

    /// Refits the model if the table has grown enough, then runs `schedule`.
    pub fn update(&mut self, graph: &PatrolGraph, schedule: Schedule) -> ConvergenceReport {
        if self.fit.refit_due(&self.table) {
            // κ is validated by the refit and the edges were when GBP was built, so neither
            // call fails in practice; the unaries are handed over whatever happened to κ.
            if self.fit.refit(graph, &self.table, &self.gbp).is_ok() {
                let _ = self.gbp.set_params(graph, self.fit.params());
            }
            let unaries = self.model_unaries_now();
            let _ = self.gbp.set_unaries(&unaries);
        }
        if self.joint_engaged() {
            self.joint_pass(graph);
        }
        self.gbp.run(schedule)
    }

    /// One pass of the joint model against GBP's current beliefs, and the node factors that
    /// follow; the largest change of a reading's message mean.
    fn joint_pass(&mut self, graph: &PatrolGraph) -> f64 {
        let Some(j) = &mut self.joint else {
            return 0.0;
        };
        let change = j.pass(graph, &self.gbp, self.fit.robot_noise_scales());
        let unaries = self.model_unaries_now();
        let _ = self.gbp.set_unaries(&unaries);
        change
    }

    /// Runs joint passes, each followed by `schedule`, until a pass changes no reading's
    /// message mean by more than `tol` or `max_passes` ran (the end of a replay: the joint
    /// model brought to its fixed point). Returns the passes run; 0 unless joint is engaged.
    pub fn settle_joint(
        &mut self,
        graph: &PatrolGraph,
        schedule: Schedule,
        tol: f64,
        max_passes: u32,
    ) -> u32 {
        if !self.joint_engaged() {
            return 0;
        }
        for k in 1..=max_passes {
            let change = self.joint_pass(graph);
            self.gbp.run(schedule);
            if change <= tol {
                return k;
            }
        }
        max_passes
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
