//! Rolling / twisting resistance (grain shape) when the base contact law lacks it: moments at
//! the contacts raise the peak friction and, through stress-dilatancy, the dilation. Where it
//! shows: peak too low, dilatancy too weak. Modelled as an extra peak friction excess
//! dphi_r (degrees), consumed by dilation like the base excess. A base model that already
//! calibrates its peak friction absorbs it entirely; it is a candidate where the base holds
//! that friction fixed (e.g. a contact law without moments). At one confining stress it trades
//! off with a cohesion intercept; a second stress separates them (cohesion scales as
//! c / sigma_r, friction does not).
//!
//! Parameter: dphi_r in degrees (null 0). Model level.

use super::{Level, Mechanism, MechanismParam, ParamRole};
use crate::diagnose::layout::TestLayout;

/// The rolling-resistance mechanism (model level).
pub struct RollingResistance;

impl Mechanism for RollingResistance {
    fn name(&self) -> &'static str {
        "rolling_resistance"
    }

    fn description(&self) -> &'static str {
        "rolling/twisting resistance (grain shape) missing from the contact law: peak too low, \
         dilatancy too weak"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "dphi_deg",
            unit: "deg",
            null_value: 0.0,
            lower: 0.0,
            upper: 10.0,
            role: ParamRole::Amplitude { probe: 2.0 },
        }]
    }

    fn level(&self) -> Level {
        Level::Model
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        // Angular natural sands: moments matter whenever the base law has none.
        0.25
    }
}
