//! Figures (PNG and SVG) and the self-contained HTML calibration report.
//!
//! This module knows nothing of HDF5, DEM or the filter: the caller (the `plot` and `report`
//! stages) reads the stage files and fills the plain structs of [`data`]; the functions of
//! [`figures`] draw them and return the encoded bytes; [`report::render_html`] writes one HTML
//! page with every figure embedded as a PNG data URI.
//!
//! - Text is drawn with an embedded font (DejaVu Sans, `assets/`), registered with plotters'
//!   ab_glyph renderer before any drawing, so no system font library is needed.
//! - Series differ by colour, line style and marker, so a greyscale print still tells them apart.
//! - Output is deterministic: same inputs, same bytes (no timestamps unless the caller gives one).
//! - Bad input (inconsistent lengths, NaN, nothing recorded yet) gives a [`PlotError`] naming
//!   what was expected, or a panel marked "no data", never a panic.
//!
//! Filling the data from a run (the caller's side):
//! - one [`data::StepRecord`] per filter step file reached so far (a partial run simply has
//!   fewer; figures and report mark it);
//! - [`data::PosteriorSnapshot`]s at the density steps (default
//!   [`figures::DEFAULT_DENSITY_STEPS`]) and at the last step reached (the corner plot uses
//!   the snapshot with the highest step);
//! - [`data::FitCurves`] from every particle's observation history and the last weights:
//!   [`stats::top_k`] picks the best particles, [`stats::ensemble_band`] gives the band;
//! - for the report, the numbers as the filter files hold them ([`data::ReportData`]); the
//!   report prints them and recomputes nothing.
//!
//! [`figures::standard_set`] draws every figure that applies, with file names, for
//! `demcal plot`; [`report::render_html`] makes `demcal report`'s page.

pub mod data;
pub mod figures;
pub mod report;
pub mod stats;

mod axes;
mod font;
mod legend;
mod raster;
mod render;
mod style;

#[cfg(test)]
mod fixture;
#[cfg(test)]
mod image_checks;
#[cfg(test)]
mod tests;

pub use render::Format;

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The input data do not have the shape or values the figure needs.
    #[error("{figure}: {message}")]
    InvalidData {
        /// Which figure (or report section) was being drawn.
        figure: String,
        /// What was expected and what was found.
        message: String,
    },
    /// The embedded font could not be registered with the text renderer.
    #[error("embedded font: {0}")]
    Font(String),
    /// The drawing backend or the PNG encoder failed.
    #[error("drawing {figure}: {message}")]
    Backend {
        /// Which figure was being drawn.
        figure: String,
        /// The backend's message.
        message: String,
    },
}

impl PlotError {
    pub(crate) fn invalid(figure: &str, message: impl Into<String>) -> Self {
        PlotError::InvalidData {
            figure: figure.to_string(),
            message: message.into(),
        }
    }
}
