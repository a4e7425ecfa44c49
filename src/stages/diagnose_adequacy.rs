//! Adequacy before attribution (`docs/diagnose.md`): a misfit is not missing physics until
//! the base calibration has converged. When the gate flags the fit, one more pass of the
//! calibration runs from the proposal fitted to every pass so far (the next iteration, run
//! now: its files are reused if `filter.iterations` is raised later). If the base model
//! alone then removes a good part of the flagged misfit, the verdict is `not_converged`:
//! the sampler, not the physics, is at fault.

use super::iterations::{self, manifest, pool};
use crate::config::Resolved;
use crate::diagnose::ensemble::Ensemble;
use crate::diagnose::noise::FrozenNoise;
use crate::diagnose::procedure::{Diagnosis, Verdict};
use crate::error::Result;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The refinement pass and what it found.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Refinement {
    /// The pass it ran as (the calibration's next iteration).
    pub iteration: usize,
    pub particles: usize,
    pub finished: usize,
    /// Residual energy, under the measurement noise, of the flagged blocks: the base's best
    /// particle and the refinement's best.
    pub base_energy: f64,
    pub refined_energy: f64,
    /// RMSE over the unmasked steps [stress ratio, eps_v as a fraction].
    pub base_rmse: [f64; 2],
    pub refined_rmse: [f64; 2],
    /// Residual energy over every unmasked step: the base's best and the refinement's best.
    pub base_total_energy: f64,
    pub refined_total_energy: f64,
    /// The refinement's best particle (least residual energy over the whole record).
    pub refined_parameters: BTreeMap<String, f64>,
}

/// Whether the base calibration has converged enough for a missing-physics verdict.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Adequacy {
    /// Passes of the calibration and the pooled posterior's ESS at the stated noise.
    pub passes: usize,
    pub pooled_ess: f64,
    /// How far the calibration's last pass moved its posterior, and whether its stop rule
    /// (`filter.stop_ess`, `filter.stop_shift`) was met (None: no stop rule).
    #[serde(default)]
    pub last_shift: Option<f64>,
    #[serde(default)]
    pub stop_rule_met: Option<bool>,
    /// Drop of the flagged residual energy from which the base counts as not converged.
    pub improvement_threshold: f64,
    pub refinement: Option<Refinement>,
    pub converged: bool,
    pub reason: String,
}

/// Residual energy of `history` (rows x [ratio, eps_v]) over every unmasked step, under the
/// measurement noise: a refined particle must fit the whole record better, not trade the
/// flagged blocks against the rest.
fn total_energy(
    observed: &[Vec<f64>],
    masked: &[bool],
    noise: &FrozenNoise,
    history: &[Vec<f64>],
) -> f64 {
    let sd = [noise.ratio_sd, noise.eps_v_sd];
    let mut e = 0.0;
    for (t, h) in history.iter().enumerate().take(observed.len()) {
        if masked.get(t).copied().unwrap_or(false) {
            continue;
        }
        for k in 0..2 {
            e += ((observed[t][k] - h[k]) / sd[k]).powi(2);
        }
    }
    e
}

/// Residual energy of `history` (rows x [ratio, eps_v]) over the flagged blocks of the
/// diagnosis's first mismatch map, under the measurement noise.
fn flagged_energy(
    d: &Diagnosis,
    observed: &[Vec<f64>],
    masked: &[bool],
    noise: &FrozenNoise,
    history: &[Vec<f64>],
) -> f64 {
    let Some(map) = d.rounds.first().and_then(|r| r.map.as_ref()) else {
        return f64::NAN;
    };
    let sd = [noise.ratio_sd, noise.eps_v_sd];
    let mut e = 0.0;
    for b in map.flagged() {
        for t in b.start..b.end.min(history.len()) {
            if masked.get(t).copied().unwrap_or(false) {
                continue;
            }
            let k = b.observable;
            e += ((observed[t][k] - history[t][k]) / sd[k]).powi(2);
        }
    }
    e
}

/// Check the base calibration behind `d` (whose pooled ensemble is `base`, made of the passes
/// `(records, manifests)`); runs the refinement pass when the gate flagged the fit.
pub fn check(
    cfg: &Resolved,
    grains: usize,
    d: &Diagnosis,
    base: &Ensemble,
    noise: &FrozenNoise,
    (records, manifests): (Vec<iterations::PassRecord>, Vec<manifest::Manifest>),
) -> Result<Adequacy> {
    let last = cfg.program.steps();
    let threshold = cfg.config.diagnose.refine_improvement;
    let (pooled_ess, last_shift) = if records.is_empty() {
        (base.ess(), None)
    } else {
        let (post, _) = pool::final_weights(cfg, &records, &manifests)?;
        let shift = iterations::shift_of(cfg, &records, &manifests, &post);
        (post.ess, shift)
    };
    let mut a = Adequacy {
        passes: records.len().max(1),
        pooled_ess,
        last_shift,
        stop_rule_met: iterations::stop_rule_met(cfg, pooled_ess, last_shift),
        improvement_threshold: threshold,
        refinement: None,
        converged: true,
        reason: String::new(),
    };
    if d.verdict == Verdict::NoDiscrepancy {
        a.reason = "the gate flags nothing: no refinement needed".into();
        return Ok(a);
    }
    let observed = super::diagnose_dem::observed(cfg);
    let masked = super::diagnose_dem::masked(cfg);
    let best = base.best_index();
    let Some(base_h) = base.histories[best].as_ref() else {
        a.reason = "the base's best particle has no history".into();
        return Ok(a);
    };
    let base_energy = flagged_energy(d, &observed, &masked, noise, base_h);
    let (records, manifests) = if records.is_empty() {
        // A calibration made before the iterative stages: pass 1 only.
        (
            vec![pool::read_pass(cfg, grains, last)?],
            vec![iterations::first_manifest(cfg, grains, last)],
        )
    } else {
        (records, manifests)
    };
    let k = records.len() + 1;
    // The refinement: the calibration's next pass, from the proposal fitted to all of it. Its
    // particle count and pass number go in as overrides, so that Slurm jobs, which load the
    // configuration afresh, run the same pass (neither enters a stage key).
    let c = cfg.derived(
        &[
            format!(
                "filter.particles_per_iteration={}",
                cfg.config.diagnose.refine_particles
            ),
            format!("filter.iterations={}", k.max(cfg.config.filter.iterations)),
        ],
        &cfg.root_dir,
    )?;
    let m = iterations::next_manifest(&c, grains, k, last, &records, &manifests)?;
    let sha = manifest::write(&cfg.root_dir, &m)?;
    let ck = c.for_iteration(k, grains, &sha);
    eprintln!(
        "N{grains} diagnose: the gate flags the fit; refining the base model with one more pass ({} particles, iteration {k}) before naming any physics",
        m.particles
    );
    iterations::run_pass(&ck, None, last)?;
    let r = pool::read_pass(&ck, grains, last)?;
    let hist = |h: &Vec<[f64; 2]>| -> Vec<Vec<f64>> { h.iter().map(|x| x.to_vec()).collect() };
    // The refinement's best is the particle fitting the whole record best.
    let mut refined: Option<(usize, f64)> = None;
    for i in 0..r.particles() {
        if r.status[i] != pool::Status::Ok {
            continue;
        }
        let e = total_energy(&observed, &masked, noise, &hist(&r.histories[i]));
        if e.is_finite() && refined.is_none_or(|(_, b)| e < b) {
            refined = Some((i, e));
        }
    }
    let finished = r.status.iter().filter(|s| **s == pool::Status::Ok).count();
    let base_rmse = rmse_of(cfg, base_h, last);
    let Some((i, refined_total_energy)) = refined else {
        a.reason = format!("the refinement pass (iteration {k}) finished no particle");
        return Ok(a);
    };
    let h: Vec<Vec<f64>> = hist(&r.histories[i]);
    let refined_energy = flagged_energy(d, &observed, &masked, noise, &h);
    let base_total_energy = total_energy(&observed, &masked, noise, base_h);
    a.refinement = Some(Refinement {
        iteration: k,
        particles: r.particles(),
        finished,
        base_energy,
        refined_energy,
        base_rmse,
        refined_rmse: rmse_of(cfg, &h, last),
        base_total_energy,
        refined_total_energy,
        refined_parameters: super::setup::param_name_strings(cfg)
            .into_iter()
            .zip(r.parameters[i].iter().copied())
            .collect(),
    });
    // Not converged when the base model alone removes a good part of the flagged misfit
    // while fitting the whole record at least as well, or when the calibration's own stop
    // rule was not met and one more pass still fits the whole record better.
    let drop = 1.0 - refined_energy / base_energy;
    let whole_better = refined_total_energy <= base_total_energy;
    let unsettled = a.stop_rule_met == Some(false);
    a.converged = !(whole_better && (drop >= threshold || unsettled));
    a.reason = format!(
        "one more pass of {} particles (iteration {k}): its best fit of the whole record has residual energy {refined_total_energy:.0} (base {base_total_energy:.0}), and {} the flagged blocks' from {base_energy:.0} to {refined_energy:.0} ({:+.0} %); the threshold is -{:.0} % with the whole record no worse{}",
        r.particles(),
        if refined_energy < base_energy { "lowers" } else { "does not lower" },
        -100.0 * drop,
        100.0 * threshold,
        if unsettled {
            format!(
                "; the calibration's stop rule was not met (ESS {pooled_ess:.1}, last shift {}), so any improvement of the whole record counts",
                last_shift.map_or("-".into(), |s| format!("{s:.2}"))
            )
        } else {
            String::new()
        }
    );
    Ok(a)
}

fn rmse_of(cfg: &Resolved, h: &[Vec<f64>], last: usize) -> [f64; 2] {
    let pairs: Vec<[f64; 2]> = h.iter().map(|x| [x[0], x[1]]).collect();
    pool::rmse(cfg, &pairs, last).unwrap_or([f64::NAN; 2])
}

/// The text of a `not_converged` verdict.
pub fn summary(a: &Adequacy, cfg: &Resolved) -> String {
    let r = a.refinement.as_ref();
    format!(
        "Not converged: the base calibration can still fit better, so the misfit is not yet evidence of missing physics. {}. {}Run more iterations (e.g. `demcal assimilate --set filter.iterations={}`) and diagnose again.",
        a.reason,
        r.map(|r| format!(
            "The refined particle fits with RMSE {:.3} in stress ratio and {:.3} % in eps_v (base {:.3} and {:.3} %). ",
            r.refined_rmse[0],
            100.0 * r.refined_rmse[1],
            r.base_rmse[0],
            100.0 * r.base_rmse[1]
        ))
        .unwrap_or_default(),
        cfg.config.filter.iterations.max(a.passes) + 3
    )
}
