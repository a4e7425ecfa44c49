//! `demcal diagnose --twin-suite` and `demcal synth --model standin`: the diagnosis loop on
//! the fast stand-in model (`diagnose::standin`, a test and demo model); `demcal synth --model
//! dem`: a DEM twin of an ensemble particle.

use crate::config::Resolved;
use crate::diagnose::layout::TestLayout;
use crate::diagnose::standin::{StandinModel, StandinParams};
use crate::diagnose::synth::{make_twin, Hidden, NoiseShape, TwinNoise};
use crate::diagnose::twin_suite::{run_suite, SuiteOptions};
use crate::error::{Error, Result};
use crate::store::write_atomically;
use std::path::Path;

fn derr(e: impl std::fmt::Display) -> Error {
    Error::input(e.to_string())
}

/// Run the twin suite (full with `seeds` >= 10, reduced otherwise) and return
/// (text tables, JSON, missed bars).
pub fn twin_suite(seeds: Option<usize>) -> Result<(String, String, Vec<String>)> {
    let mut opts = match seeds {
        Some(s) if s < 10 => SuiteOptions {
            seeds: s,
            ..SuiteOptions::reduced()
        },
        Some(s) => SuiteOptions {
            seeds: s,
            ..SuiteOptions::full()
        },
        None => SuiteOptions::full(),
    };
    if opts.seeds == 0 {
        return Err(Error::input(
            "--seeds 0: expected at least one noise seed per mechanism",
        ));
    }
    opts.control_seeds = opts.control_seeds.max(opts.seeds);
    let report = run_suite(&opts).map_err(derr)?;
    let json = serde_json::to_string_pretty(&report).map_err(|e| Error::failed(e.to_string()))?;
    Ok((report.tables_markdown(), json, report.missed_bars()))
}

fn noise_shape(noise: &str) -> Result<NoiseShape> {
    match noise {
        "gaussian" => Ok(NoiseShape::Gaussian),
        "quantised" | "quantized" => Ok(NoiseShape::Quantised),
        other => Err(Error::input(format!(
            "--noise {other}: expected gaussian or quantised"
        ))),
    }
}

fn parse_hidden(mechanisms: &[String]) -> Result<Vec<Hidden>> {
    mechanisms
        .iter()
        .map(|m| Hidden::parse(m))
        .collect::<std::result::Result<_, _>>()
        .map_err(derr)
}

/// Which parameter set a DEM twin is made of.
pub enum TwinSource<'a> {
    /// Particle I of the run's (first pass) ensemble.
    Particle(usize),
    /// `NAME=VALUE` pairs as `demcal triax --param` takes them (unset: the authors' set).
    Params(&'a [String]),
}

/// A DEM twin: particle `particle` of the run's ensemble (or given parameters) on the
/// `grains`-grain packing, the hidden mechanisms applied, noise at the recording's
/// resolution; in the obs100 format on the loading program's steps, one file per test
/// ([`twin_path`]).
pub fn synth_dem(
    cfg: &Resolved,
    grains: usize,
    source: TwinSource,
    mechanisms: &[String],
    noise: &str,
    seed: u64,
    out: &Path,
) -> Result<String> {
    let names = super::setup::param_name_strings(cfg);
    let (theta, what) = match source {
        TwinSource::Particle(particle) => {
            let samples = super::sample::load(cfg)?;
            let theta = samples.parameters.get(particle).cloned().ok_or_else(|| {
                Error::input(format!(
                    "--particle {particle}: the ensemble has {} particles",
                    samples.parameters.len()
                ))
            })?;
            (theta, format!("particle {particle}"))
        }
        TwinSource::Params(given) => {
            let p = super::triax::parse_params(cfg, super::setup::law(cfg), given)?;
            let theta = super::setup::particle_of(cfg, &p).map_err(Error::input)?;
            let prior = super::setup::prior(cfg)?;
            if let Some((n, x)) = prior
                .params()
                .iter()
                .zip(&theta)
                .find(|(q, x)| !(q.lower..=q.upper).contains(*x))
            {
                eprintln!(
                    "synth: {} = {x} lies outside its prior [{}, {}]: no calibration with this prior can recover it",
                    n.name, n.lower, n.upper
                );
            }
            let text: Vec<String> = names
                .iter()
                .zip(&theta)
                .map(|(n, v)| format!("{n}={v}"))
                .collect();
            (theta, format!("parameters {}", text.join(", ")))
        }
    };
    let model = super::diagnose_dem::DemModel {
        layout: super::diagnose_dem::layout(cfg),
        names,
        run: Some((cfg, super::prepare::load(cfg, grains)?)),
        port: None,
    };
    let noise = TwinNoise {
        shape: noise_shape(noise)?,
        ..TwinNoise::recording_gaussian()
    };
    let twin = make_twin(&model, &theta, &parse_hidden(mechanisms)?, &noise, seed).map_err(derr)?;
    let mut written = Vec::new();
    for (k, test) in cfg.program.tests.iter().enumerate() {
        let path = twin_path(out, k, &test.label);
        let text = twin.to_recording_text(k).map_err(derr)?;
        write_atomically(&path, text.as_bytes())?;
        written.push(path.display().to_string());
    }
    Ok(format!(
        "wrote {}: DEM twin of {what} (N{grains}), hidden {:?}, noise {noise:?}, seed {seed}",
        written.join(", "),
        mechanisms
    ))
}

/// The recording of test `k` of a twin written to `out`: `out` itself for the first test, and
/// `<stem>_<label>.<ext>` beside it for each later test of a joint program.
pub fn twin_path(out: &Path, k: usize, label: &str) -> std::path::PathBuf {
    if k == 0 {
        return out.to_path_buf();
    }
    let stem = out
        .file_stem()
        .map_or("twin".into(), |s| s.to_string_lossy());
    let name = match out.extension() {
        Some(ext) => format!("{stem}_{label}.{}", ext.to_string_lossy()),
        None => format!("{stem}_{label}"),
    };
    out.with_file_name(name)
}

/// A twin recording of the stand-in with hidden mechanisms, in the obs100 format of the real
/// Toyoura files (e_r %, stress ratio, e_v %; row t at t x strain per step).
pub fn synth(
    mechanisms: &[String],
    noise: &str,
    seed: u64,
    confining_pa: f64,
    strain_per_step: f64,
    steps: usize,
    out: &Path,
) -> Result<String> {
    let layout = TestLayout::single(confining_pa, strain_per_step, steps);
    let model = StandinModel::new(layout).map_err(derr)?;
    let hidden = parse_hidden(mechanisms)?;
    let noise = TwinNoise {
        shape: noise_shape(noise)?,
        ..TwinNoise::recording_gaussian()
    };
    let theta = StandinParams::toyoura_like().to_vec();
    let twin = make_twin(&model, &theta, &hidden, &noise, seed).map_err(derr)?;
    let text = twin.to_recording_text(0).map_err(derr)?;
    write_atomically(out, text.as_bytes())?;
    Ok(format!(
        "wrote {}: stand-in twin, {steps} steps of {strain_per_step} at {confining_pa} Pa, hidden {:?}, noise {noise:?}, seed {seed}",
        out.display(),
        mechanisms
    ))
}
