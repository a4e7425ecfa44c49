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
    let steps = cfg.config.experiment.steps;
    let last = to_step.unwrap_or(steps);
    if last == 0 || last > steps {
        return Err(Error::input(format!(
            "--to-step {last}: expected 1..={steps} (experiment.steps)"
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
    let ckey = dem_steps::compact_key(cfg, grains)?;
    let mut ensemble = match start(cfg, grains, &ckey, from_step, last)? {
        Some(r) => r,
        None => return calibration(cfg, grains, last, None, started),
    };
    let mut done = None;
    let mut collapse_told = false;
    while ensemble.next() <= last {
        let t = ensemble.next();
        let t0 = Instant::now();
        // States on disk only where a resume or `--from-step` may need them.
        let with_states = resident::retained(cfg, t) || t == last;
        let s = ensemble.advance(cfg, grains, with_states)?;
        if with_states {
            resident::prune_below(cfg, grains, t);
        }
        if t == 0 {
            let failed = s.outcomes.iter().filter(|o| o.record().is_none()).count();
            eprintln!(
                "N{grains} compaction: {} particles, {failed} failed, {:.1} s",
                s.outcomes.len(),
                s.wall_s
            );
            report_failures(&s.outcomes, 0);
            continue;
        }
        report_failures(&s.outcomes, t);
        let f = filter_step::run(cfg, grains, t)?;
        ensemble.prune(&f.pruned);
        eprintln!(
            "N{grains}{} step {t:>3}/{last}: ESS {:.1}{}, ln evidence {:.2}, failed or pruned {}{}, {:.1} s",
            match cfg.iteration_number() {
                1 => String::new(),
                k => format!(" iteration {k}"),
            },
            f.report.ess,
            if f.report.masked { " (masked)" } else { "" },
            f.report.log_evidence,
            f.report.n_failed,
            match f.pruned.len() {
                0 => String::new(),
                p => format!(" ({p} pruned now)"),
            },
            t0.elapsed().as_secs_f64()
        );
        if f.report.ess_collapsed && !collapse_told {
            collapse_told = true;
            eprintln!("N{grains} step {t}: the effective sample size collapsed to one particle; later weights rest on it alone");
        }
        done = Some(f);
    }
    calibration(cfg, grains, last, done.map(|f| f.state), started)
}

/// Where the calibration of `grains` (re)starts: the particles in memory before the first
/// step to run, or none when every step up to `last` is done. Without `--from-step`, the
/// first step whose outcomes or weights are missing decides, and the particles are restored
/// from the latest states on disk before it (the steps between are recomputed: same bytes).
fn start(
    cfg: &Resolved,
    grains: usize,
    ckey: &str,
    from_step: Option<usize>,
    last: usize,
) -> Result<Option<Resident>> {
    if let Some(f) = from_step {
        dem_steps::open_states(cfg, grains, ckey, f - 1)
            .map_err(|e| resident::not_kept(cfg, grains, ckey, f, e))?;
        return Resident::restore(cfg, grains, f - 1).map(Some);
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

/// Print the particles that failed at `step`.
pub(crate) fn report_failures(outcomes: &[super::records::Outcome], step: usize) {
    for (i, o) in outcomes.iter().enumerate() {
        if let super::records::Outcome::Failed {
            reason,
            loading_step,
        } = o
        {
            if *loading_step == step {
                eprintln!("  particle {i} failed at loading step {step}: {reason}");
            }
        }
    }
}
