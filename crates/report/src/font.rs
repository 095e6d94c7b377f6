//! The embedded font: DejaVu Sans (Bitstream Vera licence with public-domain DejaVu changes; the licence
//! text is `assets/DejaVuSans-LICENSE.txt`), registered with plotters' `ab_glyph` text backend.

use plotters::coord::CoordTranslate;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::sync::OnceLock;

/// The font file's bytes.
pub const DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// The family name every plot uses.
pub const FAMILY: &str = "sans-serif";

/// Registers the embedded font under [`FAMILY`] (once per process); an error when the font is invalid.
pub(crate) fn ensure() -> Result<(), crate::ReportError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        let a = plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok();
        let b = plotters::style::register_font(FAMILY, FontStyle::Bold, DEJAVU_SANS).is_ok();
        a && b
    });
    if ok { Ok(()) } else { Err(crate::ReportError::draw("text", "the embedded font is invalid")) }
}

/// Draws `chart`'s series labels in the reports' legend style: a translucent white box with a black border,
/// text of `size` pixels in [`FAMILY`].
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    size: u32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FAMILY, size))
        .draw()
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_embedded_font_registers() {
        super::ensure().unwrap();
        assert!(super::DEJAVU_SANS.len() > 100_000);
    }
}
