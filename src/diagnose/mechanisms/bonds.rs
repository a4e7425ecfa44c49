//! Fragile cohesive bonds between grains, a DEM-level mechanism (the engine's
//! `dem.cohesion_pa`, as YADE's `CohFrictMat`): the contacts present at the end of the
//! isotropic compaction are bonded, each holding tension and extra shear up to
//! C min(R1, R2)^2, and a bond that breaks never re-forms. Where it shows: a stiffer start,
//! a higher and earlier peak, more dilation (`docs/validation.md`, cohesive bonds: at 0.2 MPa
//! C = 2e5 Pa barely moves the peak, 2e6 Pa raises it by about 1 and brings it to the first
//! 0.1 %).
//!
//! Unlike `cohesion` (a cohesion intercept of the stand-in's stress-dilatancy law), this is
//! the grain-scale bond, so only a model with a DEM implements it. Parameter: C in MPa
//! (null 0). Model level: the model is rerun with the bonds.

use super::{Level, Mechanism, MechanismParam, ParamRole};
use crate::diagnose::layout::TestLayout;

/// The bonded-contact mechanism (model level, DEM only).
pub struct Bonds;

/// Pa per unit of the mechanism's parameter `c_mpa`.
pub const PA_PER_UNIT: f64 = 1e6;

impl Mechanism for Bonds {
    fn name(&self) -> &'static str {
        "bonds"
    }

    fn description(&self) -> &'static str {
        "fragile cohesive bonds between grains (DEM, as YADE's CohFrictMat): stiffer start, \
         higher and earlier peak, more dilation"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "c_mpa",
            unit: "MPa",
            null_value: 0.0,
            lower: 0.0,
            upper: 5.0,
            // Large enough that the signature stands above the trajectory's chaotic scatter
            // (a weak bond, C ~ the confining stress, mostly breaks in the first step).
            role: ParamRole::Amplitude { probe: 1.0 },
        }]
    }

    fn level(&self) -> Level {
        Level::Model
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        // A clean sand is rarely cemented (as for the cohesion intercept).
        0.08
    }
}
