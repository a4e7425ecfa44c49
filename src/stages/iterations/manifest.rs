//! The manifest of a pass: written before the pass's work starts, it says what the pass
//! draws from (its proposal, fitted to the passes before it) and what pruning compares
//! with. Its bytes are a pure function of the earlier passes' files, so a resumed
//! calibration writes it again with the same bytes; its SHA-256 enters every key of the
//! pass's files.

use crate::config::{IterationScope, Resolved};
use crate::error::{Error, Result};
use crate::filter::Proposal;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What pass `iteration` of the `grains`-grain calibration draws and compares with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub iteration: usize,
    pub grains: usize,
    pub particles: usize,
    pub proposal: Proposal,
    /// The tempering exponent and ESS of the pooled weights the proposal was fitted to, and
    /// the ESS of the pooled posterior at the stated noise before this pass.
    pub beta: f64,
    pub fit_ess: Option<f64>,
    pub posterior_ess: Option<f64>,
    /// Per loading step (index t-1), the best cumulative ln likelihood of the passes before
    /// among particles that finished (pruning's reference; `-inf`: none).
    #[serde(with = "crate::filter::serde_log")]
    pub prune_reference: Vec<f64>,
    /// The keys of the final filter files of the passes it was fitted to.
    pub inputs: Vec<String>,
}

impl Manifest {
    /// The manifest's bytes as written (canonical JSON, a newline at the end).
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut s = serde_json::to_string_pretty(self).map_err(|e| Error::failed(e.to_string()))?;
        s.push('\n');
        Ok(s.into_bytes())
    }
}

/// `<run>/calibration/N<g>/iteration_<k>.json`.
pub fn path(root: &Path, grains: usize, iteration: usize) -> PathBuf {
    root.join("calibration")
        .join(format!("N{grains}"))
        .join(format!("iteration_{iteration:02}.json"))
}

/// Write the manifest (atomically) unless the file already holds these bytes; returns its
/// SHA-256.
pub fn write(root: &Path, m: &Manifest) -> Result<String> {
    let bytes = m.to_bytes()?;
    let p = path(root, m.grains, m.iteration);
    if std::fs::read(&p).ok().as_deref() != Some(&bytes[..]) {
        crate::store::write_atomically(&p, &bytes)?;
    }
    Ok(crate::digest::sha256_hex(&bytes))
}

/// Read the manifest of `scope`, checked against the hash the configuration carries.
pub fn read(cfg: &Resolved, scope: &IterationScope) -> Result<Manifest> {
    let p = path(&cfg.root_dir, scope.grains, scope.number);
    let bytes = std::fs::read(&p).map_err(|e| {
        Error::input(format!(
            "{}: cannot read the manifest of iteration {} ({e}); run `demcal assimilate`, which writes it",
            p.display(),
            scope.number
        ))
    })?;
    let sha = crate::digest::sha256_hex(&bytes);
    if sha != scope.manifest_sha256 {
        return Err(Error::input(format!(
            "{}: changed since this iteration's files were keyed (the passes before it were recomputed); run `demcal assimilate` again",
            p.display()
        )));
    }
    read_bytes(&p, &bytes)
}

/// Parse a manifest file (for `inspect` and the per-step commands).
pub fn read_bytes(p: &Path, bytes: &[u8]) -> Result<Manifest> {
    serde_json::from_slice(bytes).map_err(|e| {
        Error::input(format!(
            "{}: not a demcal iteration manifest ({e})",
            p.display()
        ))
    })
}

/// The configuration of pass `iteration` of the `grains`-grain calibration, from its
/// manifest on disk (pass 1: the configuration itself).
pub fn pass_config(cfg: &Resolved, grains: usize, iteration: usize) -> Result<Resolved> {
    if iteration <= 1 {
        return Ok(cfg.clone());
    }
    if iteration > cfg.config.filter.iterations {
        return Err(Error::input(format!(
            "--iteration {iteration}: expected 1..={} (filter.iterations)",
            cfg.config.filter.iterations
        )));
    }
    let p = path(&cfg.root_dir, grains, iteration);
    let bytes = std::fs::read(&p).map_err(|e| {
        Error::input(format!(
            "{}: cannot read the manifest of iteration {iteration} ({e}); the passes before it must finish first (`demcal assimilate`)",
            p.display()
        ))
    })?;
    let m = read_bytes(&p, &bytes)?;
    if m.grains != grains || m.iteration != iteration {
        return Err(Error::input(format!(
            "{}: the manifest of N{} iteration {}, expected N{grains} iteration {iteration}",
            p.display(),
            m.grains,
            m.iteration
        )));
    }
    Ok(cfg.for_iteration(iteration, grains, &crate::digest::sha256_hex(&bytes)))
}
