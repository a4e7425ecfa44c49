//! `<run>/config/resolved.json`: the configuration a run's files were made under.
//!
//! Every command that writes a calibration's stage files records its resolved configuration
//! there (the whole `Config`, defaults included, with the file, its hash and the `--set`
//! overrides it came from), so that the commands that only read a run (`plot`, `report`,
//! `status`, `diagnose`) need not be given it again: a run made with `--set
//! filter.particles=8` is plotted by `demcal plot`, not refused because `pipeline.yaml` says
//! 64. A writer given another configuration than the recorded one is refused, naming the keys,
//! unless `--force`; a reader given one is refused the same way, and told to drop it. Nothing
//! here deletes a file.
//!
//! `diagnose` records the configuration of its diagnosis beside it, in
//! `<run>/config/diagnose.json`: it may weigh the calibration's trajectories against another
//! recording, which must not become the calibration's.

use crate::config::{self, diff, Config, Origin, Resolved};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The record's place in the run directory.
pub const FILE: &str = "config/resolved.json";

/// The record of the latest diagnosis (`demcal diagnose`), in the same format.
pub const DIAGNOSE_FILE: &str = "config/diagnose.json";

/// The configuration file a command reads when given no `--config`.
pub const DEFAULT_CONFIG: &str = "pipeline.yaml";

/// The record of the run directory `root` (the run itself, never a pass's subfolder: every
/// pass of an iterative calibration runs under the one configuration).
pub fn path(root: &Path) -> PathBuf {
    root.join(FILE)
}

/// What `config/resolved.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Record {
    /// The demcal that recorded it.
    pub demcal_version: String,
    /// The configuration file, absolute, and the SHA-256 of its bytes when it was read.
    pub config_file: PathBuf,
    pub config_file_sha256: String,
    /// The `--set` overrides applied to it, in order.
    pub sets: Vec<String>,
    /// The folder the configuration's relative paths (the recording) resolve against.
    pub base_dir: PathBuf,
    /// The `config_sha256` every stage file made under it carries.
    pub config_sha256: String,
    /// The resolved configuration, every key.
    pub config: Config,
}

impl Record {
    /// The record of `cfg`.
    pub fn of(cfg: &Resolved) -> Record {
        let o = cfg.origin();
        Record {
            demcal_version: env!("CARGO_PKG_VERSION").to_string(),
            config_file: o.file.clone(),
            config_file_sha256: o.file_sha256.clone(),
            sets: o.sets.clone(),
            base_dir: o.base_dir.clone(),
            config_sha256: cfg.config_sha256(),
            config: cfg.config.clone(),
        }
    }

    fn origin(&self) -> Origin {
        Origin {
            file: self.config_file.clone(),
            file_sha256: self.config_file_sha256.clone(),
            sets: self.sets.clone(),
            base_dir: self.base_dir.clone(),
        }
    }
}

/// The record of `root`, if it has one. A damaged record is an input error naming it.
pub fn read(root: &Path) -> Result<Option<Record>> {
    read_at(&path(root))
}

pub(crate) fn read_at(p: &Path) -> Result<Option<Record>> {
    let text = match std::fs::read_to_string(p) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(Error::failed(format!(
                "{}: cannot read the run's recorded configuration: {e}",
                p.display()
            )))
        }
    };
    serde_json::from_str(&text).map(Some).map_err(|e| {
        Error::input(format!(
            "{}: not a record of a configuration ({e})",
            p.display()
        ))
    })
}

/// Write `r` to `p` (atomically: a reader sees the old record or the new).
fn write(p: &Path, r: &Record) -> Result<()> {
    let json = serde_json::to_string_pretty(r).map_err(|e| Error::failed(e.to_string()))?;
    crate::store::write_atomically(p, format!("{json}\n").as_bytes())
}

/// The record this command claimed and has not written yet, with where it goes.
static PENDING: Mutex<Option<(PathBuf, Record)>> = Mutex::new(None);

/// Write the record this command claimed, if not yet written: just before its first stage
/// file (`stages::header`), and when it ends well. A command refused before it writes a file
/// (a stale ensemble, a damaged input) so leaves the record of the files there untouched.
pub fn flush() -> Result<()> {
    // Held during the write: no stage file is made before the record it belongs to.
    let mut pending = PENDING.lock().unwrap_or_else(|p| p.into_inner());
    match pending.take() {
        Some((p, r)) => write(&p, &r),
        None => Ok(()),
    }
}

/// For a command about to write stage files into `cfg`'s run directory (holding its lock):
/// refuse a configuration other than the recorded one unless `force`, then claim the record
/// for `cfg` (written by `flush`). Returns `cfg` with `replace_stale` set when `force` was
/// given or the run already recorded this configuration: its files of another are then
/// leftovers of a change forced before, replaced as the stages reach them. A run with no
/// record (made before demcal recorded configurations) gets no such licence.
///
/// A record whose run holds no stage file yet (a first command that failed) is no run to
/// protect. The record is rewritten only when a key other than `run.dir`/`run.threads`
/// changes, so that resuming with another thread count leaves it alone; the jobs of the run's
/// own Slurm chain never rewrite it (their driver did, under its lock).
pub fn claim(cfg: &Resolved, force: bool) -> Result<Resolved> {
    let root = &cfg.root_dir;
    let recorded = match read(root) {
        Ok(r) => r,
        Err(e) if force => {
            eprintln!("demcal: {e}; --force: recording this configuration in its place");
            None
        }
        Err(e) => {
            return Err(Error::input(format!(
                "{e}; pass --force to record this configuration in its place"
            )))
        }
    };
    let mut agreed = false;
    if let Some(r) = &recorded {
        let differ = diff::in_files(&r.config, &cfg.config);
        agreed = differ.is_empty();
        // A job of the run's own Slurm chain goes on under the configuration its driver
        // handed it (e.g. the overrides of diagnose's refinement pass): the driver claimed
        // the run under its lock.
        if !agreed && !force && holds_stage_files(root) && !super::cluster::scripts::in_own_job(cfg)
        {
            return Err(Error::input(format!(
                "{}: the files of this run were made under a different configuration:\n{}\n  pass --force to go on under the given one (the files that depend on what changed are recomputed and replaced as the stages reach them), or --run-dir DIR for a separate run",
                path(root).display(),
                listed(&differ)
            )));
        }
    }
    if !super::cluster::scripts::in_own_job(cfg) {
        pend(path(root), recorded, cfg);
    }
    let mut out = cfg.clone();
    out.replace_stale = force || agreed;
    out.force = force;
    Ok(out)
}

/// For `diagnose` (holding the run's lock, its configuration from `for_reading`): claim the
/// record of the diagnosis, `config/diagnose.json`.
pub fn claim_diagnosis(cfg: &Resolved) -> Result<()> {
    let p = cfg.root_dir.join(DIAGNOSE_FILE);
    // A damaged record of an earlier diagnosis is replaced: the diagnosis is made anew.
    pend(p.clone(), read_at(&p).ok().flatten(), cfg);
    Ok(())
}

/// Claim the record `p` for `cfg` unless `recorded` already says the same in every key but
/// `run.dir`/`run.threads` (a resume with another thread count leaves it alone).
fn pend(p: PathBuf, recorded: Option<Record>, cfg: &Resolved) {
    let stale = recorded
        .as_ref()
        .is_none_or(|r| !diff::in_any_but_placement(&r.config, &cfg.config).is_empty());
    if stale {
        *PENDING.lock().unwrap_or_else(|p| p.into_inner()) = Some((p, Record::of(cfg)));
    }
}

/// The configuration of the run's latest diagnosis, if `diagnose` recorded one: what a report
/// redoes the diagnosis under.
pub fn diagnosis(root: &Path) -> Result<Option<Resolved>> {
    let p = root.join(DIAGNOSE_FILE);
    match read_at(&p)? {
        Some(r) => config::from_record(r.config.clone(), &r.origin(), &p, &[], root).map(Some),
        None => Ok(None),
    }
}

/// What a reader's configuration must share with the one its run recorded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// Every key the stage files depend on (`plot`, `report`, `status`).
    Files,
    /// The keys the DEM trajectories depend on (`diagnose`, which may weigh them against
    /// another recording or noise).
    Trajectories,
}

impl Scope {
    fn differences(self, recorded: &Config, given: &Config) -> Vec<diff::Difference> {
        match self {
            Scope::Files => diff::in_files(recorded, given),
            Scope::Trajectories => diff::in_trajectories(recorded, given),
        }
    }
}

/// The configuration of a command that only reads the run (`plot`, `report`, `status`,
/// `diagnose`): with no `--config`, the run's recorded one (with `sets` applied after its
/// own), or `pipeline.yaml` for a run that has no record. A configuration given explicitly
/// must be the recorded one in every key of `scope`.
pub fn for_reading(
    file: Option<&Path>,
    sets: &[String],
    run_dir: Option<&Path>,
    scope: Scope,
) -> Result<Resolved> {
    let default = Path::new(DEFAULT_CONFIG);
    if let Some(f) = file {
        let cfg = config::load(f, sets, run_dir)?;
        check_given(&cfg, scope, DROP)?;
        return Ok(cfg);
    }
    let root = match run_dir {
        Some(d) => d.to_path_buf(),
        None => default_root(default, sets)?,
    };
    let Some(r) = read(&root).map_err(|e| {
        Error::input(format!(
            "{e}; give the configuration the run was made under with --config/--set"
        ))
    })?
    else {
        return config::load(default, sets, Some(&root));
    };
    let cfg = config::from_record(r.config.clone(), &r.origin(), &path(&root), sets, &root)?;
    refuse_other(&root, &r, &cfg, scope, DROP)?;
    Ok(cfg)
}

/// What a reader given another configuration than the recorded one is told to do.
const DROP: &str = "drop --config/--set to use the recorded one";

/// The run directory of a reader given no `--run-dir`: `run.dir` of `pipeline.yaml`, or, with
/// no `pipeline.yaml` here, the default run directory when it holds a record (a run copied
/// without its configuration).
fn default_root(default: &Path, sets: &[String]) -> Result<PathBuf> {
    match config::load(default, sets, None) {
        Ok(cfg) => Ok(cfg.root_dir),
        Err(e) => {
            let fallback = PathBuf::from(Config::default().run.dir);
            if !default.exists() && path(&fallback).exists() {
                Ok(fallback)
            } else {
                Err(e)
            }
        }
    }
}

/// Refuse `cfg`, given explicitly to a command that reads its run, when the run recorded
/// another configuration; `advice` says what to do instead. A run without a (readable)
/// record is read under `cfg` as before, the files' own checks refusing what does not fit.
pub fn check_given(cfg: &Resolved, scope: Scope, advice: &str) -> Result<()> {
    match read(&cfg.root_dir) {
        Ok(Some(r)) => refuse_other(&cfg.root_dir, &r, cfg, scope, advice),
        _ => Ok(()),
    }
}

fn refuse_other(root: &Path, r: &Record, cfg: &Resolved, scope: Scope, advice: &str) -> Result<()> {
    let differ = scope.differences(&r.config, &cfg.config);
    if differ.is_empty() {
        return Ok(());
    }
    Err(Error::input(format!(
        "{}: the run was made under another configuration than the one given:\n{}\n  {advice}",
        path(root).display(),
        listed(&differ)
    )))
}

/// One indented line per differing key.
fn listed(d: &[diff::Difference]) -> String {
    d.iter()
        .map(|d| format!("  {d}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// True when `root` holds a stage file (an HDF5 file under its final name): the work a
/// configuration change would orphan.
fn holds_stage_files(root: &Path) -> bool {
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "h5") {
                return true;
            }
        }
    }
    false
}
