//! `demcal compact` (loading step 0) and `demcal shear --step t`: every particle's DEM one
//! loading step on, in parallel, written by one writer in particle order; with
//! `--particles a..b`, particles a..b only, into part files (`parts::merge` joins them).

use super::layout;
use super::parallel::{map_particles, progress};
use super::records::{self, Outcome};
use super::sample::{self, Ensemble};
use super::setup;
use super::step_files::{self, Extent, StepFiles};
use crate::config::Resolved;
use crate::dem::simulation::Simulation;
use crate::dem::triaxial;
use crate::error::{Error, Result};
use crate::store::{self, Expect, Reader};
use std::ops::Range;
use std::path::PathBuf;
use std::time::Instant;

/// Particles processed together: bounds the states held in memory at once.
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
    let path = crate::store::packing_file::path(&cfg.run_dir, grains);
    let r = Reader::open(
        &path,
        &Expect {
            stage: "prepare",
            inputs_sha256: None,
            rerun: "demcal prepare",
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
        },
    )?;
    records::read_outcomes(&r)
}

/// What a loading step starts from: the ensemble, the input key and, per particle, its
/// outcome at the step before (none at step 0) with the states file to restore it from.
struct StepInputs {
    ensemble: Ensemble,
    key: String,
    previous: Vec<Option<Outcome>>,
    states_in: Option<Reader>,
    packing: Option<crate::packing::Packing>,
}

/// Read what loading step `step` needs; `simulate: false` skips the states and the packing
/// (enough to record particles as failed).
fn load_inputs(cfg: &Resolved, grains: usize, step: usize, simulate: bool) -> Result<StepInputs> {
    let ensemble = sample::load(cfg)?;
    let ckey = compact_key(cfg, grains)?;
    let key = step_key(cfg, &ckey, step);
    let n = ensemble.parameters.len();
    let (previous, states_in) = if step == 0 {
        (vec![None; n], None)
    } else {
        let prev = read_outcomes(cfg, grains, &ckey, step - 1).map_err(|e| {
            Error::input(format!(
                "{e}\n  loading step {step} continues from step {}: run it first",
                step - 1
            ))
        })?;
        let states = if simulate {
            let prev_key = step_key(cfg, &ckey, step - 1);
            let states_path = layout::states_file(cfg, grains, step - 1);
            let rerun = format!("demcal shear --step {}", step - 1);
            let r = Reader::open(
                &states_path,
                &Expect {
                    stage: "states",
                    inputs_sha256: Some(&prev_key),
                    rerun: &rerun,
                },
            )
            .map_err(|e| {
                Error::input(format!(
                    "{e}\n  (states are kept for the latest step and every run.keep_state_every-th)"
                ))
            })?;
            Some(r)
        } else {
            None
        };
        (prev.into_iter().map(Some).collect(), states)
    };
    if previous.len() != n {
        return Err(Error::input(format!(
            "loading step {}: {} particles, the ensemble has {n}",
            step.saturating_sub(1),
            previous.len()
        )));
    }
    let packing = if step == 0 && simulate {
        Some(super::prepare::load(cfg, grains)?)
    } else {
        None
    };
    Ok(StepInputs {
        ensemble,
        key,
        previous,
        states_in,
        packing,
    })
}

/// A particle that failed at an earlier loading step carries that failure on.
fn carried(previous: &Option<Outcome>) -> Option<Outcome> {
    match previous {
        Some(o @ Outcome::Failed { .. }) => Some(o.clone()),
        _ => None,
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

fn run_extent(cfg: &Resolved, grains: usize, step: usize, extent: &Extent) -> Result<StepSummary> {
    let started = Instant::now();
    let inputs = load_inputs(cfg, grains, step, true)?;
    let n = inputs.ensemble.parameters.len();
    let range = extent.range(n);
    check_range(&range, n)?;
    let stage = step_files::outcomes_stage(step, matches!(extent, Extent::Part(_)));
    let mut files = StepFiles::create(cfg, grains, step, &inputs.key, n, extent)?;
    let pb = progress(range.len() as u64, &format!("N{grains} step {step:>3}"));
    let threads = cfg.config.run.threads;
    let mut wall = Vec::with_capacity(range.len());
    let all: Vec<usize> = range.clone().collect();
    for idx in all.chunks(CHUNK) {
        // Read this chunk's states on this thread (HDF5 is serialised anyway).
        let mut work = Vec::with_capacity(idx.len());
        for &i in idx {
            let input = match (
                carried(&inputs.previous[i]),
                &inputs.previous[i],
                &inputs.states_in,
            ) {
                (
                    Some(Outcome::Failed {
                        reason,
                        loading_step,
                    }),
                    ..,
                ) => Err((reason, loading_step)),
                (None, Some(Outcome::Ok(_)), Some(r)) => {
                    records::read_snapshot(r, &step_files::particle_group(i))
                        .and_then(|s| {
                            Simulation::restore(&s).map_err(|e| {
                                Error::input(format!("{}: particle {i}: {e}", r.path.display()))
                            })
                        })
                        .map(Some)
                        .map_err(|e| (e.to_string(), step))
                }
                _ => Ok(None),
            };
            work.push(std::sync::Mutex::new(Some(input)));
        }
        let results = map_particles(threads, &(0..idx.len()).collect::<Vec<_>>(), &pb, |k| {
            let t0 = Instant::now();
            let input = work[k].lock().ok().and_then(|mut g| g.take());
            let res = match input {
                Some(Err((reason, at))) => (
                    Outcome::Failed {
                        reason,
                        loading_step: at,
                    },
                    None,
                ),
                Some(Ok(Some(sim))) => advance(cfg, sim, step),
                Some(Ok(None)) => match inputs.packing.as_ref() {
                    Some(p) => compact(cfg, p, &inputs.ensemble, idx[k]),
                    None => (
                        Outcome::Failed {
                            reason: "no state to continue from".into(),
                            loading_step: step,
                        },
                        None,
                    ),
                },
                None => (
                    Outcome::Failed {
                        reason: "internal: input taken twice".into(),
                        loading_step: step,
                    },
                    None,
                ),
            };
            (res, t0.elapsed().as_secs_f64())
        })?;
        if store::crash_hook("DEMCAL_TEST_DIE_IN_STEP", step) {
            // Test hook: a crash in the middle of a loading step, some particles done.
            std::process::abort();
        }
        for ((outcome, snap), secs) in results {
            files.push(outcome, snap.as_ref())?;
            wall.push(secs);
        }
    }
    pb.finish_and_clear();
    let (path, outcomes) = files.commit()?;
    let wall_s = started.elapsed().as_secs_f64();
    let mut timing = serde_json::json!({ "stage": stage, "step": step, "wall_s": wall_s, "particle_wall_s": wall, "threads": threads });
    if let Extent::Part(r) = extent {
        timing["particles"] = serde_json::json!([r.start, r.end]);
    }
    store::write_atomically(
        &layout::timing_file(&path),
        format!("{timing:#}\n").as_bytes(),
    )?;
    Ok(StepSummary {
        step,
        outcomes,
        wall_s,
        path,
    })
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
    let inputs = load_inputs(cfg, grains, step, false)?;
    let n = inputs.ensemble.parameters.len();
    check_range(&particles, n)?;
    let extent = Extent::Part(particles.clone());
    let mut files = StepFiles::create(cfg, grains, step, &inputs.key, n, &extent)?;
    for i in particles {
        let o = carried(&inputs.previous[i]).unwrap_or_else(|| Outcome::Failed {
            reason: reason.to_string(),
            loading_step: step,
        });
        files.push(o, None)?;
    }
    Ok(files.commit()?.0)
}

/// Isotropic compaction of particle `i` from the packing.
fn compact(
    cfg: &Resolved,
    p: &crate::packing::Packing,
    e: &Ensemble,
    i: usize,
) -> (Outcome, Option<crate::dem::snapshot::Snapshot>) {
    let params = setup::micro_params(&e.parameters[i]);
    let sim = setup::simulation(cfg, p, setup::law(cfg), setup::moment_mode(cfg), &params);
    let mut sim = match sim {
        Ok(s) => s,
        Err(reason) => {
            return (
                Outcome::Failed {
                    reason: format!("invalid parameters: {reason}"),
                    loading_step: 0,
                },
                None,
            )
        }
    };
    if let Err(reason) = setup::apply_density_band(cfg, &mut sim) {
        return (
            Outcome::Failed {
                reason: format!("density scaling: {reason}"),
                loading_step: 0,
            },
            None,
        );
    }
    let sigma = cfg.config.experiment.confining_stress_pa;
    match triaxial::compact_isotropic(&mut sim, sigma, &setup::rates(cfg), &setup::tolerances(cfg))
    {
        Ok(rec) => {
            triaxial::begin_shear(&mut sim, sigma, &setup::rates(cfg), &setup::tolerances(cfg));
            (Outcome::Ok(rec), Some(sim.snapshot()))
        }
        Err(f) => (Outcome::failure(&f, 0), None),
    }
}

/// One axial strain increment of a restored simulation.
fn advance(
    cfg: &Resolved,
    mut sim: Simulation,
    step: usize,
) -> (Outcome, Option<crate::dem::snapshot::Snapshot>) {
    let e = &cfg.config.experiment;
    match triaxial::shear_increment(
        &mut sim,
        e.axial_strain_per_step,
        e.confining_stress_pa,
        &setup::rates(cfg),
        &setup::tolerances(cfg),
    ) {
        Ok(rec) => (Outcome::Ok(rec), Some(sim.snapshot())),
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
