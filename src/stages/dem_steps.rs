//! `demcal compact` (loading step 0) and `demcal shear --step t`: every particle's DEM one
//! loading step on, in parallel, written by one writer in particle order.

use super::layout;
use super::parallel::{map_particles, progress};
use super::records::{self, Outcome};
use super::sample::{self, Ensemble};
use super::setup;
use crate::config::Resolved;
use crate::dem::simulation::Simulation;
use crate::dem::triaxial;
use crate::error::{Error, Result};
use crate::store::{self, Expect, Header, Reader, Writer};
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

fn particle_group(i: usize) -> String {
    format!("particle_{i:05}")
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

fn header(cfg: &Resolved, stage: &str, key: &str) -> Result<Header> {
    Ok(Header {
        stage: stage.into(),
        config_sha256: cfg.config_sha256(),
        inputs_sha256: key.to_string(),
        created_utc: store::run_started_utc(&cfg.run_dir)?,
    })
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

/// Run one loading step (0: compaction from the packing) for every particle.
pub fn run_step(cfg: &Resolved, grains: usize, step: usize) -> Result<StepSummary> {
    let started = Instant::now();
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
        (prev.into_iter().map(Some).collect(), Some(r))
    };
    if previous.len() != n {
        return Err(Error::input(format!(
            "loading step {}: {} particles, the ensemble has {n}",
            step.saturating_sub(1),
            previous.len()
        )));
    }
    let packing = if step == 0 {
        Some(super::prepare::load(cfg, grains)?)
    } else {
        None
    };
    let out_path = layout::outcomes_file(cfg, grains, step);
    let stage = if step == 0 { "compact" } else { "shear" };
    let out = Writer::create(&out_path, &header(cfg, stage, &key)?)?;
    let states = Writer::create(
        &layout::states_file(cfg, grains, step),
        &header(cfg, "states", &key)?,
    )?;
    for w in [&out, &states] {
        w.root().u64_attr("step", step as u64)?;
        w.root().u64_attr("grains", grains as u64)?;
        w.root().u64_attr("particles", n as u64)?;
    }
    let pb = progress(n as u64, &format!("N{grains} step {step:>3}"));
    let mut outcomes = Vec::with_capacity(n);
    let mut wall = Vec::with_capacity(n);
    let threads = cfg.config.run.threads;
    for chunk_start in (0..n).step_by(CHUNK) {
        let idx: Vec<usize> = (chunk_start..(chunk_start + CHUNK).min(n)).collect();
        // Read this chunk's states on this thread (HDF5 is serialised anyway).
        let mut inputs = Vec::with_capacity(idx.len());
        for &i in &idx {
            let input = match (&previous[i], &states_in) {
                (
                    Some(Outcome::Failed {
                        reason,
                        loading_step,
                    }),
                    _,
                ) => Err((reason.clone(), *loading_step)),
                (Some(Outcome::Ok(_)), Some(r)) => records::read_snapshot(r, &particle_group(i))
                    .and_then(|s| {
                        Simulation::restore(&s).map_err(|e| {
                            Error::input(format!("{}: particle {i}: {e}", r.path.display()))
                        })
                    })
                    .map(Some)
                    .map_err(|e| (e.to_string(), step)),
                _ => Ok(None),
            };
            inputs.push(std::sync::Mutex::new(Some(input)));
        }
        let results = map_particles(threads, &(0..idx.len()).collect::<Vec<_>>(), &pb, |k| {
            let t0 = Instant::now();
            let i = idx[k];
            let input = inputs[k].lock().ok().and_then(|mut g| g.take());
            let res = match input {
                Some(Err((reason, at))) => (
                    Outcome::Failed {
                        reason,
                        loading_step: at,
                    },
                    None,
                ),
                Some(Ok(Some(sim))) => advance(cfg, sim, step),
                Some(Ok(None)) => match packing.as_ref() {
                    Some(p) => compact(cfg, p, &ensemble, i),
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
        for (k, ((outcome, snap), secs)) in results.into_iter().enumerate() {
            if let Some(s) = snap {
                records::write_snapshot(&states.root().group(&particle_group(idx[k]))?, &s)?;
            }
            outcomes.push(outcome);
            wall.push(secs);
        }
    }
    pb.finish_and_clear();
    records::write_outcomes(&out.root(), &outcomes)?;
    states.commit()?;
    let path = out.commit()?;
    let wall_s = started.elapsed().as_secs_f64();
    let timing = serde_json::json!({ "stage": stage, "step": step, "wall_s": wall_s, "particle_wall_s": wall, "threads": threads });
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
