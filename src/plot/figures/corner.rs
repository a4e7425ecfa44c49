//! Figure 2 (pair plot): the final posterior. Diagonal: marginal density; below: every particle
//! (grey) and the weighted ones (area grows with weight), the best one crossed; above: the
//! weighted correlation coefficient.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{frame, frame_height};
use crate::plot::axes::{empty_panel, Axis, Panel, PanelLayout};
use crate::plot::data::{PosteriorSnapshot, RunData};
use crate::plot::legend::Entry;
use crate::plot::render::{backend_err, Figure};
use crate::plot::stats::{
    effective_sample_size, normalised_weights, top_k, weighted_correlation, weighted_kde,
};
use crate::plot::style::{self, Dash, Marker, SeriesStyle, GREY, PALETTE};
use crate::plot::PlotError;

const CELL_PX: u32 = 300;
const GRID_POINTS: usize = 201;
/// Below this effective sample size a correlation coefficient is flagged as not meaningful.
const MIN_ESS_FOR_CORRELATION: f64 = 5.0;
/// Particles lighter than this fraction of the heaviest are drawn as prior-sample dots only.
const VISIBLE_WEIGHT_FRACTION: f64 = 1e-3;

fn prior_style() -> SeriesStyle {
    SeriesStyle {
        marker: Marker::Circle,
        ..SeriesStyle::solid(GREY, 1)
    }
}

fn weighted_style() -> SeriesStyle {
    SeriesStyle {
        marker: Marker::Circle,
        ..SeriesStyle::solid(PALETTE[1], 1)
    }
}

/// The best particle: a cross in the scatter panels, a dashed line on the diagonal (the legend
/// shows both).
fn best_style() -> SeriesStyle {
    SeriesStyle {
        marker: Marker::Cross,
        dash: Dash::Dashed,
        ..SeriesStyle::solid(PALETTE[4], 2)
    }
}

pub(crate) struct Corner<'a> {
    run: &'a RunData,
    snapshot: Option<&'a PosteriorSnapshot>,
    /// Normalised weights of the snapshot.
    weights: Vec<f64>,
    best: Option<usize>,
    axes: Vec<Axis>,
    legend: Vec<Entry>,
}

impl<'a> Corner<'a> {
    pub(crate) fn new(run: &'a RunData) -> Result<Self, PlotError> {
        run.validate()?;
        let snapshot = run.snapshots.iter().max_by_key(|s| s.step);
        let fig = format!("figure 2 (pair plot, {})", run.name);
        let weights = match snapshot {
            Some(s) => normalised_weights(&s.weights)
                .map_err(|e| PlotError::invalid(&fig, format!("step {}: {e}", s.step)))?,
            None => Vec::new(),
        };
        let best = top_k(&weights, 1).first().copied();
        let axes = run
            .params
            .iter()
            .enumerate()
            .map(|(j, p)| {
                let values: Vec<f64> = snapshot
                    .map(|s| s.values.iter().map(|r| r[j]).collect())
                    .unwrap_or_default();
                Axis::fit(p.label(), &values, p.log_axis, p.bounds)
            })
            .collect();
        let mut legend = Vec::new();
        if run.params.len() > 1 {
            legend.push(Entry::marker("particle (prior sample)", prior_style()));
            legend.push(Entry::marker(
                "weighted particle (area ∝ weight)",
                weighted_style(),
            ));
        }
        legend.push(Entry::line("best particle", best_style()));
        legend.push(Entry::line(
            "marginal density",
            SeriesStyle::solid(PALETTE[1], 3),
        ));
        Ok(Corner {
            run,
            snapshot,
            weights,
            best,
            axes,
            legend,
        })
    }

    fn column(&self, j: usize) -> Vec<f64> {
        self.snapshot
            .map(|s| s.values.iter().map(|r| r[j]).collect())
            .unwrap_or_default()
    }
}

impl Figure for Corner<'_> {
    fn name(&self) -> String {
        format!("figure 2 (pair plot, {})", self.run.name)
    }

    fn size(&self) -> (u32, u32) {
        let n = self.run.params.len() as u32;
        let w = (n * CELL_PX).max(900);
        (w, frame_height(w, &self.legend, n, CELL_PX))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let n = self.run.params.len();
        let title = match self.snapshot {
            Some(s) => format!("Posterior at step {}, {}", s.step, self.run.name),
            None => format!("Posterior, {}", self.run.name),
        };
        let cells = frame(root, &title, &self.legend, n * n, n)?;
        let Some(snapshot) = self.snapshot else {
            if let Some(first) = cells.first() {
                empty_panel(first, "posterior", "no posterior snapshot stored yet")?;
            }
            return Ok(());
        };
        for (k, cell) in cells.iter().enumerate() {
            let (row, col) = (k / n, k % n);
            let layout = PanelLayout {
                x_label_px: 58,
                y_label_px: 78,
                x_ticks: 3,
                y_ticks: 4,
                margin_px: 8,
                x_desc: row == n - 1,
                y_desc: col == 0 && row > 0,
                y_tick_labels: row != col,
            };
            if row == col {
                self.diagonal(cell, col, layout)?;
            } else if col < row {
                self.scatter(cell, col, row, snapshot, layout)?;
            } else {
                self.correlation(cell, col, row)?;
            }
        }
        Ok(())
    }
}

impl Corner<'_> {
    fn diagonal<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        j: usize,
        layout: PanelLayout,
    ) -> Result<(), PlotError> {
        let axis = self.axes[j].clone();
        let param = &self.run.params[j];
        let coords: Vec<f64> = self
            .column(j)
            .into_iter()
            .map(|v| axis.coord(v).unwrap_or(f64::NAN))
            .collect();
        let grid: Vec<f64> = (0..GRID_POINTS)
            .map(|k| axis.lo + (axis.hi - axis.lo) * k as f64 / (GRID_POINTS - 1) as f64)
            .collect();
        let density = weighted_kde(&coords, &self.weights, &grid, 0.012 * (axis.hi - axis.lo))?;
        let peak = density.iter().cloned().fold(0.0, f64::max);
        let y = Axis::fixed("density", 0.0, peak * 1.15);
        let x_data: Vec<f64> = grid
            .iter()
            .map(|&g| if param.log_axis { 10f64.powf(g) } else { g })
            .collect();
        let mut panel = Panel::new(area, Some(&param.name), axis, y, layout)?;
        panel.line(&x_data, &density, &SeriesStyle::solid(PALETTE[1], 3))?;
        if let Some(b) = self.best {
            let v = self.column(j)[b];
            let s = SeriesStyle {
                marker: Marker::None,
                ..best_style()
            };
            panel.line(&[v, v], &[0.0, peak * 1.15], &s)?;
        }
        Ok(())
    }

    fn scatter<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        jx: usize,
        jy: usize,
        snapshot: &PosteriorSnapshot,
        layout: PanelLayout,
    ) -> Result<(), PlotError> {
        let xs = self.column(jx);
        let ys = self.column(jy);
        let (x, y) = (self.axes[jx].clone(), self.axes[jy].clone());
        let mut panel = Panel::new(area, Some(""), x, y, layout)?;
        panel.points(&xs, &ys, &prior_style(), 1)?;
        let w_max = self.weights.iter().cloned().fold(0.0, f64::max);
        // Lightest first so the heaviest particles end on top.
        let mut order: Vec<usize> = (0..snapshot.values.len())
            .filter(|&i| self.weights[i] > VISIBLE_WEIGHT_FRACTION * w_max)
            .collect();
        order.sort_by(|&a, &b| self.weights[a].total_cmp(&self.weights[b]).then(a.cmp(&b)));
        for i in order {
            let r = 2.0 + 8.0 * (self.weights[i] / w_max).sqrt();
            panel.points(&[xs[i]], &[ys[i]], &weighted_style(), r.round() as u32)?;
        }
        if let Some(b) = self.best {
            panel.points(&[xs[b]], &[ys[b]], &best_style(), 9)?;
        }
        Ok(())
    }

    fn correlation<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        jx: usize,
        jy: usize,
    ) -> Result<(), PlotError> {
        // With (nearly) one particle left any two parameters look perfectly correlated; say so.
        let ess = effective_sample_size(&self.weights);
        let lines = match weighted_correlation(&self.column(jx), &self.column(jy), &self.weights) {
            Some(r) if ess >= MIN_ESS_FOR_CORRELATION => vec![format!("ρ = {r:+.2}")],
            Some(r) => vec![
                format!("ρ = {r:+.2}"),
                format!("(ESS {ess:.1}: too few"),
                "particles to judge)".to_string(),
            ],
            None => vec!["ρ undefined".to_string()],
        };
        let (w, h) = area.dim_in_pixel();
        let (cx, cy) = (w as i32 / 2 + 20, h as i32 / 2 - 20);
        for (k, line) in lines.into_iter().enumerate() {
            let (size, dy) = if k == 0 {
                (26.0, 0)
            } else {
                (16.0, 12 + 20 * k as i32)
            };
            let font = style::font(size)
                .into_text_style(area)
                .color(if k == 0 { &BLACK } else { &GREY })
                .pos(Pos::new(HPos::Center, VPos::Center));
            area.draw(&Text::new(line, (cx, cy + dy), font))
                .map_err(backend_err)?;
        }
        Ok(())
    }
}
