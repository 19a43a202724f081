//! The figures against a swept setting other than the noise: time to consensus, summed MSE,
//! Spearman ρ and the share of runs that never reached consensus, against message loss
//! (`comms-loss.png`), communication range (`comms-range.png`) or the robots' pose error
//! (`pose-error.png`), one panel group per patrol (facet), one line per estimator and model
//! variant (median over seeds, IQR band).
//!
//! Range is drawn as a categorical axis (equally spaced values, "global" last): global is not
//! a number of metres, and the ranges worth sweeping span a factor of 25, which a linear axis
//! would crowd into one corner. The censored share is its own panel because a consensus time
//! that hit the step limit is a lower bound, not a measurement: the reader must see how many
//! of the medians are such bounds.

use anyhow::Result;
use std::path::Path;

use super::facet_series::{Metric, XVar, faceted_panels, group_series, range_label, series_ids};
use super::summary::{SummaryRow, scenario_order};
use crate::figures::{Layout, XAxis, draw_panels_laid_out};

/// Which setting is on x.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FigureAxis {
    Loss,
    Range,
    PoseError,
    /// Fault scenarios, categorical (`none` first).
    Scenario,
}

impl FigureAxis {
    pub fn file_name(self) -> &'static str {
        match self {
            FigureAxis::Loss => "comms-loss.png",
            FigureAxis::Range => "comms-range.png",
            FigureAxis::PoseError => "pose-error.png",
            FigureAxis::Scenario => "scenarios.png",
        }
    }

    /// The axes that take more than one value in `rows` (loss, range, pose error).
    pub fn varying(rows: &[SummaryRow]) -> Vec<FigureAxis> {
        let mut out = Vec::new();
        if rows.iter().any(|r| r.loss != rows[0].loss) {
            out.push(FigureAxis::Loss);
        }
        if rows.iter().any(|r| r.range_m != rows[0].range_m) {
            out.push(FigureAxis::Range);
        }
        if rows.iter().any(|r| r.pose_sigma_m != rows[0].pose_sigma_m) {
            out.push(FigureAxis::PoseError);
        }
        if rows.iter().any(|r| r.scenario != rows[0].scenario) {
            out.push(FigureAxis::Scenario);
        }
        out
    }
}

/// The distinct ranges in increasing order, global last (also the fusion figure's x axis).
pub(super) fn range_categories<'a>(
    rows: impl IntoIterator<Item = &'a SummaryRow>,
) -> Vec<Option<f64>> {
    let mut v: Vec<Option<f64>> = Vec::new();
    for r in rows {
        if !v.contains(&r.range_m) {
            v.push(r.range_m);
        }
    }
    v.sort_by(|a, b| {
        a.unwrap_or(f64::INFINITY)
            .total_cmp(&b.unwrap_or(f64::INFINITY))
    });
    v
}

/// The distinct scenarios, `none` first, then by name.
fn scenario_categories(rows: &[SummaryRow]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for r in rows {
        if !v.contains(&r.scenario) {
            v.push(r.scenario.clone());
        }
    }
    v.sort_by(|a, b| scenario_order(a).cmp(&scenario_order(b)));
    v
}

/// Median and quartiles, when all three are known.
fn q(m: Option<f64>, a: Option<f64>, b: Option<f64>) -> Option<(f64, f64, f64)> {
    Some((m?, a?, b?))
}

/// Draws the four panels against `axis`; `note` goes under the legend (when the figures were
/// taken, the step limit).
pub fn draw_axis_figure(
    path: &Path,
    rows: &[SummaryRow],
    axis: FigureAxis,
    include_exact: bool,
    note: &str,
) -> Result<()> {
    let rows: Vec<SummaryRow> = rows
        .iter()
        .filter(|r| include_exact || r.estimator != "exact")
        .cloned()
        .collect();
    if rows.is_empty() {
        anyhow::bail!("no summary rows to draw");
    }
    let ranges = range_categories(&rows);
    let scenarios = scenario_categories(&rows);
    let x = |r: &SummaryRow| match axis {
        FigureAxis::Loss => r.loss,
        FigureAxis::Range => ranges.iter().position(|v| *v == r.range_m).unwrap_or(0) as f64,
        FigureAxis::PoseError => r.pose_sigma_m,
        FigureAxis::Scenario => scenarios.iter().position(|v| *v == r.scenario).unwrap_or(0) as f64,
    };
    let x_var = match axis {
        FigureAxis::Loss => XVar::Loss,
        FigureAxis::Range => XVar::Range,
        FigureAxis::PoseError => XVar::PoseError,
        FigureAxis::Scenario => XVar::Scenario,
    };
    let ids = series_ids(&rows, x_var);
    let groups = group_series(&rows, ids, &|a, b| x(a) == x(b), &x);
    let metric = |title, y_label, get, skip_exact| Metric {
        title,
        y_label,
        get,
        skip_exact,
    };
    let metrics = [
        metric(
            "time to consensus",
            "steps (censored runs count as the limit)",
            &|r: &SummaryRow| q(r.consensus_median, r.consensus_q1, r.consensus_q3),
            true,
        ),
        metric(
            "runs without consensus",
            "share of runs (censored)",
            &|r: &SummaryRow| {
                let s = r.censored as f64 / r.runs.max(1) as f64;
                Some((s, s, s))
            },
            true,
        ),
        metric(
            "summed MSE",
            "Σ over agents and nodes",
            &|r: &SummaryRow| q(r.mse_median, r.mse_q1, r.mse_q3),
            false,
        ),
        metric(
            "Spearman ρ of the ranking",
            "ρ",
            &|r: &SummaryRow| q(r.spearman_median, r.spearman_q1, r.spearman_q3),
            false,
        ),
    ];
    let panels = faceted_panels(&groups, &metrics, &x);
    let x_axis = match axis {
        FigureAxis::Loss => XAxis {
            label: "message loss probability (per message and receiver)".into(),
            categories: Vec::new(),
        },
        FigureAxis::Range => XAxis {
            label: "communication range (m)".into(),
            categories: ranges.iter().map(|r| range_label(*r)).collect(),
        },
        FigureAxis::PoseError => XAxis {
            label: "pose error σ per axis (m)".into(),
            categories: Vec::new(),
        },
        FigureAxis::Scenario => XAxis {
            label: "fault scenario".into(),
            categories: scenarios.clone(),
        },
    };
    draw_panels_laid_out(
        path,
        &panels,
        &Layout {
            x: x_axis,
            columns: 2,
            note: note.into(),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::facet_series::SeriesId;

    fn row(patrol: &str, est: &str, loss: f64, range_m: Option<f64>) -> SummaryRow {
        SummaryRow {
            pose_sigma_m: 0.0,
            attribution: "pose-aware".into(),
            scenario: String::new(),
            map: "lobby".into(),
            patrol: patrol.into(),
            estimator: est.into(),
            agents: 4,
            kappa: "450".into(),
            robust: "none".into(),
            gbp_iterations: "3".into(),
            precision: "inverse-variance".into(),
            epsilon: 0.01,
            misorder: Some(0.35),
            sigma: 0.2,
            loss,
            range_m,
            runs: 4,
            censored: 1,
            consensus_median: Some(100.0 + 100.0 * loss),
            consensus_q1: Some(90.0),
            consensus_q3: Some(300.0),
            mse_median: Some(1.0 + loss),
            mse_q1: Some(0.5),
            mse_q3: Some(2.5),
            spearman_median: Some(0.9 - loss / 2.0),
            spearman_q1: Some(0.3),
            spearman_q3: Some(0.95),
            kendall_median: None,
            topk_median: None,
            fusion: "replica".into(),
            bytes_per_robot_step_median: None,
            peak_state_bytes_median: None,
            max_abs_error_vs_centralised_median: None,
            kendall_vs_centralised_mean_median: None,
            kendall_vs_centralised_min_median: None,
        }
    }

    #[test]
    fn ranges_are_categories_with_global_last_and_names_skip_the_x_axis() {
        let rows = vec![
            row("sebs", "gbp", 0.0, None),
            row("sebs", "gbp", 0.0, Some(20.0)),
            row("sebs", "gbp", 0.0, Some(5.0)),
        ];
        assert_eq!(range_categories(&rows), [Some(5.0), Some(20.0), None]);
        assert_eq!(FigureAxis::varying(&rows), [FigureAxis::Range]);
        let id = |facet: &str| SeriesId {
            facet: facet.into(),
            estimator: "gbp".into(),
            variant: String::new(),
        };
        assert_eq!(series_ids(&rows, XVar::Range)[0], id("SEBS"));
        assert_eq!(series_ids(&rows, XVar::Loss)[1], id("SEBS · range=20"));
        assert_eq!(series_ids(&rows, XVar::Loss)[1].label(), "gbp");
    }

    #[test]
    fn draws_both_figures() {
        let mut rows = Vec::new();
        for p in ["cgg", "sebs"] {
            for e in ["simple", "weighted", "gbp", "exact"] {
                for l in [0.0, 0.5, 0.9] {
                    rows.push(row(p, e, l, None));
                }
                rows.push(row(p, e, 0.0, Some(5.0)));
            }
        }
        let path = crate::figures::test_util::temp_png("comms");
        draw_axis_figure(&path, &rows, FigureAxis::Loss, true, "test").unwrap();
        // Two columns of panels; range varies too, so each series is split by it.
        let (w, h) = crate::figures::test_util::png_size(&path);
        assert_eq!(w, 2 * 560);
        assert!(h > 2 * 440, "{h}");
        draw_axis_figure(&path, &rows, FigureAxis::Range, false, "").unwrap();
        std::fs::remove_file(&path).unwrap();
        assert!(draw_axis_figure(&path, &[], FigureAxis::Loss, true, "").is_err());
    }
}
