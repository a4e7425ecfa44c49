//! The figures and report of an iterative calibration: the posterior, the fit and the
//! identified parameters come from every pass pooled (`calibration/N<g>/posterior.h5`'s
//! weights), while Figure 1 and the filter's health stay those of pass 1 (the paper's
//! sequential filter over the loading history).

use super::figures::RunFiles;
use super::iterations::{self, pool, Manifest, PassRecord};
use crate::config::{Observable, Resolved};
use crate::error::{Error, Result};
use crate::plot::data::*;
use crate::plot::stats;
use std::path::Path;

/// Replace the posterior, fit and identified parameters of `run` by the pooled ones when
/// its calibration has more than one finished pass, and add the per-pass data.
pub fn apply(cfg: &Resolved, grains: usize, run: &mut RunFiles) -> Result<()> {
    let last = cfg.program.steps();
    let (records, manifests) = iterations::read_calibration(cfg, grains, last)?;
    if records.len() < 2 {
        return Ok(());
    }
    let (post, _) = pool::final_weights(cfg, &records, &manifests)?;
    let weights: Vec<f64> = post.log_weights.iter().map(|l| l.exp()).collect();
    let theta: Vec<&Vec<f64>> = records.iter().flat_map(|r| r.parameters.iter()).collect();
    let values: Vec<Vec<f64>> = theta.iter().map(|t| plot_units(t)).collect();
    let histories: Vec<&Vec<[f64; 2]>> = records.iter().flat_map(|r| r.histories.iter()).collect();
    let top = stats::top_k(&weights, 5);
    let data = &mut run.data;
    data.n_particles = values.len();
    data.snapshots.push(PosteriorSnapshot {
        step: last as u32,
        values: values.clone(),
        weights: weights.clone(),
    });
    if cfg.config.filter.observables == [Observable::StressRatio, Observable::VolumetricStrain] {
        data.fit = Some(fit(cfg, last, &histories, &weights, &top)?);
    }
    data.iterations = Some(passes(cfg, &records, &manifests)?);
    let report = &mut run.report;
    report.data = data.clone();
    report.best_particle = top.first().map(|&i| RankedParticle {
        index: i,
        weight: weights[i],
    });
    for (k, p) in report.identified.iter_mut().enumerate() {
        let col: Vec<f64> = values.iter().map(|v| v[k]).collect();
        let (mean, std) = stats::weighted_mean_std(&col, &weights).unwrap_or((f64::NAN, f64::NAN));
        let q = crate::filter::summary::weighted_quantiles(&col, &weights, &[0.025, 0.975]);
        p.best = top.first().map_or(f64::NAN, |&i| values[i][k]);
        p.mean = mean;
        p.std = std;
        p.q025 = q.first().copied().unwrap_or(f64::NAN);
        p.q975 = q.get(1).copied().unwrap_or(f64::NAN);
    }
    if let Some(&b) = top.first() {
        report.fit_quality = quality(cfg, last, histories[b]);
    }
    run.sources.push(SourceFile {
        path: pool::posterior_path(&cfg.root_dir, grains)
            .display()
            .to_string(),
        stage: pool::STAGE.into(),
        detail: format!(
            "{} passes, {} particles pooled, ESS {:.1}",
            records.len(),
            values.len(),
            post.ess
        ),
    });
    Ok(())
}

fn plot_units(theta: &[f64]) -> Vec<f64> {
    let mut v = theta.to_vec();
    v[0] = 10f64.powf(v[0]);
    v
}

/// Figure 3 from the pooled particles: their curves (NaN where they did not run), the top
/// five by weight and the weighted 5-95 % band.
fn fit(
    cfg: &Resolved,
    last: usize,
    histories: &[&Vec<[f64; 2]>],
    weights: &[f64],
    top: &[usize],
) -> Result<FitCurves> {
    let mut observables = Vec::new();
    for (k, (name, unit, scale, o)) in [
        (
            "stress ratio sigma_a/sigma_r",
            "-",
            1.0,
            Observable::StressRatio,
        ),
        (
            "volumetric strain eps_v",
            "%",
            100.0,
            Observable::VolumetricStrain,
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let curves: Vec<Vec<f64>> = histories
            .iter()
            .map(|h| {
                (0..last)
                    .map(|t| h.get(t).map_or(f64::NAN, |x| scale * x[k]))
                    .collect()
            })
            .collect();
        let (band_low, band_high) = stats::ensemble_band(&curves, weights, 0.05, 0.95)
            .map_err(|e| Error::failed(e.to_string()))?;
        let recorded = super::figures::recorded_series(cfg, &o, last);
        observables.push(ObservableFit {
            name: name.into(),
            unit: unit.into(),
            recorded,
            band_low,
            band_high,
            top: top.iter().map(|&i| curves[i].clone()).collect(),
        });
    }
    Ok(super::figures::fit_curves(
        cfg,
        last,
        (top, weights),
        observables,
    ))
}

/// The fit of the best particle in noise units (the noise as stated, model error included).
fn quality(cfg: &Resolved, last: usize, h: &[[f64; 2]]) -> Vec<FitQuality> {
    let Ok(noise) = super::setup::noise_model(cfg) else {
        return Vec::new();
    };
    let observed = super::setup::observed(cfg);
    (0..2)
        .map(|k| {
            let (mut sq, mut m) = (0.0, 0usize);
            for (t, x) in h.iter().enumerate().take(last) {
                if cfg.program.masked_steps.contains(&(t + 1)) {
                    continue;
                }
                let sd = match crate::stages::setup::covariance_at(cfg, &noise, &observed, t) {
                    Ok(crate::filter::Covariance::Diagonal(v)) => v[k].sqrt(),
                    _ => f64::NAN,
                };
                if sd > 0.0 {
                    sq += ((x[k] - observed[t][k]) / sd).powi(2);
                    m += 1;
                }
            }
            FitQuality {
                observable: ["stress ratio sigma_a/sigma_r", "volumetric strain eps_v"][k].into(),
                rmse_noise_units: if m > 0 {
                    (sq / m as f64).sqrt()
                } else {
                    f64::NAN
                },
                n_points: m,
            }
        })
        .collect()
}

/// One point per pass (the pooled posterior after it) and every pooled particle.
fn passes(cfg: &Resolved, records: &[PassRecord], manifests: &[Manifest]) -> Result<IterationData> {
    let last = cfg.program.steps();
    let mut points = Vec::new();
    let mut wall = 0.0;
    for k in 0..records.len() {
        let (post, _) = pool::final_weights(cfg, &records[..=k], &manifests[..=k])?;
        wall += records[k].wall_s;
        let best = iterations::best_of(&records[..=k])
            .and_then(|(p, i)| pool::rmse(cfg, &records[p].histories[i], last))
            .unwrap_or([f64::NAN; 2]);
        points.push(PassPoint {
            iteration: records[k].iteration,
            cumulative_wall_s: wall,
            best_rmse: [best[0], 100.0 * best[1]],
            ess: post.ess,
            log_evidence: post.log_evidence,
        });
    }
    let (post, _) = pool::final_weights(cfg, records, manifests)?;
    let mut particles = Vec::new();
    let mut j = 0;
    for r in records {
        for i in 0..r.particles() {
            particles.push(PooledParticle {
                iteration: r.iteration,
                index: i,
                values: plot_units(&r.parameters[i]),
                weight: post.log_weights[j].exp(),
                finished: r.status[i] == pool::Status::Ok,
            });
            j += 1;
        }
    }
    Ok(IterationData {
        passes: points,
        particles,
        references: Vec::new(),
    })
}

/// Reference points to draw beside the passes (`demcal plot --reference FILE`): a JSON file
/// `{"label": ..., "points": [{"label", "wall_s", "rmse_stress_ratio",
/// "rmse_volumetric_strain" (a fraction)}]}`, e.g. `data/incumbent_grainlearning.json`.
pub fn add_references(runs: &mut [RunFiles], file: &Path) -> Result<()> {
    let text = std::fs::read_to_string(file)
        .map_err(|e| Error::input(format!("{}: cannot read ({e})", file.display())))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::input(format!("{}: not JSON ({e})", file.display())))?;
    let label = v["label"].as_str().unwrap_or("reference");
    let mut refs = Vec::new();
    for (i, p) in v["points"].as_array().into_iter().flatten().enumerate() {
        let num = |k: &str| {
            p[k].as_f64().ok_or_else(|| {
                Error::input(format!(
                    "{}: points[{i}].{k}: expected a number",
                    file.display()
                ))
            })
        };
        refs.push(ReferencePoint {
            label: format!("{label}: {}", p["label"].as_str().unwrap_or("")),
            wall_s: num("wall_s")?,
            rmse: [
                num("rmse_stress_ratio")?,
                100.0 * num("rmse_volumetric_strain")?,
            ],
        });
    }
    if refs.is_empty() {
        return Err(Error::input(format!(
            "{}: expected a list \"points\" of {{label, wall_s, rmse_stress_ratio, rmse_volumetric_strain}}",
            file.display()
        )));
    }
    for r in runs {
        if let Some(it) = r.data.iterations.as_mut() {
            it.references = refs.clone();
            r.report.data.iterations = Some(it.clone());
        }
    }
    Ok(())
}
