//! A denser initial state than the packing's, a DEM-level mechanism (the engine's
//! `dem.initial_void_ratio`): each specimen is prepared from the packing to the void ratio
//! e_packing - de0 by the authors' friction reduction with its own material, then compacted
//! and sheared as before. Where it shows: a stiffer start, a higher and earlier peak, an
//! earlier and stronger dilation, the same critical state (a denser sand dilates more to
//! reach it). A laboratory specimen's density is known to a few hundredths of a void ratio,
//! and a DEM packing of another fabric need not match it at all.
//!
//! Its signature can resemble the cohesive bonds' at one confining stress (both raise and
//! advance the peak): a second stress separates them (DISCREPANCY.md). Parameter: de0, the
//! densification below the packing's void ratio (null 0). Model level: the model is rerun
//! with the specimens prepared denser.

use super::{Level, Mechanism, MechanismParam, ParamRole};
use crate::diagnose::layout::TestLayout;

/// The denser-start mechanism (model level, DEM only).
pub struct InitialDensity;

impl Mechanism for InitialDensity {
    fn name(&self) -> &'static str {
        "initial_density"
    }

    fn description(&self) -> &'static str {
        "a denser initial state than the packing's (DEM: specimens prepared to a lower void \
         ratio before the compaction): stiffer start, higher and earlier peak, stronger \
         dilation"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![MechanismParam {
            name: "de0",
            unit: "void ratio",
            null_value: 0.0,
            lower: 0.0,
            // From a medium towards a dense packing of the scaled Toyoura grading: on the
            // 200-grain test packing (e 0.654) friction reduction reaches 0.565 with YADE's HM
            // set but stops at 0.578 with a softer one (Ec 2e9, mu 28), so 0.06 stays within
            // reach (docs/validation.md).
            upper: 0.06,
            // A densification whose signature stands above the trajectory's chaotic scatter
            // (e 0.654 to 0.615: the peak ratio up by about 0.2 at 0.2 MPa).
            role: ParamRole::Amplitude { probe: 0.04 },
        }]
    }

    fn level(&self) -> Level {
        Level::Model
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        // The packing's density is a choice of the modeller, rarely matched to the
        // specimen's; as common as a bedding error.
        0.2
    }
}
