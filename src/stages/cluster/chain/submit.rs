//! Submitting: the array of a step's chunks that have no job (first runs and retries), the
//! failure records of chunks whose retries are spent, the merge job, and the two-phase
//! `sbatch` that a driver killed half-way can pick up again.

use super::{log, Chain, Ctx};
use crate::error::{Error, Result};
use crate::slurm::{self, Queue};
use crate::stages::cluster::ledger::{Attempt, InFlight, Ledger, State};
use crate::stages::cluster::scripts;
use crate::stages::{dem_steps, parts};
use std::collections::BTreeSet;

impl Chain {
    /// Submit the chunks of step t that have no job and are not done; record as failed those
    /// whose retries are spent.
    pub(super) fn submit_chunks(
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
    pub(super) fn submit_merge(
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
