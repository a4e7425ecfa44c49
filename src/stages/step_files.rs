//! The two files of a loading step, written by one writer in particle order: the outcomes
//! (`compact|shear/N<g>/step_<t>.h5`, one column per quantity) and the DEM states
//! (`states/N<g>/step_<t>.h5`, one group per particle). The same writer makes the whole step
//! (every particle) and a part of it (particles a..b, `step_<t>.part_<a>-<b>.h5`), so a merge
//! of parts goes through exactly the calls a whole run makes and gives the same bytes. A local
//! assimilation that keeps its simulations in memory writes the states only at the steps it
//! retains (`with_states: false` otherwise); the outcomes are the same bytes either way.

use super::layout;
use super::records::{self, Outcome};
use crate::config::Resolved;
use crate::dem::snapshot::Snapshot;
use crate::error::{Error, Result};
use crate::store::Writer;
use std::ops::Range;
use std::path::PathBuf;

/// Which particles a pair of step files holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Extent {
    /// Every particle of the ensemble.
    Whole,
    /// Particles a..b (b excluded), written to part files.
    Part(Range<usize>),
}

impl Extent {
    /// The particles covered, for an ensemble of `n`.
    pub fn range(&self, n: usize) -> Range<usize> {
        match self {
            Extent::Whole => 0..n,
            Extent::Part(r) => r.clone(),
        }
    }
}

/// The stage recorded in an outcomes file (`compact`, `shear`, or `compact-part`, `shear-part`).
pub fn outcomes_stage(step: usize, part: bool) -> &'static str {
    match (step == 0, part) {
        (true, false) => "compact",
        (false, false) => "shear",
        (true, true) => "compact-part",
        (false, true) => "shear-part",
    }
}

/// The stage recorded in a states file.
pub fn states_stage(part: bool) -> &'static str {
    if part {
        "states-part"
    } else {
        "states"
    }
}

/// The outcomes file of step t (whole or part).
pub fn outcomes_path(cfg: &Resolved, grains: usize, step: usize, extent: &Extent) -> PathBuf {
    let whole = layout::outcomes_file(cfg, grains, step);
    match extent {
        Extent::Whole => whole,
        Extent::Part(r) => layout::part_file(&whole, r),
    }
}

/// The states file of step t (whole or part).
pub fn states_path(cfg: &Resolved, grains: usize, step: usize, extent: &Extent) -> PathBuf {
    let whole = layout::states_file(cfg, grains, step);
    match extent {
        Extent::Whole => whole,
        Extent::Part(r) => layout::part_file(&whole, r),
    }
}

/// The group of particle i in a states file.
pub fn particle_group(i: usize) -> String {
    format!("particle_{i:05}")
}

/// The outcomes and states files of one loading step being written, particle after particle.
pub struct StepFiles {
    out: Writer,
    states: Option<Writer>,
    range: Range<usize>,
    outcomes: Vec<Outcome>,
}

impl StepFiles {
    /// Start both files of step `step` for `extent` of an ensemble of `particles`, under input
    /// key `key`. Root attributes: `step`, `grains`, `particles` (the ensemble's size) and, for
    /// a part, `particle_start`, `particle_end` (excluded).
    pub fn create(
        cfg: &Resolved,
        grains: usize,
        step: usize,
        key: &str,
        particles: usize,
        extent: &Extent,
    ) -> Result<StepFiles> {
        Self::create_with(cfg, grains, step, key, particles, extent, true)
    }

    /// As `create`; with `with_states: false`, the outcomes file only.
    pub fn create_with(
        cfg: &Resolved,
        grains: usize,
        step: usize,
        key: &str,
        particles: usize,
        extent: &Extent,
        with_states: bool,
    ) -> Result<StepFiles> {
        let range = extent.range(particles);
        let part = matches!(extent, Extent::Part(_));
        let out = Writer::create(
            &outcomes_path(cfg, grains, step, extent),
            &super::header(cfg, outcomes_stage(step, part), key)?,
        )?;
        let states = if with_states {
            Some(Writer::create(
                &states_path(cfg, grains, step, extent),
                &super::header(cfg, states_stage(part), key)?,
            )?)
        } else {
            None
        };
        for w in std::iter::once(&out).chain(states.as_ref()) {
            w.root().u64_attr("step", step as u64)?;
            w.root().u64_attr("grains", grains as u64)?;
            w.root().u64_attr("particles", particles as u64)?;
            if part {
                w.root().u64_attr("particle_start", range.start as u64)?;
                w.root().u64_attr("particle_end", range.end as u64)?;
            }
        }
        Ok(StepFiles {
            out,
            states,
            outcomes: Vec::with_capacity(range.len()),
            range,
        })
    }

    /// The particle the next `push` is for.
    pub fn next_particle(&self) -> usize {
        self.range.start + self.outcomes.len()
    }

    /// The next particle's outcome and, when it has one, its DEM state.
    pub fn push(&mut self, outcome: Outcome, state: Option<&Snapshot>) -> Result<()> {
        let i = self.next_particle();
        if i >= self.range.end {
            return Err(Error::failed(format!(
                "internal: particle {i} beyond the particles {}..{} of this file",
                self.range.start, self.range.end
            )));
        }
        match (state, &self.states) {
            (Some(s), Some(w)) => records::write_snapshot(&w.root().group(&particle_group(i))?, s)?,
            (Some(_), None) => {
                return Err(Error::failed(format!(
                    "internal: a state for particle {i} but no states file"
                )))
            }
            (None, _) => {}
        }
        self.outcomes.push(outcome);
        Ok(())
    }

    /// Write the outcomes and rename both files into place (states first: an outcomes file
    /// written with states always has them beside it). Returns the outcomes file and outcomes.
    pub fn commit(self) -> Result<(PathBuf, Vec<Outcome>)> {
        if self.outcomes.len() != self.range.len() {
            return Err(Error::failed(format!(
                "internal: {} outcomes for the particles {}..{}",
                self.outcomes.len(),
                self.range.start,
                self.range.end
            )));
        }
        records::write_outcomes(&self.out.root(), &self.outcomes)?;
        if let Some(w) = self.states {
            w.commit()?;
        }
        let path = self.out.commit()?;
        Ok((path, self.outcomes))
    }
}
