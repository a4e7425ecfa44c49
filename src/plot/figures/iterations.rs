//! The passes of an iterative calibration: the best fit against wall time beside reference
//! points (e.g. the incumbent workflow), the pooled ESS and ln evidence per pass, and where
//! each pass's particles lay in every parameter.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{frame, frame_height, grid_cols};
use crate::plot::axes::{empty_panel, Axis, Panel, PanelLayout};
use crate::plot::data::{IterationData, RunData};
use crate::plot::legend::Entry;
use crate::plot::render::Figure;
use crate::plot::style::{Marker, SeriesStyle, GREY};
use crate::plot::PlotError;

const WIDTH: u32 = 1500;
const PANEL_H: u32 = 470;

fn iterations<'a>(run: &'a RunData, figure: &str) -> Result<&'a IterationData, PlotError> {
    run.validate()?;
    match &run.iterations {
        Some(it) if !it.passes.is_empty() => Ok(it),
        _ => Err(PlotError::invalid(
            figure,
            format!("run '{}' has no iterative calibration", run.name),
        )),
    }
}

fn reference_style(i: usize) -> SeriesStyle {
    SeriesStyle {
        marker: [Marker::Diamond, Marker::Square, Marker::Triangle][i % 3],
        ..SeriesStyle::solid(GREY, 3)
    }
}

/// Best RMSE (stress ratio, eps_v) against cumulative wall time, one point per pass, and the
/// pooled ESS and ln evidence per pass.
pub(crate) struct Progress<'a> {
    run: &'a RunData,
    it: &'a IterationData,
    legend: Vec<Entry>,
}

impl<'a> Progress<'a> {
    pub(crate) fn new(run: &'a RunData) -> Result<Self, PlotError> {
        let it = iterations(run, "calibration progress figure")?;
        let mut legend = vec![Entry::line(
            format!("{}: best particle after each pass", run.name),
            SeriesStyle::nth(0),
        )];
        for (i, r) in it.references.iter().enumerate() {
            legend.push(Entry::marker(r.label.clone(), reference_style(i)));
        }
        Ok(Progress { run, it, legend })
    }
}

impl Figure for Progress<'_> {
    fn name(&self) -> String {
        "calibration progress figure".into()
    }

    fn size(&self) -> (u32, u32) {
        (WIDTH, frame_height(WIDTH, &self.legend, 2, PANEL_H))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let title = format!(
            "Iterative calibration, {}: fit against wall time",
            self.run.name
        );
        let areas = frame(root, &title, &self.legend, 4, 2)?;
        let p = &self.it.passes;
        let wall: Vec<f64> = p.iter().map(|x| x.cumulative_wall_s / 60.0).collect();
        let refs = &self.it.references;
        let layout = PanelLayout {
            y_label_px: 96,
            ..PanelLayout::default()
        };
        for (k, (label, unit)) in [("stress ratio", "-"), ("eps_v", "%")].iter().enumerate() {
            let ys: Vec<f64> = p.iter().map(|x| x.best_rmse[k]).collect();
            let ry: Vec<f64> = refs.iter().map(|r| r.rmse[k]).collect();
            let rx: Vec<f64> = refs.iter().map(|r| r.wall_s / 60.0).collect();
            let x =
                Axis::fit("wall time [min]", wall.iter().chain(&rx), false, None).including(0.0);
            let y = Axis::fit(
                format!("best RMSE, {label} [{unit}]"),
                ys.iter().chain(&ry),
                false,
                None,
            )
            .including(0.0);
            let t = format!("RMSE of the best particle, {label}");
            let mut panel = Panel::new(&areas[k], Some(&t), x, y, layout)?;
            panel.line(
                &wall,
                &ys,
                &SeriesStyle {
                    marker_every: 1,
                    ..SeriesStyle::nth(0)
                },
            )?;
            for (i, (x, y)) in rx.iter().zip(&ry).enumerate() {
                panel.points(&[*x], &[*y], &reference_style(i), 9)?;
            }
        }
        let iters: Vec<f64> = p.iter().map(|x| x.iteration as f64).collect();
        let k_max = iters.last().copied().unwrap_or(1.0);
        for (a, (t, ylab, log10, f)) in [
            (
                "pooled ESS at the stated noise",
                "ESS [particles]",
                true,
                (|x: &crate::plot::data::PassPoint| x.ess) as fn(&_) -> f64,
            ),
            (
                "pooled ln evidence",
                "ln Z [-]",
                false,
                |x: &crate::plot::data::PassPoint| x.log_evidence,
            ),
        ]
        .into_iter()
        .enumerate()
        {
            let ys: Vec<f64> = p.iter().map(f).collect();
            if !ys.iter().any(|v| v.is_finite()) {
                empty_panel(&areas[2 + a], t, "no value")?;
                continue;
            }
            let x = Axis::fixed("iteration", 0.5, k_max + 0.5);
            let y = Axis::fit(ylab, ys.iter(), log10, None);
            let mut panel = Panel::new(&areas[2 + a], Some(t), x, y, layout)?;
            panel.line(
                &iters,
                &ys,
                &SeriesStyle {
                    marker_every: 1,
                    ..SeriesStyle::nth(0)
                },
            )?;
        }
        Ok(())
    }
}

/// Where the particles of each pass lay, per parameter (x: the pass, y: the value), the
/// marker size growing with the particle's final weight.
pub(crate) struct Proposals<'a> {
    run: &'a RunData,
    it: &'a IterationData,
    legend: Vec<Entry>,
}

impl<'a> Proposals<'a> {
    pub(crate) fn new(run: &'a RunData) -> Result<Self, PlotError> {
        let it = iterations(run, "iteration proposals figure")?;
        let legend = vec![
            Entry::marker("a particle (finished)", particle_style()),
            Entry::marker("weight >= 1 % of the pooled posterior", heavy_style()),
        ];
        Ok(Proposals { run, it, legend })
    }
}

fn particle_style() -> SeriesStyle {
    SeriesStyle {
        marker: Marker::Circle,
        ..SeriesStyle::solid(GREY, 1)
    }
}

fn heavy_style() -> SeriesStyle {
    SeriesStyle {
        marker: Marker::Circle,
        ..SeriesStyle::nth(0)
    }
}

impl Figure for Proposals<'_> {
    fn name(&self) -> String {
        "iteration proposals figure".into()
    }

    fn size(&self) -> (u32, u32) {
        let n = self.run.params.len() as u32;
        let rows = n.div_ceil(grid_cols(n as usize) as u32);
        (WIDTH, frame_height(WIDTH, &self.legend, rows, PANEL_H))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let n = self.run.params.len();
        let title = format!(
            "Iterative calibration, {}: the particles of each pass",
            self.run.name
        );
        let areas = frame(root, &title, &self.legend, n, grid_cols(n))?;
        let k_max = self.it.passes.len() as f64;
        for (j, (info, area)) in self.run.params.iter().zip(&areas).enumerate() {
            let x = Axis::fixed("iteration", 0.5, k_max + 0.5);
            let y = Axis::fit(
                info.label(),
                self.it.particles.iter().map(|p| &p.values[j]),
                info.log_axis,
                info.bounds,
            );
            let layout = PanelLayout {
                y_label_px: 96,
                ..PanelLayout::default()
            };
            let mut panel = Panel::new(area, Some(&info.name), x, y, layout)?;
            for p in &self.it.particles {
                // A little spread along x so the particles of one pass do not hide each other.
                let jitter = 0.3 * (((p.index * 7919) % 101) as f64 / 100.0 - 0.5);
                let xv = p.iteration as f64 + jitter;
                if p.weight >= 0.01 {
                    panel.points(&[xv], &[p.values[j]], &heavy_style(), 7)?;
                } else if p.finished {
                    panel.points(&[xv], &[p.values[j]], &particle_style(), 3)?;
                }
            }
        }
        Ok(())
    }
}
