//! The paper's Figure 2: mis-ordering probability (%) against sensor noise σ, with the
//! calibration table's levels marked on the curve and labelled with their σ.

use std::path::Path;

use anyhow::{Context, bail};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::axis::{GRID_BOLD, GRID_LIGHT, tick_label};
use super::font::{self, FAMILY};
use super::style::{self, okabe_ito};

const SIZE: (u32, u32) = (1000, 650);

/// Draws `curve` (`(σ, probability)` pairs, probability in `[0, 1]`) as a line and `table`
/// (`(probability, σ)` pairs, as returned by the calibration) as labelled points. The x axis
/// spans both, so let the curve's σ range cover the table's largest σ. Non-finite points are
/// skipped; an empty curve is an error.
pub fn draw_calibration(
    path: &Path,
    curve: &[(f64, f64)],
    table: &[(f64, f64)],
) -> anyhow::Result<()> {
    font::ensure_registered()?;
    let curve: Vec<(f64, f64)> = curve
        .iter()
        .filter(|(s, p)| s.is_finite() && p.is_finite())
        .map(|&(s, p)| (s, 100.0 * p))
        .collect();
    let table: Vec<(f64, f64)> = table
        .iter()
        .filter(|(p, s)| s.is_finite() && p.is_finite())
        .map(|&(p, s)| (s, 100.0 * p))
        .collect();
    if curve.is_empty() {
        bail!("calibration curve has no finite points");
    }
    let x_max = curve
        .iter()
        .chain(&table)
        .map(|p| p.0)
        .fold(0.0_f64, f64::max);
    let x_max = if x_max > 0.0 { x_max } else { 1.0 };
    let y_max = curve
        .iter()
        .chain(&table)
        .map(|p| p.1)
        .fold(50.0_f64, f64::max);

    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Pairwise mis-ordering probability against sensor noise",
            (FAMILY, style::TITLE_SIZE + 3),
        )
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .build_cartesian_2d(0.0..x_max * 1.02, 0.0..y_max)?;
    chart
        .configure_mesh()
        .x_desc("sensor noise standard deviation σ")
        .y_desc("mis-ordering probability (%)")
        .label_style((FAMILY, style::TICK_SIZE + 1))
        .axis_desc_style((FAMILY, style::AXIS_DESC_SIZE + 1))
        .bold_line_style(GRID_BOLD)
        .light_line_style(GRID_LIGHT)
        .x_label_formatter(&tick_label)
        .y_label_formatter(&tick_label)
        .draw()?;

    // Okabe–Ito blue line, vermillion circles: apart in colour and in shape.
    let line = okabe_ito::BLUE;
    let mark = okabe_ito::VERMILLION;
    chart
        .draw_series(LineSeries::new(curve.iter().copied(), line.stroke_width(3)))?
        .label("Monte Carlo estimate")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], line.stroke_width(3)));

    // Guide lines from each table point to both axes make σ readable off the x axis.
    let guide = RGBColor(170, 170, 170).stroke_width(1);
    for &(s, p) in &table {
        chart.draw_series(LineSeries::new([(0.0, p), (s, p), (s, 0.0)], guide))?;
    }
    chart
        .draw_series(table.iter().map(|&pt| Circle::new(pt, 6, mark.filled())))?
        .label("calibration levels")
        .legend(move |(x, y)| Circle::new((x + 12, y), 6, mark.filled()));
    // Labels sit below-right of their point (offsets in pixels, not data units): the curve
    // rises from the left, so that corner is clear. In the right quarter they flip to
    // above-left, the other clear corner, so they stay inside the plot.
    let right = TextStyle::from((FAMILY, style::LEGEND_SIZE - 1).into_font()).color(&BLACK);
    let left = right.pos(Pos::new(HPos::Right, VPos::Bottom));
    let x_flip = 0.75 * x_max;
    chart.draw_series(table.iter().filter(|p| p.1 > 0.0).map(|&(s, p)| {
        let text = format!("{p:.0}%: σ = {s:.4}");
        if s > x_flip {
            EmptyElement::at((s, p)) + Text::new(text, (-8, -6), left.clone())
        } else {
            EmptyElement::at((s, p)) + Text::new(text, (10, 4), right.clone())
        }
    }))?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .label_font((FAMILY, style::LEGEND_SIZE))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::test_util::{png_size, temp_png};

    #[test]
    fn renders_a_png_of_the_expected_size() {
        // A stand-in curve with the right shape: p(σ) = Φ(−0.1/σ)-like, saturating at 50 %.
        let curve: Vec<(f64, f64)> = (0..=100)
            .map(|i| {
                let s = f64::from(i) * 0.004;
                (
                    s,
                    if s == 0.0 {
                        0.0
                    } else {
                        0.5 * (1.0 - (-s / 0.1).exp())
                    },
                )
            })
            .collect();
        let table: Vec<(f64, f64)> = [0.0, 0.1, 0.2, 0.3, 0.4]
            .iter()
            .map(|&p: &f64| (p, -0.1 * (1.0 - 2.0 * p).ln()))
            .collect();
        let path = temp_png("calibration");
        draw_calibration(&path, &curve, &table).unwrap();
        assert_eq!(png_size(&path), SIZE);
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn empty_curve_is_an_error() {
        let path = temp_png("calibration-empty");
        assert!(draw_calibration(&path, &[], &[]).is_err());
        assert!(!path.exists());
    }
}
