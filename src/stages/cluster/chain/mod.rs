//! One grain count's chain of loading steps under Slurm: at every look at the queue, find
//! the steps the files show done, update the ledger from what Slurm says of each job, and
//! submit what is missing (a few steps ahead, each step's array after the merge job of the
//! step before, each merge job after its step's arrays).
//!
//! Failures: a task that failed, was cancelled or was lost is resubmitted (as a one-task
//! array with the same index) until `max_retries` is spent; then its particles are recorded
//! as failed with Slurm's reason and the run goes on. A job left pending with
//! `DependencyNeverSatisfied`, or waiting on a task that failed, is cancelled, and so is
//! everything queued after it in the chain; they are submitted again once what they wait for
//! is back in the queue. Only the files decide that a step is done.

mod reconcile;
mod submit;

pub use submit::adopt_in_flight;

use super::ledger::{Ledger, State, StepJobs};
use super::scripts::Launch;
use crate::config::{Resolved, SlurmOptions};
use crate::error::{Error, Result};
use crate::slurm::{self, Queue};
use crate::stages::{dem_steps, filter_step, parts};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

/// What every chain of one driver shares.
pub struct Ctx<'a> {
    pub cfg: &'a Resolved,
    pub launch: Launch,
    pub opts: &'a SlurmOptions,
    pub ledger_path: PathBuf,
    pub tag: String,
}

/// The jobs of one grain count.
pub struct Chain {
    pub grains: usize,
    ckey: String,
    n: usize,
    /// The first loading step not done.
    pub next: usize,
    pub last: usize,
    /// `--from-step`: steps recomputed even though files for them exist.
    forced: BTreeSet<usize>,
    scripts: BTreeMap<usize, (PathBuf, PathBuf)>,
    /// True until the first look: steps found done then were done before this driver.
    first_look: bool,
}

fn log(grains: usize, step: usize, msg: &str) {
    let what = if step == 0 {
        "compaction".to_string()
    } else {
        format!("step {step}")
    };
    eprintln!("N{grains} {what}: {msg}");
}

impl Chain {
    pub fn new(
        cfg: &Resolved,
        grains: usize,
        from_step: Option<usize>,
        last: usize,
    ) -> Result<Chain> {
        let ckey = dem_steps::compact_key(cfg, grains)?;
        Ok(Chain {
            grains,
            ckey,
            n: cfg.config.filter.particles,
            next: from_step.unwrap_or(0),
            last,
            forced: from_step.map(|f| (f..=last).collect()).unwrap_or_default(),
            scripts: BTreeMap::new(),
            first_look: true,
        })
    }

    pub fn done(&self) -> bool {
        self.next > self.last
    }

    fn key(&self, cfg: &Resolved, step: usize) -> String {
        dem_steps::step_key(cfg, &self.ckey, step)
    }

    /// The step's outcomes and states are in place (merged), for this run.
    fn merged(&self, cfg: &Resolved, step: usize) -> bool {
        !self.forced.contains(&step) && dem_steps::is_done(cfg, self.grains, &self.ckey, step)
    }

    /// The step is done: merged and (from step 1) weighted.
    fn finished(&self, cfg: &Resolved, step: usize) -> bool {
        self.merged(cfg, step)
            && (step == 0 || filter_step::is_done(cfg, self.grains, &self.ckey, step))
    }

    /// `--from-step`: forget the jobs of the recomputed steps (refused while any is queued)
    /// and delete their leftover part files, so nothing of the earlier run is reused.
    pub fn restart_from(&self, ctx: &Ctx, ledger: &mut Ledger, q: &Queue) -> Result<()> {
        let Some(&from) = self.forced.iter().next() else {
            return Ok(());
        };
        // The recomputation continues from the states of the step before: check them here
        // rather than let every task fail on them.
        let before = from - 1;
        dem_steps::read_outcomes(ctx.cfg, self.grains, &self.ckey, before)?;
        let states = crate::stages::layout::states_file(ctx.cfg, self.grains, before);
        if !states.exists() {
            return Err(Error::input(format!(
                "--from-step {from}: {} is missing (states are kept for the latest step and every run.keep_state_every-th); start from a step after one whose states are kept",
                states.display()
            )));
        }
        if let Some(chain) = ledger.chains.get_mut(&self.grains) {
            let live: Vec<String> = chain
                .range(from..)
                .flat_map(|(_, s)| s.attempts())
                .filter(|a| a.state == State::Active && q.contains_key(&a.job))
                .filter(|a| !slurm::is_finished(&q[&a.job].state))
                .map(|a| a.job.clone())
                .collect();
            if !live.is_empty() {
                return Err(Error::input(format!(
                    "--from-step {from}: jobs of N{} from step {from} on are still queued ({}); wait for them or scancel them first",
                    self.grains,
                    live.join(" ")
                )));
            }
            chain.retain(|&t, _| t < from);
        }
        for t in from..=self.last {
            for p in parts::list(ctx.cfg, self.grains, t)? {
                let _ = std::fs::remove_file(&p.outcomes);
                let _ = std::fs::remove_file(&p.states);
            }
        }
        Ok(())
    }

    /// One look: steps done, job states, submissions.
    pub fn advance(&mut self, ctx: &Ctx, ledger: &mut Ledger, q: &Queue) -> Result<()> {
        self.skip_finished(ctx.cfg, ledger, q)?;
        if self.done() {
            return Ok(());
        }
        let steps: Vec<usize> = ledger
            .chains
            .get(&self.grains)
            .map(|c| c.range(self.next..).map(|(&t, _)| t).collect())
            .unwrap_or_default();
        for t in steps {
            self.reconcile(ctx, ledger, q, t)?;
        }
        let top = (self.next + ctx.opts.steps_ahead).min(self.last);
        let mut pred: Option<String> = None;
        for t in self.next..=top {
            if t > self.next && pred.is_none() {
                break;
            }
            if ledger.step(self.grains, t).is_none() {
                let fresh = StepJobs::new(self.n, ctx.opts.particles_per_task);
                self.drop_other_parts(ctx.cfg, t, &fresh)?;
                ledger
                    .chains
                    .entry(self.grains)
                    .or_default()
                    .insert(t, fresh);
            }
            self.submit_chunks(ctx, ledger, t, pred.as_deref())?;
            self.submit_merge(ctx, ledger, t, pred.as_deref())?;
            pred = ledger
                .step(self.grains, t)
                .and_then(|s| s.active_merge())
                .map(|a| a.job.clone());
        }
        Ok(())
    }

    /// Delete part files of step t left by another split of the particles (an earlier run
    /// with another `particles_per_task`): they would overlap the parts about to be made.
    fn drop_other_parts(&self, cfg: &Resolved, t: usize, fresh: &StepJobs) -> Result<()> {
        for p in parts::list(cfg, self.grains, t)? {
            if !fresh.chunks.iter().any(|c| c.range() == p.particles) {
                log(
                    self.grains,
                    t,
                    &format!(
                        "deleting part {} of another split of the particles",
                        p.outcomes.display()
                    ),
                );
                let _ = std::fs::remove_file(&p.outcomes);
                let _ = std::fs::remove_file(&p.states);
            }
        }
        Ok(())
    }

    /// Move past the steps the files show done, reporting each and applying the retention
    /// policy as the local executor does.
    fn skip_finished(&mut self, cfg: &Resolved, ledger: &mut Ledger, q: &Queue) -> Result<()> {
        let quiet = std::mem::replace(&mut self.first_look, false);
        let from = self.next;
        while self.next <= self.last && self.finished(cfg, self.next) {
            let t = self.next;
            // The step's jobs that ended (or that Slurm forgot) are done with.
            if let Some(entry) = ledger.step_mut(self.grains, t) {
                for a in entry.attempts_mut().filter(|a| a.state == State::Active) {
                    match q.get(&a.job) {
                        Some(j) if !slurm::is_finished(&j.state) => {}
                        Some(j) if j.state != "COMPLETED" => a.set(State::Failed, j.state.clone()),
                        _ => a.set(State::Completed, ""),
                    }
                }
            }
            if t >= 1 {
                dem_steps::prune_states(cfg, self.grains, t - 1);
            }
            self.next += 1;
            if quiet {
                continue;
            }
            let outcomes = dem_steps::read_outcomes(cfg, self.grains, &self.ckey, t)?;
            super::super::machine::report_failures(&outcomes, t);
            if t == 0 {
                let failed = outcomes.iter().filter(|o| o.record().is_none()).count();
                log(
                    self.grains,
                    0,
                    &format!("{} particles, {failed} failed (slurm)", outcomes.len()),
                );
            } else {
                let s = filter_step::read_state(cfg, self.grains, &self.ckey, t, self.n)?;
                eprintln!(
                    "N{} step {t:>3}/{}: ESS {:.1}, ln evidence {:.2}, failed {} (slurm)",
                    self.grains,
                    self.last,
                    s.ess(),
                    s.log_evidence,
                    s.n_failed()
                );
            }
        }
        if quiet && self.next > from {
            let rest = if self.done() {
                String::new()
            } else {
                format!("; resuming at step {}", self.next)
            };
            eprintln!(
                "N{}: loading steps {from}..={} already done (files){rest}",
                self.grains,
                self.next - 1
            );
        }
        Ok(())
    }
}
