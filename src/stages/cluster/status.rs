//! `demcal status`: the loading steps the files show done, per grain count, and the Slurm
//! jobs of the ledger (queued, running, failed, particles recorded as failed).

use super::ledger::{Ledger, State};
use crate::config::{Executor, Resolved};
use crate::error::Result;
use crate::slurm;
use crate::stages::{dem_steps, filter_step, layout};
use std::path::PathBuf;

/// Progress of one grain count.
#[derive(Clone, Debug)]
pub struct ChainStatus {
    pub grains: usize,
    /// Loading steps of the whole program (`experiment.steps`, and the joint tests').
    pub steps: usize,
    pub compacted: bool,
    /// The last loading step k such that compaction and steps 1..=k are all done.
    pub done_through: Option<usize>,
    /// Failed particles at the last step done, of `particles`.
    pub failed: usize,
    pub particles: usize,
}

/// One job of the ledger, for the status lines.
#[derive(Clone, Debug)]
pub struct JobLine {
    pub grains: usize,
    pub step: usize,
    pub job: String,
    /// `particles a..b` or `merge`.
    pub what: String,
    /// Slurm's state and reason, or the ledger's.
    pub detail: String,
}

/// The Slurm side: what the ledger holds and what Slurm says of it now.
#[derive(Clone, Debug, Default)]
pub struct SlurmStatus {
    pub ledger: PathBuf,
    /// False when the queue could not be read (states are then the ledger's).
    pub reachable: bool,
    pub queued: Vec<JobLine>,
    pub running: Vec<JobLine>,
    pub failed: Vec<JobLine>,
    /// Chunks whose retries were spent: (grains, step, particles, reason).
    pub recorded: Vec<JobLine>,
}

#[derive(Clone, Debug)]
pub struct Status {
    pub run_dir: PathBuf,
    pub executor: Executor,
    pub chains: Vec<ChainStatus>,
    /// Present once the Slurm executor ran in this run directory.
    pub slurm: Option<SlurmStatus>,
}

pub fn chain_status(cfg: &Resolved, grains: usize) -> ChainStatus {
    let steps = cfg.program.steps();
    let particles = cfg.config.filter.particles;
    let ckey = dem_steps::compact_key(cfg, grains).ok();
    let done = |t: usize| {
        ckey.as_deref().is_some_and(|k| {
            dem_steps::is_done(cfg, grains, k, t)
                && (t == 0 || filter_step::is_done(cfg, grains, k, t))
        })
    };
    let compacted = done(0);
    let mut done_through = None;
    if compacted {
        let mut k = 0;
        while k < steps && done(k + 1) {
            k += 1;
        }
        done_through = Some(k);
    }
    let failed = match (&ckey, done_through) {
        (Some(key), Some(k)) => dem_steps::read_outcomes(cfg, grains, key, k)
            .map(|o| o.iter().filter(|o| o.record().is_none()).count())
            .unwrap_or(0),
        _ => 0,
    };
    ChainStatus {
        grains,
        steps,
        compacted,
        done_through,
        failed,
        particles,
    }
}

/// The status of the run directory of `cfg`.
pub fn status(cfg: &Resolved) -> Result<Status> {
    let chains = cfg
        .config
        .packings
        .grains
        .iter()
        .map(|&g| chain_status(cfg, g))
        .collect();
    let path = Ledger::path(&layout::slurm_dir(cfg));
    let slurm = Ledger::load(&path)?.map(|l| slurm_status(&l, path));
    Ok(Status {
        run_dir: cfg.run_dir.clone(),
        executor: cfg.config.run.executor,
        chains,
        slurm,
    })
}

fn slurm_status(l: &Ledger, path: PathBuf) -> SlurmStatus {
    let q = slurm::queue().ok();
    let mut s = SlurmStatus {
        ledger: path,
        reachable: q.is_some(),
        ..Default::default()
    };
    for (&g, chain) in &l.chains {
        for (&t, step) in chain {
            let mut lines: Vec<(String, &super::ledger::Attempt)> = Vec::new();
            for c in &step.chunks {
                let what = format!("particles {}..{}", c.particles[0], c.particles[1]);
                for a in &c.attempts {
                    lines.push((what.clone(), a));
                }
                if let Some(r) = &c.failure {
                    s.recorded.push(JobLine {
                        grains: g,
                        step: t,
                        job: String::new(),
                        what: what.clone(),
                        detail: r.clone(),
                    });
                }
            }
            for a in &step.merges {
                lines.push(("merge".into(), a));
            }
            for (what, a) in lines {
                let line = |detail: String| JobLine {
                    grains: g,
                    step: t,
                    job: a.job.clone(),
                    what: what.clone(),
                    detail,
                };
                match a.state {
                    State::Failed => s.failed.push(line(a.reason.clone())),
                    State::Active => match q.as_ref().map(|q| q.get(&a.job)) {
                        Some(Some(j)) if j.state == "RUNNING" || j.state == "COMPLETING" => {
                            s.running.push(line(j.state.clone()))
                        }
                        Some(Some(j)) if !slurm::is_finished(&j.state) => {
                            s.queued.push(line(format!("{} ({})", j.state, j.reason)))
                        }
                        Some(Some(j)) if j.state != "COMPLETED" => s.failed.push(line(format!(
                            "{} ({}), not yet seen by the driver",
                            j.state, j.reason
                        ))),
                        Some(Some(_)) => {}
                        Some(None) => {}
                        None => s
                            .queued
                            .push(line("submitted (Slurm not reachable)".into())),
                    },
                    State::Completed | State::Withdrawn => {}
                }
            }
        }
    }
    s
}
