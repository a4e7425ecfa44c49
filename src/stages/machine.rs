//! The assimilation machine: one pass of a calibration as an explicit state (the ensemble,
//! every particle's simulation between loading steps, the filter state) that [`step`]
//! advances by one loading step: the DEM of every particle, its files, the weights and the
//! pruning. What it does is told to an [`Observer`] (progress, logs). Local `assimilate`, every
//! pass of an iterative calibration and the refinement pass of `diagnose` run through it; the
//! per-step commands and the Slurm executor share its filter update
//! (`filter_step::weigh`).
//!
//! The state is rebuilt from the files at [`Assimilation::start`], so a pass killed anywhere
//! resumes with the same bytes.
//!
//! [`step`]: Assimilation::step

use super::records::Outcome;
use super::resident::{self, Resident};
use super::{dem_steps, filter_step, sample};
use crate::config::Resolved;
use crate::error::Result;
use crate::filter::{FilterState, StepReport};
use std::time::Instant;

/// What the machine tells its observer.
pub enum Event<'a> {
    /// Loading step 0 is done: every particle compacted (or failed).
    Compacted {
        outcomes: &'a [Outcome],
        wall_s: f64,
    },
    /// Loading step `step` is sheared and weighted; `pruned` particles stop after it.
    Weighted {
        step: usize,
        outcomes: &'a [Outcome],
        report: &'a StepReport,
        pruned: usize,
        wall_s: f64,
    },
}

/// Receives the machine's events (a progress log, a test's probe, ...).
pub trait Observer {
    fn notify(&mut self, cfg: &Resolved, grains: usize, last: usize, event: Event);
}

/// One pass between two loading steps.
pub struct Assimilation {
    grains: usize,
    last: usize,
    ensemble: sample::Ensemble,
    resident: Resident,
    /// The weights after the step before `resident.next()`.
    state: FilterState,
}

impl Assimilation {
    /// The pass of `cfg` for `grains` grains up to `last`, restored from its files (from
    /// step `from_step` when given); `None` when every step up to `last` is done.
    pub fn start(
        cfg: &Resolved,
        grains: usize,
        from_step: Option<usize>,
        last: usize,
    ) -> Result<Option<Assimilation>> {
        let ckey = dem_steps::compact_key(cfg, grains)?;
        let Some(resident) = super::assimilate::start(cfg, grains, &ckey, from_step, last)? else {
            return Ok(None);
        };
        let ensemble = sample::load(cfg)?;
        let n = ensemble.parameters.len();
        let before = resident.next().saturating_sub(1);
        let state = filter_step::read_state(cfg, grains, &ckey, before, n)?;
        Ok(Some(Assimilation {
            grains,
            last,
            ensemble,
            resident,
            state,
        }))
    }

    /// The loading step to run next.
    pub fn next(&self) -> usize {
        self.resident.next()
    }

    /// True once step `last` is done.
    pub fn done(&self) -> bool {
        self.resident.next() > self.last
    }

    /// The weights after the last step done.
    pub fn state(&self) -> &FilterState {
        &self.state
    }

    /// Run the next loading step: every particle's DEM, its outcomes (and states where kept),
    /// then the weights and the pruning of that step.
    pub fn step(&mut self, cfg: &Resolved, observer: &mut dyn Observer) -> Result<()> {
        let (g, t) = (self.grains, self.resident.next());
        let t0 = Instant::now();
        // States on disk only where a resume or `--from-step` may need them.
        let with_states = resident::retained(cfg, t) || t == self.last;
        let s = self.resident.advance(cfg, g, &self.ensemble, with_states)?;
        if with_states {
            resident::prune_below(cfg, g, t);
        }
        if t == 0 {
            observer.notify(
                cfg,
                g,
                self.last,
                Event::Compacted {
                    outcomes: &s.outcomes,
                    wall_s: s.wall_s,
                },
            );
            return Ok(());
        }
        let state = std::mem::replace(&mut self.state, FilterState::new(0));
        let f = filter_step::weigh(cfg, g, t, &self.ensemble, state, &s.outcomes)?;
        self.resident.prune(&f.pruned);
        self.state = f.state;
        observer.notify(
            cfg,
            g,
            self.last,
            Event::Weighted {
                step: t,
                outcomes: &s.outcomes,
                report: &f.report,
                pruned: f.pruned.len(),
                wall_s: t0.elapsed().as_secs_f64(),
            },
        );
        Ok(())
    }
}

/// The log lines of a pass on standard error: one per loading step, the failures, the
/// collapse of the effective sample size once.
#[derive(Default)]
pub struct LogObserver {
    collapse_told: bool,
}

/// Print the particles that failed at `step`.
pub(crate) fn report_failures(outcomes: &[Outcome], step: usize) {
    for (i, o) in outcomes.iter().enumerate() {
        if let Outcome::Failed {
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

impl Observer for LogObserver {
    fn notify(&mut self, cfg: &Resolved, grains: usize, last: usize, event: Event) {
        let pass = match cfg.iteration_number() {
            1 => String::new(),
            k => format!(" iteration {k}"),
        };
        match event {
            Event::Compacted { outcomes, wall_s } => {
                let failed = outcomes.iter().filter(|o| o.record().is_none()).count();
                eprintln!(
                    "N{grains}{pass} compaction: {} particles, {failed} failed, {wall_s:.1} s",
                    outcomes.len()
                );
                report_failures(outcomes, 0);
            }
            Event::Weighted {
                step,
                outcomes,
                report,
                pruned,
                wall_s,
            } => {
                report_failures(outcomes, step);
                eprintln!(
                    "N{grains}{pass} step {step:>3}/{last}: ESS {:.1}{}, ln evidence {:.2}, failed or pruned {}{}, {wall_s:.1} s",
                    report.ess,
                    if report.masked { " (masked)" } else { "" },
                    report.log_evidence,
                    report.n_failed,
                    match pruned {
                        0 => String::new(),
                        p => format!(" ({p} pruned now)"),
                    },
                );
                if report.ess_collapsed && !self.collapse_told {
                    self.collapse_told = true;
                    eprintln!("N{grains}{pass} step {step}: the effective sample size collapsed to one particle; later weights rest on it alone");
                }
            }
        }
    }
}
