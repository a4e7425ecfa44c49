//! Rough platens, a DEM-level mechanism of a specimen between rigid walls (the engine's
//! `dem.platen_friction_deg`): the grains grip the two platens with friction angle phi_p
//! instead of sliding on smooth (lubricated) ends. Where it shows: end restraint, as in a
//! laboratory cell without lubricated ends: dead zones under the platens, a higher apparent
//! peak and a stiffer response, a bulging specimen whose volume change the walls' box
//! records. Parameter: phi_p in degrees (null 0, smooth platens). Model level: the model is
//! rerun with the platens rough. It applies to a model whose specimen stands between walls
//! (`dem.boundary: walls`) with smooth platens; a periodic cell has no platens.

use super::{Level, Mechanism, MechanismParam, ParamRole};
use crate::diagnose::layout::TestLayout;

/// The rough-platen mechanism (model level, DEM between walls only).
pub struct PlatenFriction;

impl Mechanism for PlatenFriction {
    fn name(&self) -> &'static str {
        "platen_friction"
    }

    fn description(&self) -> &'static str {
        "rough platens (DEM between rigid walls: grain-platen friction phi_p): end \
         restraint, a higher apparent peak and a stiffer response"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "phi_p",
            unit: "deg",
            null_value: 0.0,
            lower: 0.0,
            // Steel or glass platens against quartz: 10 to 25 degrees (a lubricated end is a
            // few degrees); YADE's contact takes the smaller of the two materials' angles,
            // and a platen rougher than the grains changes little more.
            upper: 25.0,
            // Measured with YADE's and demcal's walls (bench/walls): 20 degrees raise the
            // 1000-grain specimen's peak ratio by 0.15 to 0.2 at 0.2 MPa.
            role: ParamRole::Amplitude { probe: 15.0 },
        }]
    }

    fn level(&self) -> Level {
        Level::Model
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        // Unlubricated ends are the laboratory's usual set-up: as common as a bedding error.
        0.2
    }
}
