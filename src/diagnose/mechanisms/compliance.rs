//! Bedding / axial (machine) compliance: the measured axial strain includes a deformation of
//! the load train and of the bedding at the platens that grows with the deviator stress,
//! eps_a,meas = eps_a + q / K_m, with q = (sigma_a/sigma_r - 1) sigma_r. Where it shows: the
//! initial slope is too soft and the whole curve is pushed to larger measured strain.
//!
//! Parameter: the compliance 1/K_m in 1/GPa (null 0). The recording's steps are at measured
//! strain, so the base history is read at the specimen strain eps_a = eps_a,meas - q/K_m by
//! linear interpolation between its loading steps (and the unloaded origin).

use super::{check_values, with_origin, Level, Mechanism, MechanismParam, ParamRole, EPS_V, RATIO};
use crate::diagnose::layout::TestLayout;
use crate::diagnose::DiagnoseError;

/// The compliance mechanism (measurement level).
pub struct Compliance;

impl Mechanism for Compliance {
    fn name(&self) -> &'static str {
        "compliance"
    }

    fn description(&self) -> &'static str {
        "bedding / axial compliance: measured axial strain = specimen strain + q/K_m; \
         initial slope too soft, curve shifted to larger strain"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "per_gpa",
            unit: "1/GPa",
            null_value: 0.0,
            lower: 0.0,
            upper: 10.0,
            role: ParamRole::Amplitude { probe: 2.0 },
        }]
    }

    fn level(&self) -> Level {
        Level::Measurement
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        // Bedding errors are common in triaxial tests without local strain gauges.
        0.2
    }

    fn apply_measurement(
        &self,
        phi: &[f64],
        layout: &TestLayout,
        history: &mut [Vec<f64>],
    ) -> Result<(), DiagnoseError> {
        check_values(self, phi)?;
        let per_pa = phi[0] * 1e-9;
        if per_pa == 0.0 {
            return Ok(());
        }
        for (i, seg) in layout.segments.iter().enumerate() {
            let rows = &mut history[layout.rows_of(i)];
            let (eps_a, ratio, eps_v) = with_origin(rows, seg.axial_strain_step);
            // Measured strain of each specimen state; kept increasing (a softening steep
            // enough to make it fall would be an unloading of the load train, not modelled).
            let mut measured = Vec::with_capacity(eps_a.len());
            let mut last = f64::NEG_INFINITY;
            for k in 0..eps_a.len() {
                let m = eps_a[k] + (ratio[k] - 1.0) * seg.confining_pa * per_pa;
                last = if m > last { m } else { last + 1e-15 };
                measured.push(last);
            }
            let mut k = 0;
            for (j, row) in rows.iter_mut().enumerate() {
                let target = (j + 1) as f64 * seg.axial_strain_step;
                while k + 2 < measured.len() && measured[k + 1] < target {
                    k += 1;
                }
                let span = measured[k + 1] - measured[k];
                let t = ((target - measured[k]) / span).clamp(0.0, 1.0);
                row[RATIO] = ratio[k] + t * (ratio[k + 1] - ratio[k]);
                row[EPS_V] = eps_v[k] + t * (eps_v[k + 1] - eps_v[k]);
            }
        }
        Ok(())
    }
}
