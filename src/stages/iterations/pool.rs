//! The finished passes of a calibration read back from their stage files, pooled into one
//! posterior (`filter::iterate`) and written to `<run>/calibration/N<g>/posterior.h5`.

use super::manifest::Manifest;
use crate::config::{Resolved, Weighting};
use crate::error::{Error, Result};
use crate::filter::{
    iterate::tempered, pooled_posterior, Pass, PooledPosterior, PooledSample, Proposal,
};
use crate::stages::records::Outcome;
use crate::stages::{dem_steps, filter_step, layout, sample, setup};
use crate::store::Writer;
use std::path::{Path, PathBuf};

pub const STAGE: &str = "posterior";

/// A particle's end: finished every step, failed, or pruned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    Ok,
    Failed { at_step: usize },
    Pruned { after_step: usize },
}

impl Status {
    pub fn code(&self) -> i64 {
        match self {
            Status::Ok => 0,
            Status::Failed { .. } => 1,
            Status::Pruned { .. } => 2,
        }
    }
}

/// One finished pass as its files hold it.
#[derive(Clone, Debug)]
pub struct PassRecord {
    pub iteration: usize,
    /// The key of its last filter file: what the pass's result is made from.
    pub key: String,
    pub unit: Vec<Vec<f64>>,
    pub parameters: Vec<Vec<f64>>,
    pub status: Vec<Status>,
    /// ln likelihood at the stated noise over every unmasked step (`-inf`: failed, pruned).
    pub ln_likelihood: Vec<f64>,
    /// Per loading step (index t-1), each particle's cumulative ln likelihood.
    pub cumulative: Vec<Vec<f64>>,
    /// Per loading step (index t-1), the unmasked steps up to it.
    pub unmasked_through: Vec<usize>,
    /// Each particle's [stress ratio, volumetric strain] per loading step it ran.
    pub histories: Vec<Vec<[f64; 2]>>,
    /// DEM steps each particle ran (compaction and shear).
    pub dem_steps: Vec<u64>,
    /// Wall seconds of the pass from its timing sidecars (not part of any byte-identical file).
    pub wall_s: f64,
}

impl PassRecord {
    pub fn particles(&self) -> usize {
        self.unit.len()
    }
}

fn sidecar_wall(path: &Path) -> f64 {
    std::fs::read_to_string(layout::timing_file(path))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["wall_s"].as_f64())
        .unwrap_or(0.0)
}

/// Read the pass of `cfg` (its own configuration: `manifest::pass_config`) up to `last`.
/// The likelihoods are computed here from the outcomes, the recording and the stated noise
/// of `cfg`, exactly as the filter sums them, so a pass can also be read against another
/// recording (a twin diagnosed on stored trajectories).
pub fn read_pass(cfg: &Resolved, grains: usize, last: usize) -> Result<PassRecord> {
    let e = sample::load(cfg)?;
    let n = e.parameters.len();
    let ckey = dem_steps::compact_key(cfg, grains)?;
    let observed = setup::observed(cfg);
    let noise = setup::noise_model(cfg)?;
    let masked = &cfg.program.masked_steps;
    let mut status = vec![Status::Ok; n];
    let mut histories = vec![Vec::with_capacity(last); n];
    let mut dem = vec![0u64; n];
    let mut cumulative = Vec::with_capacity(last);
    let mut running = vec![0.0f64; n];
    let mut wall = sidecar_wall(&layout::outcomes_file(cfg, grains, 0));
    let stop = |i: usize, o: &Outcome, status: &mut Vec<Status>| {
        if status[i] != Status::Ok {
            return;
        }
        match o {
            Outcome::Failed { loading_step, .. } => {
                status[i] = Status::Failed {
                    at_step: *loading_step,
                }
            }
            Outcome::Pruned { after_step, .. } => {
                status[i] = Status::Pruned {
                    after_step: *after_step,
                }
            }
            Outcome::Ok(_) => {}
        }
    };
    for (i, o) in dem_steps::read_outcomes(cfg, grains, &ckey, 0)?
        .iter()
        .enumerate()
    {
        if let Outcome::Ok(r) = o {
            dem[i] = r.total_dem_steps;
        }
        stop(i, o, &mut status);
    }
    for t in 1..=last {
        let outcomes = dem_steps::read_outcomes(cfg, grains, &ckey, t)?;
        if outcomes.len() != n {
            return Err(Error::input(format!(
                "iteration {} step {t}: {} particles, the ensemble has {n}",
                cfg.iteration_number(),
                outcomes.len()
            )));
        }
        let factor = if masked.contains(&t) {
            None
        } else {
            let cov = setup::covariance_at(cfg, &noise, &observed, t - 1)
                .map_err(|e| Error::failed(format!("loading step {t}: {e}")))?;
            Some(
                cov.factor()
                    .map_err(|e| Error::failed(format!("loading step {t}: {e}")))?,
            )
        };
        for (i, o) in outcomes.iter().enumerate() {
            stop(i, o, &mut status);
            match (o, status[i]) {
                (Outcome::Ok(r), Status::Ok) => {
                    histories[i].push([r.stress_ratio, r.volumetric_strain]);
                    dem[i] = r.total_dem_steps;
                    if let Some(f) = &factor {
                        let pred = filter_step::prediction(cfg, o).unwrap_or_default();
                        let res: Vec<f64> = observed[t - 1]
                            .iter()
                            .zip(&pred)
                            .map(|(y, x)| y - x)
                            .collect();
                        running[i] += f.ln_gaussian_scaled(f.mahalanobis_sq(&res), 1.0);
                    }
                }
                _ => running[i] = f64::NEG_INFINITY,
            }
        }
        cumulative.push(running.clone());
        wall += sidecar_wall(&layout::outcomes_file(cfg, grains, t));
        wall += sidecar_wall(&layout::filter_file(cfg, grains, t));
    }
    let final_ln_l = running
        .iter()
        .zip(&status)
        .map(|(l, s)| {
            if *s == Status::Ok {
                *l
            } else {
                f64::NEG_INFINITY
            }
        })
        .collect();
    let key = layout::hash(&[
        "pass",
        &dem_steps::step_key(cfg, &ckey, last),
        &layout::noise_inputs(
            cfg,
            serde_json::to_string(&(&cfg.config.filter.observables, &cfg.config.filter.noise))
                .unwrap_or_default(),
        ),
        &serde_json::to_string(masked).unwrap_or_default(),
        &cfg.recording.sha256,
    ]);
    Ok(PassRecord {
        iteration: cfg.iteration_number(),
        key,
        unit: e.unit,
        parameters: e.parameters,
        status,
        ln_likelihood: final_ln_l,
        cumulative,
        unmasked_through: (1..=last)
            .scan(0, |n, t| {
                *n += usize::from(!masked.contains(&t));
                Some(*n)
            })
            .collect(),
        histories,
        dem_steps: dem,
        wall_s: wall,
    })
}

/// The passes as the filter's pooling sees them, and every particle as a pooled sample.
/// The proposals learn from the particles that finished: a pruned particle's likelihood
/// beyond its step is unknown, and the rule found it hopeless (included with a gap
/// extrapolated from the steps it ran, the pruned ones held the proposals wide: with 15 of
/// them in a pass of 48 the tempering exponent stayed near 0.005 for three passes).
pub fn pooled_inputs(
    records: &[PassRecord],
    manifests: &[Manifest],
) -> Result<(Vec<Pass>, Vec<PooledSample>)> {
    let mut passes = Vec::new();
    let mut samples = Vec::new();
    for (k, r) in records.iter().enumerate() {
        let proposal = if k == 0 {
            Proposal::Prior
        } else {
            manifests
                .iter()
                .find(|m| m.iteration == r.iteration)
                .map(|m| m.proposal.clone())
                .ok_or_else(|| {
                    Error::failed(format!(
                        "internal: no manifest for iteration {}",
                        r.iteration
                    ))
                })?
        };
        passes.push(Pass {
            proposal,
            particles: r.particles(),
        });
        for i in 0..r.particles() {
            samples.push(PooledSample {
                pass: k,
                unit: r.unit[i].clone(),
                ln_likelihood: r.ln_likelihood[i],
            });
        }
    }
    Ok((passes, samples))
}

/// The final weights of a calibration: pooled at the stated noise (`posterior`), or
/// GrainLearning's last pass tempered to `filter.ess_target` (default 0.3) without the
/// proposal correction (`tempered`, for comparison).
pub fn final_weights(
    cfg: &Resolved,
    records: &[PassRecord],
    manifests: &[Manifest],
) -> Result<(PooledPosterior, f64)> {
    let (passes, samples) = pooled_inputs(records, manifests)?;
    let fail = |e: crate::filter::FilterError| Error::failed(e.to_string());
    let post = pooled_posterior(&passes, &samples).map_err(fail)?;
    if cfg.config.filter.weighting == Weighting::Posterior {
        return Ok((post, 1.0));
    }
    let last = passes.len() - 1;
    let ln_l: Vec<f64> = samples
        .iter()
        .map(|s| {
            if s.pass == last {
                s.ln_likelihood
            } else {
                f64::NEG_INFINITY
            }
        })
        .collect();
    let target = cfg.config.filter.ess_target.unwrap_or(0.3) * passes[last].particles as f64;
    let (beta, lw) = tempered(&ln_l, &vec![0.0; ln_l.len()], target).map_err(fail)?;
    Ok((
        PooledPosterior {
            ess: crate::filter::iterate::ess(&lw),
            log_weights: lw,
            ..post
        },
        beta,
    ))
}

/// Root-mean-square misfit of a history over the unmasked steps of the recording, per
/// observable [stress ratio, volumetric strain] (strain as a fraction); `None` when it did
/// not reach the last step.
pub fn rmse(cfg: &Resolved, history: &[[f64; 2]], last: usize) -> Option<[f64; 2]> {
    rmse_over(cfg, history, last, 1..last + 1)
}

/// [`rmse`] over the loading steps `steps` (1-based) only, e.g. one test's of a joint
/// calibration.
pub fn rmse_over(
    cfg: &Resolved,
    history: &[[f64; 2]],
    last: usize,
    steps: std::ops::Range<usize>,
) -> Option<[f64; 2]> {
    if history.len() < last {
        return None;
    }
    let r = &cfg.recording;
    let mut sum = [0.0; 2];
    let mut n = 0usize;
    for (t, h) in history.iter().take(last).enumerate() {
        if cfg.program.is_masked(t + 1) || !steps.contains(&(t + 1)) {
            continue;
        }
        sum[0] += (h[0] - r.stress_ratio[t]).powi(2);
        sum[1] += (h[1] - r.volumetric_strain[t]).powi(2);
        n += 1;
    }
    (n > 0).then(|| [(sum[0] / n as f64).sqrt(), (sum[1] / n as f64).sqrt()])
}

/// `<run>/calibration/N<g>/posterior.h5`.
pub fn posterior_path(root: &Path, grains: usize) -> PathBuf {
    root.join("calibration")
        .join(format!("N{grains}"))
        .join("posterior.h5")
}

/// Write the pooled posterior of `records` (every particle of every pass, its status,
/// likelihood, mixture density and final weight, and one row per pass).
pub fn write_posterior(
    cfg: &Resolved,
    grains: usize,
    last: usize,
    records: &[PassRecord],
    manifests: &[Manifest],
) -> Result<(PathBuf, PooledPosterior, f64)> {
    let (post, beta) = final_weights(cfg, records, manifests)?;
    let keys: Vec<&str> = records.iter().map(|r| r.key.as_str()).collect();
    let mut parts = vec![STAGE];
    parts.extend(keys.iter());
    let weighting = format!("{:?}", cfg.config.filter.weighting);
    parts.push(&weighting);
    let key = layout::hash(&parts);
    let path = posterior_path(&cfg.root_dir, grains);
    let w = Writer::create(&path, &crate::stages::header(cfg, STAGE, &key)?)?;
    let root = w.root();
    let n: usize = records.iter().map(|r| r.particles()).sum();
    let names = setup::param_name_strings(cfg);
    let d = names.len();
    root.u64_attr("grains", grains as u64)?;
    root.u64_attr("iterations", records.len() as u64)?;
    root.u64_attr("particles", n as u64)?;
    root.u64_attr("loading_steps", last as u64)?;
    root.str_attr("weighting", &weighting.to_lowercase())?;
    root.f64_attr("tempering_exponent", beta)?;
    root.f64_attr("ess", post.ess)?;
    root.f64_attr("log_evidence", post.log_evidence)?;
    root.str_list("parameter_names", &names, "parameter order of the columns")?;
    let col = |f: &dyn Fn(&PassRecord, usize) -> f64| -> Vec<f64> {
        records
            .iter()
            .flat_map(|r| (0..r.particles()).map(move |i| (r, i)))
            .map(|(r, i)| f(r, i))
            .collect()
    };
    let icol = |f: &dyn Fn(&PassRecord, usize) -> i64| -> Vec<i64> {
        records
            .iter()
            .flat_map(|r| (0..r.particles()).map(move |i| (r, i)))
            .map(|(r, i)| f(r, i))
            .collect()
    };
    root.i64_array(
        "iteration",
        &[n],
        &icol(&|r, _| r.iteration as i64),
        "1",
        "the pass each particle belongs to (1: from the prior)",
    )?;
    root.i64_array(
        "particle",
        &[n],
        &icol(&|_, i| i as i64),
        "1",
        "its index in the ensemble of its pass",
    )?;
    let flat = |f: &dyn Fn(&PassRecord, usize) -> &Vec<f64>| -> Vec<f64> {
        records
            .iter()
            .flat_map(|r| (0..r.particles()).map(move |i| (r, i)))
            .flat_map(|(r, i)| f(r, i).clone())
            .collect()
    };
    root.f64_array(
        "parameters",
        &[n, d],
        &flat(&|r, i| &r.parameters[i]),
        "see the ensembles' parameter_units",
        "one row per particle",
    )?;
    root.f64_array(
        "unit_samples",
        &[n, d],
        &flat(&|r, i| &r.unit[i]),
        "1",
        "the particles in the prior's unit cube",
    )?;
    root.i64_array(
        "status",
        &[n],
        &icol(&|r, i| r.status[i].code()),
        "1",
        "0: finished every step, 1: failed, 2: pruned",
    )?;
    root.f64_array(
        "ln_likelihood",
        &[n],
        &col(&|r, i| r.ln_likelihood[i]),
        "1",
        "ln likelihood at the stated noise over every unmasked step (-inf: failed or pruned)",
    )?;
    root.f64_array(
        "ln_mixture_density",
        &[n],
        &post.ln_mixture,
        "1",
        "ln sum_k (N_k/N) q_k(u): the density of the pooled draws in the unit cube",
    )?;
    root.f64_array(
        "log_weight",
        &[n],
        &post.log_weights,
        "1",
        "normalised final log weights (-inf: none)",
    )?;
    let rm = |k: usize| col(&|r, i| rmse(cfg, &r.histories[i], last).map_or(f64::NAN, |x| x[k]));
    root.f64_array(
        "rmse_stress_ratio",
        &[n],
        &rm(0),
        "1",
        "RMSE against the recording over the unmasked steps (NaN: did not finish)",
    )?;
    root.f64_array(
        "rmse_volumetric_strain",
        &[n],
        &rm(1),
        "1",
        "RMSE against the recording over the unmasked steps, as a fraction (NaN: did not finish)",
    )?;
    root.i64_array(
        "dem_steps",
        &[n],
        &icol(&|r, i| r.dem_steps[i] as i64),
        "1",
        "DEM steps the particle ran",
    )?;
    let k = records.len();
    root.i64_array(
        "iteration_particles",
        &[k],
        &records
            .iter()
            .map(|r| r.particles() as i64)
            .collect::<Vec<_>>(),
        "1",
        "particles of each pass",
    )?;
    let betas: Vec<f64> = std::iter::once(f64::NAN)
        .chain(
            manifests
                .iter()
                .filter(|m| m.iteration >= 2)
                .map(|m| m.beta),
        )
        .take(k)
        .collect();
    root.f64_array(
        "iteration_proposal_beta",
        &[k],
        &betas,
        "1",
        "tempering exponent of the weights each pass's proposal was fitted to (NaN: pass 1, the prior)",
    )?;
    // Recomputed on every resume from the passes' files: kept when nothing changed.
    Ok((w.commit_unless_unchanged()?, post, beta))
}
