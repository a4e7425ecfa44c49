//! The loading steps of a local `demcal assimilate` with every particle's simulation kept in
//! memory from one step to the next. The states file of a step is written only where it is
//! retained (`run.keep_state_every`) and at the last step of an invocation, so a shear step
//! costs its DEM work and its outcomes; a crash resumes from the latest states on disk and
//! recomputes the steps after them (deterministic: the same bytes). The per-step commands
//! (`demcal compact`, `demcal shear --step t`) and the Slurm executor go through
//! `dem_steps::run_extent` instead, which reads and writes the states at every step.

use super::dem_steps::{self, Start, StepSummary, StepWriter};
use super::layout;
use super::parallel::progress;
use super::step_files::Extent;
use crate::config::Resolved;
use crate::error::{Error, Result};
use std::time::Instant;

/// Every particle between two loading steps.
pub struct Resident {
    /// The loading step to run next.
    next: usize,
    starts: Vec<Start>,
    /// Each particle's wall seconds at the step before `next`: the order of the next one.
    wall: Vec<f64>,
}

impl Resident {
    /// Before the compaction: every particle of an ensemble of `n` starts from the packing.
    pub fn before_compaction(n: usize) -> Resident {
        Resident {
            next: 0,
            starts: (0..n).map(|_| Start::Compact).collect(),
            wall: Vec::new(),
        }
    }

    /// Restored from the outcomes and states files of loading step `step`.
    pub fn restore(cfg: &Resolved, grains: usize, step: usize) -> Result<Resident> {
        let starts = dem_steps::restore_starts(cfg, grains, step)?;
        let wall = dem_steps::previous_wall(cfg, grains, step + 1, starts.len());
        Ok(Resident {
            next: step + 1,
            starts,
            wall,
        })
    }

    /// The loading step to run next.
    pub fn next(&self) -> usize {
        self.next
    }

    /// Stop the particles the filter pruned after the step just run.
    pub fn prune(&mut self, pruned: &[(usize, String)]) {
        dem_steps::prune_starts(&mut self.starts, pruned, self.next.saturating_sub(1));
    }

    /// Run the next loading step for every particle, longest first, and write its outcomes
    /// file and, with `with_states`, its states file.
    pub fn advance(
        &mut self,
        cfg: &Resolved,
        grains: usize,
        ensemble: &super::sample::Ensemble,
        with_states: bool,
    ) -> Result<StepSummary> {
        let started = Instant::now();
        let step = self.next;
        let base = dem_steps::step_base_of(cfg, grains, step, true, ensemble.clone())?;
        let n = base.ensemble.parameters.len();
        if self.starts.len() != n {
            return Err(Error::failed(format!(
                "internal: {} particles in memory, the ensemble has {n}",
                self.starts.len()
            )));
        }
        let mut w = StepWriter::create(cfg, grains, step, &base, Extent::Whole, with_states)?;
        let pb = progress(n as u64, &format!("N{grains} step {step:>3}"));
        let starts = std::mem::take(&mut self.starts)
            .into_iter()
            .enumerate()
            .collect();
        let done = dem_steps::advance_particles(
            cfg,
            &base,
            step,
            starts,
            &self.wall,
            (true, with_states),
            &pb,
        )?;
        pb.finish_and_clear();
        self.wall = done.iter().map(|d| d.wall_s).collect();
        self.starts = w.push(done)?;
        self.next = step + 1;
        w.commit(started, serde_json::json!({ "resident": true }))
    }
}

/// True when the states of loading step t are kept for good (`run.keep_state_every`).
pub fn retained(cfg: &Resolved, step: usize) -> bool {
    step % cfg.config.run.keep_state_every.max(1) == 0
}

/// The steps among 0..=`last` whose states file is on disk for this configuration.
pub fn kept_states(cfg: &Resolved, grains: usize, compact_key: &str, last: usize) -> Vec<usize> {
    (0..=last)
        .filter(|&s| dem_steps::open_states(cfg, grains, compact_key, s).is_ok())
        .collect()
}

/// The latest step s <= `before` whose states file is on disk for this configuration.
pub fn latest_states(
    cfg: &Resolved,
    grains: usize,
    compact_key: &str,
    before: usize,
) -> Option<usize> {
    (0..=before)
        .rev()
        .find(|&s| dem_steps::open_states(cfg, grains, compact_key, s).is_ok())
}

/// Delete the states of the steps before `step` that are not retained: once the states of
/// `step` are on disk, the latest before it is no longer needed to resume.
pub fn prune_below(cfg: &Resolved, grains: usize, step: usize) {
    for s in (1..step).filter(|&s| !retained(cfg, s)) {
        let _ = std::fs::remove_file(layout::states_file(cfg, grains, s));
    }
}

/// The refusal of `--from-step f` when the states of step f-1 are not on disk: which are.
pub fn not_kept(cfg: &Resolved, grains: usize, compact_key: &str, from: usize, e: Error) -> Error {
    let kept = kept_states(cfg, grains, compact_key, cfg.program.steps());
    let list = if kept.is_empty() {
        "none".to_string()
    } else {
        kept.iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    Error::input(format!(
        "{e}\n  --from-step {from} continues from the DEM states of step {}, which are not kept: \
         states of N{grains} are on disk for steps {list} (every run.keep_state_every = {}-th \
         and the last of a run); use --from-step s+1 for one of those s",
        from - 1,
        cfg.config.run.keep_state_every.max(1)
    ))
}
