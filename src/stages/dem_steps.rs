//! `demcal compact` (loading step 0) and `demcal shear --step t`: every particle's DEM one
//! loading step on, in parallel, written by one writer in particle order; with
//! `--particles a..b`, particles a..b only, into part files (`parts::merge` joins them).

use super::layout;
use super::parallel::{map_longest_first, progress};
use super::records::{self, Outcome};
use super::sample::{self, Ensemble};
use super::setup;
use super::specimen::{self, CompactionFailure};
use super::step_files::{self, Extent, StepFiles};
use crate::config::Resolved;
use crate::dem::simulation::Simulation;
use crate::dem::snapshot::Snapshot;
use crate::dem::triaxial;
use crate::error::{Error, Result};
use crate::store::{self, Expect, Reader};
use std::ops::Range;
use std::path::PathBuf;
use std::time::Instant;

/// Particles processed together from files: bounds the states held in memory at once.
const CHUNK: usize = 64;

/// What a loading step produced, for reports.
pub struct StepSummary {
    pub step: usize,
    pub outcomes: Vec<Outcome>,
    pub wall_s: f64,
    pub path: PathBuf,
}

/// The compact key of this configuration and grain count (reads the packing's header).
pub fn compact_key(cfg: &Resolved, grains: usize) -> Result<String> {
    let path = crate::store::packing_file::path(&cfg.root_dir, grains);
    let r = Reader::open(
        &path,
        &Expect {
            stage: "prepare",
            inputs_sha256: None,
            rerun: "demcal prepare",
            step: None,
        },
    )?;
    Ok(layout::compact_key(cfg, &r.header.inputs_sha256))
}

/// The key a step's files must carry.
pub fn step_key(cfg: &Resolved, compact_key: &str, step: usize) -> String {
    if step == 0 {
        compact_key.to_string()
    } else {
        layout::shear_key(cfg, compact_key, step)
    }
}

/// True when step t's outcomes exist and belong to this configuration (its states are
/// written before its outcomes, so they exist too unless the retention policy pruned them).
pub fn is_done(cfg: &Resolved, grains: usize, compact_key: &str, step: usize) -> bool {
    let stage = if step == 0 { "compact" } else { "shear" };
    let key = step_key(cfg, compact_key, step);
    Reader::open(
        &layout::outcomes_file(cfg, grains, step),
        &Expect {
            stage,
            inputs_sha256: Some(&key),
            rerun: "",
            step: Some(step),
        },
    )
    .is_ok()
}

/// Read the outcomes of step t, checked against the configuration.
pub fn read_outcomes(
    cfg: &Resolved,
    grains: usize,
    compact_key: &str,
    step: usize,
) -> Result<Vec<Outcome>> {
    let (stage, rerun) = if step == 0 {
        ("compact", "demcal compact".to_string())
    } else {
        ("shear", format!("demcal shear --step {step}"))
    };
    let key = step_key(cfg, compact_key, step);
    let r = Reader::open(
        &layout::outcomes_file(cfg, grains, step),
        &Expect {
            stage,
            inputs_sha256: Some(&key),
            rerun: &rerun,
            step: Some(step),
        },
    )?;
    records::read_outcomes(&r)
}

/// What every particle of a loading step shares: the ensemble, the input key of the step's
/// files and, at step 0, the packing.
pub(crate) struct StepBase {
    pub ensemble: Ensemble,
    pub key: String,
    pub packing: Option<crate::packing::Packing>,
}

/// Read the base of loading step `step`; `simulate: false` skips the packing.
pub(crate) fn step_base(
    cfg: &Resolved,
    grains: usize,
    step: usize,
    simulate: bool,
) -> Result<StepBase> {
    // A later pass's ensemble is drawn from its manifest the first time it is needed.
    let ensemble = match cfg.iteration {
        None => sample::load(cfg)?,
        Some(_) => sample::load_or_run(cfg)?,
    };
    step_base_of(cfg, grains, step, simulate, ensemble)
}

/// The base of loading step `step` for an ensemble already in memory.
pub(crate) fn step_base_of(
    cfg: &Resolved,
    grains: usize,
    step: usize,
    simulate: bool,
    ensemble: Ensemble,
) -> Result<StepBase> {
    let ckey = compact_key(cfg, grains)?;
    // Step 0 compacts from the packing, and so does the first step of every later test of
    // a joint calibration.
    let starts_from_packing = step == 0 || cfg.program.starts_later_test(step).is_some();
    let packing = if starts_from_packing && simulate {
        Some(super::prepare::load(cfg, grains)?)
    } else {
        None
    };
    Ok(StepBase {
        ensemble,
        key: step_key(cfg, &ckey, step),
        packing,
    })
}

/// Per particle, its outcome at the step before loading step `step` (none at step 0) and,
/// with `simulate`, the states file to restore it from.
fn previous(
    cfg: &Resolved,
    grains: usize,
    step: usize,
    n: usize,
    simulate: bool,
) -> Result<(Vec<Option<Outcome>>, Option<Reader>)> {
    if step == 0 {
        return Ok((vec![None; n], None));
    }
    let ckey = compact_key(cfg, grains)?;
    let prev = read_outcomes(cfg, grains, &ckey, step - 1).map_err(|e| {
        Error::input(format!(
            "{e}\n  loading step {step} continues from step {}: run it first",
            step - 1
        ))
    })?;
    if prev.len() != n {
        return Err(Error::input(format!(
            "loading step {}: {} particles, the ensemble has {n}",
            step - 1,
            prev.len()
        )));
    }
    let states = if simulate {
        let r = open_states(cfg, grains, &ckey, step - 1).map_err(|e| {
            Error::input(format!(
                "{e}\n  (states are kept for the latest step and every run.keep_state_every-th)"
            ))
        })?;
        Some(r)
    } else {
        None
    };
    Ok((prev.into_iter().map(Some).collect(), states))
}

/// The states file of step t, checked against the configuration.
pub(crate) fn open_states(
    cfg: &Resolved,
    grains: usize,
    compact_key: &str,
    step: usize,
) -> Result<Reader> {
    let rerun = format!("demcal shear --step {step}");
    Reader::open(
        &layout::states_file(cfg, grains, step),
        &Expect {
            stage: "states",
            inputs_sha256: Some(&step_key(cfg, compact_key, step)),
            rerun: &rerun,
            step: Some(step),
        },
    )
}

/// What one particle starts a loading step from.
pub(crate) enum Start {
    /// Failed at an earlier step (or its state could not be restored): recorded as failed.
    Failed { reason: String, loading_step: usize },
    /// Stopped by the pruning rule after `after_step`: recorded as pruned, never run again.
    Pruned { after_step: usize, reason: String },
    /// Its simulation after the step before.
    Sim(Box<Simulation>),
    /// Loading step 0: compaction from the packing.
    Compact,
}

impl Start {
    /// How a particle with `outcome` and (when ok) simulation `sim` starts the next step.
    pub(crate) fn after(outcome: &Outcome, sim: Option<Box<Simulation>>, step: usize) -> Start {
        match (outcome, sim) {
            (
                Outcome::Failed {
                    reason,
                    loading_step,
                },
                _,
            ) => Start::Failed {
                reason: reason.clone(),
                loading_step: *loading_step,
            },
            (Outcome::Pruned { after_step, reason }, _) => Start::Pruned {
                after_step: *after_step,
                reason: reason.clone(),
            },
            (Outcome::Ok(_), Some(sim)) => Start::Sim(sim),
            (Outcome::Ok(_), None) => Start::Failed {
                reason: "no state to continue from".into(),
                loading_step: step + 1,
            },
        }
    }
}

/// How particle i starts loading step `step`, from its outcome at the step before and the
/// states file of that step (read here: HDF5 is serialised anyway).
fn start_of(previous: &Option<Outcome>, states: Option<&Reader>, i: usize, step: usize) -> Start {
    match (previous, states) {
        (None, _) if step == 0 => Start::Compact,
        (Some(o @ (Outcome::Failed { .. } | Outcome::Pruned { .. })), _) => {
            Start::after(o, None, step)
        }
        (Some(Outcome::Ok(_)), Some(r)) => {
            match records::read_snapshot(r, &step_files::particle_group(i)).and_then(|s| {
                Simulation::restore(&s)
                    .map_err(|e| Error::input(format!("{}: particle {i}: {e}", r.path.display())))
            }) {
                Ok(sim) => Start::Sim(Box::new(sim)),
                Err(e) => Start::Failed {
                    reason: e.to_string(),
                    loading_step: step,
                },
            }
        }
        _ => Start::Failed {
            reason: "no state to continue from".into(),
            loading_step: step,
        },
    }
}

/// How every particle starts the loading step after `step`, restored from its files (the
/// particles the filter pruned after `step` start pruned).
pub(crate) fn restore_starts(cfg: &Resolved, grains: usize, step: usize) -> Result<Vec<Start>> {
    let n = sample::load(cfg)?.parameters.len();
    let (prev, states) = previous(cfg, grains, step + 1, n, true)?;
    let mut starts: Vec<Start> = prev
        .iter()
        .enumerate()
        .map(|(i, p)| start_of(p, states.as_ref(), i, step + 1))
        .collect();
    prune_starts(&mut starts, &pruned_after(cfg, grains, step)?, step);
    Ok(starts)
}

/// The particles the filter of `step` pruned, with the reason (none without pruning).
pub(crate) fn pruned_after(
    cfg: &Resolved,
    grains: usize,
    step: usize,
) -> Result<Vec<(usize, String)>> {
    if cfg.config.filter.pruning.is_none() || step == 0 {
        return Ok(Vec::new());
    }
    let ckey = compact_key(cfg, grains)?;
    super::filter_step::read_pruned(cfg, grains, &ckey, step).map_err(|e| {
        Error::input(format!(
            "{e}\n  with filter.pruning, loading step {} starts from the weights of step {step}: run `demcal filter --step {step}` first",
            step + 1
        ))
    })
}

/// Stop the `pruned` particles (index, reason) after `step`.
pub(crate) fn prune_starts(starts: &mut [Start], pruned: &[(usize, String)], step: usize) {
    for (i, reason) in pruned {
        if let Some(s) = starts.get_mut(*i) {
            if matches!(s, Start::Sim(_)) {
                *s = Start::Pruned {
                    after_step: step,
                    reason: reason.clone(),
                };
            }
        }
    }
}

/// What one particle ended a loading step with.
pub(crate) struct Done {
    pub outcome: Outcome,
    /// Its simulation, when asked to keep it (ok particles only).
    pub sim: Option<Box<Simulation>>,
    /// Its state, when asked for it (ok particles only).
    pub snapshot: Option<Snapshot>,
    /// Wall seconds of its DEM work (the state snapshot excluded).
    pub wall_s: f64,
}

/// Run loading step `step` for `starts` (ensemble index, start) on `run.threads` threads,
/// the largest `cost` (one per start) first; results in the order of `starts`. `keep`:
/// return the simulations; `snapshot`: return their states.
pub(crate) fn advance_particles(
    cfg: &Resolved,
    base: &StepBase,
    step: usize,
    starts: Vec<(usize, Start)>,
    cost: &[f64],
    (keep, snapshot): (bool, bool),
    pb: &indicatif::ProgressBar,
) -> Result<Vec<Done>> {
    let done = map_longest_first(cfg.config.run.threads, starts, cost, pb, |(i, start)| {
        let t0 = Instant::now();
        let (outcome, sim) = match start {
            Start::Failed {
                reason,
                loading_step,
            } => (
                Outcome::Failed {
                    reason,
                    loading_step,
                },
                None,
            ),
            Start::Pruned { after_step, reason } => (Outcome::Pruned { after_step, reason }, None),
            Start::Sim(sim) => match (cfg.program.starts_later_test(step), &base.packing) {
                (None, _) => advance(cfg, *sim, step),
                // The test before is over: this test starts again from the packing.
                (Some(t), Some(p)) => {
                    let sigma = t.confining_stress_pa;
                    match compact(cfg, p, &base.ensemble, i, sigma) {
                        (Outcome::Ok(_), Some(sim)) => advance(cfg, sim, step),
                        (Outcome::Failed { reason, .. }, _) => (
                            Outcome::Failed {
                                reason: format!("compaction of test {}: {reason}", t.label),
                                loading_step: step,
                            },
                            None,
                        ),
                        (o, _) => (o, None),
                    }
                }
                (Some(_), None) => (
                    Outcome::Failed {
                        reason: "no packing to start the next test from".into(),
                        loading_step: step,
                    },
                    None,
                ),
            },
            Start::Compact => match base.packing.as_ref() {
                Some(p) => compact(
                    cfg,
                    p,
                    &base.ensemble,
                    i,
                    cfg.program.tests[0].confining_stress_pa,
                ),
                None => (
                    Outcome::Failed {
                        reason: "no state to continue from".into(),
                        loading_step: step,
                    },
                    None,
                ),
            },
        };
        let wall_s = t0.elapsed().as_secs_f64();
        Done {
            outcome,
            snapshot: sim.as_ref().filter(|_| snapshot).map(|s| s.snapshot()),
            sim: sim.filter(|_| keep).map(Box::new),
            wall_s,
        }
    })?;
    if store::crash_hook("DEMCAL_TEST_DIE_IN_STEP", step) {
        // Test hook: a crash in the middle of a loading step, particles done, none written.
        std::process::abort();
    }
    Ok(done)
}

/// Each particle's wall seconds at the step before `step` (from its timing sidecar), the
/// order to run them in; empty when unknown (step 0, a merged or missing sidecar).
pub(crate) fn previous_wall(cfg: &Resolved, grains: usize, step: usize, n: usize) -> Vec<f64> {
    let Some(before) = step.checked_sub(1) else {
        return Vec::new();
    };
    let path = layout::timing_file(&layout::outcomes_file(cfg, grains, before));
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|t| {
            let w: Vec<f64> = t["particle_wall_s"]
                .as_array()?
                .iter()
                .map(|x| x.as_f64().unwrap_or(0.0))
                .collect();
            (w.len() == n).then_some(w)
        })
        .unwrap_or_default()
}

/// A loading step's files being written: results pushed in particle order, then committed
/// with the timing sidecar.
pub(crate) struct StepWriter {
    files: StepFiles,
    step: usize,
    wall: Vec<f64>,
    timing: serde_json::Value,
}

impl StepWriter {
    /// Start the files of `step` (`with_states`: the states file too).
    pub(crate) fn create(
        cfg: &Resolved,
        grains: usize,
        step: usize,
        base: &StepBase,
        extent: Extent,
        with_states: bool,
    ) -> Result<StepWriter> {
        let n = base.ensemble.parameters.len();
        let files = StepFiles::create_with(cfg, grains, step, &base.key, n, &extent, with_states)?;
        let part = matches!(extent, Extent::Part(_));
        let mut timing = serde_json::json!({
            "stage": step_files::outcomes_stage(step, part),
            "step": step,
            "threads": super::parallel::thread_count(cfg.config.run.threads),
            "states_written": with_states,
        });
        if let Extent::Part(r) = &extent {
            timing["particles"] = serde_json::json!([r.start, r.end]);
        }
        Ok(StepWriter {
            files,
            step,
            wall: Vec::new(),
            timing,
        })
    }

    /// Push `done` in order; returns their simulations (when kept) beside their outcomes.
    pub(crate) fn push(&mut self, done: Vec<Done>) -> Result<Vec<Start>> {
        let mut next = Vec::with_capacity(done.len());
        for d in done {
            self.files.push(d.outcome.clone(), d.snapshot.as_ref())?;
            self.wall.push(d.wall_s);
            next.push(Start::after(&d.outcome, d.sim, self.step));
        }
        Ok(next)
    }

    /// Commit the files and write the timing sidecar; `extra` adds fields to it.
    pub(crate) fn commit(
        mut self,
        started: Instant,
        extra: serde_json::Value,
    ) -> Result<StepSummary> {
        let (path, outcomes) = self.files.commit()?;
        let wall_s = started.elapsed().as_secs_f64();
        self.timing["wall_s"] = serde_json::json!(wall_s);
        self.timing["particle_wall_s"] = serde_json::json!(self.wall);
        if let (Some(t), Some(e)) = (self.timing.as_object_mut(), extra.as_object()) {
            t.extend(e.clone());
        }
        store::write_atomically(
            &layout::timing_file(&path),
            format!("{:#}\n", self.timing).as_bytes(),
        )?;
        Ok(StepSummary {
            step: self.step,
            outcomes,
            wall_s,
            path,
        })
    }
}

/// Run one loading step (0: compaction from the packing) for every particle.
pub fn run_step(cfg: &Resolved, grains: usize, step: usize) -> Result<StepSummary> {
    run_extent(cfg, grains, step, &Extent::Whole)
}

/// Run one loading step for particles a..b only, into the part files
/// `step_<t>.part_<a>-<b>.h5` (outcomes and states) that `merge_parts` joins.
pub fn run_part(
    cfg: &Resolved,
    grains: usize,
    step: usize,
    particles: Range<usize>,
) -> Result<StepSummary> {
    run_extent(cfg, grains, step, &Extent::Part(particles))
}

/// Check that a..b is a non-empty range of the ensemble's particles.
pub fn check_range(particles: &Range<usize>, n: usize) -> Result<()> {
    if particles.start >= particles.end || particles.end > n {
        return Err(Error::input(format!(
            "--particles {}..{}: expected a..b with a < b <= {n} (filter.particles); b is excluded",
            particles.start, particles.end
        )));
    }
    Ok(())
}

/// One loading step from the files of the step before, every state written: the path of
/// `demcal compact|shear`, one chunk of states in memory at a time.
fn run_extent(cfg: &Resolved, grains: usize, step: usize, extent: &Extent) -> Result<StepSummary> {
    let started = Instant::now();
    let base = step_base(cfg, grains, step, true)?;
    let n = base.ensemble.parameters.len();
    let range = extent.range(n);
    check_range(&range, n)?;
    let (prev, states) = previous(cfg, grains, step, n, true)?;
    let pruned = match step {
        0 => Vec::new(),
        s => pruned_after(cfg, grains, s - 1)?,
    };
    let cost = previous_wall(cfg, grains, step, n);
    let mut w = StepWriter::create(cfg, grains, step, &base, extent.clone(), true)?;
    let pb = progress(range.len() as u64, &format!("N{grains} step {step:>3}"));
    let all: Vec<usize> = range.collect();
    for idx in all.chunks(CHUNK) {
        let starts = idx
            .iter()
            .map(|&i| {
                let mut one = [start_of(&prev[i], states.as_ref(), i, step)];
                let mine: Vec<(usize, String)> = pruned
                    .iter()
                    .filter(|(j, _)| *j == i)
                    .map(|(_, r)| (0, r.clone()))
                    .collect();
                prune_starts(&mut one, &mine, step.saturating_sub(1));
                let [start] = one;
                (i, start)
            })
            .collect();
        let c: Vec<f64> = idx
            .iter()
            .map(|&i| cost.get(i).copied().unwrap_or(0.0))
            .collect();
        let done = advance_particles(cfg, &base, step, starts, &c, (false, true), &pb)?;
        w.push(done)?;
    }
    pb.finish_and_clear();
    w.commit(started, serde_json::json!({}))
}

/// Write the part files of particles a..b of loading step `step` without running them: each
/// particle is recorded as failed at this step with `reason` (a particle that failed earlier
/// keeps its first failure). The executor's record of work that could not be done, e.g. an
/// array task Slurm failed more often than the retries allow.
pub fn record_failed_part(
    cfg: &Resolved,
    grains: usize,
    step: usize,
    particles: Range<usize>,
    reason: &str,
) -> Result<PathBuf> {
    let base = step_base(cfg, grains, step, false)?;
    let n = base.ensemble.parameters.len();
    check_range(&particles, n)?;
    let (prev, _) = previous(cfg, grains, step, n, false)?;
    let extent = Extent::Part(particles.clone());
    let mut files = StepFiles::create(cfg, grains, step, &base.key, n, &extent)?;
    for i in particles {
        let o = match &prev[i] {
            Some(o @ (Outcome::Failed { .. } | Outcome::Pruned { .. })) => o.clone(),
            _ => Outcome::Failed {
                reason: reason.to_string(),
                loading_step: step,
            },
        };
        files.push(o, None)?;
    }
    Ok(files.commit()?.0)
}

/// Isotropic compaction of particle `i` from the packing to `sigma` [Pa] (prepared to its
/// initial void ratio first when it has one).
fn compact(
    cfg: &Resolved,
    p: &crate::packing::Packing,
    e: &Ensemble,
    i: usize,
    sigma: f64,
) -> (Outcome, Option<Simulation>) {
    let params = setup::micro_params(cfg, &e.parameters[i]);
    let modes = (setup::law(cfg), setup::moment_mode(cfg));
    match specimen::compacted(cfg, p, modes, &params, sigma) {
        Ok(c) => (Outcome::Ok(c.record), Some(c.sim)),
        Err(CompactionFailure::Dem(f)) => (Outcome::failure(&f, 0), None),
        Err(other) => (
            Outcome::Failed {
                reason: other.to_string(),
                loading_step: 0,
            },
            None,
        ),
    }
}

/// One axial strain increment of a restored simulation, under the loading of the test that
/// step `step` belongs to.
fn advance(cfg: &Resolved, mut sim: Simulation, step: usize) -> (Outcome, Option<Simulation>) {
    let e = cfg.program.test_of(step);
    match triaxial::shear_increment(
        &mut sim,
        e.axial_strain_per_step,
        e.confining_stress_pa,
        &setup::rates(cfg),
        &setup::tolerances(cfg),
    ) {
        Ok(rec) => (Outcome::Ok(rec), Some(sim)),
        Err(f) => (Outcome::failure(&f, step), None),
    }
}

/// Delete the states of step t unless the retention policy keeps them (the latest is kept
/// by never pruning the step just written).
pub fn prune_states(cfg: &Resolved, grains: usize, step: usize) {
    let k = cfg.config.run.keep_state_every.max(1);
    if step % k != 0 {
        let _ = std::fs::remove_file(layout::states_file(cfg, grains, step));
    }
}
