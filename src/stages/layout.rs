//! Where each stage's files live in the run directory, and the input hashes that tie a file
//! to the configuration and the files it was made from.

use crate::config::Resolved;
use sha2::{Digest, Sha256};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// `<run>/<stage>/N<grains>/step_<t>.h5` (three digits, more when needed).
pub fn step_file(cfg: &Resolved, stage: &str, grains: usize, step: usize) -> PathBuf {
    cfg.run_dir
        .join(stage)
        .join(format!("N{grains}"))
        .join(format!("step_{step:03}.h5"))
}

/// Outcomes of loading step t (0 = after isotropic compaction).
pub fn outcomes_file(cfg: &Resolved, grains: usize, step: usize) -> PathBuf {
    step_file(
        cfg,
        if step == 0 { "compact" } else { "shear" },
        grains,
        step,
    )
}

/// Full DEM states of every particle after loading step t.
pub fn states_file(cfg: &Resolved, grains: usize, step: usize) -> PathBuf {
    step_file(cfg, "states", grains, step)
}

/// Weights after loading step t.
pub fn filter_file(cfg: &Resolved, grains: usize, step: usize) -> PathBuf {
    step_file(cfg, "filter", grains, step)
}

/// Part `a..b` (particles a to b-1) of a step file: `step_<t>.part_<a>-<b>.h5` beside it.
pub fn part_file(step_file: &Path, particles: &Range<usize>) -> PathBuf {
    let stem = step_file
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    step_file.with_file_name(format!(
        "{stem}.part_{:05}-{:05}.h5",
        particles.start, particles.end
    ))
}

/// The particles of a part file named by `part_file` for step file `step_<t>.h5`, if `name` is one.
pub fn parse_part_name(step_file: &Path, name: &str) -> Option<Range<usize>> {
    let stem = step_file.file_stem()?.to_str()?;
    let rest = name.strip_prefix(stem)?.strip_prefix(".part_")?;
    let (a, b) = rest.strip_suffix(".h5")?.split_once('-')?;
    let digits = |x: &str| !x.is_empty() && x.bytes().all(|c| c.is_ascii_digit());
    if !digits(a) || !digits(b) {
        return None;
    }
    Some(a.parse().ok()?..b.parse().ok()?)
}

/// The Slurm executor's folder: job scripts, logs, the job ledger.
pub fn slurm_dir(cfg: &Resolved) -> PathBuf {
    cfg.run_dir.join("slurm")
}

/// Wall times of a stage file (kept apart: clocks would break byte identity).
pub fn timing_file(data_file: &Path) -> PathBuf {
    data_file.with_extension("timing.json")
}

pub fn ensemble_file(cfg: &Resolved) -> PathBuf {
    cfg.run_dir.join("sample").join("ensemble.h5")
}

/// SHA-256 (hex) of `parts`, each followed by a separator (the input keys of stage files).
pub(crate) fn hash(parts: &[&str]) -> String {
    let mut h = Sha256::new();
    for p in parts {
        h.update(p.as_bytes());
        h.update(b"\x1f");
    }
    crate::config::hex(&h.finalize())
}

fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

/// A packing of `grains` grains depends on the packings section (but not on the other grain
/// counts listed) and, once densified, on the preparation settings of the DEM.
pub fn packing_key(cfg: &Resolved, grains: usize, imported_sha256: Option<&str>) -> String {
    let k = &cfg.config.packings;
    let d = &cfg.config.dem;
    hash(&[
        "packing",
        &grains.to_string(),
        &json(&(
            &k.grading,
            k.target_void_ratio,
            k.specimen_size_m,
            k.cloud_solid_fraction,
            k.seed,
            k.densify,
        )),
        &json(&(
            d.contact_law,
            d.moment_law,
            d.preparation_friction_deg,
            d.preparation_friction_factor,
            d.density_kg_m3,
            d.density_scaling,
            d.damping,
            d.timestep_safety,
            d.strain_rate_per_s,
        )),
        &json(&cfg.config.experiment.confining_stress_pa),
        imported_sha256.unwrap_or(""),
    ])
}

/// The ensemble depends on the priors and the sampler; the ensemble of a pass after the
/// first also on its number and its manifest (the proposal it draws from).
pub fn ensemble_key(cfg: &Resolved) -> String {
    let f = &cfg.config.filter;
    match &cfg.iteration {
        None => hash(&[
            "ensemble",
            &json(&cfg.config.priors),
            &json(&(f.particles, f.sampler, f.seed)),
        ]),
        Some(it) => hash(&[
            "ensemble",
            &json(&cfg.config.priors),
            &json(&(f.particles, f.seed)),
            &it.number.to_string(),
            &it.manifest_sha256,
        ]),
    }
}

/// What pruning decides from: its rule and everything the likelihood depends on (empty
/// without pruning, so the DEM's files then never depend on the likelihood).
fn pruning_inputs(cfg: &Resolved) -> String {
    let f = &cfg.config.filter;
    match &f.pruning {
        None => String::new(),
        Some(p) => hash_with_joint(
            cfg,
            &[
                "pruning",
                &json(p),
                &noise_inputs(cfg, json(&(&f.observables, &f.noise))),
                &json(&cfg.config.experiment.masked_steps),
                &cfg.recording.sha256,
            ],
        ),
    }
}

/// Loading step 0 (compaction) depends on the ensemble, the packing file and the DEM settings.
pub fn compact_key(cfg: &Resolved, packing_inputs: &str) -> String {
    hash(&[
        "compact",
        &ensemble_key(cfg),
        packing_inputs,
        &json(&cfg.config.dem),
        &json(&cfg.config.experiment.confining_stress_pa),
    ])
}

/// `filter_noise` (the filter's noise as a stage key has it), with `experiment.noise` after
/// it when given; a joint test's own noise enters with the joint tests ([`hash_with_joint`]).
pub(crate) fn noise_inputs(cfg: &Resolved, filter_noise: String) -> String {
    match &cfg.config.experiment.noise {
        None => filter_noise,
        Some(n) => format!("{filter_noise}+{}", json(n)),
    }
}

/// [`hash`] of `parts`, and of the joint tests of a joint calibration (their loading,
/// recordings and masks) for the stages they shape; a single test adds nothing, so its keys
/// stay what they were.
fn hash_with_joint(cfg: &Resolved, parts: &[&str]) -> String {
    if !cfg.program.is_joint() {
        return hash(parts);
    }
    let joint = json(&cfg.config.experiment.joint);
    let mut all = parts.to_vec();
    all.push(&joint);
    hash(&all)
}

/// Loading step t > 0 depends on step 0 and the loading program.
pub fn shear_key(cfg: &Resolved, compact_key: &str, step: usize) -> String {
    let e = &cfg.config.experiment;
    hash_with_joint(
        cfg,
        &[
            "shear",
            compact_key,
            &json(&(e.axial_strain_per_step, e.confining_stress_pa)),
            &step.to_string(),
            &pruning_inputs(cfg),
        ],
    )
}

/// Weights at step t depend on the DEM outputs up to t and the likelihood.
pub fn filter_key(cfg: &Resolved, compact_key: &str, step: usize) -> String {
    let f = &cfg.config.filter;
    let e = &cfg.config.experiment;
    hash_with_joint(
        cfg,
        &[
            "filter",
            compact_key,
            &json(&(e.axial_strain_per_step, e.confining_stress_pa)),
            &noise_inputs(cfg, json(&(&f.observables, &f.noise, f.ess_target))),
            &json(&e.masked_steps),
            &cfg.recording.sha256,
            &step.to_string(),
            &pruning_inputs(cfg),
        ],
    )
}
