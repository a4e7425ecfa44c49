//! Figure 2 (densities): weighted posterior density of each parameter at chosen steps.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{density_label, frame, frame_height, grid_cols};
use crate::plot::axes::{empty_panel, Axis, Panel, PanelLayout};
use crate::plot::data::{PosteriorSnapshot, RunData};
use crate::plot::legend::Entry;
use crate::plot::render::Figure;
use crate::plot::stats::weighted_kde;
use crate::plot::style::{Marker, SeriesStyle};
use crate::plot::PlotError;

const WIDTH: u32 = 1500;
const PANEL_H: u32 = 430;
const GRID_POINTS: usize = 241;
/// Kernel width floor as a fraction of the axis span (see `weighted_kde`).
const MIN_BANDWIDTH_FRACTION: f64 = 0.012;

/// One parameter's curves: x (data units) and the density at each chosen step.
struct ParamCurves {
    axis: Axis,
    grid_data: Vec<f64>,
    curves: Vec<Vec<f64>>,
}

pub(crate) struct Densities<'a> {
    run: &'a RunData,
    snapshots: Vec<&'a PosteriorSnapshot>,
    missing: Vec<u32>,
    panels: Vec<ParamCurves>,
    legend: Vec<Entry>,
}

impl<'a> Densities<'a> {
    pub(crate) fn new(run: &'a RunData, steps: &[u32]) -> Result<Self, PlotError> {
        run.validate()?;
        let fig = format!("figure 2 (posterior densities, {})", run.name);
        if steps.is_empty() {
            return Err(PlotError::invalid(
                &fig,
                "no steps asked for; expected at least one",
            ));
        }
        let mut snapshots = Vec::new();
        let mut missing = Vec::new();
        for &s in steps {
            match run.snapshot(s) {
                Some(snap) => snapshots.push(snap),
                None => missing.push(s),
            }
        }
        let legend = snapshots
            .iter()
            .enumerate()
            .map(|(i, snap)| Entry::line(step_label(run, snap.step), style(i)))
            .collect();
        let mut panels = Vec::new();
        for (j, p) in run.params.iter().enumerate() {
            let column = |snap: &PosteriorSnapshot| -> Vec<f64> {
                snap.values.iter().map(|row| row[j]).collect()
            };
            let all: Vec<f64> = snapshots.iter().flat_map(|s| column(s)).collect();
            let axis = Axis::fit(p.label(), &all, p.log_axis, p.bounds);
            let grid: Vec<f64> = (0..GRID_POINTS)
                .map(|k| axis.lo + (axis.hi - axis.lo) * k as f64 / (GRID_POINTS - 1) as f64)
                .collect();
            let min_bw = MIN_BANDWIDTH_FRACTION * (axis.hi - axis.lo);
            let mut curves = Vec::new();
            for snap in &snapshots {
                let coords: Vec<f64> = column(snap)
                    .into_iter()
                    .map(|v| axis.coord(v).unwrap_or(f64::NAN))
                    .collect();
                let density = weighted_kde(&coords, &snap.weights, &grid, min_bw).map_err(|e| {
                    PlotError::invalid(&fig, format!("step {}, {}: {e}", snap.step, p.name))
                })?;
                curves.push(density);
            }
            let grid_data = grid
                .iter()
                .map(|&g| if p.log_axis { 10f64.powf(g) } else { g })
                .collect();
            panels.push(ParamCurves {
                axis,
                grid_data,
                curves,
            });
        }
        Ok(Densities {
            run,
            snapshots,
            missing,
            panels,
            legend,
        })
    }
}

fn style(i: usize) -> SeriesStyle {
    SeriesStyle::nth(i)
}

/// Every 9th grid point (shifted per curve) where the density exceeds 15 % of its peak, and
/// the peak itself.
fn marker_points(x: &[f64], d: &[f64], curve: usize) -> (Vec<f64>, Vec<f64>) {
    let peak_at = (0..d.len()).max_by(|&a, &b| d[a].total_cmp(&d[b]));
    let Some(peak_at) = peak_at else {
        return (Vec::new(), Vec::new());
    };
    let level = 0.15 * d[peak_at];
    let mut keep: Vec<usize> = (0..d.len())
        .filter(|&k| d[k] > level && (k + 2 * curve) % 9 == 0 && k.abs_diff(peak_at) > 4)
        .collect();
    keep.push(peak_at);
    keep.sort_unstable();
    (
        keep.iter().map(|&k| x[k]).collect(),
        keep.iter().map(|&k| d[k]).collect(),
    )
}

/// "step 40 (εa = 3.4 %)" when the step's strain is known.
fn step_label(run: &RunData, step: u32) -> String {
    match run.steps.iter().find(|s| s.step == step) {
        Some(s) if s.axial_strain_pct.is_finite() => {
            format!("step {step} (εa = {:.2} %)", s.axial_strain_pct)
        }
        _ => format!("step {step}"),
    }
}

impl Figure for Densities<'_> {
    fn name(&self) -> String {
        format!("figure 2 (posterior densities, {})", self.run.name)
    }

    fn size(&self) -> (u32, u32) {
        let n = self.run.params.len();
        let rows = n.div_ceil(grid_cols(n)) as u32;
        (WIDTH, frame_height(WIDTH, &self.legend, rows, PANEL_H))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let mut title = format!("Posterior densities, {}", self.run.name);
        if !self.missing.is_empty() {
            let list: Vec<String> = self.missing.iter().map(|s| s.to_string()).collect();
            title.push_str(&format!(" (no snapshot for step {})", list.join(", ")));
        }
        let n = self.run.params.len();
        let areas = frame(root, &title, &self.legend, n, grid_cols(n))?;
        for ((param, curves), area) in self.run.params.iter().zip(&self.panels).zip(&areas) {
            if self.snapshots.is_empty() {
                empty_panel(
                    area,
                    &param.name,
                    "no posterior snapshot at the asked steps",
                )?;
                continue;
            }
            let peak = curves
                .curves
                .iter()
                .flatten()
                .cloned()
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max);
            let y = Axis::fixed(density_label(&param.unit, param.log_axis), 0.0, peak * 1.08);
            let mut panel = Panel::new(
                area,
                Some(&param.name),
                curves.axis.clone(),
                y,
                PanelLayout::default(),
            )?;
            for (i, d) in curves.curves.iter().enumerate() {
                let s = style(i);
                panel.line(
                    &curves.grid_data,
                    d,
                    &SeriesStyle {
                        marker: Marker::None,
                        ..s
                    },
                )?;
                // Markers only where the curve stands clear of zero, where curves are told apart.
                let (xs, ys) = marker_points(&curves.grid_data, d, i);
                panel.points(&xs, &ys, &s, 6)?;
            }
        }
        Ok(())
    }
}
