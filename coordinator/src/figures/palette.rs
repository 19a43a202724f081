//! Colours shared by the figures: a categorical palette for robots and generic series (the
//! Okabe–Ito set of [`super::style`], safe for colour-blind readers), and the viridis map for
//! severities (perceptually uniform, so equal value steps look like equal colour steps).
//!
//! The severity map is defined here once: `map.png` draws with [`severity`] on the scale of
//! [`severity_scale`], and the live view's page gets the same stops, scale and missing-value
//! grey from [`ColourMap`] (it interpolates exactly as [`severity`] does).

use plotters::style::RGBColor;
use serde::Serialize;

/// Eight evenly spaced stops of matplotlib's viridis (the same stops plotters' optional
/// `colormaps` feature uses, which this build does not enable), interpolated linearly.
pub const VIRIDIS: [(u8, u8, u8); 8] = [
    (68, 1, 84),
    (70, 50, 127),
    (54, 92, 141),
    (39, 127, 143),
    (31, 162, 136),
    (74, 194, 110),
    (160, 219, 57),
    (254, 232, 37),
];

/// The colour of a value that is not known (NaN: no truth, no estimate yet).
pub const MISSING: RGBColor = RGBColor(160, 160, 160);

/// The scale `[lo, hi]` a set of values is coloured on: their finite range, widened by ±0.5
/// when all are equal; `[0, 1]` when none is finite.
pub fn severity_scale(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    match finite_range(values) {
        None => (0.0, 1.0),
        Some((lo, hi)) if hi <= lo => (lo - 0.5, hi + 0.5),
        Some(range) => range,
    }
}

/// The smallest and largest finite value yielded; `None` when none is finite.
pub fn finite_range(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    (lo.is_finite() && hi.is_finite()).then_some((lo, hi))
}

/// The severity map as the live view's page receives it: the stops, the scale of the run's
/// true values and the missing-value grey.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ColourMap {
    pub stops: Vec<[u8; 3]>,
    pub lo: f64,
    pub hi: f64,
    pub missing: [u8; 3],
}

impl ColourMap {
    /// The map `map.png` colours `values` with.
    pub fn for_values(values: impl IntoIterator<Item = f64>) -> ColourMap {
        let (lo, hi) = severity_scale(values);
        ColourMap {
            stops: VIRIDIS.iter().map(|&(r, g, b)| [r, g, b]).collect(),
            lo,
            hi,
            missing: [MISSING.0, MISSING.1, MISSING.2],
        }
    }
}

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

    #[test]
    fn the_scale_is_the_finite_range_widened_when_flat() {
        assert_eq!(severity_scale([0.3, f64::NAN, 0.9, 0.1]), (0.1, 0.9));
        assert_eq!(severity_scale([0.4, 0.4]), (0.4 - 0.5, 0.4 + 0.5));
        assert_eq!(severity_scale([f64::NAN]), (0.0, 1.0));
        let m = ColourMap::for_values([0.2, 0.6]);
        assert_eq!((m.lo, m.hi, m.stops.len()), (0.2, 0.6, VIRIDIS.len()));
        assert_eq!(m.stops[0], [68, 1, 84]);
    }
}
