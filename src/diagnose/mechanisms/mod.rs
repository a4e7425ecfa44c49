//! The catalogue of candidate mechanisms: each a real model extension with 1-2 parameters, a
//! null value that switches it off, an admissible range, a plausibility prior, and whether it
//! needs a model (DEM) rerun. All are declared in [`catalogue`]; a new mechanism is one new
//! file implementing [`Mechanism`] plus one line there.
//!
//! Measurement-level mechanisms (compliance, membrane penetration, localisation, debonding,
//! end artefact) map the base model's history to the measured one, so any model's stored
//! trajectories can be extended without rerunning it. Model-level ones (cohesion, crushing,
//! rolling resistance, start stiffness, bonds, initial density, platen friction, rolling at
//! the walls) change the
//! constitutive response: the model itself implements them
//! ([`crate::diagnose::model::DiagnosableModel::supports`]); the stand-in model calls the
//! formulas kept in their files, the DEM runs its bonds, prepares its specimens denser and roughens its platens.
//!
//! Histories in diagnose have two columns: [`RATIO`] (sigma_a/sigma_r) and [`EPS_V`]
//! (volumetric strain, fraction, compression positive), one row per loading step.

pub mod bonds;
pub mod cohesion;
pub mod compliance;
pub mod crushing;
pub mod debonding;
pub mod end_artefact;
pub mod initial_density;
pub mod localisation;
pub mod membrane;
pub mod platen_friction;
pub mod rolling_resistance;
pub mod start_stiffness;
pub mod wall_rolling;

use serde::{Deserialize, Serialize};

use super::layout::TestLayout;
use super::DiagnoseError;

/// Column of the stress ratio sigma_a/sigma_r in a diagnose history row.
pub const RATIO: usize = 0;
/// Column of the volumetric strain (fraction, compression positive) in a history row.
pub const EPS_V: usize = 1;

/// Whether a mechanism acts on the measurement (no rerun) or inside the model (rerun).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Level {
    /// Applied to a stored history: no model rerun.
    Measurement,
    /// Changes the constitutive response: the model must be rerun with the term switched on.
    Model,
}

/// How a parameter enters the ranking's signature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ParamRole {
    /// Its null value switches the mechanism off; the signature is the secant from the null
    /// value to `probe`, and the score test estimates its size.
    Amplitude { probe: f64 },
    /// Only matters once the amplitude is off null (e.g. an onset strain); the score test is
    /// maximised over `grid`.
    Shape { grid: Vec<f64> },
}

/// One parameter of a mechanism.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MechanismParam {
    /// Short name; the full parameter name is `mechanism.name`.
    pub name: &'static str,
    /// Unit, for reports.
    pub unit: &'static str,
    /// The value that switches the mechanism off (amplitude) or a harmless default (shape).
    pub null_value: f64,
    /// Admissible range (also the uniform prior of the recalibration).
    pub lower: f64,
    pub upper: f64,
    pub role: ParamRole,
}

/// A candidate piece of missing physics.
pub trait Mechanism: Send + Sync {
    /// Catalogue name (snake case), e.g. `compliance`.
    fn name(&self) -> &'static str;
    /// Plain-language description: what it is and where it shows.
    fn description(&self) -> &'static str;
    /// Its 1-2 parameters.
    fn params(&self) -> Vec<MechanismParam>;
    /// Where it acts.
    fn level(&self) -> Level;
    /// Prior probability that this mechanism is present in a test of this layout (material and
    /// stress level), used in the ranking's log-odds.
    fn plausibility(&self, layout: &TestLayout) -> f64;
    /// Measurement-level mechanisms: turn the base history (rows x [ratio, eps_v]) into the
    /// measured one, in place. Model-level mechanisms keep this default, an error (the model
    /// applies them).
    fn apply_measurement(
        &self,
        _phi: &[f64],
        _layout: &TestLayout,
        _history: &mut [Vec<f64>],
    ) -> Result<(), DiagnoseError> {
        Err(needs_model(self.name()))
    }

    /// Whether `phi` is the null value (mechanism switched off).
    fn is_null(&self, phi: &[f64]) -> bool {
        self.params()
            .iter()
            .zip(phi)
            .any(|(p, v)| matches!(p.role, ParamRole::Amplitude { .. }) && *v == p.null_value)
    }

    /// `mechanism.param` names, in order.
    fn full_param_names(&self) -> Vec<String> {
        self.params()
            .iter()
            .map(|p| format!("{}.{}", self.name(), p.name))
            .collect()
    }

    /// The null vector (every parameter at its null value).
    fn null_values(&self) -> Vec<f64> {
        self.params().iter().map(|p| p.null_value).collect()
    }
}

/// Every candidate, in the fixed order in which they are applied and reported.
pub fn catalogue() -> Vec<&'static dyn Mechanism> {
    vec![
        &compliance::Compliance,
        &membrane::MembranePenetration,
        &localisation::Localisation,
        &debonding::Debonding,
        &end_artefact::EndArtefact,
        &cohesion::Cohesion,
        &crushing::Crushing,
        &rolling_resistance::RollingResistance,
        &start_stiffness::StartStiffness,
        &bonds::Bonds,
        &initial_density::InitialDensity,
        &platen_friction::PlatenFriction,
        &wall_rolling::WallRolling,
    ]
}

/// The catalogue entry called `name`.
pub fn find(name: &str) -> Result<&'static dyn Mechanism, DiagnoseError> {
    catalogue()
        .into_iter()
        .find(|m| m.name() == name)
        .ok_or_else(|| {
            let known: Vec<&str> = catalogue().iter().map(|m| m.name()).collect();
            DiagnoseError::InvalidInput(format!(
                "unknown mechanism '{name}': expected one of {known:?}"
            ))
        })
}

/// Position of a mechanism in the catalogue (fixes the order of application).
pub fn catalogue_index(name: &str) -> usize {
    catalogue()
        .iter()
        .position(|m| m.name() == name)
        .unwrap_or(usize::MAX)
}

/// Checks `phi` has one value per parameter, each finite and inside its admissible range.
pub fn check_values(m: &dyn Mechanism, phi: &[f64]) -> Result<(), DiagnoseError> {
    let params = m.params();
    if phi.len() != params.len() {
        return Err(DiagnoseError::InvalidInput(format!(
            "mechanism '{}': expected {} parameter values, got {}",
            m.name(),
            params.len(),
            phi.len()
        )));
    }
    for (p, v) in params.iter().zip(phi) {
        if !v.is_finite() || *v < p.lower || *v > p.upper {
            return Err(DiagnoseError::InvalidInput(format!(
                "mechanism '{}': parameter {} = {v} outside its admissible range [{}, {}] {}",
                m.name(),
                p.name,
                p.lower,
                p.upper,
                p.unit
            )));
        }
    }
    Ok(())
}

/// Error for a model-level mechanism asked to act on a stored history.
pub(crate) fn needs_model(name: &str) -> DiagnoseError {
    DiagnoseError::InvalidInput(format!(
        "mechanism '{name}' changes the constitutive response: the model must run it \
         (it cannot be applied to a stored history)"
    ))
}

/// Extends one segment's rows with the unloaded origin (axial strain 0, ratio 1, eps_v 0):
/// returns (axial strains, ratios, eps_v) of length n + 1.
pub(crate) fn with_origin(
    rows: &[Vec<f64>],
    axial_strain_step: f64,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = rows.len();
    let mut eps_a = Vec::with_capacity(n + 1);
    let mut ratio = Vec::with_capacity(n + 1);
    let mut eps_v = Vec::with_capacity(n + 1);
    eps_a.push(0.0);
    ratio.push(1.0);
    eps_v.push(0.0);
    for (k, r) in rows.iter().enumerate() {
        eps_a.push((k + 1) as f64 * axial_strain_step);
        ratio.push(r[RATIO]);
        eps_v.push(r[EPS_V]);
    }
    (eps_a, ratio, eps_v)
}

#[cfg(test)]
mod tests;
