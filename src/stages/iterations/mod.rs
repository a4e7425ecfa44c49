//! The calibration as passes (`filter.iterations`; `docs/calibration.md`): pass 1 draws
//! from the prior; each later pass draws from a proposal fitted to every pass before it,
//! runs through the same stage files (in `<run>/iterations/N<g>/iteration_<k>/`), and the
//! posterior pools them all at the stated noise (`filter::iterate`).
//!
//! One iteration is four readable steps, as in GrainLearning: fit the proposal (from the
//! files of the passes before), write its manifest, run the pass (sample, compact, then
//! shear + filter step after step, pruning on the way), pool. Every step is a function of
//! files, so a calibration killed anywhere resumes with the same bytes.

pub mod manifest;
pub mod pool;
pub mod summary;

use crate::config::{Executor, ProposalKind, Resolved, Weighting};
use crate::error::{Error, Result};
use crate::filter::{
    iterate::tempered, next_proposal, KdeProposal, PosteriorSummary, Proposal, ProposalOptions,
    ProposalRule,
};
use crate::stages::{assimilate, setup};
pub use manifest::Manifest;
pub use pool::PassRecord;
use pool::Status;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One pass in the summary of a calibration.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct IterationRow {
    pub iteration: usize,
    pub particles: usize,
    /// `prior` (pass 1), `kde` (search only) or `mixture` (search and posterior).
    pub proposal: String,
    /// Tempering exponent of the weights the proposal was fitted to (1 for pass 1).
    pub proposal_beta: f64,
    /// ESS and ln evidence of the pooled posterior after this pass, at the stated noise.
    pub ess: f64,
    pub log_evidence: f64,
    /// How far this pass moved the pooled posterior (`filter::mixture::posterior_shift`:
    /// the largest mean change in posterior sds or |ln sd ratio|; None for pass 1).
    #[serde(default)]
    pub shift: Option<f64>,
    /// The best particle so far (largest likelihood): its RMSE over the unmasked steps.
    pub best_rmse_stress_ratio: f64,
    pub best_rmse_volumetric_strain: f64,
    pub failed: usize,
    pub pruned: usize,
    pub dem_steps: u64,
    /// Wall seconds of this pass and of the calibration up to its end.
    pub wall_s: f64,
    pub cumulative_wall_s: f64,
}

/// The particle of largest likelihood at the stated noise over every pass.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BestParticle {
    pub iteration: usize,
    pub particle: usize,
    pub parameters: BTreeMap<String, f64>,
    pub ln_likelihood: f64,
    pub rmse_stress_ratio: f64,
    /// A fraction.
    pub rmse_volumetric_strain: f64,
    /// A joint calibration's: the RMSE over each test's unmasked steps (label, [stress
    /// ratio, volumetric strain]); empty for one test.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rmse_per_test: Vec<(String, [f64; 2])>,
}

/// Where an iterative calibration of one grain count ended.
#[derive(Clone, Debug)]
pub struct CalibrationResult {
    pub grains: usize,
    pub weighting: Weighting,
    /// 1 for `posterior`; the exponent of GrainLearning's ESS-targeted last pass otherwise.
    pub tempering_exponent: f64,
    pub iterations: Vec<IterationRow>,
    pub ess: f64,
    pub log_evidence: f64,
    pub best: BestParticle,
    pub summary: PosteriorSummary,
    pub dem_runs: usize,
    pub dem_steps: u64,
    pub wall_s: f64,
    /// The stop rule was met (false without one).
    pub converged: bool,
    /// What the recording identifies, from the particles' sensitivities (None when the
    /// observables are not stress ratio and eps_v or too few particles finished).
    pub identification: Option<crate::filter::identify::Identification>,
    pub posterior_file: std::path::PathBuf,
}

/// Where a command asked the calibration to start again: pass `iteration` from `step`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FromStep {
    pub iteration: usize,
    pub step: usize,
}

/// Run (or resume) the calibration of every grain count: every pass up to
/// `filter.iterations` or the stop rule. `to_step` < experiment.steps runs the first pass
/// only (the passes after it need it whole).
pub fn run(
    cfg: &Resolved,
    from: Option<FromStep>,
    to_step: Option<usize>,
) -> Result<Vec<CalibrationResult>> {
    let last = assimilate::check_steps(cfg, from.map(|f| f.step), to_step)?;
    let k_max = cfg.config.filter.iterations;
    if let Some(f) = from {
        if f.iteration == 0 || f.iteration > k_max {
            return Err(Error::input(format!(
                "--iteration {}: expected 1..={k_max} (filter.iterations)",
                f.iteration
            )));
        }
    }
    let from_in = |k: usize| from.filter(|f| f.iteration == k).map(|f| f.step);
    if cfg.recording.starts_late {
        // The recording was changed on its way to the steps: say so before any work.
        eprintln!(
            "{}: {}",
            cfg.config.experiment.recording, cfg.recording.grid
        );
    }
    assimilate::run(cfg, from_in(1), to_step)?;
    if last < cfg.program.steps() {
        if k_max > 1 {
            eprintln!("--to-step {last}: pass 1 only; the later passes need it whole");
        }
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    for &g in &cfg.config.packings.grains {
        out.push(calibrate(cfg, g, last, &from_in)?);
    }
    Ok(out)
}

/// Passes 2.. of the `grains`-grain calibration after pass 1, then the pooled result.
fn calibrate(
    cfg: &Resolved,
    grains: usize,
    last: usize,
    from_in: &dyn Fn(usize) -> Option<usize>,
) -> Result<CalibrationResult> {
    let first = first_manifest(cfg, grains, last);
    manifest::write(&cfg.root_dir, &first)?;
    let mut records = vec![pool::read_pass(cfg, grains, last)?];
    let mut manifests = vec![first];
    let mut rows = vec![row(cfg, last, &records, &manifests)?];
    log_row(grains, &rows[0]);
    let mut converged = stop(cfg, &rows[0]);
    for k in 2..=cfg.config.filter.iterations {
        if converged {
            break;
        }
        let m = next_manifest(cfg, grains, k, last, &records, &manifests)?;
        eprintln!(
            "N{grains} iteration {k}: {} particles from a proposal fitted at beta {:.3e} (ESS {:.1}); pooled ESS so far {:.1}",
            m.particles,
            m.beta,
            m.fit_ess.unwrap_or(f64::NAN),
            m.posterior_ess.unwrap_or(f64::NAN)
        );
        let sha = manifest::write(&cfg.root_dir, &m)?;
        let cfg_k = cfg.for_iteration(k, grains, &sha);
        run_pass(&cfg_k, from_in(k), last)?;
        records.push(pool::read_pass(&cfg_k, grains, last)?);
        manifests.push(m);
        rows.push(row(cfg, last, &records, &manifests)?);
        log_row(grains, rows.last().expect("a row per pass"));
        converged = stop(cfg, rows.last().expect("a row per pass"));
    }
    result(cfg, grains, last, records, manifests, rows, converged)
}

/// The manifest of pass 1: the prior.
pub(crate) fn first_manifest(cfg: &Resolved, grains: usize, last: usize) -> Manifest {
    Manifest {
        iteration: 1,
        grains,
        particles: cfg.config.filter.particles,
        proposal: Proposal::Prior,
        beta: 1.0,
        fit_ess: None,
        posterior_ess: None,
        prune_reference: vec![f64::NEG_INFINITY; last],
        inputs: Vec::new(),
    }
}

/// One pass after the first, with the configured executor.
pub(crate) fn run_pass(cfg_k: &Resolved, from_step: Option<usize>, last: usize) -> Result<()> {
    let to = Some(last);
    match cfg_k.config.run.executor {
        Executor::Slurm => crate::stages::cluster::run(cfg_k, from_step, to).map(|_| ()),
        Executor::Local => assimilate::run(cfg_k, from_step, to).map(|_| ()),
    }
}

/// The stop rule: the ESS reached and, with `filter.stop_shift`, the pass moved the
/// posterior by no more than that.
fn stop(cfg: &Resolved, r: &IterationRow) -> bool {
    stop_rule_met(cfg, r.ess, r.shift).unwrap_or(false)
}

/// Whether a pooled posterior of ESS `ess`, moved by `shift` by its last pass, meets the
/// stop rule (None: no stop rule is configured).
pub fn stop_rule_met(cfg: &Resolved, ess: f64, shift: Option<f64>) -> Option<bool> {
    let f = &cfg.config.filter;
    let settled = match f.stop_shift {
        None => true,
        Some(max) => shift.is_some_and(|s| s <= max),
    };
    f.stop_ess.map(|s| ess >= s && settled)
}

/// How far the last of `records` moved the pooled posterior `post` of them all
/// (`filter::mixture::posterior_shift`, its larger component); None for a single pass.
pub fn shift_of(
    cfg: &Resolved,
    records: &[PassRecord],
    manifests: &[Manifest],
    post: &crate::filter::PooledPosterior,
) -> Option<f64> {
    let k = records.len();
    if k < 2 {
        return None;
    }
    let unit = |rs: &[PassRecord]| -> Vec<Vec<f64>> {
        rs.iter().flat_map(|r| r.unit.iter().cloned()).collect()
    };
    let (old, _) = pool::final_weights(cfg, &records[..k - 1], &manifests[..k - 1]).ok()?;
    crate::filter::mixture::posterior_shift(
        (&unit(&records[..k - 1]), &old.log_weights),
        (&unit(records), &post.log_weights),
    )
    .map(|s| s.max())
}

fn log_row(grains: usize, r: &IterationRow) {
    eprintln!(
        "N{grains} iteration {}: pooled ESS {:.1}, ln evidence {:.2}, shift {}; best RMSE {:.4} (stress ratio), {:.4} % (eps_v); {} failed, {} pruned; {:.0} s ({:.0} s in all)",
        r.iteration,
        r.ess,
        r.log_evidence,
        r.shift.map_or("-".to_string(), |s| format!("{s:.2}")),
        r.best_rmse_stress_ratio,
        100.0 * r.best_rmse_volumetric_strain,
        r.failed,
        r.pruned,
        r.wall_s,
        r.cumulative_wall_s
    );
}

/// The manifest of pass `k`: its proposal fitted to the passes before (pooled and
/// tempered; GrainLearning's way with `weighting: tempered`) and pruning's reference.
pub(crate) fn next_manifest(
    cfg: &Resolved,
    grains: usize,
    k: usize,
    last: usize,
    records: &[PassRecord],
    manifests: &[Manifest],
) -> Result<Manifest> {
    let f = &cfg.config.filter;
    let particles = f.particles_per_iteration.unwrap_or(f.particles);
    let kde = ProposalOptions {
        bandwidth_factor: f.proposal.bandwidth_factor,
        min_std: 1e-3,
        defensive_fraction: f.proposal.defensive_fraction,
    };
    let fail = |e: crate::filter::FilterError| {
        Error::failed(format!(
            "N{grains} iteration {k}: fitting the proposal: {e}"
        ))
    };
    let (passes, samples) = pool::pooled_inputs(records, manifests)?;
    let (proposal, beta, fit_ess, posterior_ess) = match f.weighting {
        Weighting::Posterior => {
            let rule = ProposalRule {
                ess_fraction: f.proposal.ess_fraction,
                kde,
                posterior: Some(crate::filter::mixture::PosteriorShare {
                    share: f.proposal.posterior_share,
                    spread: f.proposal.posterior_spread,
                    min_ess: f.proposal.posterior_from_ess,
                    centre: f.proposal.posterior_centre,
                    dof: f.proposal.posterior_dof,
                    covariance: f.proposal.posterior_covariance,
                }),
            };
            let fit = match (f.proposal.kind, predictions(cfg, records, last)?) {
                (ProposalKind::Moved, Some((pred, observed, sd))) => {
                    let mut rng = crate::rng::Rng::derive(f.seed ^ 0x6b61_6c6d, k as u64);
                    crate::filter::iterate::next_proposal_moved(
                        &passes,
                        &samples,
                        particles,
                        &rule,
                        crate::filter::iterate::Curves {
                            predictions: &pred,
                            observed: &observed,
                            sd: &sd,
                        },
                        f.proposal.update_inflation,
                        &mut rng,
                    )
                }
                _ => next_proposal(&passes, &samples, particles, &rule),
            }
            .map_err(fail)?;
            (fit.proposal, fit.beta, fit.ess, fit.posterior_ess)
        }
        Weighting::Tempered => {
            let prev = records.last().expect("pass 1 is done");
            let last_pass = passes.len() - 1;
            let (unit, scores): (Vec<Vec<f64>>, Vec<f64>) = samples
                .iter()
                .filter(|s| s.pass == last_pass)
                .map(|s| (s.unit.clone(), s.ln_likelihood))
                .unzip();
            let target = f.ess_target.unwrap_or(0.3) * prev.particles() as f64;
            let zeros = vec![0.0; scores.len()];
            let (beta, lw) = tempered(&scores, &zeros, target).map_err(fail)?;
            let q = KdeProposal::fit(&unit, &lw, &kde).map_err(fail)?;
            let post = crate::filter::pooled_posterior(&passes, &samples).map_err(fail)?;
            (
                Proposal::Kde(q),
                beta,
                crate::filter::iterate::ess(&lw),
                post.ess,
            )
        }
    };
    Ok(Manifest {
        iteration: k,
        grains,
        particles,
        proposal,
        beta,
        fit_ess: Some(fit_ess),
        posterior_ess: Some(posterior_ess),
        prune_reference: prune_reference(records, last),
        inputs: records.iter().map(|r| r.key.clone()).collect(),
    })
}

/// Every pooled particle's prediction of the recording over the unmasked steps (stress
/// ratio, then eps_v, per step; None when it did not finish), the recording and the noise
/// sd of each entry; None when the observables are not those two.
#[allow(clippy::type_complexity)]
fn predictions(
    cfg: &Resolved,
    records: &[PassRecord],
    last: usize,
) -> Result<Option<(Vec<Option<Vec<f64>>>, Vec<f64>, Vec<f64>)>> {
    use crate::config::Observable;
    if cfg.config.filter.observables != [Observable::StressRatio, Observable::VolumetricStrain] {
        return Ok(None);
    }
    let masked = &cfg.program.masked_steps;
    let steps: Vec<usize> = (1..=last).filter(|t| !masked.contains(t)).collect();
    let observed_rows = setup::observed(cfg);
    let noise = setup::noise_model(cfg)?;
    let (mut observed, mut sd) = (Vec::new(), Vec::new());
    for &t in &steps {
        let var = match setup::covariance_at(cfg, &noise, &observed_rows, t - 1) {
            Ok(crate::filter::Covariance::Diagonal(v)) => v,
            _ => return Ok(None),
        };
        for k in 0..2 {
            observed.push(observed_rows[t - 1][k]);
            sd.push(var[k].sqrt());
        }
    }
    let steps = &steps;
    let pred = records
        .iter()
        .flat_map(|r| {
            (0..r.particles()).map(move |i| {
                (r.status[i] == Status::Ok).then(|| {
                    steps
                        .iter()
                        .flat_map(|&t| r.histories[i][t - 1])
                        .collect::<Vec<f64>>()
                })
            })
        })
        .collect();
    Ok(Some((pred, observed, sd)))
}

/// Per loading step, the best cumulative ln likelihood among the particles of `records`
/// that finished every step.
fn prune_reference(records: &[PassRecord], last: usize) -> Vec<f64> {
    (0..last)
        .map(|t| {
            records
                .iter()
                .flat_map(|r| {
                    r.status
                        .iter()
                        .zip(&r.cumulative[t])
                        .filter(|(s, _)| **s == Status::Ok)
                        .map(|(_, c)| *c)
                })
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect()
}

/// The best particle (largest likelihood) of `records`: (pass index, particle).
pub fn best_of(records: &[PassRecord]) -> Option<(usize, usize)> {
    let mut best: Option<(usize, usize, f64)> = None;
    for (k, r) in records.iter().enumerate() {
        for (i, l) in r.ln_likelihood.iter().enumerate() {
            if l.is_finite() && best.is_none_or(|b| *l > b.2) {
                best = Some((k, i, *l));
            }
        }
    }
    best.map(|(k, i, _)| (k, i))
}

fn row(
    cfg: &Resolved,
    last: usize,
    records: &[PassRecord],
    manifests: &[Manifest],
) -> Result<IterationRow> {
    let r = records.last().expect("a pass");
    let (post, _) = pool::final_weights(cfg, records, manifests)?;
    let shift = shift_of(cfg, records, manifests, &post);
    let rmse = best_of(records)
        .and_then(|(k, i)| pool::rmse(cfg, &records[k].histories[i], last))
        .unwrap_or([f64::NAN; 2]);
    let m = manifests.last().expect("a manifest per pass");
    Ok(IterationRow {
        iteration: r.iteration,
        particles: r.particles(),
        proposal: m.proposal.kind().to_string(),
        proposal_beta: m.beta,
        ess: post.ess,
        log_evidence: post.log_evidence,
        shift,
        best_rmse_stress_ratio: rmse[0],
        best_rmse_volumetric_strain: rmse[1],
        failed: r
            .status
            .iter()
            .filter(|s| matches!(s, Status::Failed { .. }))
            .count(),
        pruned: r
            .status
            .iter()
            .filter(|s| matches!(s, Status::Pruned { .. }))
            .count(),
        dem_steps: r.dem_steps.iter().sum(),
        wall_s: r.wall_s,
        cumulative_wall_s: records.iter().map(|r| r.wall_s).sum(),
    })
}

#[allow(clippy::too_many_arguments)]
fn result(
    cfg: &Resolved,
    grains: usize,
    last: usize,
    records: Vec<PassRecord>,
    manifests: Vec<Manifest>,
    iterations: Vec<IterationRow>,
    converged: bool,
) -> Result<CalibrationResult> {
    let (posterior_file, post, beta) =
        pool::write_posterior(cfg, grains, last, &records, &manifests)?;
    let (k, i) = best_of(&records)
        .ok_or_else(|| Error::failed(format!("N{grains}: every particle failed or was pruned")))?;
    let r = &records[k];
    let rmse = pool::rmse(cfg, &r.histories[i], last).unwrap_or([f64::NAN; 2]);
    let best = BestParticle {
        iteration: r.iteration,
        particle: i,
        parameters: setup::param_name_strings(cfg)
            .into_iter()
            .zip(r.parameters[i].iter().copied())
            .collect(),
        ln_likelihood: r.ln_likelihood[i],
        rmse_stress_ratio: rmse[0],
        rmse_volumetric_strain: rmse[1],
        rmse_per_test: if cfg.program.is_joint() {
            cfg.program
                .tests
                .iter()
                .map(|t| {
                    let fit = pool::rmse_over(cfg, &r.histories[i], last, t.step_range());
                    (t.label.clone(), fit.unwrap_or([f64::NAN; 2]))
                })
                .collect()
        } else {
            Vec::new()
        },
    };
    let params: Vec<Vec<f64>> = records
        .iter()
        .flat_map(|r| r.parameters.iter().cloned())
        .collect();
    let opts = crate::filter::SummaryOptions {
        quantiles: vec![0.05, 0.5, 0.95],
        ..Default::default()
    };
    let summary = crate::filter::summarize(&setup::prior(cfg)?, &params, &post.log_weights, &opts)
        .map_err(|e| Error::failed(format!("N{grains}: posterior summary: {e}")))?;
    let identification = identification(cfg, last, &records, &manifests)?;
    Ok(CalibrationResult {
        grains,
        weighting: cfg.config.filter.weighting,
        tempering_exponent: beta,
        ess: post.ess,
        log_evidence: post.log_evidence,
        best,
        summary,
        dem_runs: records.iter().map(|r| r.particles()).sum(),
        dem_steps: records.iter().flat_map(|r| r.dem_steps.iter()).sum(),
        wall_s: iterations.last().map_or(0.0, |r| r.cumulative_wall_s),
        iterations,
        converged,
        identification,
        posterior_file,
    })
}

/// What the pooled particles' curves say the recording identifies (`filter::identify`).
fn identification(
    cfg: &Resolved,
    last: usize,
    records: &[PassRecord],
    manifests: &[Manifest],
) -> Result<Option<crate::filter::identify::Identification>> {
    let Some((pred, observed, sd)) = predictions(cfg, records, last)? else {
        return Ok(None);
    };
    let (_, samples) = pool::pooled_inputs(records, manifests)?;
    let scores: Vec<f64> = samples.iter().map(|s| s.ln_likelihood).collect();
    let curves = crate::filter::iterate::Curves {
        predictions: &pred,
        observed: &observed,
        sd: &sd,
    };
    Ok(
        crate::filter::iterate::linearised_posterior(&samples, &scores, curves)
            .ok()
            .map(|lin| crate::filter::identify::identify(&lin, &setup::param_names(cfg))),
    )
}

/// How far one pass after the first has come (for `demcal status`).
#[derive(Clone, Debug)]
pub struct PassProgress {
    pub iteration: usize,
    pub chain: crate::stages::cluster::status::ChainStatus,
}

/// Every pass after the first whose manifest is written, and the steps it has done.
pub fn progress(cfg: &Resolved) -> Result<Vec<PassProgress>> {
    let mut out = Vec::new();
    for &g in &cfg.config.packings.grains {
        for k in 2..=cfg.config.filter.iterations {
            if !manifest::path(&cfg.root_dir, g, k).exists() {
                break;
            }
            let c = manifest::pass_config(cfg, g, k)?;
            out.push(PassProgress {
                iteration: k,
                chain: crate::stages::cluster::status::chain_status(&c, g),
            });
        }
    }
    Ok(out)
}

/// The finished passes of the `grains`-grain calibration on disk with their manifests, in
/// order; reading stops at the first pass that is not finished.
pub fn read_calibration(
    cfg: &Resolved,
    grains: usize,
    last: usize,
) -> Result<(Vec<PassRecord>, Vec<Manifest>)> {
    let mut records = Vec::new();
    let mut manifests = Vec::new();
    for k in 1..=cfg.config.filter.iterations {
        let p = manifest::path(&cfg.root_dir, grains, k);
        let Ok(bytes) = std::fs::read(&p) else {
            break;
        };
        let m = manifest::read_bytes(&p, &bytes)?;
        let c = manifest::pass_config(cfg, grains, k)?;
        let Ok(r) = pool::read_pass(&c, grains, last) else {
            break;
        };
        records.push(r);
        manifests.push(m);
    }
    Ok((records, manifests))
}
