//! Grain shape at the boundary through rolling resistance at the platens, a DEM-level
//! mechanism of a specimen between rigid walls (the engine's `dem.wall_rolling_strength`):
//! the grains resist rolling on the platens with strength eta_w (the meaning of eta_m, the
//! grains' beta_m as the stiffness), as angular grains do on a flat surface where spheres
//! roll freely. Where it shows: a stiffer end zone, slightly higher peak and stronger
//! dilation near the platens. Parameter: eta_w (null 0, no rolling resistance at the walls).
//! Model level: the model is rerun with it; it applies to a model between walls
//! (`dem.boundary: walls`) without it.

use super::{Level, Mechanism, MechanismParam, ParamRole};
use crate::diagnose::layout::TestLayout;

/// Rolling resistance at the platens (model level, DEM between walls only).
pub struct WallRolling;

impl Mechanism for WallRolling {
    fn name(&self) -> &'static str {
        "wall_rolling"
    }

    fn description(&self) -> &'static str {
        "grain shape at the platens (DEM between rigid walls: rolling resistance of strength \
         eta_w against the platens): a stiffer end zone, a slightly higher peak"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "eta_w",
            unit: "1",
            null_value: 0.0,
            lower: 0.0,
            // The grains' own eta_m prior is [0, 1].
            upper: 1.0,
            role: ParamRole::Amplitude { probe: 0.5 },
        }]
    }

    fn level(&self) -> Level {
        Level::Model
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        // Angular grains on smooth steel: present, but felt only by the grains at the ends.
        0.1
    }
}
