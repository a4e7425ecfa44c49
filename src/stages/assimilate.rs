//! `demcal assimilate [--from-step t] [--to-step T]`: compaction, then shear and filter step
//! after step for every particle, resuming from whatever the run directory already holds.
//!
//! The loop is the paper's: predict (every particle's DEM one loading step on), weight
//! (against the recording at that step), carry the weights on. Every step ends in its
//! outcomes and weights files; the DEM states stay in memory and reach the disk at the
//! retained steps and the last (`stages::resident`). A run killed anywhere continues from
//! the latest states on disk and ends with the same bytes.

use super::dem_steps;
use super::filter_step;
use super::machine::{Assimilation, LogObserver};
use super::resident::{self, Resident};
use super::sample;
use crate::config::{Executor, Resolved};
use crate::error::{Error, Result};
use crate::filter::PosteriorSummary;
use std::time::Instant;

/// Where a calibration ended, for the closing summary.
pub struct Calibration {
    pub grains: usize,
    pub last_step: usize,
    pub ess: f64,
    pub log_evidence: f64,
    pub failed: usize,
    pub summary: PosteriorSummary,
    pub wall_s: f64,
}

/// Check `--from-step`/`--to-step`; returns the last loading step.
pub fn check_steps(
    cfg: &Resolved,
    from_step: Option<usize>,
    to_step: Option<usize>,
) -> Result<usize> {
    let steps = cfg.program.steps();
    let last = to_step.unwrap_or(steps);
    if last == 0 || last > steps {
        return Err(Error::input(format!(
            "--to-step {last}: expected 1..={steps} (experiment.steps{})",
            if cfg.program.is_joint() {
                " and those of experiment.joint"
            } else {
                ""
            }
        )));
    }
    if let Some(f) = from_step {
        if f == 0 || f > last {
            return Err(Error::input(format!(
                "--from-step {f}: expected 1..={last}"
            )));
        }
    }
    Ok(last)
}

/// Run (or resume) the calibration of every grain count, with the executor of
/// `run.executor` (`local`: this machine; `slurm`: job arrays, see `stages::cluster`).
pub fn run(
    cfg: &Resolved,
    from_step: Option<usize>,
    to_step: Option<usize>,
) -> Result<Vec<Calibration>> {
    if cfg.config.run.executor == Executor::Slurm {
        return super::cluster::run(cfg, from_step, to_step);
    }
    let last = check_steps(cfg, from_step, to_step)?;
    sample::load_or_run(cfg)?;
    let mut out = Vec::new();
    for &grains in &cfg.config.packings.grains {
        out.push(one(cfg, grains, from_step, last)?);
    }
    Ok(out)
}

fn one(
    cfg: &Resolved,
    grains: usize,
    from_step: Option<usize>,
    last: usize,
) -> Result<Calibration> {
    let started = Instant::now();
    let Some(mut pass) = Assimilation::start(cfg, grains, from_step, last)? else {
        return calibration(cfg, grains, last, None, started);
    };
    let mut log = LogObserver::default();
    while !pass.done() {
        pass.step(cfg, &mut log)?;
    }
    calibration(cfg, grains, last, Some(pass.state().clone()), started)
}

/// Where the calibration of `grains` (re)starts: the particles in memory before the first
/// step to run, or none when every step up to `last` is done. Without `--from-step`, the
/// first step whose outcomes or weights are missing decides, and the particles are restored
/// from the latest states on disk before it (the steps between are recomputed: same bytes).
pub(crate) fn start(
    cfg: &Resolved,
    grains: usize,
    ckey: &str,
    from_step: Option<usize>,
    last: usize,
) -> Result<Option<Resident>> {
    if let Some(f) = from_step {
        // Replay from the latest states kept before f: the steps between are recomputed
        // (deterministic, the same bytes), so any step can be the first one asked for.
        let Some(s) = resident::latest_states(cfg, grains, ckey, f - 1) else {
            if !dem_steps::is_done(cfg, grains, ckey, 0) {
                return Err(resident::not_kept(
                    cfg,
                    grains,
                    ckey,
                    f,
                    Error::input("no DEM states are on disk"),
                ));
            }
            eprintln!("N{grains}: --from-step {f}: no DEM states kept before it: recomputing from the compaction");
            return Ok(Some(Resident::before_compaction(
                sample::load(cfg)?.parameters.len(),
            )));
        };
        if s + 1 < f {
            eprintln!(
                "N{grains}: --from-step {f}: replaying from the states of step {s} (steps {}..{} recomputed)",
                s + 1,
                f - 1
            );
        }
        return Resident::restore(cfg, grains, s).map(Some);
    }
    if !dem_steps::is_done(cfg, grains, ckey, 0) {
        return Ok(Some(Resident::before_compaction(
            sample::load(cfg)?.parameters.len(),
        )));
    }
    let todo = (1..=last).find(|&t| {
        !(dem_steps::is_done(cfg, grains, ckey, t) && filter_step::is_done(cfg, grains, ckey, t))
    });
    let Some(t) = todo else {
        return Ok(None);
    };
    match resident::latest_states(cfg, grains, ckey, t - 1) {
        Some(s) => {
            if s + 1 < t {
                eprintln!(
                    "N{grains}: resuming from the states of step {s}, recomputing steps {}..{}",
                    s + 1,
                    t - 1
                );
            }
            Resident::restore(cfg, grains, s).map(Some)
        }
        None => {
            eprintln!(
                "N{grains}: no DEM states on disk before step {t}: recomputing from the compaction"
            );
            Ok(Some(Resident::before_compaction(
                sample::load(cfg)?.parameters.len(),
            )))
        }
    }
}

/// The closing summary of a calibration that reached step `last` (its filter state, when
/// at hand; otherwise read from the files).
pub fn calibration(
    cfg: &Resolved,
    grains: usize,
    last: usize,
    state: Option<crate::filter::FilterState>,
    started: Instant,
) -> Result<Calibration> {
    let ensemble = sample::load(cfg)?;
    let state = match state {
        Some(s) => s,
        None => {
            let ckey = dem_steps::compact_key(cfg, grains)?;
            filter_step::read_state(cfg, grains, &ckey, last, ensemble.parameters.len())?
        }
    };
    let prior = super::setup::prior(cfg)?;
    let summary = crate::filter::summarize(
        &prior,
        &ensemble.parameters,
        &state.log_weights,
        &Default::default(),
    )
    .map_err(|e| Error::failed(e.to_string()))?;
    Ok(Calibration {
        grains,
        last_step: last,
        ess: state.ess(),
        log_evidence: state.log_evidence,
        failed: state.n_failed(),
        summary,
        wall_s: started.elapsed().as_secs_f64(),
    })
}
