//! The commands: one function each, called by `main` with the parsed arguments. They load
//! the configuration, call the stages and print what the stages report.

pub mod calibration;
pub mod results;
pub mod tools;

use crate::cli::Cli;
use crate::report;
use demcal::error::{Error, Result};
use demcal::stages::recorded::Scope;
use demcal::store::{Access, RunLock};
use demcal::{config, stages};
use std::ops::Range;
use std::path::PathBuf;

/// What every command gets from the global flags.
pub struct Ctx<'a> {
    cli: &'a Cli,
    file: PathBuf,
    /// `--iteration K`: the pass a stage command works on.
    pub iteration: Option<usize>,
    /// `--force`: go on under another configuration than the run recorded.
    pub force: bool,
}

impl<'a> Ctx<'a> {
    pub fn new(cli: &'a Cli) -> Ctx<'a> {
        Ctx {
            cli,
            file: cli
                .config
                .clone()
                .unwrap_or_else(|| PathBuf::from(stages::recorded::DEFAULT_CONFIG)),
            iteration: cli.iteration,
            force: cli.force,
        }
    }

    /// The configuration given (`--config`, default pipeline.yaml, with `--set`).
    pub fn load(&self) -> Result<config::Resolved> {
        config::load(&self.file, &self.cli.sets, self.cli.run_dir.as_deref())
    }

    /// For the commands that only read a run: the configuration it recorded when given none.
    pub fn read(&self, scope: Scope) -> Result<config::Resolved> {
        stages::recorded::for_reading(
            self.cli.config.as_deref(),
            &self.cli.sets,
            self.cli.run_dir.as_deref(),
            scope,
        )
    }
}

/// Take the run directory's lock for a writing command (inspect, status, plot, report and the
/// other read-only commands never do), recording this command line for a refused writer.
pub fn lock(cfg: &config::Resolved, access: Access) -> Result<Option<RunLock>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    stages::lock_run_dir(cfg, access, &format!("demcal {}", args.join(" ")))
}

/// Take the lock for a command that writes stage files, then hold its configuration to the one
/// the run recorded (another is refused unless `--force`) and claim the record for it. Returns
/// the configuration the command goes on with: `stages::recorded::claim` says what it may
/// replace.
pub fn claim(
    cfg: &config::Resolved,
    access: Access,
    force: bool,
) -> Result<(Option<RunLock>, config::Resolved)> {
    let lock = lock(cfg, access)?;
    let cfg = stages::recorded::claim(cfg, force)?;
    Ok((lock, cfg))
}

/// A part writer (`--particles a..b`) writes only its own part files: it shares the lock with
/// the other part writers of the run.
pub fn part_access(particles: &Option<Range<usize>>) -> Access {
    if particles.is_some() {
        Access::Shared
    } else {
        Access::Exclusive
    }
}

/// The configuration of a `--with` run of `plot` or `report`, held to the one that run recorded.
pub fn with_config(file: &std::path::Path) -> Result<config::Resolved> {
    let cfg = config::load(file, &[], None)?;
    stages::recorded::check_given(
        &cfg,
        Scope::Files,
        &format!(
            "--with {}: give the configuration that run was made under",
            file.display()
        ),
    )?;
    Ok(cfg)
}

/// Run (or resume) the calibration, print its summary and write `<run>/summary.json`.
pub fn calibrate(
    cfg: &config::Resolved,
    from: Option<stages::iterations::FromStep>,
    to_step: Option<usize>,
    json: bool,
) -> Result<()> {
    let results = stages::iterations::run(cfg, from, to_step)?;
    if results.is_empty() {
        return Ok(());
    }
    let path = stages::iterations::summary::write(cfg, &results)?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&stages::iterations::summary::to_json(cfg, &results))
                .map_err(|e| Error::failed(e.to_string()))?
        );
    } else {
        for c in &results {
            print!(
                "{}",
                report::calibration_result(
                    c,
                    cfg.config.filter.stop_ess,
                    cfg.config.filter.stop_shift
                )
            );
        }
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The configuration of pass `iteration` (default 1) of the `grains`-grain calibration.
pub fn pass(
    cfg: &config::Resolved,
    grains: usize,
    iteration: Option<usize>,
) -> Result<config::Resolved> {
    stages::iterations::manifest::pass_config(cfg, grains, iteration.unwrap_or(1))
}
