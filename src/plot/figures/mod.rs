//! The figures: each public function draws one figure from the plain data of
//! [`super::data`] and returns its bytes in the asked [`Format`].
//!
//! | function | figure |
//! |---|---|
//! | [`parameter_evolution`] | Figure 1: weighted mean +/- 1 std of each parameter vs loading step, one curve per run |
//! | [`posterior_densities`] | Figure 2: posterior density of each parameter at chosen steps |
//! | [`posterior_comparison`] | Figure 2 across runs: each run's last stored posterior, overlaid |
//! | [`corner`] | Figure 2: pair plot of the final posterior |
//! | [`fit_curves`] | Figure 3: stress ratio and eps_v vs axial strain, recording, top-k, 5-95 % band |
//! | [`filter_health`] | ESS, log-evidence increments and cumulative log evidence vs step |
//! | [`dem_cost`] | DEM time steps and wall time per loading step |
//! | [`calibration_progress`] | iterative calibration: best RMSE vs wall time (and reference points), pooled ESS and ln evidence per pass |
//! | [`iteration_proposals`] | iterative calibration: the particles of each pass per parameter, the heavy ones marked |
//! | [`diagnose_overlay`] | recording vs base model vs extended model |
//! | [`residual_maps`] | observable x loading regime heat maps of the signed bias |
//!
//! [`standard_set`] draws every figure that applies to a set of runs, with file names.

mod corner;
mod densities;
mod diagnose;
mod evolution;
mod fit;
mod health;
mod iterations;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::data::{OverlayData, ResidualMap, RunData};
use super::legend::{self, Entry};
use super::render::{backend_err, render};
use super::style;
use super::{Format, PlotError};

/// The loading steps of Figure 2 when none are asked for (the paper's choice).
pub const DEFAULT_DENSITY_STEPS: [u32; 5] = [20, 40, 60, 80, 100];

/// Figure 1: weighted mean of each parameter against loading step, one panel per parameter,
/// one curve per run with its +/- 1 std band (a log axis where [`ParamInfo::log_axis`]).
///
/// [`ParamInfo::log_axis`]: super::data::ParamInfo::log_axis
pub fn parameter_evolution(runs: &[RunData], format: Format) -> Result<Vec<u8>, PlotError> {
    render(&evolution::Evolution::new(runs)?, format)
}

/// Figure 2 (densities): the weighted posterior density of each parameter at each of `steps`
/// that has a snapshot, overlaid per parameter. Steps not reached are named in the title.
pub fn posterior_densities(
    run: &RunData,
    steps: &[u32],
    format: Format,
) -> Result<Vec<u8>, PlotError> {
    render(&densities::Densities::at_steps(run, steps)?, format)
}

/// Figure 2 across runs: the last stored posterior of every run overlaid per parameter (do
/// the posteriors of several packings of one law collapse, as the paper's scaling rule says?).
/// Panels follow the first run's parameters; a run without snapshots is left out.
pub fn posterior_comparison(runs: &[RunData], format: Format) -> Result<Vec<u8>, PlotError> {
    render(&densities::Densities::final_of_runs(runs)?, format)
}

/// Figure 2 (pair plot): the final posterior (the run's last snapshot): marginal densities on
/// the diagonal, weighted particles below it, weighted correlations above it.
pub fn corner(run: &RunData, format: Format) -> Result<Vec<u8>, PlotError> {
    render(&corner::Corner::new(run)?, format)
}

/// Figure 3: each observable against axial strain: the recording, the top-k particles and the
/// weighted band. A run without [`RunData::fit`] gives an error saying so.
pub fn fit_curves(run: &RunData, format: Format) -> Result<Vec<u8>, PlotError> {
    render(&fit::Fit::new(run)?, format)
}

/// Filter health: effective sample size (log axis), log-evidence increment and cumulative log
/// evidence against loading step, one curve per run.
pub fn filter_health(runs: &[RunData], format: Format) -> Result<Vec<u8>, PlotError> {
    render(&health::Health::new(runs, health::Kind::Filter)?, format)
}

/// DEM cost: time steps (all particles) and wall time per loading step, one curve per run.
pub fn dem_cost(runs: &[RunData], format: Format) -> Result<Vec<u8>, PlotError> {
    render(&health::Health::new(runs, health::Kind::Cost)?, format)
}

/// Iterative calibration: the best particle's RMSE against wall time, one point per pass,
/// beside the run's reference points; the pooled ESS and ln evidence per pass.
pub fn calibration_progress(run: &RunData, format: Format) -> Result<Vec<u8>, PlotError> {
    render(&iterations::Progress::new(run)?, format)
}

/// Iterative calibration: the particles of each pass in every parameter.
pub fn iteration_proposals(run: &RunData, format: Format) -> Result<Vec<u8>, PlotError> {
    render(&iterations::Proposals::new(run)?, format)
}

/// Diagnosis: the recording, the base model and (when present) the extended model, one panel
/// per observable, flagged strain ranges shaded.
pub fn diagnose_overlay(data: &OverlayData, format: Format) -> Result<Vec<u8>, PlotError> {
    render(&diagnose::Overlay::new(data)?, format)
}

/// Diagnosis: residual maps side by side (e.g. before and after), signed bias in noise units
/// per observable and loading regime, the value written in every cell.
pub fn residual_maps(maps: &[ResidualMap], format: Format) -> Result<Vec<u8>, PlotError> {
    render(&diagnose::Heatmaps::new(maps)?, format)
}

/// One figure of [`standard_set`].
#[derive(Debug)]
pub struct NamedFigure {
    /// File name without extension, e.g. "fig1_parameter_evolution".
    pub file_stem: String,
    /// Human title, e.g. "Figure 1: parameter evolution".
    pub title: String,
    /// The encoded figure, or why it could not be drawn.
    pub result: Result<Vec<u8>, PlotError>,
}

/// Every figure that applies to `runs`: Figure 1, filter health and cost over all runs, the
/// posterior comparison when there are several runs, then
/// per run Figure 2 (densities at `density_steps`, corner plot) and Figure 3 (when the run
/// has fit curves). One figure failing does not stop the others.
pub fn standard_set(runs: &[RunData], density_steps: &[u32], format: Format) -> Vec<NamedFigure> {
    let mut out = vec![
        NamedFigure {
            file_stem: "fig1_parameter_evolution".into(),
            title: "Figure 1: weighted mean of each parameter vs loading step".into(),
            result: parameter_evolution(runs, format),
        },
        NamedFigure {
            file_stem: "filter_health".into(),
            title: "Effective sample size and log evidence vs loading step".into(),
            result: filter_health(runs, format),
        },
        NamedFigure {
            file_stem: "dem_cost".into(),
            title: "DEM cost per loading step".into(),
            result: dem_cost(runs, format),
        },
    ];
    if runs.len() > 1 {
        out.push(NamedFigure {
            file_stem: "fig2_posterior_comparison".into(),
            title: "Figure 2: last stored posterior of each run".into(),
            result: posterior_comparison(runs, format),
        });
    }
    let slugs = run_slugs(runs);
    for (run, slug) in runs.iter().zip(&slugs) {
        out.push(NamedFigure {
            file_stem: format!("fig2_densities_{slug}"),
            title: format!("Figure 2: posterior densities, {}", run.name),
            result: posterior_densities(run, density_steps, format),
        });
        out.push(NamedFigure {
            file_stem: format!("fig2_corner_{slug}"),
            title: format!("Figure 2: final posterior pair plot, {}", run.name),
            result: corner(run, format),
        });
        if run.fit.is_some() {
            out.push(NamedFigure {
                file_stem: format!("fig3_fit_{slug}"),
                title: format!("Figure 3: fit to the recording, {}", run.name),
                result: fit_curves(run, format),
            });
        }
        if run.iterations.is_some() {
            out.push(NamedFigure {
                file_stem: format!("calibration_progress_{slug}"),
                title: format!("Iterative calibration: fit against wall time, {}", run.name),
                result: calibration_progress(run, format),
            });
            out.push(NamedFigure {
                file_stem: format!("iteration_proposals_{slug}"),
                title: format!(
                    "Iterative calibration: the particles of each pass, {}",
                    run.name
                ),
                result: iteration_proposals(run, format),
            });
        }
    }
    out
}

/// File-name-safe, unique slugs of the run names ("CL, 1000 grains" -> "cl_1000_grains").
pub fn run_slugs(runs: &[RunData]) -> Vec<String> {
    let mut slugs: Vec<String> = Vec::with_capacity(runs.len());
    for (i, run) in runs.iter().enumerate() {
        let mut s = String::new();
        for c in run.name.chars() {
            if c.is_ascii_alphanumeric() {
                s.push(c.to_ascii_lowercase());
            } else if !s.ends_with('_') && !s.is_empty() {
                s.push('_');
            }
        }
        let mut s = s.trim_end_matches('_').to_string();
        if s.is_empty() {
            s = format!("run{}", i + 1);
        }
        if slugs.contains(&s) {
            s = format!("{s}_{}", i + 1);
        }
        slugs.push(s);
    }
    slugs
}

/// Pixel sizes of the common frame: title strip, legend strip, panel grid.
pub(crate) const TITLE_STRIP_PX: u32 = 48;

/// Canvas height for a figure of `rows` panel rows of `panel_h` px under a title and a legend.
pub(crate) fn frame_height(width: u32, legend: &[Entry], rows: u32, panel_h: u32) -> u32 {
    TITLE_STRIP_PX + legend::height(legend, width) + rows * panel_h
}

/// Draws the title and the legend and returns the panel areas (row-major, `n` of them).
pub(crate) fn frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    legend_entries: &[Entry],
    n: usize,
    cols: usize,
) -> Result<Vec<DrawingArea<DB, Shift>>, PlotError> {
    let (w, _) = root.dim_in_pixel();
    let (title_area, rest) = root.split_vertically(TITLE_STRIP_PX);
    let font = style::font(style::TITLE_PX)
        .into_text_style(&title_area)
        .pos(Pos::new(HPos::Center, VPos::Center));
    title_area
        .draw(&Text::new(
            title.to_string(),
            (w as i32 / 2, TITLE_STRIP_PX as i32 / 2 + 2),
            font,
        ))
        .map_err(backend_err)?;
    let (legend_area, panels_area) = rest.split_vertically(legend::height(legend_entries, w));
    legend::draw(&legend_area, legend_entries)?;
    let cols = cols.max(1);
    let rows = n.div_ceil(cols).max(1);
    let mut areas = panels_area.split_evenly((rows, cols));
    areas.truncate(n);
    Ok(areas)
}

/// Columns of a panel grid: up to three side by side.
pub(crate) fn grid_cols(n: usize) -> usize {
    n.clamp(1, 3)
}

/// "density [1/unit]" for a parameter's axis.
pub(crate) fn density_label(unit: &str, log_axis: bool) -> String {
    if log_axis {
        "density [1/decade]".to_string()
    } else if unit.is_empty() || unit == "-" {
        "density [-]".to_string()
    } else {
        format!("density [1/{unit}]")
    }
}

/// "name [unit]" for an observable.
pub(crate) fn quantity_label(name: &str, unit: &str) -> String {
    if unit.is_empty() {
        name.to_string()
    } else {
        format!("{name} [{unit}]")
    }
}
