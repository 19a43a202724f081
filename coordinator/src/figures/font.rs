//! The embedded font. plotters is built without system-font support, so text needs a TTF
//! registered under the family name plotters asks for; DejaVu Sans ships in `assets/` (licence
//! in `assets/DejaVu-LICENSE.txt`) so figures look the same on every machine.

use std::sync::OnceLock;

use plotters::style::{FontStyle, register_font};

/// DejaVu Sans 2.37.
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The family every figure uses in its text styles.
pub const FAMILY: &str = "sans-serif";

/// Registers the font once per process; later calls return the first outcome. Other styles
/// (bold, italic) fall back to this normal face.
pub fn ensure_registered() -> anyhow::Result<()> {
    static RESULT: OnceLock<bool> = OnceLock::new();
    let ok = *RESULT.get_or_init(|| register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok());
    if ok {
        Ok(())
    } else {
        anyhow::bail!("the embedded DejaVu Sans font could not be parsed")
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn font_registers_and_is_idempotent() {
        super::ensure_registered().unwrap();
        super::ensure_registered().unwrap();
    }
}
