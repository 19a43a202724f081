//! The three estimators and the exact solve fed one recorded measurement at a time: shared by
//! `swarmrank estimate` (the final table) and `swarmrank replay` (the table after every
//! measurement).
//!
//! All measurements go into one statistics table with one row per robot, as the swarm would
//! hold it once every message arrived. GBP runs its schedule after each measurement, like an
//! agent that heard every measurement (messages kept between measurements: warm start).

use anyhow::{Context, Result, bail};
use swarmrank_agent::estimate::{
    ConvergenceReport, Estimate, GbpParams, GbpState, Schedule, StatsTable, StopReason,
    exact_solve, simple_means, visit_weighted_means,
};
use swarmrank_agent::map::PatrolGraph;

use crate::config::GbpIterations;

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
    match arg {
        Some(s) if s.is_finite() && s > 0.0 => Ok(s),
        Some(s) => bail!("--measurement-sigma must be positive, got {s}"),
        None => match pooled {
            None => Ok(1.0),
            Some(s) if s.is_finite() && s > 0.0 => Ok(s),
            Some(s) => bail!(
                "the readings' pooled σ (from repeat visits) is {s}: the values are too large \
                 or too spread to estimate it; rescale them or give --measurement-sigma"
            ),
        },
    }
}

/// The estimators' state.
#[derive(Debug, Clone)]
pub struct EstimatorSet<'g> {
    graph: &'g PatrolGraph,
    params: GbpParams,
    iterations: GbpIterations,
    precision: f64,
    table: StatsTable,
    gbp: GbpState,
    /// Largest |S_i| and P_i so far, for the relative tolerance.
    scale: f64,
    /// Times `until-converged` stopped at its iteration cap.
    cap_hits: usize,
}

impl<'g> EstimatorSet<'g> {
    /// `robots` rows (robot ids `0..robots`), measurements of precision `1/sigma²`.
    pub fn new(
        graph: &'g PatrolGraph,
        robots: usize,
        params: GbpParams,
        iterations: GbpIterations,
        sigma: f64,
    ) -> Result<Self> {
        if !(sigma.is_finite() && sigma > 0.0) {
            bail!("measurement σ must be positive, got {sigma}");
        }
        let gbp = GbpState::new(graph, params)?;
        Ok(EstimatorSet {
            graph,
            params,
            iterations,
            precision: 1.0 / (sigma * sigma),
            table: StatsTable::new(robots.max(1), graph.node_count()),
            gbp,
            scale: 1.0,
            cap_hits: 0,
        })
    }

    pub fn table(&self) -> &StatsTable {
        &self.table
    }

    pub fn params(&self) -> &GbpParams {
        &self.params
    }

    fn schedule(&self) -> Schedule {
        match self.iterations {
            GbpIterations::Fixed(k) => Schedule::PerMeasurement(k),
            GbpIterations::Named(_) => Schedule::UntilConverged {
                tol: UNTIL_CONVERGED_TOL * self.scale,
                max_iters: UNTIL_CONVERGED_MAX_ITERS,
            },
        }
    }

    /// Adds robot `robot`'s measurement `value` at `node`, then runs GBP's schedule.
    pub fn add(&mut self, robot: usize, node: usize, value: f64) -> Result<ConvergenceReport> {
        self.table
            .record_own(robot, node, value, self.precision)
            .with_context(|| format!("measurement of robot {robot} at node {node}"))?;
        let t = self.table.node_totals(node);
        self.scale = self.scale.max(t.weighted_sum.abs()).max(t.prec_sum.abs());
        self.gbp.set_unary(node, t.prec_sum, t.weighted_sum)?;
        let report = self.gbp.run(self.schedule());
        if report.stopped_by == StopReason::IterationCap {
            self.cap_hits += 1;
        }
        Ok(report)
    }

    /// Times `until-converged` stopped at its iteration cap instead of the tolerance.
    pub fn cap_hits(&self) -> usize {
        self.cap_hits
    }

    /// GBP's current estimates.
    pub fn gbp(&self) -> Vec<Estimate> {
        self.gbp.estimates()
    }

    /// The exact posterior of the current table.
    pub fn exact(&self) -> Result<Vec<Estimate>> {
        Ok(exact_solve(
            self.graph,
            &self.params,
            &self.table.unaries(),
        )?)
    }

    /// Simple means, visit-weighted means, GBP, exact ([`ESTIMATORS`] order).
    pub fn current(&self) -> Result<[Vec<Estimate>; 4]> {
        Ok([
            simple_means(&self.table),
            visit_weighted_means(&self.table),
            self.gbp(),
            self.exact()?,
        ])
    }
}
