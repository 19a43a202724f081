//! The figure of a sweep over fusion modes (`fusion-modes.png`, issue 12): replica against
//! GBP messages, for the GBP estimator (the one the mode changes), against communication
//! range, one block of panels per map and team size, one line per mode and message loss.
//!
//! The four panels of a block are what the modes trade: how close each robot's ranking is to
//! the centralised one (Kendall τ, mean over robots), the bytes each robot sends per step,
//! the summed MSE against the truth, and the largest |mean − exact| of any robot against
//! the centralised solve, as a 2 × 2 block. Colour is the loss, marker and dash the mode, so a panel's six
//! lines (two modes × three losses) stay apart.

use anyhow::Result;
use std::path::Path;

use super::axis_figure::range_categories;
use super::facet_series::{Grouped, Metric, SeriesId, faceted_panels, range_label};
use super::summary::SummaryRow;
use crate::figures::style::VARIANT_COLOURS;
use crate::figures::{Dash, Layout, Marker, SeriesStyle, XAxis, draw_panels_laid_out};

pub const FILE_NAME: &str = "fusion-modes.png";

/// Whether `rows` compare fusion modes (the figure is drawn then).
pub fn varies(rows: &[SummaryRow]) -> bool {
    rows.iter().any(|r| r.fusion != rows[0].fusion)
}

/// Distinct values of `key` over `rows` in first-appearance order.
fn distinct<T: PartialEq + Clone>(rows: &[&SummaryRow], key: impl Fn(&SummaryRow) -> T) -> Vec<T> {
    let mut v: Vec<T> = Vec::new();
    for r in rows {
        let k = key(r);
        if !v.contains(&k) {
            v.push(k);
        }
    }
    v
}

/// The style of `fusion` at the `loss_rank`-th loss: colour by loss, marker and dash by mode.
fn style(fusion: &str, loss_rank: usize) -> SeriesStyle {
    let (marker, dash) = match fusion {
        "replica" => (Marker::Triangle, Dash::Solid),
        _ => (Marker::Square, Dash::Dashed),
    };
    SeriesStyle {
        colour: VARIANT_COLOURS[loss_rank % VARIANT_COLOURS.len()],
        marker,
        dash,
    }
}

/// The series of the GBP rows: facet "map · N=…" (other settings that vary go into the facet
/// too, so no two conditions share a line), series mode × loss, points over range.
fn series<'a>(rows: &[&'a SummaryRow], x: &dyn Fn(&SummaryRow) -> f64) -> Vec<Grouped<'a>> {
    let mut losses = distinct(rows, |r| r.loss);
    losses.sort_by(f64::total_cmp);
    let maps = distinct(rows, |r| r.map.clone());
    let teams = distinct(rows, |r| r.agents);
    let patrols = distinct(rows, |r| r.patrol.clone());
    let facet = |r: &SummaryRow| {
        let mut parts = Vec::new();
        if maps.len() > 1 {
            parts.push(r.map.clone());
        }
        if patrols.len() > 1 {
            parts.push(r.patrol.to_uppercase());
        }
        if teams.len() > 1 {
            parts.push(format!("N={}", r.agents));
        }
        parts.join(" · ")
    };
    let mut groups: Vec<Grouped<'a>> = Vec::new();
    for r in rows {
        let id = SeriesId {
            facet: facet(r),
            estimator: r.fusion.clone(),
            variant: format!("loss={}", r.loss),
        };
        match groups.iter_mut().find(|g| g.id == id) {
            Some(g) => g.rows.push(r),
            None => {
                let rank = losses.iter().position(|l| *l == r.loss).unwrap_or(0);
                groups.push(Grouped {
                    style: style(&r.fusion, rank),
                    id,
                    rows: vec![r],
                });
            }
        }
    }
    for g in &mut groups {
        g.rows.sort_by(|a, b| x(a).total_cmp(&x(b)));
    }
    groups
}

/// A median alone (the fusion figures have no quartiles in the summary): a line, no band.
fn median(v: Option<f64>) -> Option<(f64, f64, f64)> {
    v.map(|m| (m, m, m))
}

/// Draws the figure; `note` goes under the legend.
pub fn draw_fusion_figure(path: &Path, rows: &[SummaryRow], note: &str) -> Result<()> {
    let gbp: Vec<&SummaryRow> = rows.iter().filter(|r| r.estimator == "gbp").collect();
    if gbp.is_empty() {
        anyhow::bail!("no GBP summary rows to draw");
    }
    let ranges = range_categories(gbp.iter().copied());
    let x = |r: &SummaryRow| ranges.iter().position(|v| *v == r.range_m).unwrap_or(0) as f64;
    let groups = series(&gbp, &x);
    let metrics = [
        Metric {
            title: "Kendall τ vs centralised",
            y_label: "τ, mean over robots (median over seeds)",
            get: &|r: &SummaryRow| median(r.kendall_vs_centralised_mean_median),
            skip_exact: false,
        },
        Metric {
            title: "bytes sent",
            y_label: "bytes per robot per step (median)",
            get: &|r: &SummaryRow| median(r.bytes_per_robot_step_median),
            skip_exact: false,
        },
        Metric {
            title: "summed MSE",
            y_label: "Σ over robots and nodes",
            get: &|r: &SummaryRow| Some((r.mse_median?, r.mse_q1?, r.mse_q3?)),
            skip_exact: false,
        },
        Metric {
            title: "max |mean − exact|",
            y_label: "largest over robots and nodes (median)",
            get: &|r: &SummaryRow| median(r.max_abs_error_vs_centralised_median),
            skip_exact: false,
        },
    ];
    let panels = faceted_panels(&groups, &metrics, &x);
    draw_panels_laid_out(
        path,
        &panels,
        &Layout {
            x: XAxis {
                label: "communication range (m)".into(),
                categories: ranges.iter().map(|r| range_label(*r)).collect(),
            },
            // Two by two: a team's four panels as a block (the layout's widest is three).
            columns: 2,
            note: note.into(),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::facet_series::tests::row;

    fn fusion_rows() -> Vec<SummaryRow> {
        let mut rows = Vec::new();
        for agents in [8, 32] {
            for fusion in ["replica", "gbp"] {
                for loss in [0.0, 0.5, 0.8] {
                    for range_m in [Some(5.0), None, Some(20.0)] {
                        for est in ["simple", "gbp"] {
                            let mut r = row("sebs", est, "450", 0.35);
                            r.agents = agents;
                            r.fusion = fusion.into();
                            r.loss = loss;
                            r.range_m = range_m;
                            r.kendall_vs_centralised_mean_median = Some(1.0 - loss / 4.0);
                            r.bytes_per_robot_step_median = Some(10.0 * agents as f64);
                            r.max_abs_error_vs_centralised_median = Some(loss);
                            rows.push(r);
                        }
                    }
                }
            }
        }
        rows
    }

    #[test]
    fn four_panels_per_team_with_six_distinct_lines() {
        let rows = fusion_rows();
        assert!(varies(&rows));
        let gbp: Vec<&SummaryRow> = rows.iter().filter(|r| r.estimator == "gbp").collect();
        let x = |r: &SummaryRow| r.range_m.unwrap_or(99.0);
        let groups = series(&gbp, &x);
        assert_eq!(groups.len(), 2 * 2 * 3);
        assert_eq!(groups[0].id.facet, "N=8");
        assert_eq!(groups[0].id.label(), "replica loss=0");
        // Every series has its three ranges in x order, global last.
        for g in &groups {
            let xs: Vec<f64> = g.rows.iter().map(|r| x(r)).collect();
            assert_eq!(xs, [5.0, 20.0, 99.0], "{}", g.id.label());
        }
        // Within a facet no two lines look alike.
        let styles: Vec<SeriesStyle> = groups[..6].iter().map(|g| g.style).collect();
        for (i, a) in styles.iter().enumerate() {
            for b in &styles[i + 1..] {
                assert!(a.colour != b.colour || a.marker != b.marker);
            }
        }
        let path = crate::figures::test_util::temp_png("fusion");
        draw_fusion_figure(&path, &rows, "test").unwrap();
        let (w, h) = crate::figures::test_util::png_size(&path);
        // Two teams, each a 2 × 2 block of panels.
        assert_eq!(w, 2 * 560);
        assert!(h > 4 * 440, "{h}");
        std::fs::remove_file(&path).unwrap();
        assert!(!varies(&rows[..1]));
    }
}
