//! Rust side of the GrainLearning peer check (`tests/peers/grainlearning_check.py`).
//!
//! Not part of CI: the test is ignored and reads a case file written by the Python script
//! (samples, simulated histories, observations and GrainLearning's sigma per iteration), runs
//! demcal's filter with GrainLearning's covariance form on the same numbers, and writes the
//! weights after every step, plus demcal's own Halton ensemble for the sampler comparison.
//! Run it through the script, which compares both with GrainLearning 2.0.5.

use std::path::PathBuf;

use demcal::filter::{
    sample_unit, FilterState, NoiseModel, ParamPrior, Prior, PriorKind, SamplerKind,
};
use serde::{Deserialize, Serialize};

#[derive(Deserialize)]
struct Case {
    param_min: Vec<f64>,
    param_max: Vec<f64>,
    num_samples: usize,
    inv_obs_weight: Vec<f64>,
    scale_cov_with_max: bool,
    /// steps x observables
    obs: Vec<Vec<f64>>,
    iterations: Vec<Iteration>,
}

#[derive(Deserialize)]
struct Iteration {
    sigma: f64,
    /// particles x steps x observables
    sim: Vec<Vec<Vec<f64>>>,
}

#[derive(Serialize)]
struct Output {
    /// demcal's Halton ensemble mapped to the parameter box (num_samples x params)
    halton_params: Vec<Vec<f64>>,
    /// per iteration: steps x particles
    weights: Vec<Vec<Vec<f64>>>,
    /// per iteration: ESS / N after the last step
    ess_fraction: Vec<f64>,
    log_evidence: Vec<f64>,
}

fn env_path(name: &str) -> Result<PathBuf, String> {
    std::env::var_os(name)
        .map(PathBuf::from)
        .ok_or_else(|| format!("{name} is not set: run tests/peers/grainlearning_check.py"))
}

fn run() -> Result<(), String> {
    let case_path = env_path("DEMCAL_PEER_CASE")?;
    let out_path = env_path("DEMCAL_PEER_OUT")?;
    let text =
        std::fs::read_to_string(&case_path).map_err(|e| format!("{}: {e}", case_path.display()))?;
    let case: Case =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", case_path.display()))?;

    let prior = Prior::new(
        case.param_min
            .iter()
            .zip(&case.param_max)
            .enumerate()
            .map(|(k, (&lower, &upper))| ParamPrior {
                name: format!("p{k}"),
                kind: PriorKind::Uniform,
                lower,
                upper,
            })
            .collect(),
    )
    .map_err(|e| e.to_string())?;
    let unit = sample_unit(SamplerKind::Halton, case.num_samples, prior.dim(), 0)
        .map_err(|e| e.to_string())?;
    let halton_params = prior.map_unit_samples(&unit).map_err(|e| e.to_string())?;

    let mut out = Output {
        halton_params,
        weights: Vec::new(),
        ess_fraction: Vec::new(),
        log_evidence: Vec::new(),
    };
    for it in &case.iterations {
        let noise = NoiseModel::GrainLearning {
            sigma: it.sigma,
            inv_obs_weights: case.inv_obs_weight.clone(),
            scale_with_max: case.scale_cov_with_max,
        };
        let mut state = FilterState::new(it.sim.len());
        let mut history = Vec::new();
        for t in 0..case.obs.len() {
            let cov = noise.covariance(&case.obs, t).map_err(|e| e.to_string())?;
            let preds: Vec<Option<Vec<f64>>> = it.sim.iter().map(|p| Some(p[t].clone())).collect();
            state
                .assimilate(&preds, &case.obs[t], &cov)
                .map_err(|e| e.to_string())?;
            history.push(state.weights());
        }
        out.weights.push(history);
        out.ess_fraction
            .push(state.ess() / state.n_particles() as f64);
        out.log_evidence.push(state.log_evidence);
    }
    let json = serde_json::to_string(&out).map_err(|e| e.to_string())?;
    std::fs::write(&out_path, json).map_err(|e| format!("{}: {e}", out_path.display()))
}

#[test]
#[ignore = "peer check by hand: run tests/peers/grainlearning_check.py"]
fn grainlearning_peer_case() {
    if let Err(e) = run() {
        panic!("{e}");
    }
}
