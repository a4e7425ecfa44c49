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

use super::ledger::{Attempt, InFlight, Ledger, State, StepJobs};
use super::scripts::{self, Launch};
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
            let outcomes = dem_steps::read_outcomes(cfg, self.grains, &self.ckey, t)?;
            super::super::assimilate::report_failures(&outcomes, t);
            if t == 0 {
                let failed = outcomes.iter().filter(|o| o.record().is_none()).count();
                log(
                    self.grains,
                    0,
                    &format!("{} particles, {failed} failed (slurm)", outcomes.len()),
                );
            } else {
                dem_steps::prune_states(cfg, self.grains, t - 1);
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
            self.next += 1;
        }
        Ok(())
    }

    /// Update step t's attempts from the queue; cancel what can never run.
    fn reconcile(&mut self, ctx: &Ctx, ledger: &mut Ledger, q: &Queue, t: usize) -> Result<()> {
        let cfg = ctx.cfg;
        let g = self.grains;
        let merged = self.merged(cfg, t);
        let key = self.key(cfg, t);
        let finished = self.finished(cfg, t);
        let n = self.n;
        let Some(entry) = ledger.step_mut(g, t) else {
            return Ok(());
        };
        let mut cancel = Vec::new();
        let mut merge_doomed = false;
        for chunk in entry.chunks.iter_mut() {
            let range = chunk.range();
            let Some(a) = chunk.attempts.iter_mut().find(|a| a.state == State::Active) else {
                continue;
            };
            match q.get(&a.job) {
                Some(j) if !slurm::is_finished(&j.state) => {
                    if j.reason == slurm::NEVER_SATISFIED {
                        cancel.push(a.job.clone());
                        a.set(State::Withdrawn, "DependencyNeverSatisfied: cancelled");
                        log(
                            g,
                            t,
                            &format!(
                                "task {} was left pending with DependencyNeverSatisfied: cancelled",
                                a.job
                            ),
                        );
                        merge_doomed = true;
                    }
                }
                Some(j) if j.state == "COMPLETED" => a.set(State::Completed, ""),
                Some(j) => {
                    let why = slurm::describe(&a.job)
                        .unwrap_or_else(|| format!("{}, Reason={}", j.state, j.reason));
                    log(
                        g,
                        t,
                        &format!(
                            "task {} (particles {}..{}) ended {why}",
                            a.job, range.start, range.end
                        ),
                    );
                    a.set(State::Failed, why);
                    merge_doomed = true;
                }
                None => {
                    if merged || parts::is_complete(cfg, g, t, &key, n, &range) {
                        a.set(State::Completed, "");
                    } else {
                        let why = "no longer known to Slurm (cancelled while pending, or ended longer ago than MinJobAge) and its part file is missing";
                        log(g, t, &format!("task {}: {why}", a.job));
                        a.set(State::Failed, why);
                        merge_doomed = true;
                    }
                }
            }
        }
        let mut cascade = false;
        let mut merge_failed = false;
        if let Some(m) = entry.merges.iter_mut().find(|a| a.state == State::Active) {
            match q.get(&m.job) {
                Some(j) if !slurm::is_finished(&j.state) => {
                    if j.reason == slurm::NEVER_SATISFIED {
                        cancel.push(m.job.clone());
                        log(g, t, &format!("merge job {} was left pending with DependencyNeverSatisfied: cancelled", m.job));
                        m.set(State::Withdrawn, "DependencyNeverSatisfied: cancelled");
                        cascade = true;
                    } else if merge_doomed {
                        cancel.push(m.job.clone());
                        log(
                            g,
                            t,
                            &format!(
                                "merge job {} waits for a task that failed: cancelled",
                                m.job
                            ),
                        );
                        m.set(State::Withdrawn, "a task it waited for failed: cancelled");
                        cascade = true;
                    }
                }
                Some(j) if j.state == "COMPLETED" => {
                    self.forced.remove(&t);
                    if self.finished(cfg, t) {
                        m.set(State::Completed, "");
                    } else {
                        m.set(
                            State::Failed,
                            "completed, but the step's files are missing or stale",
                        );
                        merge_failed = true;
                        cascade = true;
                    }
                }
                Some(j) => {
                    let why = slurm::describe(&m.job)
                        .unwrap_or_else(|| format!("{}, Reason={}", j.state, j.reason));
                    log(g, t, &format!("merge job {} ended {why}", m.job));
                    m.set(State::Failed, why);
                    merge_failed = true;
                    cascade = true;
                }
                None => {
                    if finished {
                        m.set(State::Completed, "");
                    } else {
                        m.set(
                            State::Failed,
                            "no longer known to Slurm and the step's files are missing",
                        );
                        merge_failed = true;
                        cascade = true;
                    }
                }
            }
        }
        if merge_failed && !merged {
            // A merge that found a part missing: rerun the chunks whose parts are not there
            // (their tasks ended well but their files did not arrive) instead of counting it.
            let mut missing = false;
            for chunk in entry.chunks.iter_mut() {
                let range = chunk.range();
                if chunk.failure.is_none()
                    && chunk.completed()
                    && !parts::is_complete(cfg, g, t, &key, n, &range)
                {
                    for a in chunk
                        .attempts
                        .iter_mut()
                        .filter(|a| a.state == State::Completed)
                    {
                        a.set(
                            State::Failed,
                            "ended well, but its part file is missing or incomplete",
                        );
                    }
                    missing = true;
                }
            }
            if missing {
                if let Some(m) = entry.merges.last_mut() {
                    m.set(State::Withdrawn, "parts were missing; the chunks run again");
                }
            }
        }
        if merge_doomed || cascade {
            cancel.extend(withdraw_after(ledger, g, t));
        }
        slurm::cancel(&cancel)
    }

    /// Submit the chunks of step t that have no job and are not done; record as failed those
    /// whose retries are spent.
    fn submit_chunks(
        &mut self,
        ctx: &Ctx,
        ledger: &mut Ledger,
        t: usize,
        pred: Option<&str>,
    ) -> Result<()> {
        let cfg = ctx.cfg;
        if self.merged(cfg, t) {
            return Ok(());
        }
        let key = self.key(cfg, t);
        let g = self.grains;
        let forced = self.forced.contains(&t);
        let mut todo = Vec::new();
        let Some(entry) = ledger.step_mut(g, t) else {
            return Ok(());
        };
        let mut changed = false;
        for (k, chunk) in entry.chunks.iter_mut().enumerate() {
            if chunk.settled_or_active() {
                continue;
            }
            let range = chunk.range();
            if chunk.attempts.is_empty()
                && !forced
                && parts::is_complete(cfg, g, t, &key, self.n, &range)
            {
                chunk.attempts.push(Attempt {
                    job: String::new(),
                    state: State::Completed,
                    reason: "part file found on disk".into(),
                });
                changed = true;
                continue;
            }
            let failures = chunk.failures();
            if failures > ctx.opts.max_retries {
                if t != self.next {
                    continue; // recorded once the steps before are done
                }
                let last = chunk
                    .attempts
                    .iter()
                    .rev()
                    .find(|a| a.state == State::Failed);
                let ids: Vec<&str> = chunk
                    .attempts
                    .iter()
                    .filter(|a| a.state == State::Failed)
                    .map(|a| a.job.as_str())
                    .collect();
                let reason = format!(
                    "Slurm: task {} {} ({failures} attempts: {})",
                    last.map(|a| a.job.as_str()).unwrap_or("?"),
                    last.map(|a| a.reason.as_str()).unwrap_or("failed"),
                    ids.join(", ")
                );
                dem_steps::record_failed_part(cfg, g, t, range.clone(), &reason)?;
                log(
                    g,
                    t,
                    &format!(
                        "particles {}..{} recorded as failed after {failures} attempts: {reason}",
                        range.start, range.end
                    ),
                );
                chunk.failure = Some(reason);
                changed = true;
                continue;
            }
            todo.push(k);
        }
        if changed {
            ledger.save(&ctx.ledger_path)?;
        }
        if todo.is_empty() {
            return Ok(());
        }
        let deps: Vec<String> = pred.map(|p| vec![p.to_string()]).unwrap_or_default();
        let retry = todo.iter().any(|&k| {
            ledger
                .step(g, t)
                .map(|s| !s.chunks[k].attempts.is_empty())
                .unwrap_or(false)
        });
        let id = self.submit(ctx, ledger, t, Some(todo.clone()), &deps)?;
        let entry = ledger
            .step_mut(g, t)
            .ok_or_else(|| Error::failed("internal: ledger step"))?;
        for &k in &todo {
            entry.chunks[k]
                .attempts
                .push(Attempt::active(format!("{id}_{k}")));
        }
        ledger.save(&ctx.ledger_path)?;
        log(
            g,
            t,
            &format!(
                "{} array job {id} (tasks {}){}",
                if retry { "resubmitted as" } else { "submitted" },
                slurm::array_spec(&todo),
                if deps.is_empty() {
                    String::new()
                } else {
                    format!(" after {}", deps.join(", "))
                }
            ),
        );
        Ok(())
    }

    /// Submit step t's merge job once every chunk is done or queued, after the arrays it
    /// needs (whole arrays only: a dependency on a single task Slurm forgot would pass).
    fn submit_merge(
        &mut self,
        ctx: &Ctx,
        ledger: &mut Ledger,
        t: usize,
        pred: Option<&str>,
    ) -> Result<()> {
        let g = self.grains;
        let merged = self.merged(ctx.cfg, t);
        let Some(entry) = ledger.step(g, t) else {
            return Ok(());
        };
        // One merge job at a time, and none once one completed (the step's files then exist;
        // the next look moves past the step).
        if entry.active_merge().is_some()
            || entry.merges.iter().any(|a| a.state == State::Completed)
        {
            return Ok(());
        }
        if !merged && !entry.chunks.iter().all(|c| c.settled_or_active()) {
            return Ok(());
        }
        let mut arrays = BTreeSet::new();
        if !merged {
            for c in &entry.chunks {
                if let Some(a) = c.active() {
                    arrays.insert(slurm::array_of(&a.job).to_string());
                }
            }
        }
        // An array with a failed or withdrawn task never satisfies afterok: wait for its
        // other tasks to end (their retries then go into arrays of their own).
        let blocked = arrays.iter().any(|arr| {
            entry
                .chunks
                .iter()
                .flat_map(|c| c.attempts.iter())
                .any(|a| {
                    slurm::array_of(&a.job) == arr
                        && matches!(a.state, State::Failed | State::Withdrawn)
                })
        });
        if blocked {
            return Ok(());
        }
        let failures = entry.merge_failures();
        if failures > ctx.opts.max_retries {
            let last = entry.merges.iter().rev().find(|a| a.state == State::Failed);
            return Err(Error::failed(format!(
                "N{g} step {t}: the merge job failed {failures} times (last: job {} {}); see its log in {}",
                last.map(|a| a.job.as_str()).unwrap_or("?"),
                last.map(|a| a.reason.as_str()).unwrap_or(""),
                ctx.launch.logs_dir().display()
            )));
        }
        let mut deps: Vec<String> = arrays.into_iter().collect();
        if let Some(p) = pred {
            deps.push(p.to_string());
        }
        let id = self.submit(ctx, ledger, t, None, &deps)?;
        if let Some(entry) = ledger.step_mut(g, t) {
            entry.merges.push(Attempt::active(id.clone()));
        }
        ledger.save(&ctx.ledger_path)?;
        log(
            g,
            t,
            &format!(
                "submitted merge job {id}{}",
                if deps.is_empty() {
                    String::new()
                } else {
                    format!(" after {}", deps.join(", "))
                }
            ),
        );
        Ok(())
    }

    /// sbatch one submission of step t (`chunks`: array tasks; none: the merge job), written
    /// down first so that a driver killed before it learns the id finds the job by name.
    fn submit(
        &mut self,
        ctx: &Ctx,
        ledger: &mut Ledger,
        t: usize,
        chunks: Option<Vec<usize>>,
        deps: &[String],
    ) -> Result<String> {
        let g = self.grains;
        if !self.scripts.contains_key(&t) {
            let paths = scripts::write_step(
                ctx.cfg,
                &ctx.launch,
                &ctx.launch.scripts_dir(),
                g,
                t,
                self.n,
            )?;
            self.scripts.insert(t, paths);
        }
        let (array_script, merge_script) = self.scripts[&t].clone();
        ledger.submissions += 1;
        let kind = if chunks.is_some() { "t" } else { "m" };
        let name = format!(
            "demcal-{}-N{g}-s{t:03}-{kind}{}",
            ctx.tag, ledger.submissions
        );
        ledger.in_flight = Some(InFlight {
            name: name.clone(),
            grains: g,
            step: t,
            chunks: chunks.clone(),
        });
        ledger.save(&ctx.ledger_path)?;
        let mut opts = vec![format!("--job-name={name}")];
        if let Some(c) = &chunks {
            opts.push(format!("--array={}", slurm::array_spec(c)));
        }
        if !deps.is_empty() {
            opts.push(format!("--dependency=afterok:{}", deps.join(":")));
        }
        let script = if chunks.is_some() {
            array_script
        } else {
            merge_script
        };
        let res = slurm::submit(&script, &opts);
        ledger.in_flight = None;
        ledger.save(&ctx.ledger_path)?;
        res
    }
}

/// Cancel every job of `grains` queued for steps after `step` (they wait, directly or not, on
/// a job of `step` that will not complete); they are submitted again later. Returns their ids.
fn withdraw_after(ledger: &mut Ledger, grains: usize, step: usize) -> Vec<String> {
    let mut ids = Vec::new();
    if let Some(chain) = ledger.chains.get_mut(&grains) {
        for (&t, s) in chain.range_mut(step + 1..) {
            let mut here = Vec::new();
            for a in s.attempts_mut().filter(|a| a.state == State::Active) {
                a.set(
                    State::Withdrawn,
                    format!("cancelled: a job of step {step} it waited for will not complete"),
                );
                here.push(a.job.clone());
            }
            if !here.is_empty() {
                log(
                    grains,
                    t,
                    &format!(
                        "cancelled {} (waiting on step {step}); submitted again after it",
                        here.join(" ")
                    ),
                );
            }
            ids.extend(here);
        }
    }
    ids
}

/// A submission written down but never given an id (the driver stopped in between): find
/// its job by name, or forget it when Slurm never got it.
pub fn adopt_in_flight(ledger: &mut Ledger, q: &Queue) {
    let Some(f) = ledger.in_flight.take() else {
        return;
    };
    let ids = slurm::ids_named(q, &f.name);
    let Some(first) = ids.first() else {
        eprintln!(
            "slurm: submission {} never reached Slurm; it is made again",
            f.name
        );
        return;
    };
    let job = slurm::array_of(first).to_string();
    let Some(entry) = ledger.step_mut(f.grains, f.step) else {
        return;
    };
    match f.chunks {
        Some(chunks) => {
            for k in chunks {
                if let Some(c) = entry.chunks.get_mut(k) {
                    c.attempts.push(Attempt::active(format!("{job}_{k}")));
                }
            }
        }
        None => entry.merges.push(Attempt::active(job.clone())),
    }
    eprintln!(
        "slurm: found job {job} ({}) submitted before the driver stopped",
        f.name
    );
}
