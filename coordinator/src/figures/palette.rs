//! Colours shared by the figures: a categorical palette for robots and generic series (the
//! Okabe–Ito set of [`super::style`], safe for colour-blind readers), and the viridis map for
//! severities (perceptually uniform, so equal value steps look like equal colour steps).

use plotters::style::RGBColor;

/// Eight evenly spaced stops of matplotlib's viridis (the same stops plotters' optional
/// `colormaps` feature uses, which this build does not enable), interpolated linearly.
const VIRIDIS: [(u8, u8, u8); 8] = [
    (68, 1, 84),
    (70, 50, 127),
    (54, 92, 141),
    (39, 127, 143),
    (31, 162, 136),
    (74, 194, 110),
    (160, 219, 57),
    (254, 232, 37),
];

/// The `i`-th categorical colour (cycles after 8; yellow, weak on white, comes last).
pub fn category(i: usize) -> RGBColor {
    let c = &super::style::CATEGORICAL;
    c[i % c.len()]
}

/// Viridis colour of `v` on the scale `[lo, hi]` (clamped; a degenerate scale gives the middle).
pub fn severity(v: f64, lo: f64, hi: f64) -> RGBColor {
    let t = if hi > lo && v.is_finite() {
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    let pos = t * (VIRIDIS.len() - 1) as f64;
    let i = (pos.floor() as usize).min(VIRIDIS.len() - 2);
    let f = pos - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |x: u8, y: u8| (f64::from(x) + (f64::from(y) - f64::from(x)) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn severity_ends_are_viridis_ends() {
        assert_eq!(severity(0.0, 0.0, 1.0), RGBColor(68, 1, 84));
        assert_eq!(severity(2.0, 0.0, 1.0), RGBColor(254, 232, 37));
        assert_eq!(severity(0.5, 0.0, 1.0), RGBColor(35, 145, 140));
        assert_eq!(severity(f64::NAN, 0.0, 1.0), severity(0.5, 0.0, 1.0));
        assert_eq!(category(8), category(0));
        assert_eq!(category(0), super::super::style::okabe_ito::BLUE);
    }
}
