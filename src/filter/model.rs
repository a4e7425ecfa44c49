//! Forward models and the whole-run filter for models cheap enough to run in one go
//! (analytic tests, the diagnose stand-in). The DEM pipeline instead drives
//! [`FilterState`](super::FilterState) step by step from its stages.
//!
//! [`run_filter`] simulates every particle in parallel (rayon; results collected in particle
//! order, so the output does not depend on the thread count), then filters step after step.
//! Step t (1-based) assimilates `observations[t - 1]` unless `mask[t - 1]` is true ("masked":
//! skipped); an empty mask masks nothing.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::noise::{check_recording, Covariance, NoiseModel};
use super::update::{EssTarget, FilterState, StepReport};
use super::FilterError;

/// A model that maps a parameter vector to an observation history.
pub trait ForwardModel: Sync {
    /// Names of the parameters, in the order `simulate` reads them.
    fn param_names(&self) -> Vec<String>;
    /// Names of the observables, in the order of each step's vector.
    fn observable_names(&self) -> Vec<String>;
    /// The history, steps x observables, or why the run failed.
    fn simulate(&self, theta: &[f64]) -> Result<Vec<Vec<f64>>, String>;
}

/// How the covariance of the noise model is scaled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CovScale {
    /// As the noise model gives it.
    #[default]
    None,
    /// Each step's covariance scaled so that the ESS after that step hits the target.
    PerStepEss(EssTarget),
    /// One scale for all steps so that the final ESS hits the target (GrainLearning's
    /// `ess_target` with its optimised sigma).
    GlobalEss(EssTarget),
}

/// Options of [`run_filter_with`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunOptions {
    /// Initial log weights (e.g. [`super::resample::importance_log_weights`]); uniform if None.
    pub initial_log_weights: Option<Vec<f64>>,
    /// Covariance scaling (evidences with an ESS target are not comparable across models).
    pub cov_scale: CovScale,
}

/// A particle whose model run failed, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParticleFailure {
    pub particle: usize,
    /// Step (1-based) at which it got zero weight.
    pub step: usize,
    pub reason: String,
}

/// Everything a whole run produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterRun {
    pub param_names: Vec<String>,
    pub observable_names: Vec<String>,
    /// One report per step, in order.
    pub reports: Vec<StepReport>,
    /// Log weights after each step (steps x particles).
    pub log_weight_history: Vec<LogWeights>,
    /// The final state (weights, evidence, failures).
    pub state: FilterState,
    /// Each particle's simulated history (None if its run failed).
    pub trajectories: Vec<Option<Vec<Vec<f64>>>>,
    pub failures: Vec<ParticleFailure>,
    /// The scale applied to every covariance with [`CovScale::GlobalEss`] (1 otherwise).
    pub global_cov_scale: f64,
}

/// Log weights of one step (a newtype so `-inf` survives serde as `null`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct LogWeights(#[serde(with = "super::serde_log")] pub Vec<f64>);

impl FilterRun {
    /// Final normalised weights.
    pub fn weights(&self) -> Vec<f64> {
        self.state.weights()
    }

    /// ln p(y_1:T) of the run.
    pub fn log_evidence(&self) -> f64 {
        self.state.log_evidence
    }
}

/// Run `model` for every sample in parallel; results in sample order.
pub fn simulate_ensemble<M: ForwardModel + ?Sized>(
    model: &M,
    samples: &[Vec<f64>],
) -> Vec<Result<Vec<Vec<f64>>, String>> {
    samples
        .par_iter()
        .map(|theta| model.simulate(theta))
        .collect()
}

/// Filter `samples` of `model` against `observations` (steps x observables).
pub fn run_filter<M: ForwardModel + ?Sized>(
    model: &M,
    samples: &[Vec<f64>],
    observations: &[Vec<f64>],
    mask: &[bool],
    noise: &NoiseModel,
) -> Result<FilterRun, FilterError> {
    run_filter_with(
        model,
        samples,
        observations,
        mask,
        noise,
        &RunOptions::default(),
    )
}

/// [`run_filter`] with initial weights and covariance scaling.
pub fn run_filter_with<M: ForwardModel + ?Sized>(
    model: &M,
    samples: &[Vec<f64>],
    observations: &[Vec<f64>],
    mask: &[bool],
    noise: &NoiseModel,
    opts: &RunOptions,
) -> Result<FilterRun, FilterError> {
    let param_names = model.param_names();
    let observable_names = model.observable_names();
    let m = observable_names.len();
    if let Some((i, s)) = samples
        .iter()
        .enumerate()
        .find(|(_, s)| s.len() != param_names.len())
    {
        return Err(FilterError::DimensionMismatch {
            what: format!("sample {i} (one value per model parameter)"),
            expected: param_names.len(),
            got: s.len(),
        });
    }
    if noise.dim() != m {
        return Err(FilterError::DimensionMismatch {
            what: "noise model (one entry per model observable)".into(),
            expected: m,
            got: noise.dim(),
        });
    }
    check_recording(observations, m)?;
    let n_steps = observations.len();
    let results = simulate_ensemble(model, samples);
    let mut failures = Vec::new();
    let trajectories: Vec<Option<Vec<Vec<f64>>>> = results
        .into_iter()
        .enumerate()
        .map(|(i, r)| match r {
            Ok(traj) => match shape_problem(&traj, n_steps, m) {
                None => Some(traj),
                Some(why) => {
                    failures.push((i, why));
                    None
                }
            },
            Err(why) => {
                failures.push((i, why));
                None
            }
        })
        .collect();
    let (reports, history, state, scale) =
        filter_trajectories(&trajectories, observations, mask, noise, opts).map_err(
            |e| match e {
                FilterError::AllParticlesFailed {
                    step, n_particles, ..
                } if !failures.is_empty() => FilterError::AllParticlesFailed {
                    step,
                    n_particles,
                    first_reason: format!("particle {}: {}", failures[0].0, failures[0].1),
                },
                e => e,
            },
        )?;
    // Reasons: model errors first, then non-finite predictions found during filtering.
    let mut listed: Vec<ParticleFailure> = Vec::new();
    for (i, step) in state.failed_at.iter().enumerate() {
        if let Some(step) = *step {
            let reason = failures
                .iter()
                .find(|(j, _)| *j == i)
                .map(|(_, r)| r.clone())
                .unwrap_or_else(|| format!("non-finite prediction at step {step}"));
            listed.push(ParticleFailure {
                particle: i,
                step,
                reason,
            });
        }
    }
    Ok(FilterRun {
        param_names,
        observable_names,
        reports,
        log_weight_history: history,
        state,
        trajectories,
        failures: listed,
        global_cov_scale: scale,
    })
}

fn shape_problem(traj: &[Vec<f64>], n_steps: usize, m: usize) -> Option<String> {
    if traj.len() < n_steps {
        return Some(format!(
            "the model returned {} steps, the recording has {n_steps}",
            traj.len()
        ));
    }
    traj.iter()
        .take(n_steps)
        .position(|row| row.len() != m)
        .map(|t| {
            format!(
                "the model returned a step {} of the wrong length (expected {m})",
                t + 1
            )
        })
}

/// Steps, log-weight history, final state and global scale of a filter over stored
/// trajectories (None = failed run). Reusable to refilter under another noise model without
/// rerunning the model.
pub fn filter_trajectories(
    trajectories: &[Option<Vec<Vec<f64>>>],
    observations: &[Vec<f64>],
    mask: &[bool],
    noise: &NoiseModel,
    opts: &RunOptions,
) -> Result<(Vec<StepReport>, Vec<LogWeights>, FilterState, f64), FilterError> {
    let n_steps = observations.len();
    if !mask.is_empty() && mask.len() != n_steps {
        return Err(FilterError::DimensionMismatch {
            what: "step mask (one flag per step, or empty)".into(),
            expected: n_steps,
            got: mask.len(),
        });
    }
    let initial = match &opts.initial_log_weights {
        None => FilterState::new(trajectories.len()),
        Some(lw) => {
            if lw.len() != trajectories.len() {
                return Err(FilterError::DimensionMismatch {
                    what: "initial log weights (one per particle)".into(),
                    expected: trajectories.len(),
                    got: lw.len(),
                });
            }
            FilterState::from_log_weights(lw.clone())?
        }
    };
    let masked = |t: usize| mask.get(t).copied().unwrap_or(false);
    // Masked steps get no covariance: a relative noise may be zero exactly there.
    let covs = (0..n_steps)
        .map(|t| {
            if masked(t) {
                Ok(None)
            } else {
                noise.covariance(observations, t).map(Some)
            }
        })
        .collect::<Result<Vec<_>, _>>()?;
    let (global, per_step) = match opts.cov_scale {
        CovScale::None => (1.0, None),
        CovScale::PerStepEss(t) => (1.0, Some(t)),
        CovScale::GlobalEss(t) => (
            global_ess_scale(trajectories, observations, &covs, &initial, &t)?,
            None,
        ),
    };
    let mut state = initial;
    let mut reports = Vec::with_capacity(n_steps);
    let mut history = Vec::with_capacity(n_steps);
    for t in 0..n_steps {
        let report = if let Some(cov) = &covs[t] {
            let preds = predictions_at(trajectories, t);
            let cov = if global == 1.0 {
                cov.clone()
            } else {
                cov.scaled(global)
            };
            let mut r = state.assimilate_with(&preds, &observations[t], &cov, per_step.as_ref())?;
            if let CovScale::GlobalEss(_) = opts.cov_scale {
                r.cov_scale = global;
                r.ess_targeted = true;
                state.cov_scaled = true;
            }
            r
        } else {
            state.skip_masked()
        };
        reports.push(report);
        history.push(LogWeights(state.log_weights.clone()));
    }
    // A failed run is zero-weighted even if every step was masked.
    let unmarked: Vec<usize> = (0..trajectories.len())
        .filter(|&i| trajectories[i].is_none() && state.failed_at[i].is_none())
        .collect();
    if !unmarked.is_empty() {
        state.mark_failed(&unmarked, state.step.max(1))?;
    }
    Ok((reports, history, state, global))
}

fn predictions_at(trajectories: &[Option<Vec<Vec<f64>>>], t: usize) -> Vec<Option<Vec<f64>>> {
    trajectories
        .iter()
        .map(|tr| tr.as_ref().map(|tr| tr[t].clone()))
        .collect()
}

/// Final ESS of a whole run with every covariance scaled by `scale`.
fn final_ess(
    trajectories: &[Option<Vec<Vec<f64>>>],
    observations: &[Vec<f64>],
    covs: &[Option<Covariance>],
    initial: &FilterState,
    scale: f64,
) -> Result<f64, FilterError> {
    let mut state = initial.clone();
    for (t, cov) in covs.iter().enumerate() {
        match cov {
            Some(cov) => {
                let preds = predictions_at(trajectories, t);
                state.assimilate(&preds, &observations[t], &cov.scaled(scale))?;
            }
            None => {
                state.skip_masked();
            }
        }
    }
    Ok(state.ess())
}

/// The scale s in [min, max] for which the final ESS / N is the target, by bisection on ln s
/// (the final ESS grows with s); the nearer bound if the target lies outside.
fn global_ess_scale(
    trajectories: &[Option<Vec<Vec<f64>>>],
    observations: &[Vec<f64>],
    covs: &[Option<Covariance>],
    initial: &FilterState,
    target: &EssTarget,
) -> Result<f64, FilterError> {
    if !(target.fraction > 0.0
        && target.fraction <= 1.0
        && target.min_scale > 0.0
        && target.min_scale < target.max_scale)
    {
        return Err(FilterError::InvalidInput(format!(
            "invalid ESS target {target:?}"
        )));
    }
    let goal = target.fraction * trajectories.len() as f64;
    let ess = |s: f64| final_ess(trajectories, observations, covs, initial, s);
    if ess(target.max_scale)? < goal {
        return Ok(target.max_scale);
    }
    if ess(target.min_scale)? > goal {
        return Ok(target.min_scale);
    }
    let (mut lo, mut hi) = (target.min_scale.ln(), target.max_scale.ln());
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if ess(mid.exp())? < goal {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-10 {
            break;
        }
    }
    Ok(hi.exp())
}
