//! The prediction check of `demcal diagnose`: calibrated on one recording, how well do the
//! base and the extended model predict another (a `diagnose.predict` entry, e.g. the same sand
//! at 0.5 MPa)? The particles of largest weight are run through the DEM on the other test
//! (cached in `<run>/diagnose/N<g>/predict_<label>.h5`, keyed by what shapes them); the
//! extended model applies its measurement mechanisms, at each pair's posterior values, to the
//! same runs.

use super::dem_steps;
use super::diagnose_dem;
use super::parallel::{map_longest_first, progress};
use super::setup;
use super::triax;
use crate::config::Resolved;
use crate::diagnose::ensemble::Ensemble;
use crate::diagnose::mechanisms;
use crate::diagnose::noise::FrozenNoise;
use crate::diagnose::procedure::Diagnosis;
use crate::error::{Error, Result};
use crate::store::{Expect, Reader, Writer};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

const STAGE: &str = "diagnose-predict";

/// How the base and the extended model predict one other recording.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Prediction {
    pub label: String,
    pub recording: String,
    pub confining_stress_pa: f64,
    pub axial_strain_per_step: f64,
    pub steps: usize,
    /// Ensemble particles run through the DEM on this test.
    pub particles_run: Vec<usize>,
    /// (particle, reason) of those whose run failed.
    pub failed: Vec<(usize, String)>,
    /// Unmasked cells compared (steps x 2 observables).
    pub cells: usize,
    /// Sum of squared standardised residuals of the posterior-predictive mean, base model.
    pub energy_base: f64,
    /// The same for the extended model (absent when nothing was added).
    pub energy_extended: Option<f64>,
    /// RMSE in noise units per observable [stress ratio, eps_v], base and extended.
    pub rmse_sd_base: [f64; 2],
    pub rmse_sd_extended: Option<[f64; 2]>,
    /// Rows x [stress ratio, eps_v]: the recording and the two predictions (for figures).
    pub observed: Vec<[f64; 2]>,
    pub base: Vec<[f64; 2]>,
    pub extended: Option<Vec<[f64; 2]>>,
    /// The base model's band, rows x [stress ratio, eps_v]: the 5 % and 95 % weighted
    /// quantiles of the particles run (their posterior weights renormalised over them).
    #[serde(default)]
    pub base_lower: Vec<[f64; 2]>,
    #[serde(default)]
    pub base_upper: Vec<[f64; 2]>,
    /// The base model's particles whose runs make the mean and the band.
    #[serde(default)]
    pub base_particles: usize,
}

/// Particle indices of the `k` largest of `weights` that are positive.
fn top(weights: &[f64], k: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..weights.len()).filter(|&i| weights[i] > 0.0).collect();
    order.sort_by(|&a, &b| weights[b].total_cmp(&weights[a]).then(a.cmp(&b)));
    order.truncate(k.max(1));
    order
}

/// The stored particle each pair of the extended ensemble came from (its base parameters are
/// the particle's, copied).
fn pair_sources(base: &Ensemble, ext: &Ensemble) -> Result<Vec<usize>> {
    let p = base.param_names.len();
    ext.params
        .iter()
        .map(|x| {
            base.params
                .iter()
                .position(|b| b[..] == x[..p])
                .ok_or_else(|| {
                    Error::failed("internal: an extended particle matches no stored particle")
                })
        })
        .collect()
}

/// The cache's key: the compaction key of the calibration, the other test, the particles
/// (their pooled indices and parameters: a later pass may add particles to the pool).
fn key(
    cfg: &Resolved,
    other: &Resolved,
    grains: usize,
    (particles, params, names): (&[usize], &[Vec<f64>], &[String]),
) -> Result<String> {
    let e = &other.config.experiment;
    let test = serde_json::json!([e.confining_stress_pa, e.axial_strain_per_step, e.steps]);
    let ids = serde_json::json!(particles
        .iter()
        .map(|&i| (i, params.get(i)))
        .collect::<Vec<_>>());
    Ok(super::layout::hash(&[
        STAGE,
        &dem_steps::compact_key(cfg, grains)?,
        &test.to_string(),
        &ids.to_string(),
        &names.join(","),
    ]))
}

fn cache_path(cfg: &Resolved, grains: usize, label: &str) -> PathBuf {
    cfg.run_dir
        .join("diagnose")
        .join(format!("N{grains}"))
        .join(format!("predict_{label}.h5"))
}

type Runs = BTreeMap<usize, std::result::Result<Vec<[f64; 2]>, String>>;

fn read_cache(
    path: &std::path::Path,
    key: &str,
    particles: &[usize],
    steps: usize,
) -> Option<Runs> {
    let r = Reader::open(
        path,
        &Expect {
            stage: STAGE,
            inputs_sha256: Some(key),
            rerun: "",
            step: None,
        },
    )
    .ok()?;
    let (ratio, _) = r.f64_array("stress_ratio").ok()?;
    let (eps_v, _) = r.f64_array("volumetric_strain").ok()?;
    let failures = r.str_list("failure").ok()?;
    if ratio.len() != particles.len() * steps || failures.len() != particles.len() {
        return None;
    }
    Some(
        particles
            .iter()
            .enumerate()
            .map(|(k, &i)| {
                let h = (0..steps)
                    .map(|t| [ratio[k * steps + t], eps_v[k * steps + t]])
                    .collect();
                let res = if failures[k].is_empty() {
                    Ok(h)
                } else {
                    Err(failures[k].clone())
                };
                (i, res)
            })
            .collect(),
    )
}

fn write_cache(
    cfg: &Resolved,
    path: &std::path::Path,
    key: &str,
    runs: &Runs,
    steps: usize,
) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)
            .map_err(|e| Error::failed(format!("{}: {e}", dir.display())))?;
    }
    let w = Writer::create(path, &super::header(cfg, STAGE, key)?)?;
    let root = w.root();
    let n = runs.len();
    let mut ratio = Vec::with_capacity(n * steps);
    let mut eps_v = Vec::with_capacity(n * steps);
    let mut failure = Vec::with_capacity(n);
    for res in runs.values() {
        match res {
            Ok(h) => {
                ratio.extend(h.iter().map(|r| r[0]));
                eps_v.extend(h.iter().map(|r| r[1]));
                failure.push(String::new());
            }
            Err(reason) => {
                ratio.extend(std::iter::repeat_n(f64::NAN, steps));
                eps_v.extend(std::iter::repeat_n(f64::NAN, steps));
                failure.push(reason.clone());
            }
        }
    }
    let ids: Vec<i64> = runs.keys().map(|&i| i as i64).collect();
    root.i64_array("particle", &[n], &ids, "1", "ensemble index of each row")?;
    root.f64_array(
        "stress_ratio",
        &[n, steps],
        &ratio,
        "1",
        "sigma_a/sigma_r at each loading step (NaN: failed)",
    )?;
    root.f64_array(
        "volumetric_strain",
        &[n, steps],
        &eps_v,
        "1",
        "volumetric strain, contraction positive (NaN: failed)",
    )?;
    root.str_list("failure", &failure, "why a run failed (empty: it did not)")?;
    w.commit()?;
    Ok(())
}

/// Run (or read from the cache `predict_<label>.h5`) the DEM of `particles` (indices into an
/// ensemble whose parameters, named `names`, are `params`) on the other test.
fn dem_runs(
    cfg: &Resolved,
    other: &Resolved,
    grains: usize,
    label: &str,
    (particles, params, names): (&[usize], &[Vec<f64>], &[String]),
) -> Result<Runs> {
    let steps = other.config.experiment.steps;
    if let Some(&i) = particles.iter().find(|&&i| i >= params.len()) {
        return Err(Error::failed(format!(
            "predict {label}: particle {i} is not in the pooled ensemble of {}",
            params.len()
        )));
    }
    let key = key(cfg, other, grains, (particles, params, names))?;
    let path = cache_path(cfg, grains, label);
    if let Some(r) = read_cache(&path, &key, particles, steps) {
        return Ok(r);
    }
    let packing = super::prepare::load(cfg, grains)?;
    let (law, mode) = (setup::law(cfg), setup::moment_mode(cfg));
    let pb = progress(
        particles.len() as u64,
        &format!("N{grains} predict {label}"),
    );
    let results = map_longest_first(cfg.config.run.threads, particles.to_vec(), &[], &pb, |i| {
        let params = super::diagnose_extension::micro_params(cfg, &packing, names, &params[i]);
        match triax::run(other, &packing, law, mode, &params, steps) {
            Ok(run) => match run.failure {
                Some((t, reason)) => Err(format!("loading step {t}: {reason}")),
                None => Ok(run
                    .steps
                    .iter()
                    .map(|(r, _)| [r.stress_ratio, r.volumetric_strain])
                    .collect::<Vec<_>>()),
            },
            Err(e) => Err(e.to_string()),
        }
    })?;
    pb.finish_and_clear();
    let runs: Runs = particles.iter().copied().zip(results).collect();
    write_cache(cfg, &path, &key, &runs, steps)?;
    Ok(runs)
}

/// The weighted `q`-quantile of `members` (history, weight) per row and observable, the
/// weights renormalised over them.
fn weighted_quantiles(members: &[(Vec<[f64; 2]>, f64)], rows: usize, q: f64) -> Vec<[f64; 2]> {
    let total: f64 = members.iter().map(|(_, w)| w).sum();
    let w: Vec<f64> = members.iter().map(|(_, x)| x / total).collect();
    (0..rows)
        .map(|t| {
            let at = |k: usize| {
                let xs: Vec<f64> = members.iter().map(|(h, _)| h[t][k]).collect();
                crate::diagnose::stats::weighted_quantile(&xs, &w, q)
            };
            [at(0), at(1)]
        })
        .collect()
}

/// Weighted mean of `members` (history, weight), renormalised over them.
fn weighted_mean(members: &[(Vec<[f64; 2]>, f64)], rows: usize) -> Option<Vec<[f64; 2]>> {
    let total: f64 = members.iter().map(|(_, w)| w).sum();
    if total.is_nan() || total <= 0.0 {
        return None;
    }
    let mut out = vec![[0.0; 2]; rows];
    for (h, w) in members {
        for (o, r) in out.iter_mut().zip(h) {
            o[0] += w / total * r[0];
            o[1] += w / total * r[1];
        }
    }
    Some(out)
}

/// Energy and RMSE (noise units) per observable over the unmasked rows.
fn misfit(
    observed: &[[f64; 2]],
    pred: &[[f64; 2]],
    masked: &[bool],
    noise: &FrozenNoise,
) -> (f64, [f64; 2], usize) {
    let mut sum = [0.0; 2];
    let mut n = 0;
    for ((o, p), m) in observed.iter().zip(pred).zip(masked) {
        if *m {
            continue;
        }
        sum[0] += ((o[0] - p[0]) / noise.ratio_sd).powi(2);
        sum[1] += ((o[1] - p[1]) / noise.eps_v_sd).powi(2);
        n += 1;
    }
    let rmse = [
        (sum[0] / n.max(1) as f64).sqrt(),
        (sum[1] / n.max(1) as f64).sqrt(),
    ];
    (sum[0] + sum[1], rmse, 2 * n)
}

/// Predict the recording of `other` (the `diagnose.predict` entry `label`) with the base and
/// the final model of diagnosis `d`, made on the calibration of `cfg`.
pub fn predict(
    cfg: &Resolved,
    other: &Resolved,
    label: &str,
    grains: usize,
    d: &Diagnosis,
    noise: &FrozenNoise,
) -> Result<Prediction> {
    let k = cfg.config.diagnose.prediction_particles;
    let base_w = d.base.weights();
    let base_top = top(&base_w, k);
    // A DEM-level mechanism added: the extended model's particles are not stored ones, and
    // are run themselves (below).
    let model_level = d
        .added
        .iter()
        .any(|n| mechanisms::find(n).is_ok_and(|m| m.level() == mechanisms::Level::Model));
    let sources = if d.added.is_empty() || model_level {
        Vec::new()
    } else {
        pair_sources(&d.base, &d.final_ensemble)?
    };
    // The extended model's best stored particles: pair weights summed per particle.
    let mut ext_w = vec![0.0; d.base.len()];
    for (i, w) in sources.iter().zip(d.final_ensemble.weights()) {
        ext_w[*i] += w;
    }
    let ext_top = if d.added.is_empty() || model_level {
        Vec::new()
    } else {
        top(&ext_w, k)
    };
    let mut run_set: Vec<usize> = base_top.iter().chain(&ext_top).copied().collect();
    run_set.sort_unstable();
    run_set.dedup();
    let runs = dem_runs(
        cfg,
        other,
        grains,
        label,
        (&run_set, &d.base.params, &d.base.param_names),
    )?;
    let e = &other.config.experiment;
    let layout = diagnose_dem::layout(other);
    let observed: Vec<[f64; 2]> = diagnose_dem::observed(other)
        .iter()
        .map(|r| [r[0], r[1]])
        .collect();
    let masked = diagnose_dem::masked(other);
    let ok = |i: usize| runs.get(&i).and_then(|r| r.as_ref().ok());
    let base_members: Vec<(Vec<[f64; 2]>, f64)> = base_top
        .iter()
        .filter_map(|&i| ok(i).map(|h| (h.clone(), base_w[i])))
        .collect();
    let base = weighted_mean(&base_members, e.steps).ok_or_else(|| {
        Error::failed(format!(
            "predict {label}: every run of the base model's best particles failed"
        ))
    })?;
    let (energy_base, rmse_sd_base, cells) = misfit(&observed, &base, &masked, noise);
    let (base_lower, base_upper) = (
        weighted_quantiles(&base_members, e.steps, 0.05),
        weighted_quantiles(&base_members, e.steps, 0.95),
    );
    let mut extended = None;
    if model_level {
        extended = extended_dem_prediction(cfg, other, grains, label, d)?;
    } else if !d.added.is_empty() {
        let fe = &d.final_ensemble;
        let mut members = Vec::new();
        for (j, (i, w)) in sources.iter().zip(fe.weights()).enumerate() {
            let Some(h) = ok(*i).filter(|_| ext_top.contains(i) && w > 0.0) else {
                continue;
            };
            let mut rows: Vec<Vec<f64>> = h.iter().map(|r| r.to_vec()).collect();
            apply_measurements(
                &d.added,
                (&fe.param_names, &fe.params[j]),
                &layout,
                &mut rows,
            )
            .map_err(|e| Error::failed(format!("predict {label}: {e}")))?;
            members.push((rows.iter().map(|r| [r[0], r[1]]).collect(), w));
        }
        extended = weighted_mean(&members, e.steps);
    }
    let ext_fit = extended
        .as_ref()
        .map(|x| misfit(&observed, x, &masked, noise));
    Ok(Prediction {
        label: label.to_string(),
        recording: e.recording.clone(),
        confining_stress_pa: e.confining_stress_pa,
        axial_strain_per_step: e.axial_strain_per_step,
        steps: e.steps,
        failed: runs
            .iter()
            .filter_map(|(i, r)| r.as_ref().err().map(|m| (*i, m.clone())))
            .collect(),
        particles_run: run_set,
        cells,
        energy_base,
        energy_extended: ext_fit.map(|f| f.0),
        rmse_sd_base,
        rmse_sd_extended: ext_fit.map(|f| f.1),
        observed,
        base,
        extended,
        base_lower,
        base_upper,
        base_particles: base_members.len(),
    })
}

/// The extended model's prediction when it holds a DEM-level mechanism: its particles of
/// largest weight run through the DEM with their own parameters (cached in
/// `predict_<label>_extended.h5`), then its measurement-level mechanisms, by parameter name.
fn extended_dem_prediction(
    cfg: &Resolved,
    other: &Resolved,
    grains: usize,
    label: &str,
    d: &Diagnosis,
) -> Result<Option<Vec<[f64; 2]>>> {
    let e = &d.final_ensemble;
    let w = e.weights();
    let picked = top(&w, cfg.config.diagnose.prediction_particles);
    let runs = dem_runs(
        cfg,
        other,
        grains,
        &format!("{label}_extended"),
        (&picked, &e.params, &e.param_names),
    )?;
    let layout = diagnose_dem::layout(other);
    let mut members = Vec::new();
    for &i in &picked {
        let Some(Ok(h)) = runs.get(&i) else { continue };
        let mut rows: Vec<Vec<f64>> = h.iter().map(|r| r.to_vec()).collect();
        apply_measurements(&d.added, (&e.param_names, &e.params[i]), &layout, &mut rows)
            .map_err(|err| Error::failed(format!("predict {label}: {err}")))?;
        members.push((rows.iter().map(|r| [r[0], r[1]]).collect(), w[i]));
    }
    Ok(weighted_mean(&members, other.config.experiment.steps))
}

/// The measurement-level mechanisms among `added` applied to `rows`, in catalogue order (as
/// the extended model applies them), at the values of a particle whose parameters, named
/// `names`, are `theta`.
fn apply_measurements(
    added: &[String],
    (names, theta): (&[String], &[f64]),
    layout: &crate::diagnose::layout::TestLayout,
    rows: &mut [Vec<f64>],
) -> std::result::Result<(), crate::diagnose::DiagnoseError> {
    let mut mechs = added
        .iter()
        .map(|n| mechanisms::find(n))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    mechs.retain(|m| m.level() == mechanisms::Level::Measurement);
    mechs.sort_by_key(|m| mechanisms::catalogue_index(m.name()));
    for m in mechs {
        let phi = m
            .full_param_names()
            .iter()
            .map(|p| {
                names
                    .iter()
                    .position(|n| n == p)
                    .map(|j| theta[j])
                    .ok_or_else(|| {
                        crate::diagnose::DiagnoseError::InvalidInput(format!("no parameter {p}"))
                    })
            })
            .collect::<std::result::Result<Vec<f64>, _>>()?;
        m.apply_measurement(&phi, layout, rows)?;
    }
    Ok(())
}
