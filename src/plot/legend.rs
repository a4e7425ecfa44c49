//! A legend strip drawn outside the panels, so it never hides data or gets clipped: entries
//! flow left to right and wrap onto further rows, each row centred.

use plotters::coord::Shift;
use plotters::element::{DashedPathElement, PathElement};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::axes::draw_marker;
use super::render::backend_err;
use super::style::{self, band_fill, Marker, SeriesStyle};
use super::PlotError;

/// What a legend entry shows beside its label.
#[derive(Clone, Debug)]
pub(crate) enum Glyph {
    /// A line sample with the series' dash pattern and marker.
    Line(SeriesStyle),
    /// A shaded box (a band) of a colour and opacity.
    Band(RGBColor, f64),
    /// A marker alone (a scatter).
    Marker(SeriesStyle),
}

/// One legend entry.
#[derive(Clone, Debug)]
pub(crate) struct Entry {
    pub label: String,
    pub glyph: Glyph,
}

impl Entry {
    pub(crate) fn line(label: impl Into<String>, style: SeriesStyle) -> Self {
        Entry {
            label: label.into(),
            glyph: Glyph::Line(style),
        }
    }
    pub(crate) fn band(label: impl Into<String>, color: RGBColor, alpha: f64) -> Self {
        Entry {
            label: label.into(),
            glyph: Glyph::Band(color, alpha),
        }
    }
    pub(crate) fn marker(label: impl Into<String>, style: SeriesStyle) -> Self {
        Entry {
            label: label.into(),
            glyph: Glyph::Marker(style),
        }
    }
}

const GLYPH_PX: i32 = 52;
const GAP_PX: i32 = 10;
const ENTRY_GAP_PX: i32 = 34;
const ROW_PX: i32 = 32;
const PAD_PX: i32 = 8;

fn label_width(label: &str) -> i32 {
    style::font(style::LEGEND_PX)
        .box_size(label)
        .map(|(w, _)| w as i32)
        // Measuring needs the registered font; a rough width keeps the layout usable otherwise.
        .unwrap_or((label.chars().count() as f64 * style::LEGEND_PX * 0.55) as i32)
}

fn entry_width(e: &Entry) -> i32 {
    GLYPH_PX + GAP_PX + label_width(&e.label)
}

/// Entries grouped into rows that fit `width_px`.
fn rows(entries: &[Entry], width_px: u32) -> Vec<Vec<&Entry>> {
    let avail = width_px as i32 - 2 * PAD_PX;
    let mut rows: Vec<Vec<&Entry>> = Vec::new();
    let mut used = 0;
    for e in entries {
        let w = entry_width(e);
        match rows.last_mut() {
            Some(row) if used + ENTRY_GAP_PX + w <= avail => {
                row.push(e);
                used += ENTRY_GAP_PX + w;
            }
            _ => {
                rows.push(vec![e]);
                used = w;
            }
        }
    }
    rows
}

/// Height in pixels a legend of these entries needs at this width.
pub(crate) fn height(entries: &[Entry], width_px: u32) -> u32 {
    if entries.is_empty() {
        return 0;
    }
    (rows(entries, width_px).len() as i32 * ROW_PX + 2 * PAD_PX) as u32
}

/// Draws the legend over the whole of `area`.
pub(crate) fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
) -> Result<(), PlotError> {
    let (w, _) = area.dim_in_pixel();
    let font = style::font(style::LEGEND_PX)
        .into_text_style(area)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (r, row) in rows(entries, w).iter().enumerate() {
        let row_w: i32 =
            row.iter().map(|e| entry_width(e)).sum::<i32>() + ENTRY_GAP_PX * (row.len() as i32 - 1);
        let mut x = (w as i32 - row_w).max(0) / 2;
        let y = PAD_PX + r as i32 * ROW_PX + ROW_PX / 2;
        for e in row {
            draw_glyph(area, &e.glyph, x, y)?;
            area.draw(&Text::new(
                e.label.clone(),
                (x + GLYPH_PX + GAP_PX, y),
                font.clone(),
            ))
            .map_err(backend_err)?;
            x += entry_width(e) + ENTRY_GAP_PX;
        }
    }
    Ok(())
}

fn draw_glyph<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    glyph: &Glyph,
    x: i32,
    y: i32,
) -> Result<(), PlotError> {
    let mid = (x + GLYPH_PX / 2, y);
    match glyph {
        Glyph::Line(s) => {
            let pts = vec![(x, y), (x + GLYPH_PX, y)];
            match s.dash.pattern() {
                None => area.draw(&PathElement::new(pts, s.stroke())),
                Some((on, off)) => area.draw(&DashedPathElement::new(pts, on, off, s.stroke())),
            }
            .map_err(backend_err)?;
            if s.marker != Marker::None {
                draw_marker(area, mid, s, 6)?;
            }
        }
        Glyph::Band(color, alpha) => {
            area.draw(&Rectangle::new(
                [(x, y - 9), (x + GLYPH_PX, y + 9)],
                band_fill(*color, *alpha),
            ))
            .map_err(backend_err)?;
        }
        Glyph::Marker(s) => draw_marker(area, mid, s, 6)?,
    }
    Ok(())
}
