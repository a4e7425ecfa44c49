//! One panel being drawn: frame, grid, ticks and labels, then lines, markers and bands.

use plotters::coord::Shift;
use plotters::element::{Circle, Cross, DashedPathElement, EmptyElement, PathElement, Polygon};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::clip::clip_polyline;
use super::{decade_ticks, Axis, Chart, PanelLayout};
use crate::plot::render::backend_err;
use crate::plot::style::{self, band_fill, Marker, SeriesStyle, GRID};
use crate::plot::PlotError;

/// A panel being drawn: the chart plus its two axes.
pub(crate) struct Panel<'a, DB: DrawingBackend> {
    pub chart: Chart<'a, DB>,
    pub x: Axis,
    pub y: Axis,
}

impl<'a, DB: DrawingBackend> Panel<'a, DB> {
    /// Builds the panel, draws its frame, grid, ticks and axis labels.
    pub(crate) fn new(
        area: &'a DrawingArea<DB, Shift>,
        title: Option<&str>,
        x: Axis,
        y: Axis,
        layout: PanelLayout,
    ) -> Result<Self, PlotError> {
        let mut builder = ChartBuilder::on(area);
        // Extra room on the right: the last x tick label is centred on the frame's edge.
        builder
            .margin(layout.margin_px)
            .margin_right(layout.margin_px + 22)
            .x_label_area_size(layout.x_label_px)
            .y_label_area_size(layout.y_label_px);
        if let Some(t) = title {
            // A blank title still reserves the caption's height, which keeps a grid aligned.
            builder.caption(
                if t.is_empty() { " " } else { t },
                style::font(style::PANEL_TITLE_PX),
            );
        }
        let mut chart = builder
            .build_cartesian_2d(x.lo..x.hi, y.lo..y.hi)
            .map_err(backend_err)?;
        let fx = |v: &f64| x.tick_label(*v);
        let fy = |v: &f64| {
            if layout.y_tick_labels {
                y.tick_label(*v)
            } else {
                String::new()
            }
        };
        let mut mesh = chart.configure_mesh();
        mesh.x_labels(decade_ticks(&x, layout.x_ticks))
            .y_labels(decade_ticks(&y, layout.y_ticks))
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .label_style(style::font(style::TICK_PX))
            .axis_desc_style(style::font(style::AXIS_LABEL_PX))
            .bold_line_style(GRID)
            .light_line_style(TRANSPARENT)
            .axis_style(BLACK);
        if layout.x_label_px > 0 && layout.x_desc {
            mesh.x_desc(x.label.as_str());
        }
        if layout.y_label_px > 0 && layout.y_desc {
            mesh.y_desc(y.label.as_str());
        }
        mesh.draw().map_err(backend_err)?;
        Ok(Panel { chart, x, y })
    }

    /// Data points mapped to plotting coordinates, split where a point is invalid.
    fn runs(&self, xs: &[f64], ys: &[f64]) -> Vec<Vec<(f64, f64)>> {
        let mut runs = Vec::new();
        let mut current = Vec::new();
        for (&xv, &yv) in xs.iter().zip(ys) {
            match (self.x.coord(xv), self.y.coord(yv)) {
                (Some(px), Some(py)) => current.push((px, py)),
                _ => {
                    if !current.is_empty() {
                        runs.push(std::mem::take(&mut current));
                    }
                }
            }
        }
        if !current.is_empty() {
            runs.push(current);
        }
        runs
    }

    /// Draws a line (with its dash pattern and markers) through the valid points.
    pub(crate) fn line(
        &mut self,
        xs: &[f64],
        ys: &[f64],
        style: &SeriesStyle,
    ) -> Result<(), PlotError> {
        let runs = self.runs(xs, ys);
        for run in &runs {
            for piece in clip_polyline(run, &self.x, &self.y) {
                if piece.len() == 1 {
                    continue;
                }
                match style.dash.pattern() {
                    None => self
                        .chart
                        .draw_series(std::iter::once(PathElement::new(piece, style.stroke())))
                        .map(|_| ())
                        .map_err(backend_err)?,
                    Some((on, off)) => self
                        .chart
                        .draw_series(std::iter::once(DashedPathElement::new(
                            piece,
                            on,
                            off,
                            style.stroke(),
                        )))
                        .map(|_| ())
                        .map_err(backend_err)?,
                }
            }
        }
        if style.marker != Marker::None {
            let every = style.marker_every.max(1);
            let pts: Vec<(f64, f64)> = runs
                .iter()
                .flatten()
                .enumerate()
                .filter(|(i, _)| (i + style.marker_phase) % every == 0)
                .map(|(_, &p)| p)
                .collect();
            self.markers_at(&pts, style, 6)?;
        }
        Ok(())
    }

    /// Draws markers only (scatter), `size_px` their radius.
    pub(crate) fn points(
        &mut self,
        xs: &[f64],
        ys: &[f64],
        style: &SeriesStyle,
        size_px: u32,
    ) -> Result<(), PlotError> {
        let pts: Vec<(f64, f64)> = self.runs(xs, ys).into_iter().flatten().collect();
        self.markers_at(&pts, style, size_px)
    }

    fn markers_at(
        &mut self,
        pts: &[(f64, f64)],
        style: &SeriesStyle,
        size_px: u32,
    ) -> Result<(), PlotError> {
        let inside: Vec<(f64, f64)> = pts
            .iter()
            .copied()
            .filter(|&(px, py)| self.x.contains(px) && self.y.contains(py))
            .collect();
        let area = self.chart.plotting_area();
        for p in inside {
            draw_marker(area, p, style, size_px)?;
        }
        Ok(())
    }

    /// Shades the region between `low` and `high` (clamped to the axes), split at gaps.
    pub(crate) fn band(
        &mut self,
        xs: &[f64],
        low: &[f64],
        high: &[f64],
        color: RGBColor,
        alpha: f64,
    ) -> Result<(), PlotError> {
        let mut segment: Vec<(f64, f64, f64)> = Vec::new();
        let mut segments = Vec::new();
        for ((&xv, &l), &h) in xs.iter().zip(low).zip(high) {
            // A lower edge at or below zero on a log axis is clipped to the axis bottom.
            let lo = if self.y.log10 && l.is_finite() && l <= 0.0 {
                Some(self.y.lo)
            } else {
                self.y.coord(l)
            };
            match (self.x.coord(xv), lo, self.y.coord(h)) {
                (Some(px), Some(pl), Some(ph)) => segment.push((px, pl, ph)),
                _ => {
                    if !segment.is_empty() {
                        segments.push(std::mem::take(&mut segment));
                    }
                }
            }
        }
        if !segment.is_empty() {
            segments.push(segment);
        }
        for seg in segments {
            if seg.len() < 2 {
                continue;
            }
            let mut poly: Vec<(f64, f64)> = seg
                .iter()
                .map(|&(px, _, ph)| (self.x.clamp(px), self.y.clamp(ph)))
                .collect();
            poly.extend(
                seg.iter()
                    .rev()
                    .map(|&(px, pl, _)| (self.x.clamp(px), self.y.clamp(pl))),
            );
            self.chart
                .draw_series(std::iter::once(Polygon::new(poly, band_fill(color, alpha))))
                .map_err(backend_err)?;
        }
        Ok(())
    }

    /// Shades a vertical strip between two x values (data units) over the full height.
    pub(crate) fn vspan(
        &mut self,
        x0: f64,
        x1: f64,
        color: RGBColor,
        alpha: f64,
    ) -> Result<(), PlotError> {
        if let (Some(a), Some(b)) = (self.x.coord(x0), self.x.coord(x1)) {
            let (a, b) = (self.x.clamp(a.min(b)), self.x.clamp(a.max(b)));
            self.chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(a, self.y.lo), (b, self.y.hi)],
                    band_fill(color, alpha),
                )))
                .map_err(backend_err)?;
        }
        Ok(())
    }

    /// A horizontal reference line at data value `y`.
    pub(crate) fn hline(&mut self, y: f64, style: &SeriesStyle) -> Result<(), PlotError> {
        let lo = self.x_data(self.x.lo);
        let hi = self.x_data(self.x.hi);
        self.line(&[lo, hi], &[y, y], style)
    }

    /// A vertical reference line at data value `x`, with `label` beside its top (e.g.
    /// where a later test of a joint calibration starts).
    pub(crate) fn vline(
        &mut self,
        x: f64,
        label: &str,
        style: &SeriesStyle,
    ) -> Result<(), PlotError> {
        let (lo, hi) = (self.y_data(self.y.lo), self.y_data(self.y.hi));
        self.line(&[x, x], &[lo, hi], style)?;
        if let Some(px) = self.x.coord(x) {
            let font = style::font(style::TICK_PX)
                .into_text_style(self.chart.plotting_area())
                .pos(Pos::new(HPos::Left, VPos::Top));
            self.chart
                .draw_series(std::iter::once(Text::new(
                    format!(" {label}"),
                    (px, self.y.hi),
                    font,
                )))
                .map_err(backend_err)?;
        }
        Ok(())
    }

    fn y_data(&self, p: f64) -> f64 {
        if self.y.log10 {
            10f64.powf(p)
        } else {
            p
        }
    }

    fn x_data(&self, p: f64) -> f64 {
        if self.x.log10 {
            10f64.powf(p)
        } else {
            p
        }
    }
}

/// Draws one marker of `style` centred at `p`, `size_px` its radius.
pub(crate) fn draw_marker<DB: DrawingBackend, CT: CoordTranslate>(
    area: &DrawingArea<DB, CT>,
    p: CT::From,
    style: &SeriesStyle,
    size_px: u32,
) -> Result<(), PlotError>
where
    CT::From: Clone + 'static,
{
    let stroke = ShapeStyle {
        color: style.color.to_rgba(),
        filled: false,
        stroke_width: 2,
    };
    let fill = stroke.filled();
    let s = size_px as i32;
    let r = match style.marker {
        Marker::None => Ok(()),
        Marker::Circle => area.draw(&Circle::new(p, size_px, fill)),
        Marker::Square => area.draw(
            &(EmptyElement::at(p) + Rectangle::new([(-s + 1, -s + 1), (s - 1, s - 1)], fill)),
        ),
        Marker::Triangle => area.draw(
            &(EmptyElement::at(p) + Polygon::new(vec![(0, -s - 1), (-s, s - 1), (s, s - 1)], fill)),
        ),
        Marker::Diamond => area.draw(
            &(EmptyElement::at(p)
                + Polygon::new(
                    vec![(0, -s - 1), (s + 1, 0), (0, s + 1), (-s - 1, 0)],
                    stroke,
                )),
        ),
        Marker::Cross => area.draw(&Cross::new(p, size_px, stroke)),
    };
    r.map_err(backend_err)
}

/// Draws a framed, empty panel with a message (no data yet, or why nothing can be shown).
pub(crate) fn empty_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    message: &str,
) -> Result<(), PlotError> {
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    area.draw(&Rectangle::new(
        [(20, 40), (w - 20, h - 20)],
        ShapeStyle {
            color: style::GREY.to_rgba(),
            filled: false,
            stroke_width: 1,
        },
    ))
    .map_err(backend_err)?;
    let title_font = style::font(style::PANEL_TITLE_PX).into_text_style(area);
    area.draw(&Text::new(
        title.to_string(),
        (w / 2, 10),
        title_font.pos(Pos::new(HPos::Center, VPos::Top)),
    ))
    .map_err(backend_err)?;
    let msg_font = style::font(style::LEGEND_PX)
        .into_text_style(area)
        .color(&style::GREY)
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new(message.to_string(), (w / 2, h / 2), msg_font))
        .map_err(backend_err)
}
