//! `demcal diagnose` on a DEM calibration: the stored ensemble (parameters, every particle's
//! history from the shear files, weights under the frozen noise) goes through the loop of
//! `diagnose::procedure` with the measurement-level candidates, recalibrated on the stored
//! trajectories (no DEM rerun). Once the base has converged (`diagnose_adequacy`), the loop
//! runs again with the DEM-level ones (`diagnose_extension`: signatures from DEM runs, the
//! recalibration through the stage pipeline). Then the recordings of `diagnose.predict` are
//! predicted by the base and the extended model (`diagnose_predict`), and the outputs are
//! written to `<run>/diagnose/N<g>/` (`diagnosis.json`, `diagnosis.txt`, figures).

use super::dem_steps;
use super::diagnose_predict::{self, Prediction};
use super::records::Outcome;
use super::sample;
use super::setup;
use crate::config::{NoiseKind, Observable, Resolved};
use crate::diagnose::ensemble::Ensemble;
use crate::diagnose::layout::{Segment, TestLayout};
use crate::diagnose::model::DiagnosableModel;
use crate::diagnose::noise::FrozenNoise;
use crate::diagnose::procedure::{diagnose, DiagnoseOptions, Diagnosis};
use crate::diagnose::report::{self, Report};
use crate::diagnose::DiagnoseError;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// The DEM as a model of the diagnosis. Its parameters are named `names` (ensemble order).
/// With `run` it runs one parameter set through compaction and the experiment's loading steps
/// on a packing (DEM twins, and the signatures of DEM-level mechanisms); without, nothing is
/// rerun (its trajectories are on disk). With `port`, a DEM-level mechanism is recalibrated
/// through the stage pipeline ([`super::diagnose_extension`]).
pub struct DemModel<'a> {
    pub layout: TestLayout,
    pub names: Vec<String>,
    pub run: Option<(&'a Resolved, crate::packing::Packing)>,
    pub port: Option<&'a dyn crate::diagnose::extend::RecalibrationPort>,
}

impl DiagnosableModel for DemModel<'_> {
    fn base_param_names(&self) -> Vec<String> {
        self.names.clone()
    }

    fn layout(&self) -> &TestLayout {
        &self.layout
    }

    fn supports(&self, name: &str) -> bool {
        self.run
            .as_ref()
            .is_some_and(|(cfg, _)| super::diagnose_extension::extends(cfg, name))
    }

    fn recalibration_port(&self) -> Option<&dyn crate::diagnose::extend::RecalibrationPort> {
        self.port
    }

    fn simulate_model(
        &self,
        theta: &[f64],
        terms: &[(&str, &[f64])],
    ) -> std::result::Result<Vec<Vec<f64>>, DiagnoseError> {
        let Some((cfg, packing)) = &self.run else {
            return Err(DiagnoseError::Model(
                "the DEM base is diagnosed from its stored trajectories; it is not rerun".into(),
            ));
        };
        // Every parameter by name: the base ones, then each mechanism's.
        let mut names = self.names.clone();
        let mut values = theta.to_vec();
        for (name, phi) in terms {
            if !self.supports(name) {
                return Err(DiagnoseError::Model(format!(
                    "the DEM does not implement mechanism '{name}' here"
                )));
            }
            let m = crate::diagnose::mechanisms::find(name)?;
            crate::diagnose::mechanisms::check_values(m, phi)?;
            names.extend(m.full_param_names());
            values.extend_from_slice(phi);
        }
        let run = super::triax::run(
            cfg,
            packing,
            setup::law(cfg),
            setup::moment_mode(cfg),
            &super::diagnose_extension::micro_params(cfg, packing, &names, &values),
            cfg.program.steps(),
        )
        .map_err(|e| DiagnoseError::Model(e.to_string()))?;
        if let Some((t, reason)) = run.failure {
            return Err(DiagnoseError::Model(format!("loading step {t}: {reason}")));
        }
        Ok(run
            .steps
            .iter()
            .map(|(r, _)| vec![r.stress_ratio, r.volumetric_strain])
            .collect())
    }
}

/// The tests of the configuration's loading program as the diagnosis lays them out: one
/// segment per test (`experiment`, then `experiment.joint`'s in label order).
pub fn layout(cfg: &Resolved) -> TestLayout {
    let joint = cfg.program.is_joint();
    TestLayout {
        segments: cfg
            .program
            .tests
            .iter()
            .map(|t| Segment {
                label: if joint {
                    format!("{} ({:.2} MPa)", t.label, t.confining_stress_pa / 1e6)
                } else {
                    format!("{:.2} MPa", t.confining_stress_pa / 1e6)
                },
                confining_pa: t.confining_stress_pa,
                axial_strain_step: t.axial_strain_per_step,
                n_steps: t.steps,
            })
            .collect(),
    }
}

/// The recording as rows x [stress ratio, eps_v], every test's one after another.
pub fn observed(cfg: &Resolved) -> Vec<Vec<f64>> {
    let r = &cfg.recording;
    (0..cfg.program.steps())
        .map(|t| vec![r.stress_ratio[t], r.volumetric_strain[t]])
        .collect()
}

/// `true` for the rows left out of the likelihood (every test's `masked_steps`, and the
/// steps before a late-starting recording's first point).
pub fn masked(cfg: &Resolved) -> Vec<bool> {
    (1..=cfg.program.steps())
        .map(|t| cfg.program.is_masked(t))
        .collect()
}

/// The filter's noise as the diagnosis freezes it: one standard deviation per observable,
/// constant over the steps (absolute, or relative to the recording's maximum), the model's own
/// error added in quadrature with `diagnose.with_model_error`.
pub fn frozen_noise(cfg: &Resolved) -> Result<FrozenNoise> {
    let f = &cfg.config.filter;
    for o in [Observable::StressRatio, Observable::VolumetricStrain] {
        if !f.observables.contains(&o) {
            return Err(cfg.key_error(
                "filter.observables",
                "diagnose compares stress_ratio and volumetric_strain: list both",
            ));
        }
    }
    if f.noise.correlation.is_some() {
        return Err(cfg.key_error(
            "filter.noise.correlation",
            "diagnose freezes a diagonal noise; remove the correlation",
        ));
    }
    let obs = observed(cfg);
    let model_error = |t: &crate::config::NoiseTerm| {
        if cfg.config.diagnose.with_model_error {
            t.model_error
        } else {
            0.0
        }
    };
    // One frozen noise for every test: each test's, relative to its own maximum.
    let mut per_test = Vec::new();
    for (i, test) in cfg.program.tests.iter().enumerate() {
        let n = cfg.test_noise(i);
        let rows = &obs[test.first_step - 1..test.first_step - 1 + test.steps];
        let key = |o: &str| format!("{}.{o}", cfg.test_noise_key(i));
        let sd = |col: usize, o: &str, t: &crate::config::NoiseTerm| -> Result<f64> {
            let measurement = match t.kind {
                NoiseKind::Absolute => t.value,
                NoiseKind::RelativeToMax => {
                    t.value * rows.iter().map(|r| r[col].abs()).fold(0.0, f64::max)
                }
                NoiseKind::RelativeToMeasurement => {
                    return Err(cfg.key_error(
                        &key(o),
                        "diagnose needs a noise that does not change with the step: absolute or relative_to_max",
                    ))
                }
            };
            Ok(measurement.hypot(model_error(t)))
        };
        per_test.push((
            &test.label,
            FrozenNoise {
                ratio_sd: sd(0, "stress_ratio", &n.stress_ratio)?,
                eps_v_sd: sd(1, "volumetric_strain", &n.volumetric_strain)?,
            },
        ));
    }
    let (first_label, noise) = per_test[0];
    if let Some((label, other)) = per_test.iter().find(|(_, n)| {
        let differs = |a: f64, b: f64| (a - b).abs() > 1e-12 * a.abs().max(b.abs());
        differs(n.ratio_sd, noise.ratio_sd) || differs(n.eps_v_sd, noise.eps_v_sd)
    }) {
        return Err(Error::input(format!(
            "diagnose freezes one noise for every test, and test {label}'s (sd {} in stress ratio, {} in eps_v) differs from test {first_label}'s ({}, {}); give the tests the same noise (an absolute one, or experiment.joint.<label>.noise) to diagnose this calibration",
            other.ratio_sd, other.eps_v_sd, noise.ratio_sd, noise.eps_v_sd
        )));
    }
    noise
        .validate()
        .map_err(|e| cfg.key_error("filter.noise", &e.to_string()))?;
    Ok(noise)
}

/// Rows (loading steps) x [stress ratio, eps_v].
type History = Vec<Vec<f64>>;
/// A particle without a history, and why.
type Failure = (usize, String);

/// Every particle's stored history (rows x [stress ratio, eps_v]), `None` for a particle
/// that failed or was physically invalid, with the reasons of those.
pub fn stored_histories(
    cfg: &Resolved,
    grains: usize,
    n_particles: usize,
) -> Result<(Vec<Option<History>>, Vec<Failure>)> {
    let ckey = dem_steps::compact_key(cfg, grains)?;
    let steps = cfg.program.steps();
    let mut rows: Vec<Option<History>> = vec![Some(Vec::with_capacity(steps)); n_particles];
    let mut failed = Vec::new();
    for t in 1..=steps {
        let outcomes = dem_steps::read_outcomes(cfg, grains, &ckey, t).map_err(|e| {
            Error::input(format!(
                "{e}\n  diagnose reads a finished calibration: run `demcal assimilate` first"
            ))
        })?;
        if outcomes.len() != n_particles {
            return Err(Error::input(format!(
                "loading step {t}: {} particles, the ensemble has {n_particles}",
                outcomes.len()
            )));
        }
        for (i, o) in outcomes.iter().enumerate() {
            match (o, &mut rows[i]) {
                (Outcome::Ok(r), Some(h)) => h.push(vec![r.stress_ratio, r.volumetric_strain]),
                (Outcome::Failed { reason, .. }, slot @ Some(_)) => {
                    *slot = None;
                    failed.push((i, reason.clone()));
                }
                // Stopped by the pruning rule: no whole history, weight zero, as in the filter.
                (Outcome::Pruned { after_step, reason }, slot @ Some(_)) => {
                    *slot = None;
                    failed.push((i, format!("pruned after step {after_step}: {reason}")));
                }
                _ => {}
            }
        }
    }
    Ok((rows, failed))
}

/// The stored calibration of `grains` grains as a weighted ensemble under the frozen noise:
/// pass 1, or every finished pass of an iterative calibration pooled with its
/// deterministic-mixture weights (`docs/calibration.md`).
/// `(records, manifests)` are the passes `iterations::read_calibration` read.
pub fn stored_ensemble(
    cfg: &Resolved,
    grains: usize,
    noise: &FrozenNoise,
    (records, manifests): (
        &[super::iterations::PassRecord],
        &[super::iterations::Manifest],
    ),
) -> Result<(Ensemble, Vec<Failure>)> {
    if records.len() >= 2 {
        return pooled_ensemble(cfg, grains, noise, records, manifests);
    }
    let samples = sample::load(cfg)?;
    let n = samples.parameters.len();
    let (histories, failed) = stored_histories(cfg, grains, n)?;
    let e = Ensemble::from_prior_samples(
        samples.names.clone(),
        samples.parameters,
        samples.unit,
        histories,
        &observed(cfg),
        masked(cfg),
        noise,
    )
    .map_err(|e| Error::failed(format!("N{grains}: {e}")))?;
    Ok((e, failed))
}

fn pooled_ensemble(
    cfg: &Resolved,
    grains: usize,
    noise: &FrozenNoise,
    records: &[super::iterations::PassRecord],
    manifests: &[super::iterations::Manifest],
) -> Result<(Ensemble, Vec<Failure>)> {
    use super::iterations::pool::{pooled_inputs, Status};
    let (passes, samples) = pooled_inputs(records, manifests)?;
    let ln_ratio = samples
        .iter()
        .map(|s| crate::filter::iterate::mixture_ln_density(&passes, &s.unit).map(|m| -m))
        .collect::<std::result::Result<Vec<f64>, _>>()
        .map_err(|e| Error::failed(e.to_string()))?;
    let mut params = Vec::new();
    let mut unit = Vec::new();
    let mut histories = Vec::new();
    let mut failed = Vec::new();
    let mut j = 0;
    for r in records {
        for i in 0..r.particles() {
            params.push(r.parameters[i].clone());
            unit.push(r.unit[i].clone());
            histories.push((r.status[i] == Status::Ok).then(|| {
                r.histories[i]
                    .iter()
                    .map(|x| x.to_vec())
                    .collect::<Vec<_>>()
            }));
            if r.status[i] != Status::Ok {
                failed.push((
                    j,
                    format!("iteration {} particle {i}: {:?}", r.iteration, r.status[i]),
                ));
            }
            j += 1;
        }
    }
    let e = Ensemble::from_samples(
        setup::param_name_strings(cfg),
        params,
        unit,
        histories,
        (&observed(cfg), masked(cfg)),
        noise,
        &ln_ratio,
    )
    .map_err(|e| Error::failed(format!("N{grains}: {e}")))?;
    Ok((e, failed))
}

/// What `demcal diagnose` found for one grain count: the report of the loop, the
/// predictions of the other recordings, and the particles left out.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DemDiagnosis {
    pub grains: usize,
    /// The recording (of a joint calibration: every test's, joined by ` + `).
    pub recording: String,
    /// The tests diagnosed, one segment each, at their loading steps in the sequence.
    #[serde(default)]
    pub tests: Vec<crate::experiment::TestSegment>,
    /// Rows left out of the likelihood (1-based loading steps of the sequence).
    pub masked_steps: Vec<usize>,
    pub noise: FrozenNoise,
    pub particles: usize,
    /// (particle, reason) of the runs without a history.
    pub failed_particles: Vec<(usize, String)>,
    /// The base posterior's particle of largest weight.
    pub best_particle: usize,
    /// ESS of the base posterior under the frozen noise.
    pub base_ess: f64,
    /// ln p(y) of the base calibration under the frozen noise (the filter's ln evidence at
    /// the last step when the filter's noise is this one).
    pub base_log_evidence: f64,
    /// Tempering exponent of the base sensitivities' regression (1: the posterior weights;
    /// below 1 when the posterior rests on too few particles for a regression).
    pub sensitivity_tempering: f64,
    /// Whether the base calibration had converged before physics was named.
    pub adequacy: super::diagnose_adequacy::Adequacy,
    /// Whether the DEM-level mechanisms were candidates (the base converged, the gate
    /// flagged, `diagnose.dem_mechanisms`): their signatures from DEM runs, and the one tried
    /// recalibrated under `diagnose/N<g>/extend_<mechanism>/`.
    pub dem_level: bool,
    /// The DEM-level mechanisms this configuration can take (the engine's catalogue less
    /// those it already has or cannot have).
    #[serde(default)]
    pub dem_candidates: Vec<String>,
    /// Every extension tried, accepted or not, with its ln Bayes factor, the added
    /// parameters' posterior and the reasons of a rejection.
    pub extensions: Vec<crate::diagnose::extend::Extension>,
    /// Every candidate ranked, per round of the loop (the report keeps the top three), with
    /// its score, sign, estimate and the model runs its signature took.
    pub rankings: Vec<Vec<crate::diagnose::rank::Candidate>>,
    pub report: Report,
    pub predictions: Vec<Prediction>,
}

/// Diagnose the calibration of `grains` grains (reading its stage files) and predict the
/// recordings of `diagnose.predict`. Returns the result and the full diagnosis.
pub fn run(cfg: &Resolved, grains: usize) -> Result<(DemDiagnosis, Diagnosis)> {
    let noise = frozen_noise(cfg)?;
    // The recordings to predict, read first: a bad one is refused before any DEM run.
    let others = cfg
        .config
        .diagnose
        .predict
        .iter()
        .map(|(label, e)| {
            let other = cfg.with_experiment(&format!("diagnose.predict.{label}"), e)?;
            // Its residuals at its own test's noise (`diagnose.predict.<label>.noise`, else the
            // filter's; relative to its own recording's maximum).
            let other_noise = frozen_noise(&other)?;
            Ok((label, other, other_noise))
        })
        .collect::<Result<Vec<_>>>()?;
    // Every pass's files, read once: the pooled ensemble and the adequacy check use them.
    let (records, manifests) =
        super::iterations::read_calibration(cfg, grains, cfg.program.steps())?;
    let (ensemble, failed) = stored_ensemble(cfg, grains, &noise, (&records, &manifests))?;
    let names = ensemble.param_names.clone();
    let model = DemModel {
        layout: layout(cfg),
        names: names.clone(),
        run: None,
        port: None,
    };
    let opts = DiagnoseOptions {
        rerun_base: false,
        ..Default::default()
    };
    let prior = setup::prior(cfg)?;
    let particles = ensemble.len();
    let base_ess = ensemble.ess();
    let best_particle = ensemble.best_index();
    let base_log_evidence = ensemble.log_evidence;
    let (_, sensitivity_tempering) =
        crate::diagnose::sensitivity::regression_weights(&ensemble, ensemble.param_names.len())
            .map_err(|e| Error::failed(format!("diagnose N{grains}: {e}")))?;
    let base = ensemble.clone();
    let mut d = diagnose(
        &model,
        &prior,
        &observed(cfg),
        &masked(cfg),
        &noise,
        Some(ensemble),
        &opts,
    )
    .map_err(|e| Error::failed(format!("diagnose N{grains}: {e}")))?;
    let adequacy = if cfg.config.diagnose.refine_particles == 0 {
        super::diagnose_adequacy::Adequacy {
            passes: 1,
            pooled_ess: base_ess,
            last_shift: None,
            stop_rule_met: None,
            improvement_threshold: cfg.config.diagnose.refine_improvement,
            refinement: None,
            converged: true,
            reason: "not checked (diagnose.refine_particles = 0)".into(),
        }
    } else {
        super::diagnose_adequacy::check(cfg, grains, &d, &base, &noise, (records, manifests))?
    };
    let dem_candidates: Vec<String> = super::diagnose_extension::DEM_MECHANISMS
        .iter()
        .filter(|m| super::diagnose_extension::extends(cfg, m.mechanism))
        .map(|m| m.mechanism.to_string())
        .collect();
    let dem_level = adequacy.converged
        && d.verdict != crate::diagnose::procedure::Verdict::NoDiscrepancy
        && cfg.config.diagnose.dem_mechanisms
        && !dem_candidates.is_empty();
    if !adequacy.converged {
        // The sampler, not the physics: nothing is added, no candidate is a finding, and the
        // fit, the figures and the predictions are the base model's.
        d.verdict = crate::diagnose::procedure::Verdict::NotConverged;
        d.added.clear();
        d.ambiguous_between = None;
        d.final_ensemble = d.base.clone();
        d.ln_bayes_factor = 0.0;
        d.residual_energy_after = d.residual_energy_before;
    } else if dem_level {
        // Converged and still flagged: the loop again, now with the DEM-level candidates
        // (their signatures from DEM runs at the best particle, the one tried recalibrated
        // through the stage pipeline).
        let port = super::diagnose_extension::PipelinePort {
            cfg,
            grains,
            noise,
            base: &base,
        };
        let dem = DemModel {
            layout: layout(cfg),
            names,
            run: Some((cfg, super::prepare::load(cfg, grains)?)),
            port: Some(&port),
        };
        d = diagnose(
            &dem,
            &prior,
            &observed(cfg),
            &masked(cfg),
            &noise,
            Some(base.clone()),
            &opts,
        )
        .map_err(|e| Error::failed(format!("diagnose N{grains} (DEM-level mechanisms): {e}")))?;
    }
    let mut rep = report::build(&d, &model.layout);
    if !adequacy.converged {
        rep.summary = super::diagnose_adequacy::summary(&adequacy, cfg);
        rep.mechanism_added = None;
        rep.mechanisms_added.clear();
        rep.added_parameters.clear();
        rep.ln_bayes_factor = None;
        rep.ambiguous_between = None;
    }
    // Not converged: what was tried is no finding, and is not reported as one.
    let extensions = if adequacy.converged {
        d.rounds.iter().flat_map(|r| r.tried.clone()).collect()
    } else {
        Vec::new()
    };
    let mut predictions = Vec::new();
    for (label, other, other_noise) in &others {
        predictions.push(diagnose_predict::predict(
            cfg,
            other,
            label,
            grains,
            &d,
            other_noise,
        )?);
    }
    Ok((
        DemDiagnosis {
            grains,
            recording: cfg
                .program
                .tests
                .iter()
                .map(|t| t.recording.as_str())
                .collect::<Vec<_>>()
                .join(" + "),
            tests: cfg.program.tests.clone(),
            masked_steps: cfg.program.masked_steps.clone(),
            noise,
            particles,
            failed_particles: failed,
            best_particle,
            base_ess,
            base_log_evidence,
            sensitivity_tempering,
            adequacy,
            dem_level,
            dem_candidates,
            extensions,
            rankings: d
                .rounds
                .iter()
                .filter_map(|r| r.ranking.as_ref().map(|k| k.candidates.clone()))
                .collect(),
            report: rep,
            predictions,
        },
        d,
    ))
}

/// The plain-language text: the loop's report, then the particles left out and the
/// predictions.
pub fn text(dd: &DemDiagnosis) -> String {
    let mut out = format!(
        "Diagnosis of the N{} calibration against {} ({} particles, {} without a history; masked steps {:?}; noise sd {} in stress ratio, {:.3} % in eps_v)\n\n",
        dd.grains,
        dd.recording,
        dd.particles,
        dd.failed_particles.len(),
        dd.masked_steps,
        dd.noise.ratio_sd,
        100.0 * dd.noise.eps_v_sd
    );
    out.push_str(&format!(
        "Base posterior: ESS {:.1} of {} particles, best particle {}{}.\n",
        dd.base_ess,
        dd.particles,
        dd.best_particle,
        if dd.sensitivity_tempering < 1.0 {
            format!(
                "; too few for a regression on the parameters, so the base sensitivities come from the likelihood tempered to the power {:.2e}",
                dd.sensitivity_tempering
            )
        } else {
            String::new()
        }
    ));
    out.push_str(&format!(
        "Adequacy of the base calibration ({} passes, pooled ESS {:.1} at the stated noise): {}; {}.\n",
        dd.adequacy.passes,
        dd.adequacy.pooled_ess,
        if dd.adequacy.converged { "converged" } else { "NOT CONVERGED" },
        dd.adequacy.reason
    ));
    out.push_str(&dd.report.text());
    let dem = &dd.dem_candidates;
    out.push_str(&format!(
        "\nOn a DEM calibration the measurement-level candidates are tried on the stored \
         trajectories (no DEM rerun). Once the base has converged, the DEM-level ones this \
         model can take ({}) are ranked from DEM runs at the best particle, and one tried is \
         recalibrated through the stage pipeline under diagnose/N<g>/extend_<name>/; grain \
         crushing is not a candidate yet.\n",
        if dem.is_empty() {
            "none".to_string()
        } else {
            dem.join(", ")
        }
    ));
    if !dd.dem_level {
        out.push_str(
            "The DEM-level pass did not run (the base has not converged, the gate flags \
             nothing, or diagnose.dem_mechanisms is false).\n",
        );
    }
    for (k, ranking) in dd.rankings.iter().enumerate() {
        let line: Vec<String> = ranking
            .iter()
            .map(|c| {
                format!(
                    "{} {:.1}{}{}",
                    c.mechanism,
                    c.score,
                    if c.sign_ok {
                        ""
                    } else {
                        " (sign outside its range)"
                    },
                    if c.model_runs > 0 {
                        format!(" [signature from {} DEM run(s)]", c.model_runs)
                    } else {
                        String::new()
                    }
                )
            })
            .collect();
        out.push_str(&format!(
            "Every candidate of round {}, in ranking order, with its score: {}.\n",
            k + 1,
            line.join(", ")
        ));
    }
    for p in &dd.predictions {
        out.push_str(&format!(
            "\nPrediction of {} ({}, {} steps of {} % at {} MPa; DEM runs of particles {:?}{}):\n  base model: residual energy {:.1} over {} cells (RMSE {:.2} sd in stress ratio, {:.2} sd in eps_v)\n",
            p.label,
            p.recording,
            p.steps,
            100.0 * p.axial_strain_per_step,
            p.confining_stress_pa / 1e6,
            p.particles_run,
            if p.failed.is_empty() { String::new() } else { format!(", {} failed", p.failed.len()) },
            p.energy_base,
            p.cells,
            p.rmse_sd_base[0],
            p.rmse_sd_base[1],
        ));
        if let (Some(lo), Some(hi), Some(obs)) =
            (p.base_lower.last(), p.base_upper.last(), p.observed.last())
        {
            out.push_str(&format!(
                "  at the last step, 5-95 % of the base model's {} particles run: stress ratio [{:.3}, {:.3}] (recorded {:.3}), eps_v [{:.3}, {:.3}] % (recorded {:.3} %)\n",
                p.base_particles,
                lo[0],
                hi[0],
                obs[0],
                100.0 * lo[1],
                100.0 * hi[1],
                100.0 * obs[1]
            ));
        }
        if let (Some(e), Some(r)) = (p.energy_extended, p.rmse_sd_extended) {
            out.push_str(&format!(
                "  extended model: residual energy {e:.1} (RMSE {:.2} and {:.2} sd): the prediction {}\n",
                r[0],
                r[1],
                if e < p.energy_base { "improves" } else { "does not improve" }
            ));
        }
    }
    out
}

/// `<run>/diagnose/N<g>/`.
pub fn out_dir(cfg: &Resolved, grains: usize) -> std::path::PathBuf {
    cfg.run_dir.join("diagnose").join(format!("N{grains}"))
}

/// Diagnose, then write `diagnosis.json`, `diagnosis.txt` and the figures into
/// [`out_dir`]. Returns the result and the files written.
pub fn run_and_write(
    cfg: &Resolved,
    grains: usize,
) -> Result<(DemDiagnosis, Vec<std::path::PathBuf>)> {
    let (dd, d) = run(cfg, grains)?;
    let dir = out_dir(cfg, grains);
    std::fs::create_dir_all(&dir).map_err(|e| Error::failed(format!("{}: {e}", dir.display())))?;
    // Figures of an earlier diagnosis (e.g. of a prediction no longer configured) must not
    // stay beside this one's.
    for entry in std::fs::read_dir(&dir)
        .map_err(|e| Error::failed(format!("{}: {e}", dir.display())))?
        .flatten()
    {
        let name = entry.file_name().to_string_lossy().to_string();
        if name.ends_with(".png") || name.ends_with(".svg") {
            let _ = std::fs::remove_file(entry.path());
        }
    }
    let json = serde_json::to_string_pretty(&dd).map_err(|e| Error::failed(e.to_string()))?;
    let mut files = vec![dir.join("diagnosis.json"), dir.join("diagnosis.txt")];
    crate::store::write_atomically(&files[0], format!("{json}\n").as_bytes())?;
    crate::store::write_atomically(&files[1], text(&dd).as_bytes())?;
    if let Some(f) = super::diagnose_figures::build(&dd, &d, &layout(cfg), &observed(cfg)) {
        files.extend(super::diagnose_figures::write(&dir, &f)?);
    }
    Ok((dd, files))
}
