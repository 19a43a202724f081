//! Median and inter-quartile range per condition × estimator, and the Figure 3 panels.
//!
//! A condition is everything in a `runs.csv` row but the seed and the outcome, the channel
//! columns (`loss`, `range_m`) included, so a channel sweep summarises per loss or range.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

use super::facet_series::{Metric, XVar, faceted_panels, group_series, series_ids};
use super::sweep_row::SweepRow;
use crate::figures::{Layout, XAxis, draw_panels_laid_out};
use crate::output::RunsRow;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SummaryRow {
    pub map: String,
    pub patrol: String,
    pub estimator: String,
    pub agents: usize,
    pub kappa: String,
    pub robust: String,
    pub gbp_iterations: String,
    pub precision: String,
    pub epsilon: f64,
    pub misorder: Option<f64>,
    pub sigma: f64,
    /// Message loss probability of the channel.
    pub loss: f64,
    /// Communication range in metres (empty: global).
    pub range_m: Option<f64>,
    /// Per-axis std of the robots' pose error, metres.
    pub pose_sigma_m: f64,
    /// `naive` or `pose-aware`.
    pub attribution: String,
    /// The fault scenario (empty without a scenario axis).
    pub scenario: String,
    /// `replica` or `gbp`.
    pub fusion: String,
    pub runs: usize,
    /// Runs without consensus by the step limit; their consensus time counts as the limit, so
    /// the consensus quantiles are lower bounds when this is > 0.
    pub censored: usize,
    pub consensus_median: Option<f64>,
    pub consensus_q1: Option<f64>,
    pub consensus_q3: Option<f64>,
    pub mse_median: Option<f64>,
    pub mse_q1: Option<f64>,
    pub mse_q3: Option<f64>,
    pub spearman_median: Option<f64>,
    pub spearman_q1: Option<f64>,
    pub spearman_q3: Option<f64>,
    pub kendall_median: Option<f64>,
    pub topk_median: Option<f64>,
    /// Medians over the runs of their fusion figures (empty for parts written before them).
    pub bytes_per_robot_step_median: Option<f64>,
    pub peak_state_bytes_median: Option<f64>,
    pub max_abs_error_vs_centralised_median: Option<f64>,
    pub kendall_vs_centralised_mean_median: Option<f64>,
    pub kendall_vs_centralised_min_median: Option<f64>,
}

/// Sort key of a scenario: `none` (the fault-free baseline) first, then by name.
pub fn scenario_order(name: &str) -> (bool, &str) {
    (name != "none", name)
}

/// Sort key of a κ label: `auto` first, then the numbers in order.
fn kappa_order(label: &str) -> f64 {
    label.parse().unwrap_or(f64::NEG_INFINITY)
}

/// Linear-interpolation quantile (numpy's default) of finite values.
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let pos = q * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    Some(v[lo] + (v[hi] - v[lo]) * (pos - lo as f64))
}

type Key = (
    String,
    String,
    String,
    usize,
    (String, String),
    String,
    String,
    u64,
    Option<u64>,
    u64,
    (u64, Option<u64>),
    (u64, String, String, String),
);

fn key(row: &SweepRow) -> Key {
    let r = &row.run;
    (
        r.map.clone(),
        r.patrol.clone(),
        r.estimator.clone(),
        r.agents,
        (r.kappa.clone(), r.robust.clone()),
        r.gbp_iterations.clone(),
        r.precision.clone(),
        r.epsilon.to_bits(),
        r.misorder.map(f64::to_bits),
        r.sigma.to_bits(),
        (
            row.channel.loss.to_bits(),
            row.channel.range_m.map(f64::to_bits),
        ),
        (
            row.pose.pose_sigma_m.to_bits(),
            row.pose.attribution.clone(),
            row.scenario.scenario.clone(),
            row.fusion.fusion.clone(),
        ),
    )
}

pub fn summarise(rows: &[SweepRow]) -> Vec<SummaryRow> {
    let mut groups: BTreeMap<Key, Vec<&SweepRow>> = BTreeMap::new();
    for r in rows {
        groups.entry(key(r)).or_default().push(r);
    }
    let mut out: Vec<SummaryRow> = groups
        .into_values()
        .map(|rows| {
            let channel = rows[0].channel;
            let pose = rows[0].pose.clone();
            let g: Vec<&RunsRow> = rows.iter().map(|r| &r.run).collect();
            let f = g[0];
            let col = |get: &dyn Fn(&RunsRow) -> Option<f64>| -> Vec<f64> {
                g.iter().filter_map(|r| get(r)).collect()
            };
            let cons = col(&|r| {
                if r.estimator == "exact" {
                    None
                } else {
                    Some(r.consensus_step.map_or(r.steps_run as f64, |s| s as f64))
                }
            });
            let mse = col(&|r| r.mse_sum);
            let sp = col(&|r| r.spearman);
            let fu = |get: &dyn Fn(&super::sweep_row::FusionColumns) -> Option<f64>| {
                let v: Vec<f64> = rows.iter().filter_map(|r| get(&r.fusion)).collect();
                quantile(&v, 0.5)
            };
            SummaryRow {
                map: f.map.clone(),
                patrol: f.patrol.clone(),
                estimator: f.estimator.clone(),
                agents: f.agents,
                kappa: f.kappa.clone(),
                robust: f.robust.clone(),
                gbp_iterations: f.gbp_iterations.clone(),
                precision: f.precision.clone(),
                epsilon: f.epsilon,
                misorder: f.misorder,
                sigma: f.sigma,
                loss: channel.loss,
                range_m: channel.range_m,
                pose_sigma_m: pose.pose_sigma_m,
                attribution: pose.attribution,
                scenario: rows[0].scenario.scenario.clone(),
                fusion: rows[0].fusion.fusion.clone(),
                runs: g.len(),
                censored: g.iter().filter(|r| r.censored).count(),
                consensus_median: quantile(&cons, 0.5),
                consensus_q1: quantile(&cons, 0.25),
                consensus_q3: quantile(&cons, 0.75),
                mse_median: quantile(&mse, 0.5),
                mse_q1: quantile(&mse, 0.25),
                mse_q3: quantile(&mse, 0.75),
                spearman_median: quantile(&sp, 0.5),
                spearman_q1: quantile(&sp, 0.25),
                spearman_q3: quantile(&sp, 0.75),
                kendall_median: quantile(&col(&|r| r.kendall), 0.5),
                topk_median: quantile(&col(&|r| r.topk_precision), 0.5),
                bytes_per_robot_step_median: fu(&|f| f.bytes_per_robot_step_mean),
                peak_state_bytes_median: fu(&|f| f.peak_state_bytes_per_robot.map(|b| b as f64)),
                max_abs_error_vs_centralised_median: fu(&|f| f.max_abs_error_vs_centralised),
                kendall_vs_centralised_mean_median: fu(&|f| f.kendall_vs_centralised_mean),
                kendall_vs_centralised_min_median: fu(&|f| f.kendall_vs_centralised_min),
            }
        })
        .collect();
    // Present by mis-ordering level, then loss, then range (global last) within each series.
    out.sort_by(|a, b| {
        (
            &a.map,
            &a.patrol,
            &a.estimator,
            a.agents,
            a.gbp_iterations.as_str(),
            a.precision.as_str(),
        )
            .cmp(&(
                &b.map,
                &b.patrol,
                &b.estimator,
                b.agents,
                b.gbp_iterations.as_str(),
                b.precision.as_str(),
            ))
            .then(kappa_order(&a.kappa).total_cmp(&kappa_order(&b.kappa)))
            .then(a.robust.cmp(&b.robust))
            .then(a.attribution.cmp(&b.attribution))
            .then(a.epsilon.total_cmp(&b.epsilon))
            .then(
                a.misorder
                    .unwrap_or(a.sigma)
                    .total_cmp(&b.misorder.unwrap_or(b.sigma)),
            )
            .then(a.loss.total_cmp(&b.loss))
            .then(
                a.range_m
                    .unwrap_or(f64::INFINITY)
                    .total_cmp(&b.range_m.unwrap_or(f64::INFINITY)),
            )
            .then(a.pose_sigma_m.total_cmp(&b.pose_sigma_m))
            .then(scenario_order(&a.scenario).cmp(&scenario_order(&b.scenario)))
            .then(a.fusion.cmp(&b.fusion))
    });
    out
}

pub fn write_summary_csv(path: &Path, rows: &[SummaryRow]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    for r in rows {
        w.serialize(r)?;
    }
    w.flush()?;
    Ok(())
}

/// Reads a sweep's `summary.csv` back (as [`write_summary_csv`] wrote it).
pub fn read_summary_csv(path: &Path) -> Result<Vec<SummaryRow>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    r.deserialize()
        .enumerate()
        .map(|(i, row)| row.with_context(|| format!("{} line {}", path.display(), i + 2)))
        .collect()
}

/// The paper's Figure 3 layout: consensus time, summed MSE and Spearman against the
/// mis-ordering level (σ when no level was given), one row of panels per patrol (facet; see
/// [`super::facet_series`]), one series per estimator and model variant.
pub fn draw_figure3(path: &Path, rows: &[SummaryRow], include_exact: bool) -> Result<()> {
    let rows: Vec<SummaryRow> = rows
        .iter()
        .filter(|r| include_exact || r.estimator != "exact")
        .cloned()
        .collect();
    let x = |r: &SummaryRow| r.misorder.map_or(r.sigma, |m| 100.0 * m);
    let x_label = if rows.iter().all(|r| r.misorder.is_some()) {
        "mis-ordering (%)"
    } else {
        "σ"
    };
    let ids = series_ids(&rows, XVar::Noise);
    let same_x = |a: &SummaryRow, b: &SummaryRow| a.misorder == b.misorder && a.sigma == b.sigma;
    let groups = group_series(&rows, ids, &same_x, &x);
    let metric = |title, y_label, get, skip_exact| Metric {
        title,
        y_label,
        get,
        skip_exact,
    };
    let metrics = [
        metric(
            "time to consensus",
            "steps",
            &|r: &SummaryRow| Some((r.consensus_median?, r.consensus_q1?, r.consensus_q3?)),
            true,
        ),
        metric(
            "summed MSE",
            "Σ over agents and nodes",
            &|r: &SummaryRow| Some((r.mse_median?, r.mse_q1?, r.mse_q3?)),
            false,
        ),
        metric(
            "Spearman ρ of the ranking",
            "ρ (same moment)",
            &|r: &SummaryRow| Some((r.spearman_median?, r.spearman_q1?, r.spearman_q3?)),
            false,
        ),
    ];
    let panels = faceted_panels(&groups, &metrics, &x);
    let layout = Layout {
        x: XAxis {
            label: x_label.into(),
            categories: Vec::new(),
        },
        columns: 3,
        note: "MSE and ρ at consensus or the step limit.".into(),
    };
    draw_panels_laid_out(path, &panels, &layout)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert_eq!(quantile(&v, 0.25), Some(1.75));
        assert_eq!(quantile(&v, 0.75), Some(3.25));
        assert_eq!(quantile(&[], 0.5), None);
        assert_eq!(quantile(&[f64::NAN, 5.0], 0.5), Some(5.0));
    }

    #[test]
    fn summary_csv_reads_back_what_was_written() {
        use crate::sweep::facet_series::tests::rows;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("summary.csv");
        let mut written = rows(&["auto", "450"]);
        written[0].range_m = Some(10.0);
        written[1].misorder = None;
        written[1].kendall_vs_centralised_mean_median = Some(0.1 + 0.2);
        write_summary_csv(&path, &written).unwrap();
        assert_eq!(read_summary_csv(&path).unwrap(), written);
        // A damaged row is refused naming its line.
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replacen(",8,", ",eight,", 2)).unwrap();
        let e = format!("{:#}", read_summary_csv(&path).unwrap_err());
        assert!(e.contains("summary.csv line 2"), "{e}");
    }

    #[test]
    fn figure3_draws_a_row_per_patrol_part() {
        use crate::figures::test_util::{png_size, temp_png};
        use crate::sweep::facet_series::tests::rows;
        let path = temp_png("figure3");
        // Two κ: six series per patrol, one row each.
        draw_figure3(&path, &rows(&["1", "450"]), true).unwrap();
        let (w, h) = png_size(&path);
        assert_eq!(w, 3 * 560);
        assert!((2 * 440..3 * 440).contains(&h), "{h}");
        // Five κ with the exact solve: twelve per patrol, split in two rows each.
        draw_figure3(&path, &rows(&["auto", "1", "100", "450", "2000"]), true).unwrap();
        assert!(png_size(&path).1 > 4 * 440);
        std::fs::remove_file(&path).unwrap();
    }
}
