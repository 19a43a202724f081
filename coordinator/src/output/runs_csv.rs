//! `runs.csv` (one row per run × estimator), `series.csv` (metrics every K steps) and
//! `calibration.csv` (each agent's learned κ and σ every K steps).
//!
//! The same row type is written by `swarmrank run` and by the sweep, so one run's file and a
//! sweep's file concatenate into one pandas frame.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::run::RunReport;
use crate::run::setup::SetupSummary;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunsRow {
    pub map: String,
    pub patrol: String,
    pub estimator: String,
    /// Requested mis-ordering level (empty when σ was given directly).
    pub misorder: Option<f64>,
    pub sigma: f64,
    pub seed: u64,
    pub agents: usize,
    /// κ as configured: a number, or `auto` (learned by each agent).
    pub kappa: String,
    /// Robust kernel: none, huber or dcs.
    pub robust: String,
    pub gbp_iterations: String,
    /// Measurement precision model: `inverse-variance` or the constant used.
    pub precision: String,
    pub epsilon: f64,
    /// Empty when censored (no consensus by the step limit) or not tracked (exact).
    pub consensus_step: Option<u64>,
    pub censored: bool,
    pub evaluated_at: u64,
    pub steps_run: u64,
    /// Empty when the estimator knows no node (nothing to score).
    pub mse_sum: Option<f64>,
    pub spearman: Option<f64>,
    pub kendall: Option<f64>,
    pub topk_precision: Option<f64>,
    pub unknown_nodes: usize,
    pub avg_idleness: Option<f64>,
    pub worst_idleness: Option<f64>,
    pub measurements: u64,
}

pub fn runs_rows(
    cfg: &crate::config::RunConfig,
    setup: &SetupSummary,
    report: &RunReport,
) -> Vec<RunsRow> {
    let iters = cfg.estimators.gbp_iterations.label();
    report
        .estimators
        .iter()
        .map(|e| RunsRow {
            map: setup.map.clone(),
            patrol: cfg.patrol.to_ascii_lowercase(),
            estimator: e.estimator.to_string(),
            misorder: setup.misorder,
            sigma: setup.sigma,
            seed: cfg.seed,
            agents: cfg.agents,
            kappa: cfg.estimators.smoothness_kappa.label(),
            robust: cfg.estimators.robust.as_str().to_owned(),
            gbp_iterations: iters.clone(),
            precision: cfg.estimators.measurement_precision.label(),
            epsilon: cfg.consensus.epsilon,
            consensus_step: e.consensus_step,
            censored: e.consensus_step.is_none() && e.estimator != "exact",
            evaluated_at: e.evaluated_at,
            steps_run: report.steps_run,
            mse_sum: e.mse_sum,
            spearman: e.spearman,
            kendall: e.kendall,
            topk_precision: e.topk_precision,
            unknown_nodes: e.unknown_nodes,
            avg_idleness: report.patrol.graph_avg_idleness,
            worst_idleness: report.patrol.graph_worst_avg_idleness,
            measurements: report.measurements_taken,
        })
        .collect()
}

pub fn write_runs_csv(path: &Path, rows: &[RunsRow]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    for r in rows {
        w.serialize(r)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

pub fn write_series_csv(path: &Path, report: &RunReport) -> Result<()> {
    write_rows(path, &report.series)
}

/// `calibration.csv`: every live agent's κ and σ at every series step (one row per step and
/// agent; series.csv keeps one row per estimator).
pub fn write_calibration_csv(path: &Path, report: &RunReport) -> Result<()> {
    write_rows(path, &report.calibration)
}

fn write_rows<T: Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    for p in rows {
        w.serialize(p)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
