//! `demcal filter --step t`: the weights after loading step t from the DEM observations at t,
//! the weights at t-1 and the recording (METHOD.md, sequential importance sampling).

use super::dem_steps;
use super::layout;
use super::records::Outcome;
use super::sample;
use super::setup;
use crate::config::{Observable, Resolved};
use crate::error::{Error, Result};
use crate::filter::{
    summarize, EssTarget, FilterState, PosteriorSummary, StepReport, SummaryOptions,
};
use crate::store::{self, Expect, Reader, Writer};
use std::path::PathBuf;

pub const STAGE: &str = "filter";

/// What `filter --step t` computed.
pub struct FilterStep {
    pub path: PathBuf,
    pub state: FilterState,
    pub report: StepReport,
    pub summary: PosteriorSummary,
    /// Particles the pruning rule stops after this step, with the reason.
    pub pruned: Vec<(usize, String)>,
}

/// The filter state after step t (t = 0: uniform weights over the ensemble).
pub fn read_state(
    cfg: &Resolved,
    grains: usize,
    compact_key: &str,
    step: usize,
    particles: usize,
) -> Result<FilterState> {
    if step == 0 {
        if cfg.iteration.is_none() {
            return Ok(FilterState::new(particles));
        }
        // A pass drawn from a proposal starts from its importance weights prior / proposal.
        let e = sample::load(cfg)?;
        return FilterState::from_log_weights(e.initial_log_weights)
            .map_err(|e| Error::input(format!("{}: {e}", layout::ensemble_file(cfg).display())));
    }
    let key = layout::filter_key(cfg, compact_key, step);
    let rerun = format!("demcal filter --step {step}");
    let r = Reader::open(
        &layout::filter_file(cfg, grains, step),
        &Expect {
            stage: STAGE,
            inputs_sha256: Some(&key),
            rerun: &rerun,
            step: Some(step),
        },
    )?;
    let json = r.str_attr("", "filter_state_json")?;
    serde_json::from_str(&json).map_err(|e| {
        Error::input(format!(
            "{}: filter state unreadable ({e}); rerun `{rerun}`",
            r.path.display()
        ))
    })
}

/// The particles the filter of step t pruned, with the reasons.
pub fn read_pruned(
    cfg: &Resolved,
    grains: usize,
    compact_key: &str,
    step: usize,
) -> Result<Vec<(usize, String)>> {
    let key = layout::filter_key(cfg, compact_key, step);
    let rerun = format!("demcal filter --step {step}");
    let r = Reader::open(
        &layout::filter_file(cfg, grains, step),
        &Expect {
            stage: STAGE,
            inputs_sha256: Some(&key),
            rerun: &rerun,
            step: Some(step),
        },
    )?;
    let flags = r.i64_array("pruned")?.0;
    let reasons = r.str_list("prune_reason")?;
    Ok(flags
        .iter()
        .zip(reasons)
        .enumerate()
        .filter(|(_, (f, _))| **f != 0)
        .map(|(i, (_, why))| (i, why))
        .collect())
}

/// The particles to stop after `step` by `filter.pruning`: alive ones more than the gap
/// below the best cumulative ln likelihood at this step, of this pass or the passes before
/// (`reference`, from the ensemble); never after the last step.
fn prune(
    cfg: &Resolved,
    step: usize,
    state: &FilterState,
    reference: Option<f64>,
) -> Vec<(usize, String)> {
    let Some(rule) = &cfg.config.filter.pruning else {
        return Vec::new();
    };
    if step >= cfg.program.steps() {
        return Vec::new();
    }
    let rule = crate::filter::PruneRule {
        at_steps: rule.at_steps.clone(),
        gap_per_step: rule.gap_per_step,
    };
    let alive: Vec<f64> = state
        .ln_likelihood
        .iter()
        .zip(&state.failed_at)
        .map(|(l, f)| if f.is_none() { *l } else { f64::NEG_INFINITY })
        .collect();
    let best = alive
        .iter()
        .copied()
        .chain(reference)
        .fold(f64::NEG_INFINITY, f64::max);
    let unmasked = (1..=step)
        .filter(|t| !cfg.program.masked_steps.contains(t))
        .count();
    rule.select(step, unmasked, &alive, best)
        .into_iter()
        .map(|i| {
            let why = format!(
                "pruned after loading step {step}: ln likelihood {:.1} is more than {} x {unmasked} below the best {best:.1}",
                alive[i], rule.gap_per_step
            );
            (i, why)
        })
        .collect()
}

/// True when the weights of step t exist for this configuration.
pub fn is_done(cfg: &Resolved, grains: usize, compact_key: &str, step: usize) -> bool {
    let key = layout::filter_key(cfg, compact_key, step);
    Reader::open(
        &layout::filter_file(cfg, grains, step),
        &Expect {
            stage: STAGE,
            inputs_sha256: Some(&key),
            rerun: "",
            step: Some(step),
        },
    )
    .is_ok()
}

/// The observables of `filter.observables` in an outcome (none when it failed).
pub(crate) fn prediction(cfg: &Resolved, o: &Outcome) -> Option<Vec<f64>> {
    let r = o.record()?;
    Some(
        cfg.config
            .filter
            .observables
            .iter()
            .map(|ob| match ob {
                Observable::StressRatio => r.stress_ratio,
                Observable::VolumetricStrain => r.volumetric_strain,
                Observable::RadialStrain => r.radial_strain,
            })
            .collect(),
    )
}

/// Weight the particles at loading step `step` (>= 1) from the files (the ensemble, the
/// weights at step - 1, the outcomes at step) and write `<run>/filter/N<g>/step_<t>.h5`: the
/// command `demcal filter --step t` and the Slurm executor's merge job.
pub fn run(cfg: &Resolved, grains: usize, step: usize) -> Result<FilterStep> {
    if step == 0 || step > cfg.program.steps() {
        return Err(Error::input(format!(
            "--step {step}: expected a loading step in 1..={}",
            cfg.program.steps()
        )));
    }
    let ensemble = sample::load(cfg)?;
    let ckey = dem_steps::compact_key(cfg, grains)?;
    let n = ensemble.parameters.len();
    let state = read_state(cfg, grains, &ckey, step - 1, n).map_err(|e| {
        Error::input(format!(
            "{e}\n  the weights at step {step} need those at step {}",
            step - 1
        ))
    })?;
    let outcomes = dem_steps::read_outcomes(cfg, grains, &ckey, step)?;
    weigh(cfg, grains, step, &ensemble, state, &outcomes)
}

/// Weight the particles at loading step `step` given the weights before it (`state`) and
/// the step's `outcomes`, decide the pruning, and write the step's filter file: the one
/// filter update of every path (the in-memory assimilation calls it directly, without
/// reading back what it has just written).
pub(crate) fn weigh(
    cfg: &Resolved,
    grains: usize,
    step: usize,
    ensemble: &sample::Ensemble,
    mut state: FilterState,
    outcomes: &[Outcome],
) -> Result<FilterStep> {
    let started = std::time::Instant::now();
    let n = ensemble.parameters.len();
    if outcomes.len() != n || state.n_particles() != n {
        return Err(Error::input(format!(
            "step {step}: {} particles observed and {} weighted, the ensemble has {n}",
            outcomes.len(),
            state.n_particles()
        )));
    }
    let predictions: Vec<Option<Vec<f64>>> = outcomes.iter().map(|o| prediction(cfg, o)).collect();
    let masked = cfg.program.masked_steps.contains(&step);
    let report = if masked {
        let failed: Vec<usize> = (0..n)
            .filter(|&i| predictions[i].is_none() && state.failed_at[i].is_none())
            .collect();
        if !failed.is_empty() {
            state
                .mark_failed(&failed, step)
                .map_err(|e| Error::failed(e.to_string()))?;
        }
        state.skip_masked()
    } else {
        let observed = setup::observed(cfg);
        let cov = setup::covariance_at(cfg, &setup::noise_model(cfg)?, &observed, step - 1)
            .map_err(|e| Error::failed(format!("loading step {step}: {e}")))?;
        let target = cfg.config.filter.ess_target.map(EssTarget::new);
        state
            .assimilate_with(&predictions, &observed[step - 1], &cov, target.as_ref())
            .map_err(|e| Error::failed(format!("loading step {step}: {e}")))?
    };
    let prior = setup::prior(cfg)?;
    let summary = summarize(
        &prior,
        &ensemble.parameters,
        &state.log_weights,
        &SummaryOptions::default(),
    )
    .map_err(|e| Error::failed(format!("loading step {step}: {e}")))?;
    let reference = ensemble
        .prune_reference
        .get(step - 1)
        .copied()
        .filter(|r| r.is_finite());
    let pruned = prune(cfg, step, &state, reference);
    let ckey = dem_steps::compact_key(cfg, grains)?;
    let key = layout::filter_key(cfg, &ckey, step);
    let path = write(
        cfg,
        grains,
        step,
        &key,
        (&state, &report, &summary),
        &pruned,
    )?;
    let timing = serde_json::json!({ "stage": STAGE, "step": step, "wall_s": started.elapsed().as_secs_f64() });
    store::write_atomically(
        &layout::timing_file(&path),
        format!("{timing:#}\n").as_bytes(),
    )?;
    Ok(FilterStep {
        path,
        state,
        report,
        summary,
        pruned,
    })
}

fn write(
    cfg: &Resolved,
    grains: usize,
    step: usize,
    key: &str,
    (state, report, summary): (&FilterState, &StepReport, &PosteriorSummary),
    pruned: &[(usize, String)],
) -> Result<PathBuf> {
    let header = super::header(cfg, STAGE, key)?;
    let w = Writer::create(&layout::filter_file(cfg, grains, step), &header)?;
    let root = w.root();
    let n = state.n_particles();
    root.u64_attr("step", step as u64)?;
    root.u64_attr("grains", grains as u64)?;
    root.u64_attr("particles", n as u64)?;
    root.u64_attr("masked", report.masked as u64)?;
    root.f64_attr("ess", report.ess)?;
    root.f64_attr("log_evidence_increment", report.log_evidence_increment)?;
    root.f64_attr("log_evidence", report.log_evidence)?;
    root.f64_attr("covariance_scale", report.cov_scale)?;
    root.u64_attr("ess_targeted", report.ess_targeted as u64)?;
    root.u64_attr("failed_particles", report.n_failed as u64)?;
    let json = serde_json::to_string(state).map_err(|e| Error::failed(e.to_string()))?;
    root.str_attr("filter_state_json", &json)?;
    root.f64_array(
        "log_weight",
        &[n],
        &state.log_weights,
        "1",
        "normalised log weights (-inf: failed)",
    )?;
    root.f64_array("weight", &[n], &state.weights(), "1", "normalised weights")?;
    root.f64_array(
        "ln_likelihood",
        &[n],
        &state.ln_likelihood,
        "1",
        "ln likelihood of each particle over the steps so far, at the noise as stated (-inf: failed or pruned)",
    )?;
    let mut flags = vec![0i64; n];
    let mut reasons = vec![String::new(); n];
    for (i, why) in pruned {
        flags[*i] = 1;
        reasons[*i] = why.clone();
    }
    root.i64_array(
        "pruned",
        &[n],
        &flags,
        "1",
        "1: stopped by filter.pruning after this step",
    )?;
    root.str_list("prune_reason", &reasons, "why a particle was pruned here")?;
    let d = summary.params.len();
    let names: Vec<String> = summary.params.iter().map(|p| p.name.clone()).collect();
    root.str_list("parameter_names", &names, "order of the posterior columns")?;
    let col = |f: &dyn Fn(&crate::filter::summary::ParamSummary) -> f64| {
        summary.params.iter().map(f).collect::<Vec<f64>>()
    };
    root.f64_array(
        "posterior_mean",
        &[d],
        &col(&|p| p.mean),
        "see the ensemble's parameter_units",
        "weighted mean",
    )?;
    root.f64_array(
        "posterior_std",
        &[d],
        &col(&|p| p.std),
        "see the ensemble's parameter_units",
        "weighted standard deviation",
    )?;
    let q = summary
        .params
        .first()
        .map(|p| p.quantiles.len())
        .unwrap_or(0);
    let qv: Vec<f64> = summary
        .params
        .iter()
        .flat_map(|p| p.quantiles.iter().map(|q| q.value))
        .collect();
    let qp: Vec<f64> = summary
        .params
        .first()
        .map(|p| p.quantiles.iter().map(|q| q.probability).collect())
        .unwrap_or_default();
    root.f64_array(
        "posterior_quantiles",
        &[d, q],
        &qv,
        "see the ensemble's parameter_units",
        "weighted quantiles, one row per parameter",
    )?;
    root.f64_array(
        "quantile_probabilities",
        &[q],
        &qp,
        "1",
        "probabilities of posterior_quantiles' columns",
    )?;
    w.commit()
}
