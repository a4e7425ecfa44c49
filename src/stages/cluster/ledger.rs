//! The job ledger, `<run>/slurm/ledger.json`: every job the Slurm driver submitted and what
//! became of it, so that a stopped driver started again follows the jobs still queued instead
//! of submitting them twice. A submission is written down before `sbatch` runs (by its job
//! name, unique in the run) and its id after: a driver killed in between finds the job by
//! name. The step files stay the contract; the ledger only remembers jobs.

use crate::error::{Error, Result};
use crate::store;
use crate::store::lock::{process_alive, this_host};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

pub const VERSION: u32 = 1;

/// What became of a submitted job, as far as the driver has seen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum State {
    /// Submitted; pending or running.
    Active,
    /// Ended with exit code 0 (or its output was found on disk).
    Completed,
    /// Ended otherwise: failed, cancelled, timed out, lost. Counts against the retries.
    Failed,
    /// Cancelled by the driver because it could never run (its dependency failed); not counted.
    Withdrawn,
}

/// One submission of a chunk's array task or of a step's merge job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Attempt {
    /// `123_4` (task 4 of array job 123) or `124`.
    pub job: String,
    pub state: State,
    /// Slurm's reason for a failure, or why the driver withdrew it.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
}

impl Attempt {
    pub fn active(job: String) -> Attempt {
        Attempt {
            job,
            state: State::Active,
            reason: String::new(),
        }
    }
    pub fn set(&mut self, state: State, reason: impl Into<String>) {
        self.state = state;
        self.reason = reason.into();
    }
}

/// The particles of one array task and its attempts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Chunk {
    /// First particle and one past the last.
    pub particles: [usize; 2],
    pub attempts: Vec<Attempt>,
    /// Set once the retries are spent: the reason its particles were recorded as failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

impl Chunk {
    pub fn range(&self) -> Range<usize> {
        self.particles[0]..self.particles[1]
    }
    pub fn active(&self) -> Option<&Attempt> {
        self.attempts.iter().find(|a| a.state == State::Active)
    }
    pub fn completed(&self) -> bool {
        self.attempts.iter().any(|a| a.state == State::Completed)
    }
    pub fn failures(&self) -> usize {
        self.attempts
            .iter()
            .filter(|a| a.state == State::Failed)
            .count()
    }
    /// Nothing more to run: done, recorded as failed, or running now.
    pub fn settled_or_active(&self) -> bool {
        self.failure.is_some() || self.completed() || self.active().is_some()
    }
}

/// The jobs of one loading step of one grain count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepJobs {
    pub particles_per_task: usize,
    pub chunks: Vec<Chunk>,
    /// Merge-and-filter jobs, in order.
    pub merges: Vec<Attempt>,
}

impl StepJobs {
    /// Chunks of `per_task` particles over an ensemble of `n`.
    pub fn new(n: usize, per_task: usize) -> StepJobs {
        let per_task = per_task.max(1);
        let chunks = (0..n)
            .step_by(per_task)
            .map(|a| Chunk {
                particles: [a, (a + per_task).min(n)],
                attempts: Vec::new(),
                failure: None,
            })
            .collect();
        StepJobs {
            particles_per_task: per_task,
            chunks,
            merges: Vec::new(),
        }
    }
    pub fn active_merge(&self) -> Option<&Attempt> {
        self.merges.iter().find(|a| a.state == State::Active)
    }
    pub fn merge_failures(&self) -> usize {
        self.merges
            .iter()
            .filter(|a| a.state == State::Failed)
            .count()
    }
    /// Every attempt of the step, chunks then merges.
    pub fn attempts_mut(&mut self) -> impl Iterator<Item = &mut Attempt> {
        self.chunks
            .iter_mut()
            .flat_map(|c| c.attempts.iter_mut())
            .chain(self.merges.iter_mut())
    }
    pub fn attempts(&self) -> impl Iterator<Item = &Attempt> {
        self.chunks
            .iter()
            .flat_map(|c| c.attempts.iter())
            .chain(self.merges.iter())
    }
}

/// A submission written down before `sbatch` ran.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InFlight {
    pub name: String,
    pub grains: usize,
    pub step: usize,
    /// Chunk indices of an array submission; absent for a merge job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chunks: Option<Vec<usize>>,
}

/// The ledger of one run directory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ledger {
    pub version: u32,
    /// The configuration of the jobs (the files' config_sha256).
    pub config_sha256: String,
    /// Job names start with `demcal-<tag>-` (the tag names the run directory).
    pub tag: String,
    /// Submissions so far (numbers the job names).
    pub submissions: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub in_flight: Option<InFlight>,
    /// Per grain count, per loading step.
    pub chains: BTreeMap<usize, BTreeMap<usize, StepJobs>>,
    /// The text last written, so that an unchanged ledger is not written again.
    #[serde(skip)]
    saved: String,
}

impl Ledger {
    pub fn new(config_sha256: &str, tag: &str) -> Ledger {
        Ledger {
            version: VERSION,
            config_sha256: config_sha256.to_string(),
            tag: tag.to_string(),
            submissions: 0,
            in_flight: None,
            chains: BTreeMap::new(),
            saved: String::new(),
        }
    }

    pub fn path(slurm_dir: &Path) -> PathBuf {
        slurm_dir.join("ledger.json")
    }

    /// The ledger at `path`, if there is one.
    pub fn load(path: &Path) -> Result<Option<Ledger>> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => {
                return Err(Error::failed(format!(
                    "{}: cannot read: {e}",
                    path.display()
                )))
            }
        };
        let l: Ledger = serde_json::from_str(&text).map_err(|e| {
            Error::input(format!(
                "{}: not a demcal job ledger ({e}); if no job of this run is queued, delete it",
                path.display()
            ))
        })?;
        if l.version != VERSION {
            return Err(Error::input(format!(
                "{}: ledger version {} (this demcal writes {VERSION}); if no job of this run is queued, delete it",
                path.display(),
                l.version
            )));
        }
        Ok(Some(l))
    }

    /// Write the ledger atomically (when it changed since the last write).
    pub fn save(&mut self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::failed(e.to_string()))?;
        if text != self.saved || !path.exists() {
            store::write_atomically(path, format!("{text}\n").as_bytes())?;
            self.saved = text;
        }
        Ok(())
    }

    pub fn step(&self, grains: usize, step: usize) -> Option<&StepJobs> {
        self.chains.get(&grains)?.get(&step)
    }

    pub fn step_mut(&mut self, grains: usize, step: usize) -> Option<&mut StepJobs> {
        self.chains.get_mut(&grains)?.get_mut(&step)
    }

    /// Every attempt Slurm may still be running.
    pub fn active_jobs(&self) -> Vec<String> {
        self.chains
            .values()
            .flat_map(|c| c.values())
            .flat_map(|s| s.attempts())
            .filter(|a| a.state == State::Active)
            .map(|a| a.job.clone())
            .collect()
    }
}

/// `<run>/slurm/driver.lock`: one driver per run directory.
pub struct DriverLock {
    path: PathBuf,
}

impl DriverLock {
    /// Take the lock, or say which driver holds it. A lock left by a driver that died on this
    /// host is taken over.
    pub fn acquire(slurm_dir: &Path) -> Result<DriverLock> {
        let path = slurm_dir.join("driver.lock");
        let me = serde_json::json!({ "pid": std::process::id(), "host": this_host() });
        for _ in 0..3 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    use std::io::Write;
                    f.write_all(format!("{me}\n").as_bytes()).map_err(|e| {
                        Error::failed(format!("{}: cannot write: {e}", path.display()))
                    })?;
                    return Ok(DriverLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let held: serde_json::Value = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|t| serde_json::from_str(&t).ok())
                        .unwrap_or_default();
                    let pid = held["pid"].as_u64().unwrap_or(0);
                    let host = held["host"].as_str().unwrap_or("").to_string();
                    let alive = pid != 0 && process_alive(pid);
                    if host == this_host() && !alive {
                        let _ = std::fs::remove_file(&path);
                        continue;
                    }
                    return Err(Error::input(format!(
                        "{}: another Slurm driver (pid {pid} on host {host:?}) follows this run directory; if it is no longer running, delete the lock",
                        path.display()
                    )));
                }
                Err(e) => {
                    return Err(Error::failed(format!(
                        "{}: cannot create: {e}",
                        path.display()
                    )))
                }
            }
        }
        Err(Error::failed(format!(
            "{}: cannot take the lock",
            path.display()
        )))
    }
}

impl Drop for DriverLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_cover_the_ensemble() {
        let s = StepJobs::new(10, 4);
        let r: Vec<[usize; 2]> = s.chunks.iter().map(|c| c.particles).collect();
        assert_eq!(r, vec![[0, 4], [4, 8], [8, 10]]);
        assert_eq!(StepJobs::new(3, 1).chunks.len(), 3);
    }

    #[test]
    fn round_trip_and_counts() {
        let mut l = Ledger::new("abc", "t");
        let mut s = StepJobs::new(4, 2);
        s.chunks[0].attempts.push(Attempt::active("5_0".into()));
        s.chunks[1].attempts.push(Attempt {
            job: "5_1".into(),
            state: State::Failed,
            reason: "CANCELLED".into(),
        });
        l.chains.entry(200).or_default().insert(3, s);
        let text = serde_json::to_string(&l).unwrap();
        let back: Ledger = serde_json::from_str(&text).unwrap();
        assert_eq!(back, l);
        let s = back.step(200, 3).unwrap();
        assert_eq!(s.chunks[1].failures(), 1);
        assert!(s.chunks[0].settled_or_active() && !s.chunks[1].settled_or_active());
        assert_eq!(back.active_jobs(), vec!["5_0".to_string()]);
    }

    #[test]
    fn the_lock_is_exclusive_and_released() {
        let dir = tempfile::tempdir().unwrap();
        let a = DriverLock::acquire(dir.path()).unwrap();
        assert!(DriverLock::acquire(dir.path()).is_err());
        drop(a);
        let _b = DriverLock::acquire(dir.path()).unwrap();
    }

    #[test]
    fn a_lock_left_by_a_dead_driver_is_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        let stale = serde_json::json!({ "pid": 4_000_000_000u64, "host": this_host() });
        std::fs::write(dir.path().join("driver.lock"), stale.to_string()).unwrap();
        assert!(DriverLock::acquire(dir.path()).is_ok());
    }
}
