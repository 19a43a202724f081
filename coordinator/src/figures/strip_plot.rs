//! A multi-panel strip chart for comparing methods across repeated trials (the paper's
//! Figure 5 layout): one panel per metric, the methods side by side on x, one point per trial
//! (spread sideways so equal values stay visible, and joined by a faint line across the
//! methods, so a trial can be followed), and a black bar at each method's median.
//!
//! Missing values (a metric undefined for a trial) are left out and counted under the method's
//! name ("n/a: 2").
//!
//! A method named after an estimator takes that estimator's colour and marker from
//! [`super::style`], as in the sweep figures; other names take the generic styles in order.

use std::path::Path;

use anyhow::{Context, bail};
use plotters::prelude::*;

use super::axis::{GRID_BOLD, GRID_LIGHT, tick_label};
use super::font::{self, FAMILY};
use super::style::{self, SeriesStyle};

/// One method's values in one panel, one entry per trial (same trial order in every group).
#[derive(Debug, Clone, PartialEq)]
pub struct StripGroup {
    pub name: String,
    pub values: Vec<Option<f64>>,
}

/// One metric.
#[derive(Debug, Clone, PartialEq)]
pub struct StripPanel {
    pub title: String,
    pub y_label: String,
    pub groups: Vec<StripGroup>,
}

const PANEL_W: u32 = 520;
const PANEL_H: u32 = 460;
const MAX_COLUMNS: usize = 3;
const FOOTER_H: u32 = 34;

/// The style of method `k` named `name`: its estimator's, or the `k`-th generic one.
fn group_style(k: usize, name: &str) -> SeriesStyle {
    if style::estimator_rank(name) < 4 {
        SeriesStyle::of(name, 0)
    } else {
        SeriesStyle::nth(k)
    }
}

/// Sideways offset of trial `i` of `n`, within ±0.18 of the method's position.
fn jitter(i: usize, n: usize) -> f64 {
    if n <= 1 {
        0.0
    } else {
        -0.18 + 0.36 * i as f64 / (n - 1) as f64
    }
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[m]
    } else {
        (v[m - 1] + v[m]) / 2.0
    })
}

/// Draws the panels (up to three per row) to a PNG; `footer` is a line of text under them
/// (e.g. the replay settings).
pub fn draw_strips(path: &Path, panels: &[StripPanel], footer: &str) -> anyhow::Result<()> {
    font::ensure_registered()?;
    if panels.is_empty() {
        bail!("no panels to draw");
    }
    let cols = panels.len().min(MAX_COLUMNS);
    let rows = panels.len().div_ceil(cols);
    let width = PANEL_W * cols as u32;
    let height = PANEL_H * rows as u32 + FOOTER_H;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let (grid, foot) = root.split_vertically(PANEL_H * rows as u32);
    let areas = grid.split_evenly((rows, cols));

    for (panel, area) in panels.iter().zip(&areas) {
        let g = panel.groups.len().max(1);
        let finite = panel
            .groups
            .iter()
            .flat_map(|gr| gr.values.iter().flatten().copied())
            .filter(|v| v.is_finite());
        let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
        let (y0, y1) = if !(lo.is_finite() && hi.is_finite()) {
            (0.0, 1.0)
        } else if hi <= lo {
            (lo - 0.5, hi + 0.5)
        } else {
            let pad = 0.08 * (hi - lo);
            (lo - pad, hi + pad)
        };
        let names: Vec<String> = panel
            .groups
            .iter()
            .map(|gr| {
                let missing = gr
                    .values
                    .iter()
                    .filter(|v| !v.is_some_and(f64::is_finite))
                    .count();
                if missing > 0 {
                    format!("{} (n/a: {missing})", gr.name)
                } else {
                    gr.name.clone()
                }
            })
            .collect();
        let label_of = move |v: &f64| -> String {
            let r = v.round();
            if (v - r).abs() < 1e-6 && r >= 0.0 && (r as usize) < names.len() {
                names[r as usize].clone()
            } else {
                String::new()
            }
        };
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, (FAMILY, style::TITLE_SIZE))
            .margin(style::PANEL_MARGIN)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5..(g as f64 - 0.5), y0..y1)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(g + 1)
            .x_label_formatter(&label_of)
            .y_desc(&panel.y_label)
            .label_style((FAMILY, style::TICK_SIZE))
            .axis_desc_style((FAMILY, style::AXIS_DESC_SIZE))
            .bold_line_style(GRID_BOLD)
            .light_line_style(GRID_LIGHT)
            .y_label_formatter(&tick_label)
            .draw()?;
        let trials = panel
            .groups
            .iter()
            .map(|gr| gr.values.len())
            .max()
            .unwrap_or(0);
        // Faint lines joining each trial across the methods.
        for t in 0..trials {
            let pts: Vec<(f64, f64)> = panel
                .groups
                .iter()
                .enumerate()
                .filter_map(|(k, gr)| {
                    let v = gr.values.get(t).copied().flatten()?;
                    v.is_finite().then_some((k as f64 + jitter(t, trials), v))
                })
                .collect();
            if pts.len() > 1 {
                chart.draw_series(LineSeries::new(
                    pts,
                    RGBColor(205, 205, 205).stroke_width(1),
                ))?;
            }
        }
        for (k, gr) in panel.groups.iter().enumerate() {
            let st = group_style(k, &gr.name);
            let pts: Vec<(f64, f64)> = gr
                .values
                .iter()
                .enumerate()
                .filter_map(|(t, v)| {
                    let v = (*v)?;
                    v.is_finite().then_some((k as f64 + jitter(t, trials), v))
                })
                .collect();
            for &p in &pts {
                style::draw_marker(chart.plotting_area(), p, st.marker, st.colour.mix(0.75))?;
            }
            let mut vals: Vec<f64> = pts.iter().map(|p| p.1).collect();
            if let Some(m) = median(&mut vals) {
                let x = k as f64;
                chart.draw_series(LineSeries::new(
                    [(x - 0.3, m), (x + 0.3, m)],
                    BLACK.stroke_width(3),
                ))?;
            }
        }
    }
    foot.draw_text(
        &format!("points: trials; bars: median. {footer}"),
        &TextStyle::from((FAMILY, style::NOTE_SIZE).into_font()).color(&style::NOTE_COLOUR),
        (12, 8),
    )?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::test_util::{png_size, temp_png};

    #[test]
    fn renders_panels_and_tolerates_missing_values() {
        let groups = |shift: f64| {
            ["simple", "weighted", "gbp", "exact"]
                .iter()
                .enumerate()
                .map(|(k, n)| StripGroup {
                    name: (*n).into(),
                    values: (0..5)
                        .map(|t| (t != 3 || k != 0).then_some(shift + k as f64 + 0.1 * t as f64))
                        .collect(),
                })
                .collect()
        };
        let panels = [
            StripPanel {
                title: "MSE".into(),
                y_label: "dBm²".into(),
                groups: groups(10.0),
            },
            StripPanel {
                title: "Spearman".into(),
                y_label: "ρ".into(),
                groups: groups(0.0),
            },
            StripPanel {
                title: "nothing".into(),
                y_label: "s".into(),
                groups: vec![StripGroup {
                    name: "a".into(),
                    values: vec![None, Some(f64::NAN)],
                }],
            },
        ];
        let path = temp_png("strips");
        draw_strips(&path, &panels, "test").unwrap();
        assert_eq!(png_size(&path), (3 * 520, 460 + 34));
        std::fs::remove_file(&path).unwrap();
        assert!(draw_strips(&path, &[], "").is_err());
        assert_eq!(median(&mut [3.0, 1.0, 2.0, 10.0]), Some(2.5));
    }
}
