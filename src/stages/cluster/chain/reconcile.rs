//! Reading the queue into the ledger: what became of each job of a step, and cancelling what
//! can never run (a job left with DependencyNeverSatisfied, a merge job waiting on a task that
//! failed, and everything queued after them in the chain).

use super::{log, Chain, Ctx};
use crate::error::Result;
use crate::slurm::{self, Queue};
use crate::stages::cluster::ledger::{Ledger, State};
use crate::stages::parts;

impl Chain {
    /// Update step t's attempts from the queue; cancel what can never run.
    pub(super) fn reconcile(
        &mut self,
        ctx: &Ctx,
        ledger: &mut Ledger,
        q: &Queue,
        t: usize,
    ) -> Result<()> {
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
