//! The statistical loop: gate -> locate -> rank -> extend -> verify, forward selection one
//! mechanism at a time until the gate passes. Verdicts:
//! - `no_discrepancy`: the gate passes on the base calibration ("no detectable discrepancy at
//!   this noise level");
//! - `extended`: at least one mechanism was added and verified;
//! - `ambiguous`: the gate flags but two candidates tie at screening (the data give them the
//!   same support, [`super::rank::Ranking::ambiguous`]) and both verify with ln Bayes factors
//!   within the tie margin, or the leader cannot be told apart from a base parameter (it fails
//!   verification while mostly absorbed by it), or no candidate verifies: "add a test at
//!   another confining stress".

use serde::{Deserialize, Serialize};

use super::calibrate::{calibrate, CalibrationOptions};
use super::ensemble::Ensemble;
use super::extend::{extend, AcceptanceRule, Extension, Recalibration};
use super::gate::{gate, GateOptions, GateResult};
use super::locate::{locate, LocateOptions, MismatchMap};
use super::mechanisms::{self, Level};
use super::model::{DiagnosableModel, ExtendedModel};
use super::noise::FrozenNoise;
use super::rank::{confounds, rank, Confound, RankOptions, Ranking};
use super::stored::StoredOptions;
use super::DiagnoseError;
use crate::filter::Prior;

/// Options of the whole loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnoseOptions {
    pub calibration: CalibrationOptions,
    pub gate: GateOptions,
    pub locate: LocateOptions,
    pub rank: RankOptions,
    pub acceptance: AcceptanceRule,
    /// Most mechanisms added by forward selection.
    pub max_additions: usize,
    /// A candidate whose signature the base absorbs by this share is listed as confounded
    /// (neither detectable nor excludable with these tests).
    pub confound_threshold: f64,
    /// Candidates tried per round when the leader fails verification.
    pub max_tries_per_round: usize,
    /// Rerun the model to recalibrate an extension (cheap models). When false (the DEM),
    /// measurement-level candidates are tried on the stored trajectories, and model-level
    /// ones only through the model's [`super::extend::RecalibrationPort`].
    pub rerun_base: bool,
    /// Options of the stored-trajectory recalibration.
    pub stored: StoredOptions,
}

impl Default for DiagnoseOptions {
    fn default() -> Self {
        DiagnoseOptions {
            calibration: CalibrationOptions::default(),
            gate: GateOptions::default(),
            locate: LocateOptions::default(),
            rank: RankOptions::default(),
            acceptance: AcceptanceRule::default(),
            max_additions: 2,
            max_tries_per_round: 2,
            rerun_base: true,
            stored: StoredOptions::default(),
            confound_threshold: 0.98,
        }
    }
}

/// The verdict of a diagnosis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    NoDiscrepancy,
    Extended,
    Ambiguous,
    /// The base calibration can still fit better: a misfit is not yet missing physics
    /// (set by the caller's adequacy check, never by the loop itself).
    NotConverged,
}

impl Verdict {
    /// The JSON spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Verdict::NoDiscrepancy => "no_discrepancy",
            Verdict::Extended => "extended",
            Verdict::Ambiguous => "ambiguous",
            Verdict::NotConverged => "not_converged",
        }
    }
}

/// One round of the loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Round {
    /// Mechanisms in the model this round started from.
    pub model_mechanisms: Vec<String>,
    pub gate: GateResult,
    pub map: Option<MismatchMap>,
    pub ranking: Option<Ranking>,
    pub tried: Vec<Extension>,
    pub added: Option<String>,
}

/// Everything the loop found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    pub verdict: Verdict,
    /// Names of the tied explanations when ambiguous (a mechanism and a rival mechanism or
    /// base parameter).
    pub ambiguous_between: Option<(String, String)>,
    pub rounds: Vec<Round>,
    /// Mechanisms added, in order.
    pub added: Vec<String>,
    /// Candidates the base model absorbs with these tests (what they cannot exclude).
    pub confounded: Vec<Confound>,
    pub base: Ensemble,
    /// The final model's calibration (the base one when nothing was added).
    pub final_ensemble: Ensemble,
    /// ln Bayes factor of the final model over the base (0 when nothing was added).
    pub ln_bayes_factor: f64,
    /// Residual energy over all unmasked cells, base and final posterior-mean predictions.
    pub residual_energy_before: f64,
    pub residual_energy_after: f64,
}

fn total_energy(e: &Ensemble, observed: &[Vec<f64>], noise: &FrozenNoise) -> f64 {
    let mean = e.mean_history();
    noise
        .standardise(observed, &mean)
        .iter()
        .zip(&e.masked)
        .filter(|(_, m)| !**m)
        .map(|(z, _)| z[0] * z[0] + z[1] * z[1])
        .sum()
}

/// Runs the loop on `model` (base prior `prior`) against `observed`, masked rows `masked`
/// skipped, under the frozen `noise`. `base` is an existing base calibration (from stored
/// trajectories); without one the base model is calibrated here.
pub fn diagnose(
    model: &dyn DiagnosableModel,
    prior: &Prior,
    observed: &[Vec<f64>],
    masked: &[bool],
    noise: &FrozenNoise,
    base: Option<Ensemble>,
    opts: &DiagnoseOptions,
) -> Result<Diagnosis, DiagnoseError> {
    let layout = model.layout();
    let base_ensemble = match base {
        Some(e) => {
            e.validate(layout.n_rows())?;
            e
        }
        None => {
            let m = ExtendedModel::new(model, &[])?;
            calibrate(&m, prior, observed, masked, noise, &opts.calibration, &[])?
        }
    };
    let confounded = confounds(model, &base_ensemble, noise, opts.confound_threshold)?;
    let mut current = base_ensemble.clone();
    // The trajectories measurement-level candidates are applied to: the base's, or those of
    // the port's recalibration once a model-level mechanism is added.
    let mut model_base = base_ensemble.clone();
    let mut added: Vec<String> = Vec::new();
    let mut rounds = Vec::new();
    let mut ambiguous_between = None;
    let verdict = loop {
        let g = gate(&current, observed, noise, layout, &opts.gate)?;
        let mut round = Round {
            model_mechanisms: added.clone(),
            gate: g.clone(),
            map: None,
            ranking: None,
            tried: Vec::new(),
            added: None,
        };
        if g.passed || added.len() >= opts.max_additions {
            rounds.push(round);
            break if added.is_empty() {
                Verdict::NoDiscrepancy
            } else {
                Verdict::Extended
            };
        }
        let map = locate(&current, observed, noise, layout, &opts.locate)?;
        let names: Vec<&str> = added.iter().map(|s| s.as_str()).collect();
        let current_model = ExtendedModel::new(model, &names)?;
        let ranking = rank(&current_model, &current, observed, noise, &map, &opts.rank)?;
        round.map = Some(map.clone());
        round.ranking = Some(ranking.clone());
        let give_up = |between: Option<(String, String)>| {
            if added.is_empty() {
                (Verdict::Ambiguous, between)
            } else {
                (Verdict::Extended, between)
            }
        };
        // A tie at screening is settled by verification: each tied candidate is extended; when
        // both verify with ln BF within the tie margin the data cannot tell them apart
        // (ambiguous); when one verifies clearly better, or only one verifies, it is added;
        // when neither does, the loop goes on to the next candidates.
        let tie = ranking.ambiguous.clone();
        // How a candidate is recalibrated, None when it cannot be here: a model-level one
        // without a rerun needs the port, and the port carries model-level mechanisms only.
        let recalibration = |name: &str| -> Option<Recalibration> {
            let level = mechanisms::find(name).ok()?.level();
            if opts.rerun_base {
                Some(Recalibration::Rerun(&opts.calibration))
            } else if level == Level::Measurement {
                Some(Recalibration::Stored {
                    base: &model_base,
                    opts: &opts.stored,
                })
            } else {
                let only_model_level = added
                    .iter()
                    .all(|n| mechanisms::find(n).is_ok_and(|m| m.level() == Level::Model));
                model
                    .recalibration_port()
                    .filter(|_| only_model_level)
                    .map(Recalibration::Port)
            }
        };
        let supported: Vec<_> = ranking
            .candidates
            .iter()
            .filter(|c| c.has_support(ranking.n_cells))
            .filter(|c| recalibration(&c.mechanism).is_some())
            .take(opts.max_tries_per_round + usize::from(tie.is_some()))
            .cloned()
            .collect();
        let try_one = |cand: &super::rank::Candidate| {
            let how = recalibration(&cand.mechanism).ok_or_else(|| {
                DiagnoseError::InvalidInput(format!("{}: no recalibration", cand.mechanism))
            })?;
            extend(
                model,
                prior,
                &added,
                &current,
                &map,
                cand,
                observed,
                noise,
                how,
                &opts.locate,
                &opts.acceptance,
            )
        };
        let mut accepted = None;
        let mut tied_both_verify = None;
        for cand in &supported {
            if round.tried.iter().any(|e| e.mechanism == cand.mechanism) {
                continue;
            }
            let (ext, ens, _) = try_one(cand)?;
            let ok = ext.accepted;
            let ln_bf = ext.ln_bayes_factor;
            round.tried.push(ext);
            if !ok {
                continue;
            }
            // The other member of a tie this candidate belongs to, if not tried yet.
            let rival = tie.as_ref().and_then(|(a, b)| {
                let other = if *a == cand.mechanism {
                    b
                } else if *b == cand.mechanism {
                    a
                } else {
                    return None;
                };
                ranking.candidates.iter().find(|c| {
                    c.mechanism == *other
                        && !round.tried.iter().any(|e| e.mechanism == c.mechanism)
                        && recalibration(&c.mechanism).is_some()
                })
            });
            accepted = Some((cand.mechanism.clone(), ens));
            if let Some(r) = rival {
                let (ext_r, ens_r, _) = try_one(r)?;
                let (ok_r, ln_bf_r) = (ext_r.accepted, ext_r.ln_bayes_factor);
                round.tried.push(ext_r);
                if ok_r && (ln_bf_r - ln_bf).abs() < opts.rank.tie_log_odds {
                    tied_both_verify = Some((cand.mechanism.clone(), r.mechanism.clone()));
                    accepted = None;
                } else if ok_r && ln_bf_r > ln_bf {
                    accepted = Some((r.mechanism.clone(), ens_r));
                }
            }
            break;
        }
        if let Some(pair) = tied_both_verify {
            rounds.push(round);
            let (v, b) = give_up(Some(pair));
            ambiguous_between = b;
            break v;
        }
        match accepted {
            Some((name, ens)) => {
                round.added = Some(name.clone());
                rounds.push(round);
                if mechanisms::find(&name).is_ok_and(|m| m.level() == Level::Model) {
                    model_base = ens.clone();
                }
                added.push(name);
                current = ens;
            }
            None => {
                let between = ranking.candidates.first().map(|lead| {
                    let rival = lead.confounded_with.clone().or_else(|| {
                        // A runner-up is a rival only when the data support it.
                        ranking
                            .candidates
                            .get(1)
                            .filter(|c| c.has_support(ranking.n_cells))
                            .map(|c| c.mechanism.clone())
                    });
                    (lead.mechanism.clone(), rival.unwrap_or_default())
                });
                rounds.push(round);
                let (v, b) = give_up(between);
                ambiguous_between = b;
                break v;
            }
        }
    };
    let ln_bayes_factor = if added.is_empty() {
        0.0
    } else {
        current.log_evidence - base_ensemble.log_evidence
    };
    Ok(Diagnosis {
        verdict,
        ambiguous_between,
        rounds,
        added,
        confounded,
        residual_energy_before: total_energy(&base_ensemble, observed, noise),
        residual_energy_after: total_energy(&current, observed, noise),
        base: base_ensemble,
        final_ensemble: current,
        ln_bayes_factor,
    })
}
