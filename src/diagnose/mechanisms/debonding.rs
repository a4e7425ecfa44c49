//! Loss of cementation bonds after the peak (destructuration of a bonded sand): after a
//! bond-yield strain eps_b the bonds break progressively and the destructured zone shears at
//! critical state (the critical stress ratio, no further volume change), while the rest of the
//! specimen keeps the homogeneous response. The share of the specimen whose response the bonds
//! control grows with the bond strength relative to the confinement, f = c_b / sigma_r (capped
//! at 0.8): a bonded sand is brittle at low confining stress and ductile at high (Coop &
//! Atkinson 1993, Geotechnique 43:53; Cuccovillo & Coop 1999, Geotechnique 49:741). Where it
//! shows: post-peak, the ratio softens towards critical state and the global eps_v flattens.
//!
//! At one confining stress this is the same specimen-average response as shear-band
//! localisation with band fraction c_b / sigma_r (an exact confound of the pair, not of a base
//! parameter); the band fraction does not depend on sigma_r while the destructured share falls
//! as 1/sigma_r, so a second confining stress separates them.
//!
//! Parameters: the bond strength c_b in kPa (null 0) and the bond-yield strain in %. Applied
//! to the history like [`super::localisation`] (no model rerun).

use super::localisation::{mix_critical_zones, onset_param};
use super::{check_values, Level, Mechanism, MechanismParam, ParamRole};
use crate::diagnose::layout::TestLayout;
use crate::diagnose::DiagnoseError;

/// Largest destructured share of the specimen.
pub const MAX_SHARE: f64 = 0.8;

/// The debonding mechanism (history level, no rerun).
pub struct Debonding;

/// Destructured share of the specimen for bond strength `bond_kpa` at confining stress
/// `confining_pa`: c_b / sigma_r, capped at [`MAX_SHARE`].
pub fn destructured_share(bond_kpa: f64, confining_pa: f64) -> f64 {
    (bond_kpa * 1e3 / confining_pa).min(MAX_SHARE)
}

impl Mechanism for Debonding {
    fn name(&self) -> &'static str {
        "debonding"
    }

    fn description(&self) -> &'static str {
        "loss of cementation bonds after peak: a destructured zone of share c_b/sigma_r goes \
         to critical state; the ratio softens and the global eps_v flattens, less so at high \
         confining stress"
    }

    fn params(&self) -> Vec<MechanismParam> {
        vec![
            MechanismParam {
                name: "bond_kpa",
                unit: "kPa",
                null_value: 0.0,
                lower: 0.0,
                upper: 160.0,
                role: ParamRole::Amplitude { probe: 60.0 },
            },
            onset_param(),
        ]
    }

    fn level(&self) -> Level {
        Level::Measurement
    }

    fn plausibility(&self, _layout: &TestLayout) -> f64 {
        // A clean sand is rarely cemented (as for the cohesion intercept).
        0.08
    }

    fn apply_measurement(
        &self,
        phi: &[f64],
        layout: &TestLayout,
        history: &mut [Vec<f64>],
    ) -> Result<(), DiagnoseError> {
        check_values(self, phi)?;
        let (bond_kpa, onset) = (phi[0], phi[1] * 0.01);
        if bond_kpa == 0.0 {
            return Ok(());
        }
        mix_critical_zones(history, layout, onset, |seg| {
            destructured_share(bond_kpa, seg.confining_pa)
        });
        Ok(())
    }
}
