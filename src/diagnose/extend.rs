//! Extend and verify: add one candidate to the current model, recalibrate on (theta, phi_c)
//! with the same frozen noise model, warm-started at the current best point with the
//! candidate's estimated size (importance weights corrected for the proposal), and accept
//! when ln Bayes factor > 3, the residual energy in the flagged blocks falls by at least half
//! and no new block is flagged. The energy is counted above its noise floor: n standardised
//! cells carry an energy of about n even for a perfect model, so "falls by half" is read as
//! the excess energy E - n falling by at least half (a model cannot beat the noise). Where a recording at another confining stress exists, the
//! prediction of it is checked before and after ([`prediction_check`]).

use serde::{Deserialize, Serialize};

use super::calibrate::{calibrate, extended_prior, CalibrationOptions};
use super::ensemble::Ensemble;
use super::locate::{locate, LocateOptions, MismatchMap};
use super::model::{DiagnosableModel, ExtendedModel};
use super::noise::FrozenNoise;
use super::rank::Candidate;
use super::stored::{calibrate_stored, StoredOptions};
use super::DiagnoseError;
use crate::filter::Prior;

/// Acceptance rule of the method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AcceptanceRule {
    /// ln Bayes factor the extension must exceed.
    pub min_ln_bayes_factor: f64,
    /// Share of the flagged blocks' residual energy it must remove.
    pub min_energy_drop: f64,
}

impl Default for AcceptanceRule {
    fn default() -> Self {
        AcceptanceRule {
            min_ln_bayes_factor: 3.0,
            min_energy_drop: 0.5,
        }
    }
}

/// Posterior of one added parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamPosterior {
    pub name: String,
    pub mean: f64,
    pub sd: f64,
    pub q025: f64,
    pub q975: f64,
}

/// What adding one mechanism did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Extension {
    pub mechanism: String,
    /// All mechanisms of the extended model (earlier additions + this one).
    pub mechanisms: Vec<String>,
    pub ln_bayes_factor: f64,
    /// Residual energy (sum of squared standardised residuals at the posterior-mean
    /// prediction) in the blocks flagged before ([`MismatchMap::focus_cells`]), before and
    /// after.
    pub flagged_energy_before: f64,
    pub flagged_energy_after: f64,
    /// Cells in those blocks: the energy a perfect model leaves (the noise floor).
    pub flagged_cells: usize,
    /// Share of the excess energy (E - n) removed: 1 - max(E_after - n, 0) / (E_before - n).
    pub excess_energy_drop: f64,
    /// Total residual energy over all unmasked cells, before and after.
    pub total_energy_before: f64,
    pub total_energy_after: f64,
    /// Blocks flagged after that were not flagged before (segment, regime label, observable).
    pub new_flags: Vec<String>,
    pub added_params: Vec<ParamPosterior>,
    pub accepted: bool,
    /// Why not, when not accepted.
    pub reasons: Vec<String>,
}

fn energy(
    observed: &[Vec<f64>],
    sim: &[Vec<f64>],
    noise: &FrozenNoise,
    cells: &[[bool; 2]],
) -> f64 {
    noise
        .standardise(observed, sim)
        .iter()
        .zip(cells)
        .map(|(z, c)| {
            (if c[0] { z[0] * z[0] } else { 0.0 }) + (if c[1] { z[1] * z[1] } else { 0.0 })
        })
        .sum()
}

/// Unit-cube warm-start points of the extended model: the current model's best particles
/// (by weight) with the candidate's estimate, placed by parameter name.
fn warm_starts(
    current: &Ensemble,
    ext_names: &[String],
    ext_prior: &Prior,
    candidate: &Candidate,
    mech_names: &[String],
) -> Result<Vec<Vec<f64>>, DiagnoseError> {
    let mut order: Vec<usize> = (0..current.len()).collect();
    order.sort_by(|&a, &b| current.log_weights[b].total_cmp(&current.log_weights[a]));
    let mut out = Vec::new();
    for &i in order.iter().take(2) {
        let mut theta = Vec::with_capacity(ext_names.len());
        for name in ext_names {
            if let Some(j) = current.param_names.iter().position(|n| n == name) {
                theta.push(current.params[i][j]);
            } else if let Some(k) = mech_names.iter().position(|n| n == name) {
                theta.push(candidate.estimate[k]);
            } else {
                return Err(DiagnoseError::InvalidInput(format!(
                    "warm start: no value for parameter '{name}'"
                )));
            }
        }
        out.push(
            ext_prior
                .to_unit(&theta)
                .map_err(|e| DiagnoseError::Filter(e.to_string()))?,
        );
    }
    Ok(out)
}

/// Recalibrates the base model with model-level mechanisms outside diagnose (the DEM: a
/// calibration of its own through the stage pipeline) and hands the result back as a stored
/// ensemble, so diagnose knows nothing of how the model runs.
pub trait RecalibrationPort: Sync {
    /// Calibrates base + the model-level `mechanisms` (catalogue names) from their priors (the
    /// base prior, each mechanism's admissible range) on the diagnosis's recording and returns
    /// the result weighted under the frozen noise, its parameters the base ones followed by
    /// the mechanisms' `full_param_names`, by name.
    fn recalibrate(&self, mechanisms: &[&str]) -> Result<Ensemble, DiagnoseError>;
}

/// How an extended model is recalibrated.
#[derive(Clone, Copy)]
pub enum Recalibration<'a> {
    /// Rerun the model for every particle ([`calibrate`]): the stand-in, cheap models.
    Rerun(&'a CalibrationOptions),
    /// Reuse the base calibration's stored trajectories (measurement-level mechanisms only, no
    /// model rerun: the DEM path).
    Stored {
        base: &'a Ensemble,
        opts: &'a StoredOptions,
    },
    /// Model-level mechanisms through a [`RecalibrationPort`] (the DEM's own pipeline); the
    /// measurement-level ones added before are not carried over, so the extension holds
    /// model-level mechanisms only.
    Port(&'a dyn RecalibrationPort),
}

/// Adds `candidate` to `base` + `added` and verifies it.
#[allow(clippy::too_many_arguments)]
pub fn extend(
    base: &dyn DiagnosableModel,
    base_prior: &Prior,
    added: &[String],
    current: &Ensemble,
    current_map: &MismatchMap,
    candidate: &Candidate,
    observed: &[Vec<f64>],
    noise: &FrozenNoise,
    recalibration: Recalibration,
    locate_opts: &LocateOptions,
    rule: &AcceptanceRule,
) -> Result<(Extension, Ensemble, MismatchMap), DiagnoseError> {
    let mut names: Vec<&str> = added.iter().map(|s| s.as_str()).collect();
    names.push(candidate.mechanism.as_str());
    let ext = ExtendedModel::new(base, &names)?;
    let mech = super::mechanisms::find(&candidate.mechanism)?;
    let mech_names = mech.full_param_names();
    let layout = base.layout();
    let ensemble = match recalibration {
        Recalibration::Rerun(calibration) => {
            let prior = extended_prior(base_prior, &ext)?;
            let starts = warm_starts(current, &ext.param_names(), &prior, candidate, &mech_names)?;
            calibrate(
                &ext,
                &prior,
                observed,
                &current.masked,
                noise,
                calibration,
                &starts,
            )?
        }
        // `stored` may already carry model-level mechanisms (a port's ensemble): only the
        // measurement-level ones are applied to its trajectories.
        Recalibration::Stored { base: stored, opts } => {
            let mut measurement = Vec::new();
            for n in &names {
                let m = super::mechanisms::find(n)?;
                if m.level() == super::mechanisms::Level::Measurement {
                    measurement.push(*n);
                } else if !m
                    .full_param_names()
                    .iter()
                    .all(|p| stored.param_names.contains(p))
                {
                    return Err(DiagnoseError::InvalidInput(format!(
                        "stored recalibration: the stored ensemble does not carry mechanism '{n}'"
                    )));
                }
            }
            calibrate_stored(stored, layout, &measurement, observed, noise, opts)?
                .in_param_order(&ext.param_names())?
        }
        Recalibration::Port(port) => {
            if names.iter().any(|n| {
                super::mechanisms::find(n)
                    .is_ok_and(|m| m.level() == super::mechanisms::Level::Measurement)
            }) {
                return Err(DiagnoseError::InvalidInput(format!(
                    "{}: a model-level recalibration cannot carry the measurement-level \
                     mechanisms added before ({added:?})",
                    candidate.mechanism
                )));
            }
            port.recalibrate(&names)?
                .in_param_order(&ext.param_names())?
        }
    };
    let map_after = locate(&ensemble, observed, noise, layout, locate_opts)?;

    let n_rows = layout.n_rows();
    let flagged = current_map.focus_cells(n_rows);
    let all: Vec<[bool; 2]> = current.masked.iter().map(|m| [!m, !m]).collect();
    let before = current.mean_history();
    let after = ensemble.mean_history();
    let flagged_energy_before = energy(observed, &before, noise, &flagged);
    let flagged_energy_after = energy(observed, &after, noise, &flagged);
    let ln_bayes_factor = ensemble.log_evidence - current.log_evidence;
    let old = current_map.flagged_keys();
    let new_flags: Vec<String> = map_after
        .flagged()
        .filter(|b| !old.contains(&(b.segment, b.regime, b.observable)))
        .map(|b| {
            format!(
                "{} {} ({})",
                layout.segments[b.segment].label,
                super::locate::OBSERVABLE_NAMES[b.observable],
                b.regime.label()
            )
        })
        .collect();
    let offset = ensemble
        .param_names
        .iter()
        .position(|n| *n == mech_names[0])
        .unwrap_or(0);
    let (mean, sd) = (ensemble.mean(), ensemble.sd());
    let added_params = mech_names
        .iter()
        .enumerate()
        .map(|(k, name)| ParamPosterior {
            name: name.clone(),
            mean: mean[offset + k],
            sd: sd[offset + k],
            q025: ensemble.quantile(offset + k, 0.025),
            q975: ensemble.quantile(offset + k, 0.975),
        })
        .collect();

    let mut reasons = Vec::new();
    if ln_bayes_factor.is_nan() || ln_bayes_factor <= rule.min_ln_bayes_factor {
        reasons.push(format!(
            "ln Bayes factor {ln_bayes_factor:.1} not above {}",
            rule.min_ln_bayes_factor
        ));
    }
    let flagged_cells: usize = flagged
        .iter()
        .zip(&current.masked)
        .filter(|(_, m)| !**m)
        .map(|(c, _)| usize::from(c[0]) + usize::from(c[1]))
        .sum();
    let floor = flagged_cells as f64;
    let excess_before = flagged_energy_before - floor;
    let excess_energy_drop = if excess_before > 0.0 {
        1.0 - (flagged_energy_after - floor).max(0.0) / excess_before
    } else {
        0.0
    };
    if excess_before > 0.0 && excess_energy_drop < rule.min_energy_drop {
        reasons.push(format!(
            "the excess residual energy of the flagged blocks fell by {:.0} %, less than {:.0} %",
            100.0 * excess_energy_drop,
            100.0 * rule.min_energy_drop
        ));
    }
    if !new_flags.is_empty() {
        reasons.push(format!("new blocks flagged: {}", new_flags.join(", ")));
    }
    let extension = Extension {
        mechanism: candidate.mechanism.clone(),
        mechanisms: ext.mechanism_names(),
        ln_bayes_factor,
        flagged_energy_before,
        flagged_energy_after,
        flagged_cells,
        excess_energy_drop,
        total_energy_before: energy(observed, &before, noise, &all),
        total_energy_after: energy(observed, &after, noise, &all),
        new_flags,
        added_params,
        accepted: reasons.is_empty(),
        reasons,
    };
    Ok((extension, ensemble, map_after))
}

/// Prediction of a recording at another confining stress, before and after an extension.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionCheck {
    /// Residual energy (standardised) of the posterior-predictive mean, base model.
    pub energy_base: f64,
    /// The same for the extended model.
    pub energy_extended: f64,
    pub improved: bool,
}

/// Posterior-predictive mean history of `ensemble`'s particles run through `model` (the same
/// model on the other test's layout), using the `top` particles of largest weight.
pub fn predict(
    model: &ExtendedModel,
    ensemble: &Ensemble,
    top: usize,
) -> Result<Vec<Vec<f64>>, DiagnoseError> {
    let mut order: Vec<usize> = (0..ensemble.len()).collect();
    order.sort_by(|&a, &b| ensemble.log_weights[b].total_cmp(&ensemble.log_weights[a]));
    let picked: Vec<usize> = order
        .into_iter()
        .take(top.max(1))
        .filter(|&i| ensemble.log_weights[i].is_finite())
        .collect();
    let lw: Vec<f64> = picked.iter().map(|&i| ensemble.log_weights[i]).collect();
    let w = super::stats::normalise_log_weights(&lw);
    let n_rows = model.layout().n_rows();
    let mut out = vec![vec![0.0; 2]; n_rows];
    for (&i, wi) in picked.iter().zip(&w) {
        let h = model.simulate(&ensemble.params[i])?;
        for (o, r) in out.iter_mut().zip(&h) {
            o[0] += wi * r[0];
            o[1] += wi * r[1];
        }
    }
    Ok(out)
}

/// Calibrated on one recording, predicting another: does the extension predict it better?
pub fn prediction_check(
    base_other: &ExtendedModel,
    base_ensemble: &Ensemble,
    extended_other: &ExtendedModel,
    extended_ensemble: &Ensemble,
    observed_other: &[Vec<f64>],
    noise: &FrozenNoise,
) -> Result<PredictionCheck, DiagnoseError> {
    super::layout::check_history(observed_other, base_other.layout(), 2, "other recording")?;
    let all = vec![[true, true]; observed_other.len()];
    let pb = predict(base_other, base_ensemble, 200)?;
    let pe = predict(extended_other, extended_ensemble, 200)?;
    let energy_base = energy(observed_other, &pb, noise, &all);
    let energy_extended = energy(observed_other, &pe, noise, &all);
    Ok(PredictionCheck {
        energy_base,
        energy_extended,
        improved: energy_extended < energy_base,
    })
}
