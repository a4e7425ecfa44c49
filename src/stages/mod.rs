//! One thin module per subcommand: read inputs, call the engine/filter, write outputs.

pub mod assimilate;
pub mod bench;
pub mod cluster;
pub mod dem_steps;
pub mod densify;
pub mod diagnose_adequacy;
pub mod diagnose_cli;
pub mod diagnose_dem;
pub mod diagnose_extension;
pub mod diagnose_figures;
pub mod diagnose_predict;
pub mod export;
pub mod figures;
pub mod figures_pooled;
pub mod filter_step;
pub mod inspect;
pub mod iterations;
pub mod layout;
pub mod machine;
pub mod parallel;
pub mod parts;
pub mod prepare;
pub mod recorded;
pub mod records;
pub mod resident;
pub mod sample;
pub mod setup;
pub mod specimen;
pub mod step_files;
pub mod triax;
pub mod vtk;

use crate::config::Resolved;
use crate::error::{Error, Result};
use crate::store::{self, Header};
use std::path::Path;

/// The header of a file written by `stage` whose content is fixed by `inputs_sha256` (the
/// stage's key from `layout`): one place stamps the configuration hash and the run's start,
/// and writes the configuration the command claimed (`recorded::claim`) before its first file.
pub fn header(cfg: &Resolved, stage: &str, inputs_sha256: &str) -> Result<Header> {
    // The run's record of its configuration comes before the first file made under it.
    recorded::flush()?;
    Ok(Header {
        stage: stage.to_string(),
        config_sha256: cfg.config_sha256(),
        inputs_sha256: inputs_sha256.to_string(),
        created_utc: store::run_started_utc(&cfg.root_dir)?,
    })
}

/// Take the run directory's lock for a command that writes into it (`command`: its words, for
/// a refused writer to read), after which the temporaries of crashed writers are removed.
///
/// `None` for a job of this run's Slurm chain: its writes are ordered by the chain's
/// dependencies, under the lock of the driver that submitted it, and a driver killed and
/// started again must find its running jobs holding nothing. (A chain left running by a dead
/// driver is therefore not seen by a writer started meanwhile.)
pub fn lock_run_dir(
    cfg: &Resolved,
    access: store::Access,
    command: &str,
) -> Result<Option<store::RunLock>> {
    if cluster::scripts::in_own_job(cfg) {
        return Ok(None);
    }
    let lock = store::RunLock::acquire(&cfg.root_dir, access, command)?;
    if access == store::Access::Exclusive {
        let removed = store::lock::remove_stale_temporaries(&cfg.root_dir);
        if let Some(first) = removed.first() {
            eprintln!(
                "demcal: removed {} temporary file(s) left by interrupted writes (e.g. {})",
                removed.len(),
                first.display()
            );
        }
    }
    Ok(Some(lock))
}

/// The grain counts a command works on: all of `packings.grains`, or the one asked for.
pub fn select_grains(cfg: &Resolved, only: Option<usize>) -> Result<Vec<usize>> {
    let all = &cfg.config.packings.grains;
    match only {
        None => Ok(all.clone()),
        Some(g) if all.contains(&g) => Ok(vec![g]),
        Some(g) => Err(Error::input(format!(
            "--grains {g}: not one of packings.grains {all:?}"
        ))),
    }
}

/// Refuse to write `path` over a file made from other inputs than `key` (a `sample` or
/// `prepare` would orphan the calibration built on it) unless `licensed` (`--force`, or for
/// a file of the configuration alone `Resolved::replace_stale`). A missing or unreadable
/// file is replaced: nothing is lost with it.
pub fn check_replace(path: &Path, key: &str, licensed: bool, command: &str) -> Result<()> {
    if licensed {
        return Ok(());
    }
    let Ok(r) = store::Reader::open_any(path) else {
        return Ok(());
    };
    if r.header.inputs_sha256 == key {
        return Ok(());
    }
    Err(Error::input(format!(
        "{}: made under a different configuration (inputs {} here, {} now), and the files made from it would no longer fit: pass --force to `{command}` to replace it, or --run-dir DIR for a separate run",
        path.display(),
        store::short(&r.header.inputs_sha256),
        store::short(key)
    )))
}
