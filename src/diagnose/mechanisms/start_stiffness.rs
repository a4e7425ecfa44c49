//! Stiffer or softer start than the base model: the small-strain stiffness differs (fabric,
//! ageing, a contact law too soft or too stiff at small overlaps), fading over the first
//! ~0.3 % of axial strain. Modelled as the hardening strain scaled by
//! 10^(-s exp(-eps_a / 0.3 %)): s > 0 a stiffer start, s < 0 a softer one.
//!
//! Parameter: s, log10 of the small-strain stiffness factor (null 0). Model level.

use super::{Level, Mechanism, MechanismParam, ParamRole};
use crate::diagnose::layout::TestLayout;

/// Axial strain over which the start's extra stiffness fades (fraction).
pub const FADE_STRAIN: f64 = 0.003;

/// The start-stiffness mechanism (model level).
pub struct StartStiffness;

/// Factor on the hardening strain at axial strain `eps_a` for log10 factor `s` (1 at s = 0).
pub fn hardening_strain_factor(s: f64, eps_a: f64) -> f64 {
    if s == 0.0 {
        return 1.0;
    }
    10f64.powf(-s * (-eps_a / FADE_STRAIN).exp())
}

impl Mechanism for StartStiffness {
    fn name(&self) -> &'static str {
        "start_stiffness"
    }

    fn description(&self) -> &'static str {
        "stiffer or softer start: small-strain stiffness off by a factor, fading over the \
         first ~0.3 % axial strain"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "log10_factor",
            unit: "log10(-)",
            null_value: 0.0,
            lower: -0.5,
            upper: 0.5,
            role: ParamRole::Amplitude { probe: 0.2 },
        }]
    }

    fn level(&self) -> Level {
        Level::Model
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        0.15
    }
}
