//! Axis styling shared by the charts: tick labels without spurious decimals ("5" rather than
//! "5.0") and a quiet grid, so the data lines are what the eye finds first.

use plotters::style::RGBColor;

/// Grid colour of the major (labelled) lines.
pub const GRID_BOLD: RGBColor = RGBColor(222, 222, 222);
/// Grid colour of the minor lines.
pub const GRID_LIGHT: RGBColor = RGBColor(246, 246, 246);

/// A tick value rounded to 6 decimals and printed without trailing zeros.
pub fn tick_label(v: &f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    // `-0` prints as "-0"; ticks at zero should read "0".
    if r == 0.0 {
        "0".to_owned()
    } else {
        format!("{r}")
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn ticks_drop_trailing_zeros() {
        assert_eq!(super::tick_label(&5.0), "5");
        assert_eq!(super::tick_label(&0.1), "0.1");
        assert_eq!(super::tick_label(&-0.30000000000000004), "-0.3");
        assert_eq!(super::tick_label(&-0.0), "0");
        assert_eq!(super::tick_label(&-30.0), "-30");
    }
}
