//! Membrane penetration: the rubber membrane is pressed into the surface voids as the
//! effective mean stress changes, so the drained volume (the measured eps_v) carries an offset
//! proportional to the stress change, eps_v,meas = eps_v + m (p - p0)/sigma_r with
//! (p - p0)/sigma_r = (sigma_a/sigma_r - 1)/3 in a test at constant cell stress. Where it
//! shows: an eps_v-only offset that follows the shape of the stress ratio.
//!
//! Parameter: m in % of volumetric strain per unit of (p - p0)/sigma_r (null 0).

use super::{check_values, Level, Mechanism, MechanismParam, ParamRole, EPS_V, RATIO};
use crate::diagnose::layout::TestLayout;
use crate::diagnose::DiagnoseError;

/// The membrane penetration mechanism (measurement level).
pub struct MembranePenetration;

impl Mechanism for MembranePenetration {
    fn name(&self) -> &'static str {
        "membrane"
    }

    fn description(&self) -> &'static str {
        "membrane penetration: apparent extra contraction proportional to the mean-stress \
         change; an eps_v-only offset shaped like the stress ratio"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "pct",
            unit: "% eps_v per unit (p-p0)/sigma_r",
            null_value: 0.0,
            lower: 0.0,
            upper: 0.5,
            role: ParamRole::Amplitude { probe: 0.1 },
        }]
    }

    fn level(&self) -> Level {
        Level::Measurement
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        0.15
    }

    fn apply_measurement(
        &self,
        phi: &[f64],
        _layout: &TestLayout,
        history: &mut [Vec<f64>],
    ) -> Result<(), DiagnoseError> {
        check_values(self, phi)?;
        let m = phi[0] * 0.01;
        if m == 0.0 {
            return Ok(());
        }
        for row in history.iter_mut() {
            row[EPS_V] += m * (row[RATIO] - 1.0) / 3.0;
        }
        Ok(())
    }
}
