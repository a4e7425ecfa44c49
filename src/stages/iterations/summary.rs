//! `<run>/summary.json`: what a script reads of a finished calibration, per grain count
//! (`demcal run --json` prints the same).

use super::CalibrationResult;
use crate::config::Resolved;
use crate::error::{Error, Result};
use serde_json::{json, Value};
use std::path::PathBuf;

/// The summary of `results` as JSON.
pub fn to_json(cfg: &Resolved, results: &[CalibrationResult]) -> Value {
    let calibrations: Vec<Value> = results.iter().map(|c| one(cfg, c)).collect();
    json!({
        "demcal_version": env!("CARGO_PKG_VERSION"),
        "recording": cfg.config.experiment.recording,
        "contact_law": cfg.config.dem.contact_law,
        "moment_law": cfg.config.dem.moment_law,
        "noise": cfg.test_noise(0),
        "masked_steps": cfg.program.masked_steps,
        "calibrations": calibrations,
    })
}

fn one(cfg: &Resolved, c: &CalibrationResult) -> Value {
    let posterior: serde_json::Map<String, Value> = c
        .summary
        .params
        .iter()
        .map(|p| {
            let q = |prob: f64| {
                p.quantiles
                    .iter()
                    .find(|q| (q.probability - prob).abs() < 1e-9)
                    .map(|q| q.value)
            };
            (
                p.name.clone(),
                json!({
                    "mean": p.mean,
                    "sd": p.std,
                    "median": q(0.5),
                    "interval_90": [q(0.05), q(0.95)],
                }),
            )
        })
        .collect();
    let mut out = json!({
        "grains": c.grains,
        "weighting": c.weighting,
        "tempering_exponent": c.tempering_exponent,
        "best": {
            "iteration": c.best.iteration,
            "particle": c.best.particle,
            "parameters": c.best.parameters,
            "ln_likelihood": c.best.ln_likelihood,
        },
        "rmse": {
            "stress_ratio": c.best.rmse_stress_ratio,
            "volumetric_strain": c.best.rmse_volumetric_strain,
        },
        "ess": c.ess,
        "log_evidence": c.log_evidence,
        "posterior": posterior,
        "dem_runs": c.dem_runs,
        "dem_steps": c.dem_steps,
        "wall_s": c.wall_s,
        "converged": c.converged,
        "identification": c.identification,
        "iterations": c.iterations,
        "posterior_file": c.posterior_file,
    });
    // A joint calibration: each test's loading and the best particle's fit to it.
    if cfg.program.is_joint() {
        out["tests"] = cfg
            .program
            .tests
            .iter()
            .zip(&c.best.rmse_per_test)
            .enumerate()
            .map(|(i, (t, (_, r)))| {
                json!({
                    "label": t.label,
                    "recording": t.recording,
                    "noise": cfg.test_noise(i),
                    "confining_stress_pa": t.confining_stress_pa,
                    "axial_strain_per_step": t.axial_strain_per_step,
                    "loading_steps": [t.first_step, t.first_step + t.steps - 1],
                    "rmse": {"stress_ratio": r[0], "volumetric_strain": r[1]},
                })
            })
            .collect();
    }
    out
}

/// Write `<run>/summary.json`.
pub fn write(cfg: &Resolved, results: &[CalibrationResult]) -> Result<PathBuf> {
    let path = cfg.root_dir.join("summary.json");
    let text = serde_json::to_string_pretty(&to_json(cfg, results))
        .map_err(|e| Error::failed(e.to_string()))?;
    crate::store::write_atomically(&path, format!("{text}\n").as_bytes())?;
    Ok(path)
}
