//! Colours, line styles, markers and text sizes shared by every figure.
//!
//! Series are told apart three ways at once (colour, dash pattern, marker) so that a greyscale
//! print or a colour-blind reader still can. The colours are the Okabe-Ito set, ordered so
//! that the first five also differ from their neighbours in lightness.

use plotters::style::{FontDesc, FontFamily, FontStyle, RGBColor, ShapeStyle};

use super::font::FAMILY;

/// Colour-blind-safe colours; the first five differ from their neighbours in lightness.
pub(crate) const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 0, 0),       // black
    RGBColor(0, 114, 178),   // blue
    RGBColor(230, 159, 0),   // orange
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(204, 121, 167), // reddish purple
];

/// Colour of the recording (measured data) in every figure.
pub(crate) const RECORDING: RGBColor = RGBColor(0, 0, 0);
/// Grey for secondary marks (prior sample, grid, empty cells).
pub(crate) const GREY: RGBColor = RGBColor(150, 150, 150);
/// Light grid lines.
pub(crate) const GRID: RGBColor = RGBColor(225, 225, 225);

/// Text sizes in pixels (the PNGs are about 1500 px wide, read at half size on a screen).
pub(crate) const TITLE_PX: f64 = 26.0;
pub(crate) const PANEL_TITLE_PX: f64 = 22.0;
pub(crate) const AXIS_LABEL_PX: f64 = 20.0;
pub(crate) const TICK_PX: f64 = 17.0;
pub(crate) const LEGEND_PX: f64 = 18.0;

/// The embedded font at a given size.
pub(crate) fn font(size_px: f64) -> FontDesc<'static> {
    FontDesc::new(FontFamily::Name(FAMILY), size_px, FontStyle::Normal)
}

/// How a line is stroked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Dash {
    Solid,
    /// Long dashes.
    Dashed,
    /// Short dashes.
    Short,
    /// Dots.
    Dotted,
}

impl Dash {
    /// (dash length, gap) in pixels, `None` for solid.
    pub(crate) fn pattern(self) -> Option<(u32, u32)> {
        match self {
            Dash::Solid => None,
            Dash::Dashed => Some((14, 7)),
            Dash::Short => Some((6, 5)),
            Dash::Dotted => Some((2, 5)),
        }
    }
}

/// The mark drawn at some points of a series.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Marker {
    None,
    Circle,
    Square,
    Triangle,
    Cross,
    Diamond,
}

/// Everything needed to draw one series and its legend entry.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SeriesStyle {
    pub color: RGBColor,
    pub dash: Dash,
    pub marker: Marker,
    pub width: u32,
    /// Draw a marker every this many points (markers on every point of a 100-step curve hide it).
    pub marker_every: usize,
    /// Shift of the markers along the series, so markers of overlaid series do not coincide.
    pub marker_phase: usize,
}

impl SeriesStyle {
    /// The i-th style of a family of series (runs, steps): colour, dash and marker all change.
    pub(crate) fn nth(i: usize) -> Self {
        const DASHES: [Dash; 4] = [Dash::Solid, Dash::Dashed, Dash::Short, Dash::Dotted];
        const MARKERS: [Marker; 5] = [
            Marker::Circle,
            Marker::Square,
            Marker::Triangle,
            Marker::Diamond,
            Marker::Cross,
        ];
        SeriesStyle {
            color: PALETTE[i % PALETTE.len()],
            dash: DASHES[i % DASHES.len()],
            marker: MARKERS[i % MARKERS.len()],
            width: 3,
            marker_every: 10,
            marker_phase: 3 * i,
        }
    }

    /// A plain solid line without markers.
    pub(crate) fn solid(color: RGBColor, width: u32) -> Self {
        SeriesStyle {
            color,
            dash: Dash::Solid,
            marker: Marker::None,
            width,
            marker_every: 1,
            marker_phase: 0,
        }
    }

    /// The stroke for lines of this series.
    pub(crate) fn stroke(&self) -> ShapeStyle {
        ShapeStyle {
            color: plotters::style::Color::to_rgba(&self.color),
            filled: false,
            stroke_width: self.width,
        }
    }
}

/// Fill for a shaded band of the given colour (light enough that lines on it stay visible).
pub(crate) fn band_fill(color: RGBColor, alpha: f64) -> ShapeStyle {
    ShapeStyle {
        color: plotters::style::Color::mix(&color, alpha),
        filled: true,
        stroke_width: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn luminance(c: RGBColor) -> f64 {
        0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64
    }

    #[test]
    fn series_stay_distinct_in_greyscale() {
        // The first four series (runs, steps) differ in dash pattern and marker both, so
        // greyscale alone never has to tell them apart.
        for i in 0..4 {
            for j in (i + 1)..4 {
                let (a, b) = (SeriesStyle::nth(i), SeriesStyle::nth(j));
                assert!(
                    a.dash != b.dash && a.marker != b.marker,
                    "series {i} and {j}"
                );
            }
        }
        // And neighbouring colours differ in lightness as well.
        for k in 0..4 {
            let d = (luminance(PALETTE[k]) - luminance(PALETTE[k + 1])).abs();
            assert!(
                d >= 10.0,
                "colours {k} and {} differ by {d:.0} in lightness",
                k + 1
            );
        }
    }
}
