//! A multi-panel line chart: each panel plots one metric against a shared x (the sweep's
//! mis-ordering level), with one series per condition drawn as a median line over an
//! inter-quartile band. The paper's Figure 3 layout (consensus time, summed MSE, Spearman).
//!
//! The x axis is numeric, or categorical ([`XAxis::categories`]: positions 0, 1, … labelled
//! by name, for an axis such as the communication range whose last value is "global").
//!
//! Series are matched across panels by name: the same name gets the same colour and marker in
//! every panel, and the legend (below the panels, shared) lists each name once.

use std::path::Path;

use anyhow::{Context, bail};
use plotters::prelude::*;

use super::axis::{GRID_BOLD, GRID_LIGHT, tick_label};
use super::font::{self, FAMILY};
use super::palette;

/// One condition's summary along x.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    /// `(x, median, q1, q3)`, in increasing x. Points with a non-finite field are skipped.
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// One chart panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub title: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

/// The shared x axis of the panels.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct XAxis {
    pub label: String,
    /// Names of the positions 0, 1, …; empty for a numeric axis.
    pub categories: Vec<String>,
}

/// How the panels are laid out.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub x: XAxis,
    /// Panels per row (at most three are drawn side by side).
    pub columns: usize,
    /// Grey text under the legend (after the median/IQR note); empty for none.
    pub note: String,
}

const PANEL_W: u32 = 560;
const PANEL_H: u32 = 440;
const MAX_COLUMNS: usize = 3;
const LEGEND_ROW_H: u32 = 30;
const LEGEND_ENTRY_W: u32 = 280;

fn finite_points(s: &Series) -> Vec<(f64, f64, f64, f64)> {
    s.points
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite() && p.3.is_finite())
        .collect()
}

/// `[lo, hi]` padded by 5 % (or ±0.5 when flat), over all finite values yielded.
fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        (0.0, 1.0)
    } else if hi <= lo {
        (lo - 0.5, hi + 0.5)
    } else {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    }
}

/// Draws `panels` side by side (up to three per row) with a shared legend, to a PNG.
pub fn draw_panels(path: &Path, panels: &[Panel], x_label: &str) -> anyhow::Result<()> {
    let layout = Layout {
        x: XAxis {
            label: x_label.into(),
            categories: Vec::new(),
        },
        columns: MAX_COLUMNS,
        note: String::new(),
    };
    draw_panels_laid_out(path, panels, &layout)
}

/// [`draw_panels`] with a chosen x axis (numeric or categorical), columns and note.
pub fn draw_panels_laid_out(path: &Path, panels: &[Panel], layout: &Layout) -> anyhow::Result<()> {
    font::ensure_registered()?;
    if panels.is_empty() {
        bail!("no panels to draw");
    }
    // Legend order = first appearance across panels.
    let mut names: Vec<&str> = Vec::new();
    for p in panels {
        for s in &p.series {
            if !names.contains(&s.name.as_str()) {
                names.push(&s.name);
            }
        }
    }
    let index_of = |name: &str| names.iter().position(|n| *n == name).unwrap_or(0);

    let cols = panels.len().min(layout.columns.clamp(1, MAX_COLUMNS));
    let rows = panels.len().div_ceil(cols);
    let width = PANEL_W * cols as u32;
    let per_row = (width / LEGEND_ENTRY_W).max(1) as usize;
    let legend_rows = names.len().div_ceil(per_row).max(1) as u32;
    let legend_h = LEGEND_ROW_H * legend_rows + 20;
    let height = PANEL_H * rows as u32 + legend_h;

    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let (grid, legend) = root.split_vertically(PANEL_H * rows as u32);
    let areas = grid.split_evenly((rows, cols));

    // x is shared by all panels so they line up.
    let categories = &layout.x.categories;
    let (x0, x1) = if categories.is_empty() {
        padded_range(
            panels
                .iter()
                .flat_map(|p| &p.series)
                .flat_map(|s| s.points.iter().map(|q| q.0)),
        )
    } else {
        (-0.5, categories.len() as f64 - 0.5)
    };
    let x_tick = |v: &f64| -> String {
        if categories.is_empty() {
            return tick_label(v);
        }
        let r = v.round();
        if (v - r).abs() < 1e-6 && r >= 0.0 && (r as usize) < categories.len() {
            categories[r as usize].clone()
        } else {
            String::new()
        }
    };

    for (panel, area) in panels.iter().zip(&areas) {
        let pts: Vec<Vec<(f64, f64, f64, f64)>> = panel.series.iter().map(finite_points).collect();
        let (y0, y1) = padded_range(pts.iter().flatten().flat_map(|q| [q.1, q.2, q.3]));
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, (FAMILY, 22))
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let mut mesh = chart.configure_mesh();
        if !categories.is_empty() {
            // One label per category: plotters then puts its ticks on the integers.
            mesh.x_labels(categories.len() + 1).disable_x_mesh();
        }
        mesh.x_desc(&layout.x.label)
            .y_desc(&panel.y_label)
            .label_style((FAMILY, 15))
            .axis_desc_style((FAMILY, 17))
            .bold_line_style(GRID_BOLD)
            .light_line_style(GRID_LIGHT)
            .x_label_formatter(&x_tick)
            .y_label_formatter(&tick_label)
            .draw()?;
        for (s, pts) in panel.series.iter().zip(&pts) {
            if pts.is_empty() {
                continue;
            }
            let k = index_of(&s.name);
            let colour = palette::category(k);
            // IQR band: q3 forwards, q1 backwards.
            let band: Vec<(f64, f64)> = pts
                .iter()
                .map(|q| (q.0, q.3))
                .chain(pts.iter().rev().map(|q| (q.0, q.2)))
                .collect();
            chart.draw_series([Polygon::new(band, colour.mix(0.18).filled())])?;
            chart.draw_series(LineSeries::new(
                pts.iter().map(|q| (q.0, q.1)),
                colour.stroke_width(2),
            ))?;
            // Marker shape changes once the 10 colours repeat, so every name stays distinct.
            let at = pts.iter().map(|q| (q.0, q.1));
            match (k / 10) % 3 {
                0 => chart.draw_series(at.map(|p| Circle::new(p, 4, colour.filled())))?,
                1 => chart.draw_series(at.map(|p| TriangleMarker::new(p, 6, colour.filled())))?,
                _ => chart.draw_series(at.map(|p| {
                    EmptyElement::at(p) + Rectangle::new([(-4, -4), (4, 4)], colour.filled())
                }))?,
            };
        }
    }

    // Shared legend.
    let text = TextStyle::from((FAMILY, 17).into_font()).color(&BLACK);
    let note = if layout.note.is_empty() {
        "lines: median; bands: inter-quartile range".to_owned()
    } else {
        format!(
            "lines: median; bands: inter-quartile range. {}",
            layout.note
        )
    };
    legend.draw_text(
        &note,
        &TextStyle::from((FAMILY, 14).into_font()).color(&RGBColor(90, 90, 90)),
        (12, (legend_h - 18) as i32),
    )?;
    for (k, name) in names.iter().enumerate() {
        let (r, c) = ((k / per_row) as i32, (k % per_row) as i32);
        let x = 20 + c * LEGEND_ENTRY_W as i32;
        let y = 8 + r * LEGEND_ROW_H as i32;
        let colour = palette::category(k);
        legend.draw(&Rectangle::new(
            [(x, y + 2), (x + 30, y + 16)],
            colour.mix(0.18).filled(),
        ))?;
        legend.draw(&PathElement::new(
            [(x, y + 9), (x + 30, y + 9)],
            colour.stroke_width(2),
        ))?;
        legend.draw_text(name, &text, (x + 38, y))?;
    }

    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::test_util::{png_size, temp_png};

    fn fake_series(name: &str, slope: f64, spread: f64) -> Series {
        Series {
            name: name.to_owned(),
            points: (0..10)
                .map(|i| {
                    let x = f64::from(i) * 5.0;
                    let m = 10.0 + slope * x;
                    (x, m, m - spread, m + spread * 1.5)
                })
                .collect(),
        }
    }

    #[test]
    fn renders_three_panels_with_a_shared_legend() {
        let names = ["CGG × GBP", "CGG × mean", "random × GBP", "random × mean"];
        let panel = |title: &str, y: &str, scale: f64| Panel {
            title: title.to_owned(),
            y_label: y.to_owned(),
            series: names
                .iter()
                .enumerate()
                .map(|(k, n)| fake_series(n, scale * (1.0 + k as f64 * 0.3), scale * 2.0))
                .collect(),
        };
        let panels = [
            panel("Consensus time", "time (s)", 3.0),
            panel("Summed MSE", "MSE", 0.01),
            panel("Spearman correlation", "ρ", -0.01),
        ];
        let path = temp_png("panels");
        draw_panels(&path, &panels, "mis-ordering (%)").unwrap();
        // 3 columns × 560 px; 4 names fit one legend row (6 per row at 280 px) → 440 + 30 + 20.
        assert_eq!(png_size(&path), (1680, 440 + 50));
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn empty_input_is_an_error_and_empty_series_is_tolerated() {
        let path = temp_png("panels-empty");
        assert!(draw_panels(&path, &[], "x").is_err());
        let panels = [Panel {
            title: "nothing yet".into(),
            y_label: "y".into(),
            series: vec![Series {
                name: "a".into(),
                points: vec![(f64::NAN, 1.0, 0.0, 2.0)],
            }],
        }];
        draw_panels(&path, &panels, "x").unwrap();
        assert_eq!(png_size(&path), (560, 440 + 50));
        std::fs::remove_file(&path).unwrap();
    }
}
