//! The Slurm executor of `demcal assimilate`: each loading step of each grain count is one
//! job array over chunks of particles (`demcal shear --step t --particles a..b`; `compact`
//! at step 0) and one `afterok`-dependent job that merges the parts and runs
//! `demcal filter --step t`. The driver follows the jobs with `squeue`/`scontrol` (no
//! accounting database), keeps a ledger of them in `<run>/slurm/ledger.json`, and resumes
//! from the files and the jobs still queued when started again. The files it leaves are
//! byte-identical to a local run's.

pub mod chain;
pub mod ledger;
pub mod scripts;
pub mod status;

use super::assimilate::{self, Calibration};
use super::sample;
use crate::config::Resolved;
use crate::error::{Error, Result};
use crate::slurm;
use chain::{Chain, Ctx};
use ledger::{DriverLock, Ledger};
use std::time::{Duration, Instant};

/// Give up when the queue cannot be read for this long.
const QUEUE_PATIENCE_S: f64 = 300.0;

/// Run (or resume) the calibration of every grain count through Slurm.
pub fn run(
    cfg: &Resolved,
    from_step: Option<usize>,
    to_step: Option<usize>,
) -> Result<Vec<Calibration>> {
    let started = Instant::now();
    let last = assimilate::check_steps(cfg, from_step, to_step)?;
    sample::load_or_run(cfg)?;
    slurm::check()?;
    let launch = scripts::Launch::new(cfg)?;
    for d in [launch.scripts_dir(), launch.logs_dir()] {
        std::fs::create_dir_all(&d)
            .map_err(|e| Error::failed(format!("{}: cannot create: {e}", d.display())))?;
    }
    let _lock = DriverLock::acquire(&launch.slurm_dir())?;
    let ledger_path = Ledger::path(&launch.slurm_dir());
    let q = slurm::queue()?;
    let mut ledger = open_ledger(cfg, &ledger_path, &scripts::tag(&launch), &q)?;
    chain::adopt_in_flight(&mut ledger, &q);
    let ctx = Ctx {
        cfg,
        tag: ledger.tag.clone(),
        launch,
        opts: &cfg.config.run.slurm,
        ledger_path,
    };
    let mut chains = Vec::new();
    for &g in &cfg.config.packings.grains {
        let c = Chain::new(cfg, g, from_step, last)?;
        c.restart_from(&ctx, &mut ledger, &q)?;
        chains.push(c);
    }
    ledger.save(&ctx.ledger_path)?;
    eprintln!(
        "slurm: following loading steps up to {last} of {} (ledger {}); stopping this driver leaves the jobs queued, starting it again resumes",
        grains_list(cfg),
        ctx.ledger_path.display()
    );
    let poll = Duration::from_secs_f64(ctx.opts.poll_seconds);
    let mut unreadable_since: Option<Instant> = None;
    let mut q = Some(q);
    loop {
        let queue = match q.take().map(Ok).unwrap_or_else(slurm::queue) {
            Ok(q) => {
                unreadable_since = None;
                q
            }
            Err(e) => {
                let since = *unreadable_since.get_or_insert_with(Instant::now);
                if since.elapsed().as_secs_f64() > QUEUE_PATIENCE_S {
                    return Err(Error::failed(format!(
                        "{e}\n  (the queue could not be read for {QUEUE_PATIENCE_S} s; the jobs stay queued: start the driver again later)"
                    )));
                }
                eprintln!("slurm: {e}; trying again");
                std::thread::sleep(poll);
                continue;
            }
        };
        chain::adopt_in_flight(&mut ledger, &queue);
        for c in &mut chains {
            c.advance(&ctx, &mut ledger, &queue)?;
        }
        ledger.save(&ctx.ledger_path)?;
        if chains.iter().all(|c| c.done()) {
            break;
        }
        std::thread::sleep(poll);
    }
    chains
        .iter()
        .map(|c| assimilate::calibration(cfg, c.grains, last, None, started))
        .collect()
}

fn grains_list(cfg: &Resolved) -> String {
    let g: Vec<String> = cfg
        .config
        .packings
        .grains
        .iter()
        .map(|g| format!("N{g}"))
        .collect();
    g.join(", ")
}

/// The ledger of this run directory; one of another configuration is replaced when none of
/// its jobs is still queued, and refused otherwise.
fn open_ledger(
    cfg: &Resolved,
    path: &std::path::Path,
    tag: &str,
    q: &slurm::Queue,
) -> Result<Ledger> {
    let sha = cfg.config_sha256();
    match Ledger::load(path)? {
        None => Ok(Ledger::new(&sha, tag)),
        Some(l) if l.config_sha256 == sha => Ok(l),
        Some(l) => {
            let live: Vec<String> = l
                .active_jobs()
                .into_iter()
                .filter(|j| q.get(j).is_some_and(|x| !slurm::is_finished(&x.state)))
                .collect();
            if !live.is_empty() {
                return Err(Error::input(format!(
                    "{}: jobs of another configuration of this run directory are still queued ({}); wait for them or scancel them, or use another --run-dir",
                    path.display(),
                    live.join(" ")
                )));
            }
            eprintln!(
                "slurm: {} belonged to another configuration (none of its jobs is queued): starting a new ledger",
                path.display()
            );
            Ok(Ledger::new(&sha, tag))
        }
    }
}
