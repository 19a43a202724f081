//! The one look every figure shares: the Okabe–Ito colour-blind-safe palette, a marker shape
//! per estimator (so series stay apart in greyscale and for readers who cannot tell the
//! colours apart), line dashes, text sizes and margins.
//!
//! The mapping is fixed, so a reader learns it once: the marker says which estimator a line
//! is (simple ○, weighted □, GBP △, exact ◇, anything else ×) and the exact solve is dashed
//! (it is the reference the GBP converges to, and often sits on the GBP line). The baselines
//! have their own colours (simple black, weighted reddish purple); GBP and the exact solve are
//! coloured by their model variant (κ, precision, robust kernel, …), the same variant taking
//! the same colour for both, so "GBP κ=450" and "exact κ=450" read as one model, two solvers.

use plotters::coord::CoordTranslate;
use plotters::prelude::*;

/// Okabe & Ito (2008), "Color Universal Design": eight colours distinguishable under the
/// common colour-vision deficiencies.
pub mod okabe_ito {
    use plotters::style::RGBColor;
    pub const BLACK: RGBColor = RGBColor(0x00, 0x00, 0x00);
    pub const ORANGE: RGBColor = RGBColor(0xE6, 0x9F, 0x00);
    pub const SKY_BLUE: RGBColor = RGBColor(0x56, 0xB4, 0xE9);
    pub const BLUISH_GREEN: RGBColor = RGBColor(0x00, 0x9E, 0x73);
    pub const YELLOW: RGBColor = RGBColor(0xF0, 0xE4, 0x42);
    pub const BLUE: RGBColor = RGBColor(0x00, 0x72, 0xB2);
    pub const VERMILLION: RGBColor = RGBColor(0xD5, 0x5E, 0x00);
    pub const REDDISH_PURPLE: RGBColor = RGBColor(0xCC, 0x79, 0xA7);
}

use okabe_ito as oi;

/// All eight in the order categorical uses take them: strong colours first, yellow (weak on
/// white) last.
pub const CATEGORICAL: [RGBColor; 8] = [
    oi::BLUE,
    oi::ORANGE,
    oi::BLUISH_GREEN,
    oi::VERMILLION,
    oi::REDDISH_PURPLE,
    oi::SKY_BLUE,
    oi::BLACK,
    oi::YELLOW,
];

/// Colours of model variants (GBP, exact, unknown estimators): the palette without the two
/// the baselines own, yellow last.
pub const VARIANT_COLOURS: [RGBColor; 6] = [
    oi::BLUE,
    oi::ORANGE,
    oi::BLUISH_GREEN,
    oi::VERMILLION,
    oi::SKY_BLUE,
    oi::YELLOW,
];

/// Text sizes (pixels) of every chart, so captions and ticks read alike across figures.
pub const TITLE_SIZE: u32 = 21;
/// Smallest a caption shrinks to when it does not fit its panel.
pub const TITLE_MIN_SIZE: u32 = 14;
pub const TICK_SIZE: u32 = 15;
pub const AXIS_DESC_SIZE: u32 = 17;
pub const LEGEND_SIZE: u32 = 17;
pub const NOTE_SIZE: u32 = 14;
/// Grey of notes and footers under a chart.
pub const NOTE_COLOUR: RGBColor = RGBColor(80, 80, 80);
/// Margin around each chart panel, pixels.
pub const PANEL_MARGIN: u32 = 12;
/// Opacity of inter-quartile bands.
pub const BAND_ALPHA: f64 = 0.16;
/// Line width of series.
pub const LINE_WIDTH: u32 = 2;
/// Marker half-size, pixels.
pub const MARKER_SIZE: i32 = 5;

/// A marker shape drawn at every data point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Marker {
    Circle,
    Square,
    Triangle,
    Diamond,
    Cross,
}

/// A line pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dash {
    Solid,
    Dashed,
}

/// How one series looks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeriesStyle {
    pub colour: RGBColor,
    pub marker: Marker,
    pub dash: Dash,
}

/// The estimators the baselines are (they ignore every model setting, so have no variants).
pub fn is_baseline(estimator: &str) -> bool {
    estimator == "simple" || estimator == "weighted"
}

/// Presentation order of estimators: baselines, GBP, the exact solve, then anything else.
pub fn estimator_rank(estimator: &str) -> usize {
    match estimator {
        "simple" => 0,
        "weighted" => 1,
        "gbp" => 2,
        "exact" => 3,
        _ => 4,
    }
}

impl SeriesStyle {
    /// The style of `estimator` in its `variant`-th model variant (0 when it has none;
    /// ignored for the baselines). Variants past the six colours cycle: keep a panel to six
    /// series and [`check_panel`] refuses the rare clash that could still leave.
    pub fn of(estimator: &str, variant: usize) -> SeriesStyle {
        let marker = match estimator {
            "simple" => Marker::Circle,
            "weighted" => Marker::Square,
            "gbp" => Marker::Triangle,
            "exact" => Marker::Diamond,
            _ => Marker::Cross,
        };
        let colour = match estimator {
            "simple" => oi::BLACK,
            "weighted" => oi::REDDISH_PURPLE,
            _ => VARIANT_COLOURS[variant % VARIANT_COLOURS.len()],
        };
        let dash = if estimator == "exact" {
            Dash::Dashed
        } else {
            Dash::Solid
        };
        SeriesStyle {
            colour,
            marker,
            dash,
        }
    }

    /// A generic `k`-th style for series that are not estimators: colours in palette order,
    /// then the next marker once the colours run out.
    pub fn nth(k: usize) -> SeriesStyle {
        const MARKERS: [Marker; 5] = [
            Marker::Circle,
            Marker::Square,
            Marker::Triangle,
            Marker::Diamond,
            Marker::Cross,
        ];
        let n = CATEGORICAL.len();
        SeriesStyle {
            colour: CATEGORICAL[k % n],
            marker: MARKERS[(k / n) % MARKERS.len()],
            dash: Dash::Solid,
        }
    }
}

/// Why a panel cannot be drawn so that a reader can tell its series apart.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StyleError {
    #[error("panel \"{panel}\" has {count} series; at most {max} can be told apart")]
    TooManySeries {
        panel: String,
        count: usize,
        max: usize,
    },
    #[error("series \"{a}\" and \"{b}\" in panel \"{panel}\" would share colour and marker")]
    Indistinct { panel: String, a: String, b: String },
}

/// Refuses a panel with more than [`super::facet::MAX_SERIES_PER_PANEL`] series or two
/// series of different names with the same colour and marker.
pub fn check_panel(panel: &str, series: &[(&str, SeriesStyle)]) -> Result<(), StyleError> {
    let max = super::facet::MAX_SERIES_PER_PANEL;
    if series.len() > max {
        return Err(StyleError::TooManySeries {
            panel: panel.to_owned(),
            count: series.len(),
            max,
        });
    }
    for (i, (a, sa)) in series.iter().enumerate() {
        for (b, sb) in &series[i + 1..] {
            if a != b && sa.colour == sb.colour && sa.marker == sb.marker {
                return Err(StyleError::Indistinct {
                    panel: panel.to_owned(),
                    a: (*a).to_owned(),
                    b: (*b).to_owned(),
                });
            }
        }
    }
    Ok(())
}

/// Draws `marker` centred on `at` (in the area's own coordinates) in `colour` (pass
/// `c.to_rgba()` for an opaque one, `c.mix(a)` for a translucent one). The diamond
/// is open (the exact solve's marker), so a GBP triangle under it stays visible.
pub fn draw_marker<DB, CT>(
    area: &DrawingArea<DB, CT>,
    at: CT::From,
    marker: Marker,
    colour: RGBAColor,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
    CT: CoordTranslate,
    CT::From: Clone + 'static,
{
    let r = MARKER_SIZE;
    let fill = colour.filled();
    let at = EmptyElement::at(at);
    match marker {
        Marker::Circle => area.draw(&(at + Circle::new((0, 0), r, fill))),
        Marker::Square => {
            let s = r - 1;
            area.draw(&(at + Rectangle::new([(-s, -s), (s, s)], fill)))
        }
        Marker::Triangle => {
            let pts = vec![(0, -r - 1), (r + 1, r), (-r - 1, r)];
            area.draw(&(at + Polygon::new(pts, fill)))
        }
        Marker::Diamond => {
            let d = r + 2;
            let pts = vec![(0, -d), (d, 0), (0, d), (-d, 0), (0, -d)];
            area.draw(&(at + PathElement::new(pts, colour.stroke_width(2))))
        }
        Marker::Cross => {
            let thick = colour.stroke_width(3);
            let a = PathElement::new(vec![(-r, -r), (r, r)], thick);
            let b = PathElement::new(vec![(-r, r), (r, -r)], thick);
            area.draw(&(at + a + b))
        }
    }
}

/// Draws a polyline through `points` in `style`'s colour and dash.
pub fn draw_line<DB, CT>(
    area: &DrawingArea<DB, CT>,
    points: Vec<CT::From>,
    style: SeriesStyle,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
    CT: CoordTranslate,
    CT::From: Clone + 'static,
{
    let stroke = style.colour.stroke_width(LINE_WIDTH);
    match style.dash {
        Dash::Solid => area.draw(&PathElement::new(points, stroke)),
        Dash::Dashed => area.draw(&plotters::element::DashedPathElement::new(
            points, 9, 5, stroke,
        )),
    }
}

/// The largest caption size from [`TITLE_SIZE`] down to [`TITLE_MIN_SIZE`] at which `text`
/// fits `width` pixels, so a long facet title shrinks instead of running off its panel.
pub fn caption_size<DB: DrawingBackend, CT: CoordTranslate>(
    area: &DrawingArea<DB, CT>,
    text: &str,
    width: u32,
) -> u32 {
    (TITLE_MIN_SIZE..=TITLE_SIZE)
        .rev()
        .find(|&size| {
            let font = (super::font::FAMILY, size).into_font();
            area.estimate_text_size(text, &TextStyle::from(font))
                .is_ok_and(|(w, _)| w <= width)
        })
        .unwrap_or(TITLE_MIN_SIZE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimators_keep_their_marker_and_baselines_their_colour() {
        for v in 0..8 {
            assert_eq!(SeriesStyle::of("gbp", v).marker, Marker::Triangle);
            assert_eq!(SeriesStyle::of("exact", v).dash, Dash::Dashed);
            assert_eq!(SeriesStyle::of("simple", v), SeriesStyle::of("simple", 0));
            assert_eq!(SeriesStyle::of("weighted", v).colour, oi::REDDISH_PURPLE);
        }
        assert_eq!(SeriesStyle::of("gbp", 0).colour, oi::BLUE);
        // Deterministic: the same inputs give the same style.
        assert_eq!(SeriesStyle::of("gbp", 3), SeriesStyle::of("gbp", 3));
        assert_eq!(SeriesStyle::of("mystery", 1).marker, Marker::Cross);
    }

    #[test]
    fn six_variants_of_two_solvers_with_the_baselines_are_distinct() {
        let mut all: Vec<(String, SeriesStyle)> = vec![
            ("simple".into(), SeriesStyle::of("simple", 0)),
            ("weighted".into(), SeriesStyle::of("weighted", 0)),
        ];
        for v in 0..VARIANT_COLOURS.len() {
            for e in ["gbp", "exact"] {
                all.push((format!("{e} {v}"), SeriesStyle::of(e, v)));
            }
        }
        for (i, (a, sa)) in all.iter().enumerate() {
            for (b, sb) in &all[i + 1..] {
                assert!(
                    sa.colour != sb.colour || sa.marker != sb.marker,
                    "{a} and {b} look alike"
                );
            }
        }
        // No variant colour is a baseline's.
        assert!(!VARIANT_COLOURS.contains(&oi::BLACK));
        assert!(!VARIANT_COLOURS.contains(&oi::REDDISH_PURPLE));
    }

    #[test]
    fn panel_check_refuses_crowds_and_clashes() {
        let s = |k: usize| SeriesStyle::nth(k);
        let names = ["a", "b", "c", "d", "e", "f", "g"];
        let six: Vec<(&str, SeriesStyle)> = (0..6).map(|k| (names[k], s(k))).collect();
        assert_eq!(check_panel("p", &six), Ok(()));
        let seven: Vec<(&str, SeriesStyle)> = (0..7).map(|k| (names[k], s(k))).collect();
        assert!(matches!(
            check_panel("p", &seven),
            Err(StyleError::TooManySeries { count: 7, .. })
        ));
        let clash = [
            ("gbp 0", SeriesStyle::of("gbp", 0)),
            ("gbp 6", SeriesStyle::of("gbp", 6)),
        ];
        assert!(matches!(
            check_panel("p", &clash),
            Err(StyleError::Indistinct { .. })
        ));
        // The same name twice (one series) is not a clash.
        let same = [("x", s(0)), ("x", s(0))];
        assert_eq!(check_panel("p", &same), Ok(()));
        // Generic styles stay distinct past the palette.
        assert_ne!(SeriesStyle::nth(0), SeriesStyle::nth(8));
    }
}
