//! Artefact at the end of a recording: the last steps of an interpolated or digitised curve
//! flatten the volumetric strain (the Toyoura 0.2 MPa obs100 file's last ~5 steps go from
//! dilating at -0.7 to +0.02). Modelled as the eps_v increments tapered linearly to zero over
//! the last n steps of each segment, so the diagnosis can tell an artefact of the recording
//! from physics; when it wins, the report recommends masking those steps instead.
//!
//! Parameter: n, the number of flattened steps (continuous, null 0).

use super::{check_values, Level, Mechanism, MechanismParam, ParamRole, EPS_V};
use crate::diagnose::layout::TestLayout;
use crate::diagnose::DiagnoseError;

/// The end-of-recording artefact (measurement level).
pub struct EndArtefact;

/// Factor on the eps_v increment of 1-based step `k` of `n_steps` for `n` flattened steps.
pub fn taper(k: usize, n_steps: usize, n: f64) -> f64 {
    if n <= 0.0 {
        return 1.0;
    }
    ((n_steps - k) as f64 / n).clamp(0.0, 1.0)
}

impl Mechanism for EndArtefact {
    fn name(&self) -> &'static str {
        "end_artefact"
    }

    fn description(&self) -> &'static str {
        "artefact at the end of the recording (interpolation/digitising): eps_v flattens over \
         the last steps; mask them rather than blaming physics"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "steps",
            unit: "loading steps",
            null_value: 0.0,
            lower: 0.0,
            upper: 20.0,
            role: ParamRole::Amplitude { probe: 5.0 },
        }]
    }

    fn level(&self) -> Level {
        Level::Measurement
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        0.1
    }

    fn apply_measurement(
        &self,
        phi: &[f64],
        layout: &TestLayout,
        history: &mut [Vec<f64>],
    ) -> Result<(), DiagnoseError> {
        check_values(self, phi)?;
        let n = phi[0];
        if n == 0.0 {
            return Ok(());
        }
        for (i, seg) in layout.segments.iter().enumerate() {
            let rows = &mut history[layout.rows_of(i)];
            // Rows before the taper stay bit-identical; the tapered ones accumulate from there.
            let mut previous_base = 0.0;
            let mut measured = 0.0;
            for (j, row) in rows.iter_mut().enumerate() {
                let factor = taper(j + 1, seg.n_steps, n);
                let base = row[EPS_V];
                if factor < 1.0 {
                    measured += factor * (base - previous_base);
                    row[EPS_V] = measured;
                } else {
                    measured = base;
                }
                previous_base = base;
            }
        }
        Ok(())
    }
}
