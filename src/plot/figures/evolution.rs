//! Figure 1: weighted mean +/- 1 std of each parameter against loading step.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{frame, frame_height, grid_cols};
use crate::plot::axes::{empty_panel, Axis, Panel, PanelLayout};
use crate::plot::data::{ParamInfo, RunData};
use crate::plot::legend::Entry;
use crate::plot::render::Figure;
use crate::plot::style::{SeriesStyle, GREY};
use crate::plot::PlotError;

const WIDTH: u32 = 1500;
const PANEL_H: u32 = 430;
const BAND_ALPHA: f64 = 0.15;

pub(crate) struct Evolution<'a> {
    runs: &'a [RunData],
    /// Union of the runs' parameters, in order of first appearance.
    params: Vec<ParamInfo>,
    legend: Vec<Entry>,
}

impl<'a> Evolution<'a> {
    pub(crate) fn new(runs: &'a [RunData]) -> Result<Self, PlotError> {
        if runs.is_empty() {
            return Err(PlotError::invalid(
                "figure 1 (parameter evolution)",
                "no runs given; expected at least one",
            ));
        }
        let mut params: Vec<ParamInfo> = Vec::new();
        for run in runs {
            run.validate()?;
            for p in &run.params {
                if !params.iter().any(|q| q.name == p.name) {
                    params.push(p.clone());
                }
            }
        }
        let mut legend: Vec<Entry> = runs
            .iter()
            .enumerate()
            .map(|(i, r)| Entry::line(format!("{} (weighted mean)", r.name), SeriesStyle::nth(i)))
            .collect();
        legend.push(Entry::band(
            "± 1 std (shaded in the run's colour)",
            GREY,
            0.35,
        ));
        Ok(Evolution {
            runs,
            params,
            legend,
        })
    }
}

impl Figure for Evolution<'_> {
    fn name(&self) -> String {
        "figure 1 (parameter evolution)".into()
    }

    fn size(&self) -> (u32, u32) {
        let rows = self.params.len().div_ceil(grid_cols(self.params.len())) as u32;
        (WIDTH, frame_height(WIDTH, &self.legend, rows, PANEL_H))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let areas = frame(
            root,
            "Weighted mean of each parameter vs loading step",
            &self.legend,
            self.params.len(),
            grid_cols(self.params.len()),
        )?;
        let last_step = self
            .runs
            .iter()
            .filter_map(|r| r.steps.last().map(|s| s.step))
            .max();
        for (param, area) in self.params.iter().zip(&areas) {
            let Some(last_step) = last_step else {
                empty_panel(area, &param.name, "no loading step recorded yet")?;
                continue;
            };
            self.draw_panel(area, param, last_step)?;
        }
        Ok(())
    }
}

impl Evolution<'_> {
    fn draw_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        param: &ParamInfo,
        last_step: u32,
    ) -> Result<(), PlotError> {
        // (run index, steps, mean, mean - std, mean + std) of each run that has this parameter.
        let mut series = Vec::new();
        for (i, run) in self.runs.iter().enumerate() {
            let Some(j) = run.params.iter().position(|p| p.name == param.name) else {
                continue;
            };
            let steps: Vec<f64> = run.steps.iter().map(|s| s.step as f64).collect();
            let mean: Vec<f64> = run.steps.iter().map(|s| s.mean[j]).collect();
            let lo: Vec<f64> = run.steps.iter().map(|s| s.mean[j] - s.std[j]).collect();
            let hi: Vec<f64> = run.steps.iter().map(|s| s.mean[j] + s.std[j]).collect();
            series.push((i, steps, mean, lo, hi));
        }
        let x = Axis::fixed("loading step", 0.0, last_step.max(1) as f64);
        // Without prior bounds the axis covers the means and the upper band edge (the lower edge
        // may be <= 0 on a log axis).
        let y_values: Vec<f64> = series
            .iter()
            .flat_map(|s| s.2.iter().chain(s.4.iter()).chain(s.3.iter()))
            .copied()
            .filter(|v| !param.log_axis || *v > 0.0)
            .collect();
        let y = Axis::fit(param.label(), &y_values, param.log_axis, param.bounds);
        let mut panel = Panel::new(area, Some(&param.name), x, y, PanelLayout::default())?;
        for (i, steps, _, lo, hi) in &series {
            panel.band(steps, lo, hi, SeriesStyle::nth(*i).color, BAND_ALPHA)?;
        }
        for (i, steps, mean, _, _) in &series {
            panel.line(steps, mean, &SeriesStyle::nth(*i))?;
        }
        // Where a later test of a joint calibration starts.
        for (step, label) in self.runs.first().map_or(&[][..], |r| &r.test_starts[..]) {
            panel.vline(*step as f64 - 0.5, label, &super::health::reference_style())?;
        }
        Ok(())
    }
}
