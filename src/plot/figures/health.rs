//! Per-step run diagnostics against loading step, one curve per run: the filter's health (ESS,
//! log-evidence increments, cumulative log evidence) or the DEM cost (time steps, wall time).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{frame, frame_height};
use crate::plot::axes::{empty_panel, Axis, Panel, PanelLayout};
use crate::plot::data::{RunData, StepRecord};
use crate::plot::legend::Entry;
use crate::plot::render::Figure;
use crate::plot::style::{SeriesStyle, GREY};
use crate::plot::PlotError;

const WIDTH: u32 = 1500;
const PANEL_H: u32 = 470;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    Filter,
    Cost,
}

/// One panel: title, y label, log axis, the value of a step (NaN = unknown).
struct Quantity {
    title: &'static str,
    y_label: &'static str,
    log10: bool,
    value: fn(&[StepRecord], usize) -> f64,
}

fn quantities(kind: Kind) -> Vec<Quantity> {
    match kind {
        Kind::Filter => vec![
            Quantity {
                title: "effective sample size",
                y_label: "ESS [particles]",
                log10: true,
                value: |s, k| s[k].ess,
            },
            Quantity {
                title: "log-evidence increment",
                y_label: "ln p(y_t | y_1:t-1) [-]",
                log10: false,
                value: |s, k| s[k].log_evidence_increment,
            },
            Quantity {
                title: "cumulative log evidence",
                y_label: "ln p(y_1:t) [-]",
                log10: false,
                value: |s, k| s[..=k].iter().map(|r| r.log_evidence_increment).sum(),
            },
        ],
        Kind::Cost => vec![
            Quantity {
                title: "DEM time steps per loading step",
                y_label: "DEM steps, all particles [-]",
                log10: false,
                value: |s, k| s[k].dem_steps.map_or(f64::NAN, |n| n as f64),
            },
            Quantity {
                title: "wall time per loading step",
                y_label: "wall time [s]",
                log10: false,
                value: |s, k| s[k].wall_time_s.unwrap_or(f64::NAN),
            },
        ],
    }
}

pub(crate) struct Health<'a> {
    runs: &'a [RunData],
    kind: Kind,
    legend: Vec<Entry>,
}

impl<'a> Health<'a> {
    pub(crate) fn new(runs: &'a [RunData], kind: Kind) -> Result<Self, PlotError> {
        let name = figure_name(kind);
        if runs.is_empty() {
            return Err(PlotError::invalid(
                name,
                "no runs given; expected at least one",
            ));
        }
        for r in runs {
            r.validate()?;
        }
        let mut legend: Vec<Entry> = runs
            .iter()
            .enumerate()
            .map(|(i, r)| Entry::line(r.name.clone(), style(i)))
            .collect();
        if kind == Kind::Filter {
            legend.push(Entry::line(
                "ensemble size N (ESS limit)",
                reference_style(),
            ));
        }
        Ok(Health { runs, kind, legend })
    }
}

fn figure_name(kind: Kind) -> &'static str {
    match kind {
        Kind::Filter => "filter health figure",
        Kind::Cost => "DEM cost figure",
    }
}

fn style(i: usize) -> SeriesStyle {
    SeriesStyle::nth(i)
}

/// Grey dotted line of the ensemble size N (the ESS's upper limit).
/// A dotted grey reference line (the ensemble size, where a later test starts).
pub(crate) fn reference_style() -> SeriesStyle {
    SeriesStyle {
        dash: crate::plot::style::Dash::Dotted,
        ..SeriesStyle::solid(GREY, 2)
    }
}

impl Health<'_> {
    /// Distinct ensemble sizes of the runs, ascending.
    fn ensemble_sizes(&self) -> Vec<usize> {
        let mut sizes: Vec<usize> = self
            .runs
            .iter()
            .map(|r| r.n_particles)
            .filter(|&n| n > 0)
            .collect();
        sizes.sort_unstable();
        sizes.dedup();
        sizes
    }
}

impl Figure for Health<'_> {
    fn name(&self) -> String {
        figure_name(self.kind).to_string()
    }

    fn size(&self) -> (u32, u32) {
        (WIDTH, frame_height(WIDTH, &self.legend, 1, PANEL_H))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let qs = quantities(self.kind);
        let title = match self.kind {
            Kind::Filter => "Filter health vs loading step",
            Kind::Cost => "DEM cost vs loading step",
        };
        let areas = frame(root, title, &self.legend, qs.len(), qs.len())?;
        let last_step = self
            .runs
            .iter()
            .filter_map(|r| r.steps.last().map(|s| s.step))
            .max();
        for (q, area) in qs.iter().zip(&areas) {
            let series: Vec<(Vec<f64>, Vec<f64>)> = self
                .runs
                .iter()
                .map(|r| {
                    let x = r.steps.iter().map(|s| s.step as f64).collect();
                    let y = (0..r.steps.len()).map(|k| (q.value)(&r.steps, k)).collect();
                    (x, y)
                })
                .collect();
            let any_value = series
                .iter()
                .flat_map(|s| s.1.iter())
                .any(|v| v.is_finite() && (!q.log10 || *v > 0.0));
            let Some(last_step) = last_step.filter(|_| any_value) else {
                let msg = match self.kind {
                    Kind::Filter => "no loading step recorded yet",
                    Kind::Cost => "no cost recorded",
                };
                empty_panel(area, q.title, msg)?;
                continue;
            };
            let x = Axis::fixed("loading step", 0.0, last_step.max(1) as f64);
            let mut y = Axis::fit(
                q.y_label,
                series.iter().flat_map(|s| s.1.iter()),
                q.log10,
                None,
            );
            if !q.log10 && self.kind == Kind::Cost {
                y = y.including(0.0);
            }
            // The ESS panel reaches up to the ensemble size, drawn as a reference line.
            let sizes = self.ensemble_sizes();
            if q.log10 {
                for &n in &sizes {
                    y = y.including(n as f64);
                }
            }
            let layout = PanelLayout {
                y_label_px: 96,
                ..PanelLayout::default()
            };
            let mut panel = Panel::new(area, Some(q.title), x, y, layout)?;
            if q.log10 {
                for &n in &sizes {
                    panel.hline(n as f64, &reference_style())?;
                }
            }
            for (i, (xs, ys)) in series.iter().enumerate() {
                panel.line(xs, ys, &style(i))?;
            }
            for (step, label) in self.runs.first().map_or(&[][..], |r| &r.test_starts[..]) {
                panel.vline(*step as f64 - 0.5, label, &reference_style())?;
            }
        }
        Ok(())
    }
}
