//! The embedded font: plotters' ab_glyph text renderer knows only registered fonts, so the
//! figures carry their own (DejaVu Sans, licence in `assets/`) instead of asking the system.

use std::sync::OnceLock;

use plotters::style::FontStyle;

use super::PlotError;

/// The family every figure asks for. Registering the embedded font under this generic name
/// also covers plotters' own default text, and SVG viewers map it to a sans-serif font.
pub(crate) const FAMILY: &str = "sans-serif";

pub(crate) static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Registers the embedded font once per process; later calls return the first outcome.
pub(crate) fn ensure_registered() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS)
                .map_err(|_| "DejaVuSans.ttf is not a readable TrueType font".to_string())
        })
        .clone()
        .map_err(PlotError::Font)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_font_registers_and_measures_text() {
        ensure_registered().expect("font registers");
        let font = plotters::style::FontDesc::new(
            plotters::style::FontFamily::Name(FAMILY),
            20.0,
            FontStyle::Normal,
        );
        let (w, h) = font.box_size("axial strain").expect("layout");
        assert!(
            w > 60 && h > 5,
            "text box {w} x {h} too small for 12 glyphs at 20 px"
        );
    }
}
