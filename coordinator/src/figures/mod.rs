//! PNG figures, drawn with plotters' bitmap backend and an embedded font: the calibration
//! curve (the paper's Figure 2), a picture of a map with its patrol graph, field and robot
//! paths, the multi-panel median/IQR chart used by the sweep (Figure 3 layout), and the
//! per-trial strip chart used by replay (Figure 5 layout). They share one look
//! ([`style`]: colour-blind-safe palette, a marker per estimator, text sizes) and crowded
//! figures are split into facets of at most six series per panel ([`facet`]).
//!
//! Every function takes plain data (no simulator types beyond the map) so figures can be
//! redrawn from saved results.

pub mod axis;
pub mod calibration_plot;
pub mod facet;
pub mod font;
pub mod map_picture;
pub mod palette;
pub mod series_plot;
pub mod strip_plot;
pub mod style;

pub use calibration_plot::draw_calibration;
pub use map_picture::{ImagePlacement, MapPicture, draw_map};
pub use series_plot::{Layout, Panel, Series, XAxis, draw_panels, draw_panels_laid_out};
pub use strip_plot::{StripGroup, StripPanel, draw_strips};
pub use style::{Dash, Marker, SeriesStyle, StyleError};

#[cfg(test)]
pub(crate) mod test_util {
    use std::path::PathBuf;

    /// A fresh path in the system temp dir, unique per process and call.
    pub fn temp_png(stem: &str) -> PathBuf {
        use std::sync::atomic::{AtomicU32, Ordering};
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let k = COUNTER.fetch_add(1, Ordering::Relaxed);
        std::env::temp_dir().join(format!(
            "swarmrank-fig-{stem}-{}-{k}.png",
            std::process::id()
        ))
    }

    /// Width and height from a PNG's IHDR chunk (bytes 16..24, big-endian).
    pub fn png_size(path: &std::path::Path) -> (u32, u32) {
        let bytes = std::fs::read(path).expect("figure was written");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
        let be =
            |r: std::ops::Range<usize>| u32::from_be_bytes(bytes[r].try_into().expect("4 bytes"));
        (be(16..20), be(20..24))
    }
}
