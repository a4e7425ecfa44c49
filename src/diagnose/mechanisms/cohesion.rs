//! Inter-particle cohesion / cementation: a cohesion intercept c in the Mohr-Coulomb strength,
//! sigma_a = sigma_r K + 2 c sqrt(K), mobilised with the friction. Where it shows: a higher
//! ratio at low confining stress (the term scales as c/sigma_r), a stiffer start and a brittle
//! peak; dilatancy is governed by the frictional part only (Rowe's relation for c-phi soils),
//! so the ratio rises without extra dilation. At a single confining stress it trades off with
//! friction; a second stress separates them.
//!
//! Parameter: c in kPa (null 0). Model level: the model is rerun with the term.

use super::{Level, Mechanism, MechanismParam, ParamRole};
use crate::diagnose::layout::TestLayout;

/// The cohesion mechanism (model level).
pub struct Cohesion;

/// Stress ratio with a mobilised cohesion: the frictional ratio `k_mob` plus
/// 2 (c h / sigma_r) sqrt(k_mob), `mobilisation` h in [0, 1].
pub fn ratio_with_cohesion(
    k_mob: f64,
    mobilisation: f64,
    cohesion_pa: f64,
    confining_pa: f64,
) -> f64 {
    k_mob + 2.0 * cohesion_pa * mobilisation / confining_pa * k_mob.sqrt()
}

impl Mechanism for Cohesion {
    fn name(&self) -> &'static str {
        "cohesion"
    }

    fn description(&self) -> &'static str {
        "inter-particle cohesion / cementation: higher ratio at low stress, stiffer start, \
         brittle peak, no extra dilation"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "kpa",
            unit: "kPa",
            null_value: 0.0,
            lower: 0.0,
            upper: 50.0,
            role: ParamRole::Amplitude { probe: 5.0 },
        }]
    }

    fn level(&self) -> Level {
        Level::Model
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        // A clean sand is rarely cemented.
        0.08
    }
}
