//! Grain crushing: breakage adds plastic contraction that grows with the stress level and the
//! mobilisation, and it erodes the interlocking that gives the peak. Where it shows: extra
//! contraction and a lower peak, more so at high confining stress.
//!
//! Parameter: the crushing contraction rate b, d eps_v/d eps_a at the reference stress
//! 0.2 MPa and full mobilisation (null 0); it scales with sigma_r / 0.2 MPa. Model level.

use super::{Level, Mechanism, MechanismParam, ParamRole};
use crate::diagnose::layout::TestLayout;

/// Reference stress of the crushing rate, Pa.
pub const REFERENCE_PA: f64 = 0.2e6;

/// The crushing mechanism (model level).
pub struct Crushing;

/// Crushing contraction rate d eps_v / d eps_a at confining stress `confining_pa` and
/// mobilisation `mobilisation` in [0, 1].
pub fn contraction_rate(rate: f64, confining_pa: f64, mobilisation: f64) -> f64 {
    rate * (confining_pa / REFERENCE_PA) * mobilisation
}

impl Mechanism for Crushing {
    fn name(&self) -> &'static str {
        "crushing"
    }

    fn description(&self) -> &'static str {
        "grain crushing: extra contraction growing with stress and mobilisation, lower peak"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "rate",
            unit: "d eps_v/d eps_a at 0.2 MPa",
            null_value: 0.0,
            lower: 0.0,
            upper: 0.3,
            role: ParamRole::Amplitude { probe: 0.05 },
        }]
    }

    fn level(&self) -> Level {
        Level::Model
    }

    fn plausibility(&self, layout: &TestLayout) -> f64 {
        // Quartz sands crush noticeably from a few MPa; rare at 0.1-0.5 MPa.
        let max_pa = layout
            .segments
            .iter()
            .map(|s| s.confining_pa)
            .fold(0.0, f64::max);
        (0.05 + 0.3 * (max_pa / 5e6)).min(0.5)
    }
}
