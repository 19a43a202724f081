//! A multi-panel line chart: each panel plots one metric against a shared x (the sweep's
//! mis-ordering level), with one series per condition drawn as a median line over an
//! inter-quartile band. The paper's Figure 3 layout (consensus time, summed MSE, Spearman).
//!
//! The x axis is numeric, or categorical ([`XAxis::categories`]: positions 0, 1, … labelled
//! by name, for an axis such as the communication range whose last value is "global").
//!
//! Each series carries its [`SeriesStyle`] (colour, marker, dash; see [`super::style`]); the
//! legend (below the panels, shared, so it never covers data) lists each name once with the
//! style of its first appearance. A panel with more than six series, or two series a reader
//! could not tell apart, is refused ([`super::style::check_panel`]): split it into facets
//! first ([`super::facet`]).

use std::path::Path;

use anyhow::{Context, bail};
use plotters::prelude::*;

use super::axis::{GRID_BOLD, GRID_LIGHT, tick_label};
use super::font::{self, FAMILY};
use super::style::{self, SeriesStyle};

/// One condition's summary along x.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend label; series of one name across panels are one legend entry.
    pub name: String,
    pub style: SeriesStyle,
    /// `(x, median, q1, q3)`, in increasing x. Points with a non-finite field are skipped.
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// One chart panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub title: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Panels with the same group share one y range (the parts of a split facet, so their
    /// lines compare by eye); `None`: the panel's own range.
    pub y_group: Option<String>,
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
    match super::palette::finite_range(values) {
        None => (0.0, 1.0),
        Some((lo, hi)) if hi <= lo => (lo - 0.5, hi + 0.5),
        Some((lo, hi)) => {
            let pad = 0.05 * (hi - lo);
            (lo - pad, hi + pad)
        }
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

/// The legend entries: each name once, in order of first appearance, with its first style.
fn legend_entries(panels: &[Panel]) -> Vec<(&str, SeriesStyle)> {
    let mut out: Vec<(&str, SeriesStyle)> = Vec::new();
    for s in panels.iter().flat_map(|p| &p.series) {
        if !out.iter().any(|(n, _)| *n == s.name) {
            out.push((&s.name, s.style));
        }
    }
    out
}

/// The y range of every panel: its own, or the union over its `y_group`.
fn y_ranges(panels: &[Panel]) -> Vec<(f64, f64)> {
    let values = |p: &Panel| -> Vec<f64> {
        p.series
            .iter()
            .flat_map(finite_points)
            .flat_map(|q| [q.1, q.2, q.3])
            .collect()
    };
    panels
        .iter()
        .map(|p| match &p.y_group {
            None => padded_range(values(p).into_iter()),
            Some(g) => padded_range(
                panels
                    .iter()
                    .filter(|o| o.y_group.as_ref() == Some(g))
                    .flat_map(values),
            ),
        })
        .collect()
}

/// The shared x range: padded data range, or one slot per category.
fn x_range(panels: &[Panel], categories: &[String]) -> (f64, f64) {
    if categories.is_empty() {
        padded_range(
            panels
                .iter()
                .flat_map(|p| &p.series)
                .flat_map(|s| s.points.iter().map(|q| q.0)),
        )
    } else {
        (-0.5, categories.len() as f64 - 0.5)
    }
}

/// [`draw_panels`] with a chosen x axis (numeric or categorical), columns and note.
pub fn draw_panels_laid_out(path: &Path, panels: &[Panel], layout: &Layout) -> anyhow::Result<()> {
    font::ensure_registered()?;
    if panels.is_empty() {
        bail!("no panels to draw");
    }
    for p in panels {
        let named: Vec<(&str, SeriesStyle)> = p
            .series
            .iter()
            .map(|s| (s.name.as_str(), s.style))
            .collect();
        style::check_panel(&p.title, &named)?;
    }
    let entries = legend_entries(panels);
    let cols = panels.len().min(layout.columns.clamp(1, MAX_COLUMNS));
    let rows = panels.len().div_ceil(cols);
    let width = PANEL_W * cols as u32;
    let per_row = (width / LEGEND_ENTRY_W).max(1) as usize;
    let legend_rows = entries.len().div_ceil(per_row).max(1) as u32;
    let legend_h = LEGEND_ROW_H * legend_rows + 20;
    let height = PANEL_H * rows as u32 + legend_h;

    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let (grid, legend) = root.split_vertically(PANEL_H * rows as u32);
    let areas = grid.split_evenly((rows, cols));
    // x is shared by all panels so they line up.
    let x = x_range(panels, &layout.x.categories);
    for ((panel, area), y) in panels.iter().zip(&areas).zip(y_ranges(panels)) {
        draw_panel(area, panel, &layout.x, x, y)?;
    }
    draw_legend(&legend, &entries, per_row, legend_h, &layout.note)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// One panel: axes, then per series its IQR band, median line and markers.
fn draw_panel(
    area: &Area,
    panel: &Panel,
    x_axis: &XAxis,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> anyhow::Result<()> {
    let categories = &x_axis.categories;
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
    let caption = style::caption_size(area, &panel.title, PANEL_W - 2 * style::PANEL_MARGIN);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FAMILY, caption))
        .margin(style::PANEL_MARGIN)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let mut mesh = chart.configure_mesh();
    if !categories.is_empty() {
        // One label per category: plotters then puts its ticks on the integers.
        mesh.x_labels(categories.len() + 1).disable_x_mesh();
    }
    mesh.x_desc(&x_axis.label)
        .y_desc(&panel.y_label)
        .label_style((FAMILY, style::TICK_SIZE))
        .axis_desc_style((FAMILY, style::AXIS_DESC_SIZE))
        .bold_line_style(GRID_BOLD)
        .light_line_style(GRID_LIGHT)
        .x_label_formatter(&x_tick)
        .y_label_formatter(&tick_label)
        .draw()?;
    let pts: Vec<Vec<(f64, f64, f64, f64)>> = panel.series.iter().map(finite_points).collect();
    // All bands first, so no band veils another series' line.
    for (s, pts) in panel.series.iter().zip(&pts) {
        // IQR band: q3 forwards, q1 backwards.
        let band: Vec<(f64, f64)> = pts
            .iter()
            .map(|q| (q.0, q.3))
            .chain(pts.iter().rev().map(|q| (q.0, q.2)))
            .collect();
        let fill = s.style.colour.mix(style::BAND_ALPHA).filled();
        chart.draw_series([Polygon::new(band, fill)])?;
    }
    let plot = chart.plotting_area();
    for (s, pts) in panel.series.iter().zip(&pts) {
        style::draw_line(plot, pts.iter().map(|q| (q.0, q.1)).collect(), s.style)?;
        for q in pts {
            style::draw_marker(plot, (q.0, q.1), s.style.marker, s.style.colour.to_rgba())?;
        }
    }
    Ok(())
}

/// The shared legend under the panels (line sample with its marker, then the name) and the
/// note line.
fn draw_legend(
    legend: &Area,
    entries: &[(&str, SeriesStyle)],
    per_row: usize,
    legend_h: u32,
    note: &str,
) -> anyhow::Result<()> {
    let text = TextStyle::from((FAMILY, style::LEGEND_SIZE).into_font()).color(&BLACK);
    let note = if note.is_empty() {
        "lines: median; bands: inter-quartile range".to_owned()
    } else {
        format!("lines: median; bands: inter-quartile range. {note}")
    };
    let note_style =
        TextStyle::from((FAMILY, style::NOTE_SIZE).into_font()).color(&style::NOTE_COLOUR);
    legend.draw_text(&note, &note_style, (12, (legend_h - 18) as i32))?;
    for (k, (name, st)) in entries.iter().enumerate() {
        let (r, c) = ((k / per_row) as i32, (k % per_row) as i32);
        let x = 20 + c * LEGEND_ENTRY_W as i32;
        let y = 8 + r * LEGEND_ROW_H as i32;
        legend.draw(&Rectangle::new(
            [(x, y + 2), (x + 36, y + 16)],
            st.colour.mix(style::BAND_ALPHA).filled(),
        ))?;
        style::draw_line(legend, vec![(x, y + 9), (x + 36, y + 9)], *st)?;
        style::draw_marker(legend, (x + 18, y + 9), st.marker, st.colour.to_rgba())?;
        legend.draw_text(name, &text, (x + 44, y))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::test_util::{png_size, temp_png};

    fn fake_series(name: &str, k: usize, slope: f64, spread: f64) -> Series {
        Series {
            name: name.to_owned(),
            style: SeriesStyle::nth(k),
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
                .map(|(k, n)| fake_series(n, k, scale * (1.0 + k as f64 * 0.3), scale * 2.0))
                .collect(),
            y_group: None,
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
                style: SeriesStyle::nth(0),
                points: vec![(f64::NAN, 1.0, 0.0, 2.0)],
            }],
            y_group: None,
        }];
        draw_panels(&path, &panels, "x").unwrap();
        assert_eq!(png_size(&path), (560, 440 + 50));
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn crowded_or_ambiguous_panels_are_refused_and_groups_share_y() {
        let path = temp_png("panels-crowded");
        let crowd = |n: usize| Panel {
            title: "crowd".into(),
            y_label: "y".into(),
            series: (0..n)
                .map(|k| fake_series(&format!("s{k}"), k, 1.0, 1.0))
                .collect(),
            y_group: None,
        };
        assert!(draw_panels(&path, &[crowd(7)], "x").is_err());
        let mut twins = crowd(2);
        twins.series[1].style = twins.series[0].style;
        assert!(draw_panels(&path, &[twins], "x").is_err());
        assert!(!path.exists());
        let mut a = crowd(1);
        let mut b = crowd(1);
        b.series[0]
            .points
            .iter_mut()
            .for_each(|p| *p = (p.0, 100.0, 90.0, 110.0));
        a.y_group = Some("g".into());
        b.y_group = Some("g".into());
        let c = crowd(1);
        let r = y_ranges(&[a, b, c]);
        assert_eq!(r[0], r[1]);
        assert!(r[0].1 > 100.0 && r[2].1 < 100.0, "{r:?}");
    }
}
