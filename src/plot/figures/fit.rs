//! Figure 3: each observable against axial strain: recording (symbols), the top-k particles
//! (lines, best on top) and the weighted quantile band.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{frame, frame_height, grid_cols, quantity_label};
use crate::plot::axes::{Axis, Panel, PanelLayout};
use crate::plot::data::{FitCurves, FitTest, RunData};
use crate::plot::legend::Entry;
use crate::plot::render::Figure;
use crate::plot::style::{Marker, SeriesStyle, GREY, RECORDING};
use crate::plot::PlotError;

const WIDTH: u32 = 1500;
const PANEL_H: u32 = 560;
const BAND_COLOR: RGBColor = GREY;
const BAND_ALPHA: f64 = 0.35;

/// Style of the i-th best particle: the best is thick and solid, the others thinner and dashed.
fn particle_style(i: usize) -> SeriesStyle {
    let mut s = SeriesStyle::nth(i + 1);
    s.width = if i == 0 { 4 } else { 2 };
    s.marker_every = 12;
    if i == 0 {
        s.dash = crate::plot::style::Dash::Solid;
    }
    s
}

/// A weight with three significant digits, small ones in scientific notation.
fn weight_label(w: f64) -> String {
    if w >= 0.001 {
        format!("{w:.3}")
    } else if w > 0.0 {
        format!("{w:.1e}")
    } else {
        "0".to_string()
    }
}

fn recording_style() -> SeriesStyle {
    SeriesStyle {
        marker: Marker::Circle,
        ..SeriesStyle::solid(RECORDING, 1)
    }
}

pub(crate) struct Fit<'a> {
    run: &'a RunData,
    fit: &'a FitCurves,
    legend: Vec<Entry>,
}

impl<'a> Fit<'a> {
    pub(crate) fn new(run: &'a RunData) -> Result<Self, PlotError> {
        run.validate()?;
        let fig = format!("figure 3 (fit, {})", run.name);
        let fit = run.fit.as_ref().ok_or_else(|| {
            PlotError::invalid(&fig, "the run has no fit curves; expected RunData::fit")
        })?;
        if fit.observables.is_empty() {
            return Err(PlotError::invalid(
                &fig,
                "no observables; expected at least one",
            ));
        }
        let mut legend = vec![Entry::marker("recording", recording_style())];
        for (i, p) in fit.top_particles.iter().enumerate() {
            let rank = if i == 0 {
                "best".to_string()
            } else {
                format!("#{}", i + 1)
            };
            legend.push(Entry::line(
                format!(
                    "{rank}: particle {} (w = {})",
                    p.index,
                    weight_label(p.weight)
                ),
                particle_style(i),
            ));
        }
        let (lo, hi) = fit.band_levels;
        legend.push(Entry::band(
            format!("weighted {:.0}-{:.0} % band", lo * 100.0, hi * 100.0),
            BAND_COLOR,
            BAND_ALPHA,
        ));
        Ok(Fit { run, fit, legend })
    }
}

impl Figure for Fit<'_> {
    fn name(&self) -> String {
        format!("figure 3 (fit, {})", self.run.name)
    }

    fn size(&self) -> (u32, u32) {
        let n = self.fit.observables.len() * self.tests().len();
        let cols = grid_cols(n).min(2);
        let rows = n.div_ceil(cols) as u32;
        (WIDTH, frame_height(WIDTH, &self.legend, rows, PANEL_H))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let tests = self.tests();
        let n = self.fit.observables.len() * tests.len();
        let title = format!(
            "{}: recording and simulations (weights of step {})",
            self.run.name, self.fit.weights_step
        );
        let areas = frame(root, &title, &self.legend, n, grid_cols(n).min(2))?;
        // A joint calibration: one row of panels per test, its own steps only.
        let panels = tests
            .iter()
            .flat_map(|t| self.fit.observables.iter().map(move |o| (t, o)));
        for ((test, obs), area) in panels.zip(&areas) {
            let rows = test.rows.clone();
            let eps = &self.fit.axial_strain_pct[rows.clone()];
            let x = Axis::fit("axial strain εa [%]", eps, false, None).including(0.0);
            let (recorded, low, high) = (
                clip_rows(&obs.recorded, &rows),
                clip_rows(&obs.band_low, &rows),
                clip_rows(&obs.band_high, &rows),
            );
            let values = recorded
                .iter()
                .chain(low.iter())
                .chain(high.iter())
                .chain(obs.top.iter().flat_map(|c| clip_rows(c, &rows).iter()));
            let y = Axis::fit(quantity_label(&obs.name, &obs.unit), values, false, None);
            let title = if test.label.is_empty() {
                obs.name.clone()
            } else {
                format!("{} ({})", obs.name, test.label)
            };
            let mut panel = Panel::new(area, Some(&title), x, y, PanelLayout::default())?;
            panel.band(eps, low, high, BAND_COLOR, BAND_ALPHA)?;
            // Worst first so the best particle is drawn last, on top.
            for (i, curve) in obs.top.iter().enumerate().rev() {
                let c = clip_rows(curve, &rows);
                panel.line(&eps[..c.len()], c, &particle_style(i))?;
            }
            panel.points(eps, recorded, &recording_style(), 3)?;
        }
        Ok(())
    }
}

/// The rows `rows` of a curve that may be shorter than the recording.
fn clip_rows<'c>(c: &'c [f64], rows: &std::ops::Range<usize>) -> &'c [f64] {
    &c[rows.start.min(c.len())..rows.end.min(c.len())]
}

impl Fit<'_> {
    /// The tests drawn in panels of their own (one, unlabelled, for a single test).
    fn tests(&self) -> Vec<FitTest> {
        if self.fit.tests.is_empty() {
            vec![FitTest {
                label: String::new(),
                rows: 0..self.fit.axial_strain_pct.len(),
            }]
        } else {
            self.fit.tests.clone()
        }
    }
}
