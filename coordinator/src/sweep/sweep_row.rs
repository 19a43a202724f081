//! One row of a sweep's `runs.csv`: the run's `RunsRow` followed by the channel it ran over.
//!
//! `RunsRow` (shared with `swarmrank run`) has no channel columns, yet a sweep over `loss` or
//! `range` needs them to tell its rows apart, so the sweep appends `loss` and `range_m` (empty:
//! global range), a sweep over the pose error needs `pose_sigma_m` and `attribution`, and one
//! over fault scenarios `scenario`.
//! The per-run part files stay plain `RunsRow` files; the channel comes from the
//! run's condition when the parts are collected, so parts written before these columns existed
//! still resume.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::config::RunConfig;
use crate::output::RunsRow;
use crate::run::FusionReport;

/// The channel settings a sweep varies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChannelColumns {
    /// Probability that one message to one receiver is lost.
    pub loss: f64,
    /// Communication range in metres; `None` is global.
    pub range_m: Option<f64>,
}

impl ChannelColumns {
    pub fn of(cfg: &RunConfig) -> Self {
        ChannelColumns {
            loss: cfg.comms.loss,
            range_m: cfg.comms.range_m,
        }
    }
}

/// The localisation settings a sweep varies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseColumns {
    /// Per-axis std of the robots' pose error, metres.
    pub pose_sigma_m: f64,
    /// `naive` or `pose-aware`.
    pub attribution: String,
}

impl PoseColumns {
    pub fn of(cfg: &RunConfig) -> Self {
        PoseColumns {
            pose_sigma_m: cfg.pose.sigma_m,
            attribution: cfg.estimators.attribution.as_str().to_owned(),
        }
    }
}

/// The fusion mode and its per-run figures (run.json's `fusion`). The figures come from the
/// run's fusion part file; they are empty for a part written before that file existed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FusionColumns {
    /// `replica` or `gbp`.
    pub fusion: String,
    pub bytes_per_robot_step_mean: Option<f64>,
    pub bytes_per_robot_step_max: Option<f64>,
    pub peak_state_bytes_per_robot: Option<u64>,
    pub gbp_iterations_per_robot: Option<f64>,
    pub max_abs_error_vs_centralised: Option<f64>,
    pub kendall_vs_centralised_mean: Option<f64>,
    pub kendall_vs_centralised_min: Option<f64>,
}

impl FusionColumns {
    pub fn of(cfg: &RunConfig, report: Option<&FusionReport>) -> Self {
        FusionColumns {
            fusion: cfg.estimators.fusion.as_str().to_owned(),
            bytes_per_robot_step_mean: report.map(|r| r.bytes_per_robot_step_mean),
            bytes_per_robot_step_max: report.map(|r| r.bytes_per_robot_step_max),
            peak_state_bytes_per_robot: report.map(|r| r.peak_state_bytes_per_robot),
            gbp_iterations_per_robot: report.map(|r| r.gbp_iterations_per_robot),
            max_abs_error_vs_centralised: report.and_then(|r| r.max_abs_error_vs_centralised),
            kendall_vs_centralised_mean: report.and_then(|r| r.kendall_vs_centralised_mean),
            kendall_vs_centralised_min: report.and_then(|r| r.kendall_vs_centralised_min),
        }
    }

    /// The figures of a run's fusion part file (`None` when the part predates them).
    pub fn read(path: &Path) -> Result<Option<FusionColumns>> {
        if !path.exists() {
            return Ok(None);
        }
        let mut r =
            csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
        let row = r.deserialize::<FusionColumns>().next().transpose();
        row.with_context(|| format!("{} line 2", path.display()))
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        let mut w =
            csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
        w.serialize(self)
            .and_then(|_| w.flush().map_err(csv::Error::from))
            .with_context(|| format!("writing {}", path.display()))
    }
}

/// The fault scenario of the `scenario` axis (empty without one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioColumn {
    pub scenario: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SweepRow {
    pub run: RunsRow,
    pub channel: ChannelColumns,
    pub pose: PoseColumns,
    pub scenario: ScenarioColumn,
    pub fusion: FusionColumns,
}

/// Writes `runs.csv`: the `RunsRow` columns, then `loss` and `range_m`, then `pose_sigma_m`
/// and `attribution`, then `scenario`, then `fusion` and its figures.
pub fn write_sweep_runs_csv(path: &Path, rows: &[SweepRow]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    for r in rows {
        // csv writes a tuple of structs as their fields side by side, headers included.
        w.serialize((&r.run, &r.channel, &r.pose, &r.scenario, &r.fusion))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
