//! Figure 2 (densities): weighted posterior density of each parameter at chosen steps of one
//! run, or at the last stored step of several runs.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{density_label, frame, frame_height, grid_cols};
use crate::plot::axes::{empty_panel, Axis, Panel, PanelLayout};
use crate::plot::data::{ParamInfo, PosteriorSnapshot, RunData};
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

/// One parameter's curves: x (data units) and the density of each ensemble.
struct ParamCurves {
    axis: Axis,
    grid_data: Vec<f64>,
    curves: Vec<Vec<f64>>,
}

/// One curve of every panel: a labelled ensemble and the run it belongs to.
struct Ensemble<'a> {
    label: String,
    run: &'a RunData,
    snapshot: &'a PosteriorSnapshot,
}

pub(crate) struct Densities<'a> {
    name: String,
    title: String,
    /// Panel parameters (the first run's), matched by name in the other runs.
    params: &'a [ParamInfo],
    ensembles: Vec<Ensemble<'a>>,
    panels: Vec<ParamCurves>,
    legend: Vec<Entry>,
}

impl<'a> Densities<'a> {
    /// One run's posterior at each of `steps` (Figure 2).
    pub(crate) fn at_steps(run: &'a RunData, steps: &[u32]) -> Result<Self, PlotError> {
        run.validate()?;
        let name = format!("figure 2 (posterior densities, {})", run.name);
        if steps.is_empty() {
            return Err(PlotError::invalid(
                &name,
                "no steps asked for; expected at least one",
            ));
        }
        let mut ensembles = Vec::new();
        let mut missing = Vec::new();
        for &s in steps {
            match run.snapshot(s) {
                Some(snapshot) => ensembles.push(Ensemble {
                    label: step_label(run, s),
                    run,
                    snapshot,
                }),
                None => missing.push(s.to_string()),
            }
        }
        let mut title = format!("Posterior densities, {}", run.name);
        if !missing.is_empty() {
            title.push_str(&format!(" (no snapshot for step {})", missing.join(", ")));
        }
        Self::build(name, title, &run.params, ensembles)
    }

    /// The last snapshot of every run overlaid (do the posteriors of several packings or laws
    /// agree?).
    pub(crate) fn final_of_runs(runs: &'a [RunData]) -> Result<Self, PlotError> {
        let name = "posterior comparison".to_string();
        let Some(first) = runs.first() else {
            return Err(PlotError::invalid(
                &name,
                "no runs given; expected at least one",
            ));
        };
        let mut ensembles = Vec::new();
        for run in runs {
            run.validate()?;
            if let Some(snapshot) = run.snapshots.iter().max_by_key(|s| s.step) {
                ensembles.push(Ensemble {
                    label: format!("{}, step {}", run.name, snapshot.step),
                    run,
                    snapshot,
                });
            }
        }
        let title = "Last stored posterior of each run".to_string();
        Self::build(name, title, &first.params, ensembles)
    }

    fn build(
        name: String,
        title: String,
        params: &'a [ParamInfo],
        ensembles: Vec<Ensemble<'a>>,
    ) -> Result<Self, PlotError> {
        let legend = ensembles
            .iter()
            .enumerate()
            .map(|(i, e)| Entry::line(e.label.clone(), style(i)))
            .collect();
        // Values of parameter `name` in an ensemble (NaN where its run lacks the parameter).
        let column = |e: &Ensemble, name: &str| -> Vec<f64> {
            match e.run.params.iter().position(|p| p.name == name) {
                Some(j) => e.snapshot.values.iter().map(|row| row[j]).collect(),
                None => Vec::new(),
            }
        };
        let mut panels = Vec::new();
        for p in params {
            let all: Vec<f64> = ensembles.iter().flat_map(|e| column(e, &p.name)).collect();
            let axis = Axis::fit(p.label(), &all, p.log_axis, p.bounds);
            let grid: Vec<f64> = (0..GRID_POINTS)
                .map(|k| axis.lo + (axis.hi - axis.lo) * k as f64 / (GRID_POINTS - 1) as f64)
                .collect();
            let min_bw = MIN_BANDWIDTH_FRACTION * (axis.hi - axis.lo);
            let mut curves = Vec::new();
            for e in &ensembles {
                let values = column(e, &p.name);
                if values.is_empty() {
                    curves.push(Vec::new());
                    continue;
                }
                let coords: Vec<f64> = values
                    .into_iter()
                    .map(|v| axis.coord(v).unwrap_or(f64::NAN))
                    .collect();
                let density =
                    weighted_kde(&coords, &e.snapshot.weights, &grid, min_bw).map_err(|err| {
                        PlotError::invalid(&name, format!("{}, {}: {err}", e.label, p.name))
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
            name,
            title,
            params,
            ensembles,
            panels,
            legend,
        })
    }
}

fn style(i: usize) -> SeriesStyle {
    SeriesStyle::nth(i)
}

/// Every 20th grid point (shifted per curve) where the density exceeds 15 % of its peak, and
/// the peak itself.
fn marker_points(x: &[f64], d: &[f64], curve: usize) -> (Vec<f64>, Vec<f64>) {
    let peak_at = (0..d.len()).max_by(|&a, &b| d[a].total_cmp(&d[b]));
    let Some(peak_at) = peak_at else {
        return (Vec::new(), Vec::new());
    };
    let level = 0.15 * d[peak_at];
    let mut keep: Vec<usize> = (0..d.len())
        .filter(|&k| d[k] > level && (k + 5 * curve) % 20 == 0 && k.abs_diff(peak_at) > 6)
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
        self.name.clone()
    }

    fn size(&self) -> (u32, u32) {
        let n = self.params.len();
        let rows = n.div_ceil(grid_cols(n)) as u32;
        (WIDTH, frame_height(WIDTH, &self.legend, rows, PANEL_H))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let n = self.params.len();
        let areas = frame(root, &self.title, &self.legend, n, grid_cols(n))?;
        for ((param, curves), area) in self.params.iter().zip(&self.panels).zip(&areas) {
            if self.ensembles.is_empty() {
                empty_panel(
                    area,
                    &param.name,
                    "no posterior snapshot stored for these steps",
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
