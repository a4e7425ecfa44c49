//! Panels with f64 axes (linear or base-10 log): the axes and their ranges here, tick labels
//! in `ticks`, clipping in `clip`, the panel and what is drawn in it in `panel`.
//!
//! Log axes are drawn as linear axes over log10(value) with tick labels written as powers of
//! ten, which keeps every panel the same Rust type. plotters does not clip to the plotting
//! area, so lines are clipped here and points outside the axes are dropped.

mod clip;
mod panel;
mod ticks;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

pub(crate) use panel::{draw_marker, empty_panel, Panel};
pub(crate) use ticks::number_label;
use ticks::power_of_ten_label;

/// A chart with two f64 axes.
pub(crate) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One axis: its label (with unit) and its range in plotting coordinates (log10 for log axes).
#[derive(Clone, Debug)]
pub(crate) struct Axis {
    pub label: String,
    pub lo: f64,
    pub hi: f64,
    pub log10: bool,
}

impl Axis {
    /// An axis over the given data values (plotting coordinates are computed here), padded by
    /// 4 % each side; `bounds` (data units) replaces the data range when given and valid.
    pub(crate) fn fit<'v>(
        label: impl Into<String>,
        values: impl IntoIterator<Item = &'v f64>,
        log10: bool,
        bounds: Option<(f64, f64)>,
    ) -> Axis {
        let to_plot = |v: f64| plot_coord(v, log10);
        if let Some((a, b)) = bounds {
            if let (Some(lo), Some(hi)) = (to_plot(a), to_plot(b)) {
                if hi > lo {
                    return Axis {
                        label: label.into(),
                        lo,
                        hi,
                        log10,
                    };
                }
            }
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.into_iter().filter_map(|&v| to_plot(v)) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let (lo, hi) = padded(lo, hi);
        Axis {
            label: label.into(),
            lo,
            hi,
            log10,
        }
    }

    /// A linear axis with a fixed range.
    pub(crate) fn fixed(label: impl Into<String>, lo: f64, hi: f64) -> Axis {
        let (lo, hi) = if hi > lo && lo.is_finite() && hi.is_finite() {
            (lo, hi)
        } else {
            padded(lo, hi)
        };
        Axis {
            label: label.into(),
            lo,
            hi,
            log10: false,
        }
    }

    /// Makes sure `lo` is included (e.g. zero for densities and counts).
    pub(crate) fn including(mut self, v: f64) -> Axis {
        if let Some(p) = plot_coord(v, self.log10) {
            if p < self.lo {
                self.lo = p;
            }
            if p > self.hi {
                self.hi = p;
            }
        }
        self
    }

    /// Data value to plotting coordinate (None for NaN, infinities, or <= 0 on a log axis).
    pub(crate) fn coord(&self, v: f64) -> Option<f64> {
        plot_coord(v, self.log10)
    }

    fn contains(&self, p: f64) -> bool {
        let eps = 1e-9 * (self.hi - self.lo);
        p >= self.lo - eps && p <= self.hi + eps
    }

    fn clamp(&self, p: f64) -> f64 {
        p.clamp(self.lo, self.hi)
    }

    /// The tick label for plotting coordinate `p`.
    pub(crate) fn tick_label(&self, p: f64) -> String {
        if self.log10 {
            power_of_ten_label(p)
        } else {
            number_label(p, self.hi - self.lo)
        }
    }
}

fn plot_coord(v: f64, log10: bool) -> Option<f64> {
    if !v.is_finite() {
        return None;
    }
    if log10 {
        (v > 0.0).then(|| v.log10())
    } else {
        Some(v)
    }
}

/// A range with 4 % padding; a degenerate or empty range gets a sensible width.
fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi - lo <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        let half = if lo.abs() > 0.0 { 0.1 * lo.abs() } else { 1.0 };
        return (lo - half, hi + half);
    }
    let pad = 0.04 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Tick count for an axis: on a log axis spanning two decades or more, few enough ticks that
/// plotters' step becomes one decade (labels 10⁸, 10⁹ rather than 3.2×10⁸).
fn decade_ticks(axis: &Axis, ticks: usize) -> usize {
    let span = axis.hi - axis.lo;
    if axis.log10 && span >= 2.0 {
        ticks.min(span.floor() as usize + 1).max(2)
    } else {
        ticks
    }
}

/// Layout options of one panel.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PanelLayout {
    /// Height of the x tick + label area (0 hides the x axis labels).
    pub x_label_px: u32,
    /// Width of the y tick + label area (0 hides the y axis labels).
    pub y_label_px: u32,
    pub x_ticks: usize,
    pub y_ticks: usize,
    pub margin_px: u32,
    /// Write the axis descriptions (a grid of small panels labels only its outer edges).
    pub x_desc: bool,
    pub y_desc: bool,
    /// Write the y tick labels (off for a density axis beside parameter axes).
    pub y_tick_labels: bool,
}

impl Default for PanelLayout {
    fn default() -> Self {
        PanelLayout {
            x_label_px: 62,
            y_label_px: 84,
            x_ticks: 6,
            y_ticks: 6,
            margin_px: 14,
            x_desc: true,
            y_desc: true,
            y_tick_labels: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_fit_handles_degenerate_and_invalid_values() {
        let a = Axis::fit("x", &[2.0, 2.0, f64::NAN], false, None);
        assert!(a.lo < 2.0 && a.hi > 2.0);
        let empty: [f64; 0] = [];
        let b = Axis::fit("x", &empty, false, None);
        assert!(b.hi > b.lo);
        let c = Axis::fit("E", &[1e8, -1.0, 1e10], true, None);
        assert!(c.lo < 8.0 && c.hi > 10.0 && c.hi < 10.2, "{c:?}");
        let d = Axis::fit("E", &[1e8], true, Some((1e7, 1e11)));
        assert_eq!((d.lo, d.hi), (7.0, 11.0));
    }
}
