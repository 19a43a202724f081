//! The three estimators and the exact solve fed one recorded measurement at a time: shared by
//! `swarmrank estimate` (the final table) and `swarmrank replay` (the table after every
//! measurement).
//!
//! All measurements go into one statistics table with one row per robot, as the swarm would
//! hold it once every message arrived. GBP runs its schedule after each measurement, like an
//! agent that heard every measurement (messages kept between measurements: warm start), on
//! the same [`Fusion`] an agent uses: with `auto`, κ and σ are learned as the data arrive.

use anyhow::{Context, Result, bail};
use swarmrank_agent::estimate::{
    ConvergenceReport, Estimate, FitSettings, Fusion, GbpParams, KappaEstimate,
    MeasurementPrecision, Reading, Schedule, StatsTable, StopReason, simple_means, variogram_kappa,
    visit_weighted_means,
};
use swarmrank_agent::map::PatrolGraph;

use crate::config::GbpIterations;
use crate::measurements::Recorded;

/// Column names of the four estimates, in [`EstimatorSet::current`] order.
pub const ESTIMATORS: [&str; 4] = ["simple", "weighted", "gbp", "exact"];

/// Tolerance of `until-converged`, relative to the largest unary `|S_i|` or `P_i` seen (at
/// least 1): the residual is absolute, in the units of η = Σ p·z, so with dBm data (|z| ≈ 60,
/// η in the hundreds) a fixed absolute tolerance would sit at or below the rounding noise of η
/// and GBP would run to its iteration cap after every measurement. 1e-14 is about 45 ulps of
/// the largest unary: tight enough that GBP's means match the exact solve to 1e-9 even at nodes
/// that are only weakly determined (far from any measurement, small κ), above the rounding
/// floor of the fixed-point iteration.
pub const UNTIL_CONVERGED_TOL: f64 = 1e-14;
/// Iteration cap of `until-converged`.
pub const UNTIL_CONVERGED_MAX_ITERS: u32 = 100_000;

/// The measurement σ: `arg` if given (must be positive), else `pooled` (the pooled std of
/// repeat measurements of one node by one robot), else 1.
pub fn resolve_sigma(arg: Option<f64>, pooled: Option<f64>) -> Result<f64> {
    // σ gives every reading the precision 1/σ²: a σ whose precision a double cannot hold
    // (σ = 1e300 gives 0) would refuse every reading one by one.
    let usable = |s: f64| s > 0.0 && MeasurementPrecision::InverseVariance.precision(s).is_some();
    match arg {
        Some(s) if usable(s) => Ok(s),
        Some(s) => bail!(
            "`--measurement-sigma` = {}: must be a positive number whose precision 1/σ² is a \
             positive finite number (about 1e-150 to 1e150)",
            swarmrank_agent::error_text::number(s)
        ),
        None => match pooled {
            None => Ok(1.0),
            Some(s) if usable(s) => Ok(s),
            Some(s) => bail!(
                "the readings' pooled σ (from repeat visits) is {s}: the values are too large \
                 or too spread to estimate it; rescale them or give --measurement-sigma"
            ),
        },
    }
}

/// The variogram κ̂ of recorded measurements (every one at precision `1/sigma²`, one row per
/// robot): the hindsight κ of `--smoothness-kappa variogram`, shared by `estimate` and
/// `replay`. `None` when no edge has both ends measured or the data vary no more than σ
/// explains.
pub fn hindsight_variogram(
    graph: &PatrolGraph,
    robots: usize,
    recorded: &[Recorded],
    sigma: f64,
) -> Result<Option<KappaEstimate>> {
    let mut table = StatsTable::new(robots.max(1), graph.node_count());
    let prec = 1.0 / (sigma * sigma);
    for m in recorded {
        table.record_own(m.robot, m.node, m.value, prec)?;
    }
    Ok(variogram_kappa(graph, &table.unaries()))
}

/// The estimators' state.
#[derive(Debug, Clone)]
pub struct EstimatorSet<'g> {
    graph: &'g PatrolGraph,
    iterations: GbpIterations,
    precision: f64,
    fusion: Fusion,
    /// Largest |S_i| and P_i so far, for the relative tolerance.
    scale: f64,
    /// Times `until-converged` stopped at its iteration cap.
    cap_hits: usize,
}

impl<'g> EstimatorSet<'g> {
    /// `robots` rows (robot ids `0..robots`), measurements of precision `1/sigma²`; `fit`
    /// says what is learned (with `Auto`, `params.kappa` is only the start).
    pub fn new(
        graph: &'g PatrolGraph,
        robots: usize,
        params: GbpParams,
        fit: FitSettings,
        iterations: GbpIterations,
        sigma: f64,
    ) -> Result<Self> {
        if !(sigma.is_finite() && sigma > 0.0) {
            bail!("measurement σ must be positive, got {sigma}");
        }
        let table = StatsTable::new(robots.max(1), graph.node_count());
        Ok(EstimatorSet {
            graph,
            iterations,
            precision: 1.0 / (sigma * sigma),
            fusion: Fusion::new(graph, table, params, fit)?,
            scale: 1.0,
            cap_hits: 0,
        })
    }

    pub fn table(&self) -> &StatsTable {
        self.fusion.table()
    }

    /// The model's parameters now (κ learned so far with `auto`).
    pub fn params(&self) -> GbpParams {
        self.fusion.fit().params()
    }

    /// The measurement σ under the model now (learned with `auto`).
    pub fn sigma(&self) -> f64 {
        self.fusion.fit().sigma(self.precision)
    }

    fn schedule(&self) -> Schedule {
        self.iterations
            .schedule(UNTIL_CONVERGED_TOL * self.scale, UNTIL_CONVERGED_MAX_ITERS)
    }

    /// The joint model's error correlation time (`attribution = "joint"`), in the unit of the
    /// times [`EstimatorSet::add_at`] is given; before the first measurement.
    pub fn with_pose_tau(mut self, tau: f64) -> Self {
        self.fusion.set_pose_tau(tau);
        self
    }

    /// Adds robot `robot`'s `reading` at `node`, then runs GBP's schedule.
    pub fn add(
        &mut self,
        robot: usize,
        node: usize,
        reading: Reading,
    ) -> Result<ConvergenceReport> {
        self.add_at(robot, node, reading, None)
    }

    /// [`EstimatorSet::add`] of a reading taken at time `t` (the joint model ties a robot's
    /// consecutive offsets by the time between them).
    pub fn add_at(
        &mut self,
        robot: usize,
        node: usize,
        reading: Reading,
        t: Option<f64>,
    ) -> Result<ConvergenceReport> {
        self.fusion
            .record_reading_at(robot, node, reading, self.precision, t)
            .with_context(|| format!("measurement of robot {robot} at node {node}"))?;
        let (p, s) = self.fusion.unary(node);
        self.scale = self.scale.max(s.abs()).max(p.abs());
        let report = self.fusion.update(self.graph, self.schedule());
        if report.stopped_by == StopReason::IterationCap {
            self.cap_hits += 1;
        }
        Ok(report)
    }

    /// The joint model's estimate of each of `robot`'s pose offsets (metres, believed minus
    /// true position), in the order its readings were added; `None` without joint or without
    /// any pose variance (every offset is then exactly 0).
    pub fn offsets(&self, robot: usize) -> Option<Vec<[f64; 2]>> {
        self.fusion
            .joint()
            .filter(|_| self.fusion.table().has_pose_variance())
            .map(|j| j.offsets(robot))
    }

    /// Times `until-converged` stopped at its iteration cap instead of the tolerance.
    pub fn cap_hits(&self) -> usize {
        self.cap_hits
    }

    /// GBP's current estimates.
    pub fn gbp(&self) -> Vec<Estimate> {
        self.fusion.gbp().estimates()
    }

    /// The exact posterior of the current model (GBP's oracle).
    pub fn exact(&self) -> Result<Vec<Estimate>> {
        Ok(self.fusion.exact(self.graph)?)
    }

    /// The model's unary factors now.
    pub fn model_unaries(&self) -> Vec<(f64, f64)> {
        self.fusion.model_unaries()
    }

    /// Simple means, visit-weighted means, GBP, exact ([`ESTIMATORS`] order).
    pub fn current(&self) -> Result<[Vec<Estimate>; 4]> {
        Ok([
            simple_means(self.fusion.table()),
            visit_weighted_means(self.fusion.table()),
            self.gbp(),
            self.exact()?,
        ])
    }
}
