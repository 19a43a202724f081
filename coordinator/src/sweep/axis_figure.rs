//! The figures against a swept setting other than the noise: time to consensus, summed MSE,
//! Spearman ρ and the share of runs that never reached consensus, against message loss
//! (`comms-loss.png`), communication range (`comms-range.png`) or the robots' pose error
//! (`pose-error.png`), one line per patrol × estimator (median over seeds, IQR band).
//!
//! Range is drawn as a categorical axis (equally spaced values, "global" last): global is not
//! a number of metres, and the ranges worth sweeping span a factor of 25, which a linear axis
//! would crowd into one corner. The censored share is its own panel because a consensus time
//! that hit the step limit is a lower bound, not a measurement: the reader must see how many
//! of the medians are such bounds.

use anyhow::Result;
use std::collections::BTreeMap;
use std::path::Path;

use super::summary::{SummaryRow, scenario_order};
use crate::figures::{Layout, Panel, Series, XAxis, draw_panels_laid_out};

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

fn range_label(r: Option<f64>) -> String {
    r.map_or_else(|| "global".to_owned(), |m| m.to_string())
}

/// The distinct ranges in increasing order, global last.
fn range_categories(rows: &[SummaryRow]) -> Vec<Option<f64>> {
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

/// A series name: patrol and estimator, plus whatever else varies (the x axis aside). The
/// baselines ignore κ, the GBP schedule and the precision model, so those do not split them.
fn series_names(rows: &[SummaryRow], axis: FigureAxis) -> Vec<String> {
    let first = &rows[0];
    let varies = |f: &dyn Fn(&SummaryRow) -> String| rows.iter().any(|r| f(r) != f(first));
    let map = varies(&|r| r.map.clone());
    let agents = varies(&|r| r.agents.to_string());
    let noise = varies(&|r| format!("{:?} {}", r.misorder, r.sigma));
    let kappa = varies(&|r| r.kappa.clone());
    let robust = varies(&|r| r.robust.clone());
    let iters = varies(&|r| r.gbp_iterations.clone());
    let precision = varies(&|r| r.precision.clone());
    let eps = varies(&|r| r.epsilon.to_string());
    let loss = axis != FigureAxis::Loss && varies(&|r| r.loss.to_string());
    let range = axis != FigureAxis::Range && varies(&|r| range_label(r.range_m));
    let pose = axis != FigureAxis::PoseError && varies(&|r| r.pose_sigma_m.to_string());
    let attribution = varies(&|r| r.attribution.clone());
    let scenario = axis != FigureAxis::Scenario && varies(&|r| r.scenario.clone());
    rows.iter()
        .map(|r| {
            let baseline = r.estimator == "simple" || r.estimator == "weighted";
            let mut n = format!("{} · {}", r.patrol.to_uppercase(), r.estimator);
            let mut add = |on: bool, s: String| {
                if on {
                    n.push(' ');
                    n.push_str(&s);
                }
            };
            add(map, r.map.clone());
            add(agents, format!("N={}", r.agents));
            add(
                noise,
                r.misorder
                    .map_or(format!("σ={}", r.sigma), |m| format!("{}%", 100.0 * m)),
            );
            add(kappa && !baseline, format!("κ={}", r.kappa));
            add(robust && !baseline, format!("robust={}", r.robust));
            add(iters && !baseline, format!("it={}", r.gbp_iterations));
            add(precision && !baseline, format!("p={}", r.precision));
            add(eps, format!("ε={}", r.epsilon));
            add(loss, format!("loss={}", r.loss));
            add(range, format!("range={}", range_label(r.range_m)));
            add(pose, format!("pose σ={} m", r.pose_sigma_m));
            add(attribution && !baseline, r.attribution.clone());
            add(scenario, format!("[{}]", r.scenario));
            n
        })
        .collect()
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
    // Series in first-appearance order, points sorted by x (the summary is ordered by
    // mis-ordering, loss, range within a series, but sorting here does not rely on it).
    let names = series_names(&rows, axis);
    let mut order: Vec<String> = Vec::new();
    let mut by_series: BTreeMap<String, Vec<&SummaryRow>> = BTreeMap::new();
    for (r, n) in rows.iter().zip(names) {
        if !order.contains(&n) {
            order.push(n.clone());
        }
        let entry = by_series.entry(n).or_default();
        // Baselines repeated over a GBP-only setting are one series, not copies.
        if entry.iter().any(|e| x(e) == x(r)) {
            continue;
        }
        entry.push(r);
    }
    for v in by_series.values_mut() {
        v.sort_by(|a, b| x(a).total_cmp(&x(b)));
    }
    type Get = dyn Fn(&SummaryRow) -> Option<(f64, f64, f64)>;
    let panel = |title: &str, y: &str, get: &Get, skip_exact: bool| Panel {
        title: title.into(),
        y_label: y.into(),
        series: order
            .iter()
            .filter_map(|name| {
                let v = &by_series[name];
                if skip_exact && v[0].estimator == "exact" {
                    return None;
                }
                Some(Series {
                    name: name.clone(),
                    points: v
                        .iter()
                        .filter_map(|r| get(r).map(|(m, a, b)| (x(r), m, a, b)))
                        .collect(),
                })
            })
            .collect(),
    };
    let panels = [
        panel(
            "time to consensus",
            "steps (censored runs count as the limit)",
            &|r| q(r.consensus_median, r.consensus_q1, r.consensus_q3),
            true,
        ),
        panel(
            "runs without consensus (censored)",
            "share of runs",
            &|r| {
                let s = r.censored as f64 / r.runs.max(1) as f64;
                Some((s, s, s))
            },
            true,
        ),
        panel(
            "summed MSE",
            "Σ over agents and nodes",
            &|r| q(r.mse_median, r.mse_q1, r.mse_q3),
            false,
        ),
        panel(
            "Spearman ρ of the collective ranking",
            "ρ",
            &|r| q(r.spearman_median, r.spearman_q1, r.spearman_q3),
            false,
        ),
    ];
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
        assert_eq!(series_names(&rows, FigureAxis::Range)[0], "SEBS · gbp");
        assert_eq!(
            series_names(&rows, FigureAxis::Loss)[1],
            "SEBS · gbp range=20"
        );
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
