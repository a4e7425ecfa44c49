//! Post-peak shear-band localisation: after an onset strain eps_loc the deformation
//! concentrates in a band that sits at critical state (no further volume change, the critical
//! stress ratio), so the specimen-average response is a mixture: a weight w(eps) = f (1 -
//! exp(-(eps - eps_loc)/ramp)) of the band and 1 - w of the homogeneous response. Where it
//! shows: post-peak, the ratio softens towards critical state and the global eps_v flattens.
//!
//! Parameters: the band fraction f (null 0) and the onset strain eps_loc in %. The band's
//! ratio is the base history's last recorded ratio in the segment (the nearest thing to
//! critical state a history offers); the ramp is fixed at 0.5 % axial strain.

use super::{check_values, with_origin, Level, Mechanism, MechanismParam, ParamRole, EPS_V, RATIO};
use crate::diagnose::layout::{Segment, TestLayout};
use crate::diagnose::DiagnoseError;

/// Axial strain over which the band takes its share (fraction).
pub const RAMP_STRAIN: f64 = 0.005;

/// The shear-band localisation mechanism (measurement level).
pub struct Localisation;

/// Band weight at axial strain `eps_a` for onset `onset` and band fraction `fraction`.
pub fn band_weight(eps_a: f64, onset: f64, fraction: f64) -> f64 {
    if eps_a <= onset {
        0.0
    } else {
        fraction * (1.0 - (-(eps_a - onset) / RAMP_STRAIN).exp())
    }
}

impl Mechanism for Localisation {
    fn name(&self) -> &'static str {
        "localisation"
    }

    fn description(&self) -> &'static str {
        "post-peak shear-band localisation: after an onset strain a band at critical state \
         takes over; the ratio softens and the global eps_v flattens"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![
            MechanismParam {
                name: "band_fraction",
                unit: "-",
                null_value: 0.0,
                lower: 0.0,
                upper: 0.8,
                role: ParamRole::Amplitude { probe: 0.3 },
            },
            onset_param(),
        ]
    }

    fn level(&self) -> Level {
        Level::Measurement
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        // Dense sands localise after peak in most laboratory tests.
        0.25
    }

    fn apply_measurement(
        &self,
        phi: &[f64],
        layout: &TestLayout,
        history: &mut [Vec<f64>],
    ) -> Result<(), DiagnoseError> {
        check_values(self, phi)?;
        let (fraction, onset) = (phi[0], phi[1] * 0.01);
        if fraction == 0.0 {
            return Ok(());
        }
        mix_critical_zones(history, layout, onset, |_| fraction);
        Ok(())
    }
}

/// [`mix_critical_zone`] on every segment of `layout`, the zone's share given per segment.
pub(crate) fn mix_critical_zones(
    history: &mut [Vec<f64>],
    layout: &TestLayout,
    onset: f64,
    share: impl Fn(&Segment) -> f64,
) {
    for (i, seg) in layout.segments.iter().enumerate() {
        mix_critical_zone(
            &mut history[layout.rows_of(i)],
            seg.axial_strain_step,
            onset,
            share(seg),
        );
    }
}

/// The specimen-average response when, after the onset strain `onset` (fraction), a zone of
/// share w(eps) = `fraction` (1 - exp(-(eps - onset)/[`RAMP_STRAIN`])) reaches critical state
/// (the segment's last recorded ratio, no further volume change) while the rest keeps the
/// homogeneous response: one segment's `rows`, in place. Shared by [`Localisation`] (a shear
/// band) and [`super::debonding::Debonding`] (a destructured zone).
pub(crate) fn mix_critical_zone(
    rows: &mut [Vec<f64>],
    axial_strain_step: f64,
    onset: f64,
    fraction: f64,
) {
    if fraction == 0.0 {
        return;
    }
    let (eps_a, ratio, eps_v) = with_origin(rows, axial_strain_step);
    let band_ratio = ratio[ratio.len() - 1];
    let mut measured_eps_v = 0.0;
    let mut w_prev = 0.0;
    for (j, row) in rows.iter_mut().enumerate() {
        let k = j + 1;
        let w = band_weight(eps_a[k], onset, fraction);
        if w == 0.0 {
            // Before the onset the history is untouched.
            measured_eps_v = eps_v[k];
            continue;
        }
        // The zone no longer changes volume: only the homogeneous part's share of the
        // increment is seen (trapezoidal weight over the step).
        measured_eps_v += (1.0 - 0.5 * (w + w_prev)) * (eps_v[k] - eps_v[k - 1]);
        row[EPS_V] = measured_eps_v;
        row[RATIO] = (1.0 - w) * ratio[k] + w * band_ratio;
        w_prev = w;
    }
}

/// The strain (in %) from which a zone goes to critical state: a shape parameter scanned on a
/// grid (shared by `localisation` and `debonding`, whose onsets mean the same).
pub(super) fn onset_param() -> MechanismParam {
    MechanismParam {
        name: "onset_pct",
        unit: "% axial strain",
        null_value: 4.0,
        lower: 1.0,
        upper: 8.0,
        role: ParamRole::Shape {
            grid: (0..15).map(|i| 1.0 + 0.5 * i as f64).collect(),
        },
    }
}
