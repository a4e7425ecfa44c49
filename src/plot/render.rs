//! From a figure description to encoded bytes: the same drawing code runs on the bitmap
//! backend (then encoded as PNG in memory) or on the SVG backend.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::raster::RasterBackend;
use super::{font, PlotError};

/// The output encoding of a figure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// RGB PNG with the embedded font rasterised in.
    Png,
    /// SVG text; glyphs are `<text>` elements in a generic sans-serif family.
    Svg,
}

impl Format {
    /// The usual file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }
}

/// A figure that can be drawn on any plotters backend.
pub(crate) trait Figure {
    /// Short name used in error messages (e.g. "figure 1 (parameter evolution)").
    fn name(&self) -> String;
    /// Canvas size in pixels (width, height).
    fn size(&self) -> (u32, u32);
    /// Draws the whole figure on `root` (already filled white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError>;
}

/// Turns any backend error into a [`PlotError::Backend`]; the figure name is added by [`render`].
pub(crate) fn backend_err<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Backend {
        figure: String::new(),
        message: e.to_string(),
    }
}

/// Draws `figure` and encodes it in `format`.
pub(crate) fn render<F: Figure>(figure: &F, format: Format) -> Result<Vec<u8>, PlotError> {
    font::ensure_registered()?;
    let (w, h) = figure.size();
    if w == 0 || h == 0 || w > 10_000 || h > 10_000 {
        return Err(PlotError::invalid(
            &figure.name(),
            format!("canvas of {w} x {h} px; expected 1..10000 px each way"),
        ));
    }
    let named = |e: PlotError| match e {
        PlotError::Backend { figure: f, message } if f.is_empty() => PlotError::Backend {
            figure: figure.name(),
            message,
        },
        other => other,
    };
    match format {
        Format::Png => {
            let mut rgb = vec![255u8; w as usize * h as usize * 3];
            {
                let backend = RasterBackend::new(BitMapBackend::with_buffer(&mut rgb, (w, h)));
                let root = backend.into_drawing_area();
                root.fill(&WHITE).map_err(backend_err).map_err(named)?;
                figure.draw(&root).map_err(named)?;
                root.present().map_err(backend_err).map_err(named)?;
            }
            encode_png(&rgb, w, h).map_err(named)
        }
        Format::Svg => {
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
                root.fill(&WHITE).map_err(backend_err).map_err(named)?;
                figure.draw(&root).map_err(named)?;
                root.present().map_err(backend_err).map_err(named)?;
            }
            Ok(svg.into_bytes())
        }
    }
}

/// Encodes an RGB8 buffer as PNG (deterministic: fixed compression settings, no metadata).
fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, PlotError> {
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Default);
        let mut writer = encoder.write_header().map_err(backend_err)?;
        writer.write_image_data(rgb).map_err(backend_err)?;
        writer.finish().map_err(backend_err)?;
    }
    Ok(out)
}
