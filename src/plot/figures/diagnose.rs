//! Diagnosis figures: the before/after overlay and the residual heat maps.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{frame, frame_height, grid_cols, quantity_label, TITLE_STRIP_PX};
use crate::plot::axes::{number_label, Axis, Panel, PanelLayout};
use crate::plot::data::{OverlayData, ResidualMap};
use crate::plot::legend::Entry;
use crate::plot::render::{backend_err, Figure};
use crate::plot::style::{self, Dash, Marker, SeriesStyle, GREY, PALETTE, RECORDING};
use crate::plot::PlotError;

/// Opacity of a prediction's band.
const BAND_ALPHA: f64 = 0.2;

const WIDTH: u32 = 1500;
const PANEL_H: u32 = 560;
const FLAG_COLOR: RGBColor = PALETTE[2];
const FLAG_ALPHA: f64 = 0.22;

fn recording_style() -> SeriesStyle {
    SeriesStyle {
        marker: Marker::Circle,
        ..SeriesStyle::solid(RECORDING, 1)
    }
}

fn before_style() -> SeriesStyle {
    SeriesStyle {
        dash: Dash::Dashed,
        marker: Marker::Square,
        marker_every: 12,
        ..SeriesStyle::solid(PALETTE[4], 3)
    }
}

fn after_style() -> SeriesStyle {
    SeriesStyle {
        marker: Marker::Triangle,
        marker_every: 12,
        marker_phase: 6,
        ..SeriesStyle::solid(PALETTE[1], 3)
    }
}

pub(crate) struct Overlay<'a> {
    data: &'a OverlayData,
    legend: Vec<Entry>,
}

impl<'a> Overlay<'a> {
    pub(crate) fn new(data: &'a OverlayData) -> Result<Self, PlotError> {
        data.validate()?;
        if data.observables.is_empty() {
            return Err(PlotError::invalid(
                &format!("overlay '{}'", data.title),
                "no observables; expected at least one",
            ));
        }
        let mut legend = vec![
            Entry::marker("recording", recording_style()),
            Entry::line(data.before_label.clone(), before_style()),
        ];
        if data.observables.iter().any(|o| o.before_band.is_some()) {
            legend.push(Entry::band(
                format!("{}, {}", data.before_label, data.band_label),
                PALETTE[4],
                BAND_ALPHA,
            ));
        }
        if data.observables.iter().any(|o| o.after.is_some()) {
            legend.push(Entry::line(data.after_label.clone(), after_style()));
        }
        if !data.flagged_ranges_pct.is_empty() {
            legend.push(Entry::band(
                "flagged by the diagnosis",
                FLAG_COLOR,
                FLAG_ALPHA,
            ));
        }
        Ok(Overlay { data, legend })
    }
}

impl Figure for Overlay<'_> {
    fn name(&self) -> String {
        format!("diagnosis overlay '{}'", self.data.title)
    }

    fn size(&self) -> (u32, u32) {
        let n = self.data.observables.len();
        let rows = n.div_ceil(grid_cols(n).min(2)) as u32;
        (WIDTH, frame_height(WIDTH, &self.legend, rows, PANEL_H))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let d = self.data;
        let n = d.observables.len();
        let areas = frame(root, &d.title, &self.legend, n, grid_cols(n).min(2))?;
        let eps = &d.axial_strain_pct;
        for (obs, area) in d.observables.iter().zip(&areas) {
            let x = Axis::fit("axial strain εa [%]", eps, false, None).including(0.0);
            let after: &[f64] = obs.after.as_deref().unwrap_or(&[]);
            let (lo, hi): (&[f64], &[f64]) = match &obs.before_band {
                Some((l, h)) => (l, h),
                None => (&[], &[]),
            };
            let values = obs
                .recorded
                .iter()
                .chain(&obs.before)
                .chain(after)
                .chain(lo)
                .chain(hi);
            let y = Axis::fit(quantity_label(&obs.name, &obs.unit), values, false, None);
            let mut panel = Panel::new(area, Some(&obs.name), x, y, PanelLayout::default())?;
            for &(a, b) in &d.flagged_ranges_pct {
                panel.vspan(a, b, FLAG_COLOR, FLAG_ALPHA)?;
            }
            if obs.before_band.is_some() {
                panel.band(eps, lo, hi, PALETTE[4], BAND_ALPHA)?;
            }
            panel.line(eps, &obs.before, &before_style())?;
            if let Some(a) = &obs.after {
                panel.line(eps, a, &after_style())?;
            }
            panel.points(eps, &obs.recorded, &recording_style(), 3)?;
        }
        Ok(())
    }
}

const MAP_TITLE_PX: i32 = 40;
const ROW_PX: i32 = 78;
const COLUMN_LABEL_PX: i32 = 64;
const COLORBAR_W: u32 = 230;

pub(crate) struct Heatmaps<'a> {
    maps: &'a [ResidualMap],
    /// Half-range of the shared, symmetric colour scale [noise std].
    limit: f64,
}

impl<'a> Heatmaps<'a> {
    pub(crate) fn new(maps: &'a [ResidualMap]) -> Result<Self, PlotError> {
        if maps.is_empty() {
            return Err(PlotError::invalid(
                "residual maps",
                "no map given; expected at least one",
            ));
        }
        for m in maps {
            m.validate()?;
            if m.observables.is_empty() || m.regimes.is_empty() {
                return Err(PlotError::invalid(
                    &format!("residual map '{}'", m.title),
                    "no observables or no regimes; expected at least one of each",
                ));
            }
        }
        // At least +/- 3 noise std so that small biases look pale, as they should.
        let max_abs = maps
            .iter()
            .flat_map(|m| m.bias_sigma.iter().flatten())
            .filter(|v| v.is_finite())
            .fold(0.0f64, |a, v| a.max(v.abs()));
        Ok(Heatmaps {
            maps,
            limit: max_abs.max(3.0).ceil(),
        })
    }

    fn label_width(&self) -> i32 {
        self.maps
            .iter()
            .flat_map(|m| m.observables.iter())
            .map(|o| text_width(o, style::AXIS_LABEL_PX))
            .max()
            .unwrap_or(0)
            + 24
    }
}

fn text_width(s: &str, px: f64) -> i32 {
    style::font(px)
        .box_size(s)
        .map(|(w, _)| w as i32)
        .unwrap_or((s.chars().count() as f64 * px * 0.55) as i32)
}

/// Diverging blue (simulation below recording) - white - red (above), by value / limit.
fn diverging(t: f64) -> RGBColor {
    let t = t.clamp(-1.0, 1.0);
    let white = (247.0, 247.0, 247.0);
    let end = if t < 0.0 {
        (33.0, 102.0, 172.0)
    } else {
        (178.0, 24.0, 43.0)
    };
    let a = t.abs();
    let mix = |w: f64, e: f64| (w + (e - w) * a).round() as u8;
    RGBColor(
        mix(white.0, end.0),
        mix(white.1, end.1),
        mix(white.2, end.2),
    )
}

/// Splits a label into at most two lines that fit `width` px.
fn wrap2(label: &str, width: i32, px: f64) -> Vec<String> {
    if text_width(label, px) <= width {
        return vec![label.to_string()];
    }
    let words: Vec<&str> = label.split_whitespace().collect();
    for cut in (1..words.len()).rev() {
        let first = words[..cut].join(" ");
        if text_width(&first, px) <= width {
            return vec![first, words[cut..].join(" ")];
        }
    }
    vec![label.to_string()]
}

impl Figure for Heatmaps<'_> {
    fn name(&self) -> String {
        "residual maps".into()
    }

    fn size(&self) -> (u32, u32) {
        // The colour bar spans at least two rows and its caption needs four lines below it.
        let rows = self
            .maps
            .iter()
            .map(|m| m.observables.len())
            .max()
            .unwrap_or(1) as i32;
        let h = TITLE_STRIP_PX as i32 + MAP_TITLE_PX + rows.max(2) * ROW_PX + COLUMN_LABEL_PX + 40;
        let w = (self.maps.len() as u32 * 700 + COLORBAR_W).clamp(900, 2400);
        (w, h as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let (w, _) = root.dim_in_pixel();
        let no_legend: [Entry; 0] = [];
        let frame_areas = frame(
            root,
            "Signed bias (simulation − recording) per observable and loading regime",
            &no_legend,
            1,
            1,
        )?;
        let Some(body) = frame_areas.first() else {
            return Ok(());
        };
        let (maps_area, bar_area) = body.split_horizontally(w.saturating_sub(COLORBAR_W));
        let cols = maps_area.split_evenly((1, self.maps.len()));
        for (m, area) in self.maps.iter().zip(&cols) {
            self.draw_map(area, m)?;
        }
        let rows = self
            .maps
            .iter()
            .map(|m| m.observables.len())
            .max()
            .unwrap_or(1);
        self.draw_colorbar(&bar_area, rows as i32)
    }
}

impl Heatmaps<'_> {
    fn draw_map<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        m: &ResidualMap,
    ) -> Result<(), PlotError> {
        let (w, _) = area.dim_in_pixel();
        let left = self.label_width();
        let cell_w = ((w as i32 - left - 16) / m.regimes.len() as i32).max(20);
        let top = MAP_TITLE_PX;
        let title_font = style::font(style::PANEL_TITLE_PX)
            .into_text_style(area)
            .pos(Pos::new(HPos::Center, VPos::Center));
        let grid_w = cell_w * m.regimes.len() as i32;
        area.draw(&Text::new(
            m.title.clone(),
            (left + grid_w / 2, top / 2),
            title_font,
        ))
        .map_err(backend_err)?;
        let row_font = style::font(style::AXIS_LABEL_PX)
            .into_text_style(area)
            .pos(Pos::new(HPos::Right, VPos::Center));
        for (r, obs) in m.observables.iter().enumerate() {
            let y0 = top + r as i32 * ROW_PX;
            area.draw(&Text::new(
                obs.clone(),
                (left - 12, y0 + ROW_PX / 2),
                row_font.clone(),
            ))
            .map_err(backend_err)?;
            for (c, v) in m.bias_sigma[r].iter().enumerate() {
                let x0 = left + c as i32 * cell_w;
                let (fill, text, dark) = if v.is_finite() {
                    let t = v / self.limit;
                    (diverging(t), format!("{v:+.1}"), t.abs() > 0.6)
                } else {
                    (RGBColor(230, 230, 230), "no data".to_string(), false)
                };
                area.draw(&Rectangle::new(
                    [(x0, y0), (x0 + cell_w, y0 + ROW_PX)],
                    fill.filled(),
                ))
                .map_err(backend_err)?;
                area.draw(&Rectangle::new(
                    [(x0, y0), (x0 + cell_w, y0 + ROW_PX)],
                    WHITE.stroke_width(2),
                ))
                .map_err(backend_err)?;
                let flagged = m.flagged.get(r).and_then(|row| row.get(c)).copied() == Some(true);
                if flagged {
                    area.draw(&Rectangle::new(
                        [(x0 + 3, y0 + 3), (x0 + cell_w - 3, y0 + ROW_PX - 3)],
                        BLACK.stroke_width(4),
                    ))
                    .map_err(backend_err)?;
                }
                let color = if dark { WHITE } else { BLACK };
                let label = if flagged { format!("{text} !") } else { text };
                let font = style::font(if v.is_finite() { 24.0 } else { 17.0 })
                    .into_text_style(area)
                    .color(&color)
                    .pos(Pos::new(HPos::Center, VPos::Center));
                area.draw(&Text::new(label, (x0 + cell_w / 2, y0 + ROW_PX / 2), font))
                    .map_err(backend_err)?;
            }
        }
        let y_labels = top + m.observables.len() as i32 * ROW_PX + 8;
        let col_font = style::font(style::TICK_PX)
            .into_text_style(area)
            .pos(Pos::new(HPos::Center, VPos::Top));
        for (c, regime) in m.regimes.iter().enumerate() {
            let xc = left + c as i32 * cell_w + cell_w / 2;
            for (k, line) in wrap2(regime, cell_w - 6, style::TICK_PX)
                .into_iter()
                .enumerate()
            {
                area.draw(&Text::new(
                    line,
                    (xc, y_labels + k as i32 * 22),
                    col_font.clone(),
                ))
                .map_err(backend_err)?;
            }
        }
        Ok(())
    }

    fn draw_colorbar<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        rows: i32,
    ) -> Result<(), PlotError> {
        let (x0, x1) = (24, 54);
        let (y0, y1) = (MAP_TITLE_PX, MAP_TITLE_PX + rows.max(2) * ROW_PX);
        let n = 60;
        for k in 0..n {
            // Top = +limit, bottom = -limit.
            let t = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
            let ya = y0 + (y1 - y0) * k / n;
            let yb = y0 + (y1 - y0) * (k + 1) / n;
            area.draw(&Rectangle::new([(x0, ya), (x1, yb)], diverging(t).filled()))
                .map_err(backend_err)?;
        }
        area.draw(&Rectangle::new([(x0, y0), (x1, y1)], GREY.stroke_width(1)))
            .map_err(backend_err)?;
        let font = style::font(style::TICK_PX)
            .into_text_style(area)
            .pos(Pos::new(HPos::Left, VPos::Center));
        for (v, y) in [(self.limit, y0), (0.0, (y0 + y1) / 2), (-self.limit, y1)] {
            let text = if v == 0.0 {
                "0".to_string()
            } else {
                format!(
                    "{}{}",
                    if v > 0.0 { "+" } else { "-" },
                    number_label(v.abs(), self.limit)
                )
            };
            area.draw(&Text::new(text, (x1 + 8, y), font.clone()))
                .map_err(backend_err)?;
        }
        let caption = style::font(style::TICK_PX)
            .into_text_style(area)
            .pos(Pos::new(HPos::Left, VPos::Top));
        let lines = [
            "bias [noise std]",
            "red: simulation high",
            "blue: simulation low",
            "box and !: flagged",
        ];
        for (k, line) in lines.iter().enumerate() {
            let pos = (6, y1 + 10 + 21 * k as i32);
            area.draw(&Text::new(line.to_string(), pos, caption.clone()))
                .map_err(backend_err)?;
        }
        Ok(())
    }
}
