//! `demcal sample`: the ensemble of parameter vectors ("particles"), drawn from the prior
//! with a low-discrepancy sequence, written to `<run>/sample/ensemble.h5`.

use super::layout;
use super::setup;
use crate::config::Resolved;
use crate::error::{Error, Result};
use crate::store::{Expect, Reader, Writer};
use std::path::PathBuf;

pub const STAGE: &str = "sample";

/// The ensemble: one parameter vector per particle, in ensemble order.
#[derive(Clone, Debug, PartialEq)]
pub struct Ensemble {
    pub names: Vec<String>,
    /// Points of the unit cube the parameters were mapped from.
    pub unit: Vec<Vec<f64>>,
    pub parameters: Vec<Vec<f64>>,
    /// ln(prior / proposal) of each particle: the filter's initial weights (0 in pass 1).
    pub initial_log_weights: Vec<f64>,
    /// Per loading step (index t-1), the best cumulative ln likelihood of the passes before
    /// (`-inf` in pass 1): the reference of the pruning rule.
    pub prune_reference: Vec<f64>,
}

/// Draw the ensemble and write it: pass 1 from the prior with the low-discrepancy sampler,
/// a later pass from the proposal of its manifest.
pub fn run(cfg: &Resolved) -> Result<(PathBuf, Ensemble)> {
    let path = layout::ensemble_file(cfg);
    // The first pass's ensemble is drawn from the configuration alone: replacing it orphans
    // the calibration. A later pass's is derived from its manifest (a function of the passes
    // before it), so it is replaced whenever they change.
    super::check_replace(
        &path,
        &layout::ensemble_key(cfg),
        cfg.replace_stale || cfg.iteration.is_some(),
        "demcal sample",
    )?;
    let prior = setup::prior(cfg)?;
    let f = &cfg.config.filter;
    let steps = cfg.program.steps();
    let (unit, initial_log_weights, prune_reference) = match &cfg.iteration {
        None => {
            let unit =
                crate::filter::sample_unit(setup::sampler(cfg), f.particles, prior.dim(), f.seed)
                    .map_err(|e| cfg.key_error("filter.sampler", &e.to_string()))?;
            let n = unit.len();
            (unit, vec![0.0; n], vec![f64::NEG_INFINITY; steps])
        }
        Some(it) => {
            let m = super::iterations::manifest::read(cfg, it)?;
            let mut rng = crate::rng::Rng::derive(f.seed, it.number as u64);
            let unit = m.proposal.draw(f.particles, prior.dim(), &mut rng);
            let lw = unit
                .iter()
                .map(|u| m.proposal.ln_density(u).map(|l| -l))
                .collect::<std::result::Result<Vec<f64>, _>>()
                .map_err(|e| Error::failed(e.to_string()))?;
            (unit, lw, m.prune_reference.clone())
        }
    };
    let parameters = prior
        .map_unit_samples(&unit)
        .map_err(|e| Error::failed(e.to_string()))?;
    let e = Ensemble {
        names: setup::param_name_strings(cfg),
        unit,
        parameters,
        initial_log_weights,
        prune_reference,
    };
    let w = Writer::create(
        &path,
        &super::header(cfg, STAGE, &layout::ensemble_key(cfg))?,
    )?;
    let root = w.root();
    let (n, d) = (e.parameters.len(), e.names.len());
    root.u64_attr("particles", n as u64)?;
    root.u64_attr("iteration", cfg.iteration_number() as u64)?;
    root.u64_attr("seed", f.seed)?;
    root.str_attr("sampler", &format!("{:?}", f.sampler).to_lowercase())?;
    root.str_list(
        "parameter_names",
        &e.names,
        "parameter order of the columns",
    )?;
    let units: Vec<String> = setup::param_units(cfg)
        .iter()
        .map(|s| s.to_string())
        .collect();
    root.str_list("parameter_units", &units, "units of the columns")?;
    let flat = |m: &[Vec<f64>]| m.iter().flatten().cloned().collect::<Vec<f64>>();
    root.f64_array(
        "parameters",
        &[n, d],
        &flat(&e.parameters),
        "see parameter_units",
        "one row per particle",
    )?;
    root.f64_array(
        "unit_samples",
        &[n, d],
        &flat(&e.unit),
        "1",
        "low-discrepancy points in [0,1)^d mapped to the parameters",
    )?;
    let lower: Vec<f64> = prior.params().iter().map(|p| p.lower).collect();
    let upper: Vec<f64> = prior.params().iter().map(|p| p.upper).collect();
    let kinds: Vec<String> = prior
        .params()
        .iter()
        .map(|p| format!("{:?}", p.kind).to_lowercase())
        .collect();
    root.f64_array(
        "prior_lower",
        &[d],
        &lower,
        "see parameter_units",
        "prior lower bounds",
    )?;
    root.f64_array(
        "prior_upper",
        &[d],
        &upper,
        "see parameter_units",
        "prior upper bounds",
    )?;
    root.str_list("prior_kind", &kinds, "uniform or loguniform")?;
    root.f64_array(
        "initial_log_weight",
        &[n],
        &e.initial_log_weights,
        "1",
        "ln(prior / proposal) of each particle: the filter's weights before step 1",
    )?;
    root.f64_array(
        "prune_reference",
        &[e.prune_reference.len()],
        &e.prune_reference,
        "1",
        "best cumulative ln likelihood after each loading step in the passes before (-inf: none)",
    )?;
    Ok((w.commit()?, e))
}

/// The ensemble of this configuration (refused if drawn under other priors or sampler).
pub fn load(cfg: &Resolved) -> Result<Ensemble> {
    let path = layout::ensemble_file(cfg);
    let key = layout::ensemble_key(cfg);
    let r = Reader::open(
        &path,
        &Expect {
            stage: STAGE,
            inputs_sha256: Some(&key),
            rerun: "demcal sample",
            step: None,
        },
    )?;
    read(&r)
}

/// Read the ensemble from an opened file.
pub fn read(r: &Reader) -> Result<Ensemble> {
    let names = r.str_list("parameter_names")?;
    let (p, ps) = r.f64_array("parameters")?;
    let (u, us) = r.f64_array("unit_samples")?;
    let d = names.len();
    if ps.len() != 2 || ps[1] != d || us != ps {
        return Err(Error::input(format!(
            "{}: parameters have shape {ps:?}, expected [N, {d}]",
            r.path.display()
        )));
    }
    let rows = |v: Vec<f64>| v.chunks(d).map(|c| c.to_vec()).collect::<Vec<_>>();
    let (initial_log_weights, _) = r.f64_array("initial_log_weight")?;
    let (prune_reference, _) = r.f64_array("prune_reference")?;
    if initial_log_weights.len() != ps[0] {
        return Err(Error::input(format!(
            "{}: {} initial weights for {} particles",
            r.path.display(),
            initial_log_weights.len(),
            ps[0]
        )));
    }
    Ok(Ensemble {
        names,
        unit: rows(u),
        parameters: rows(p),
        initial_log_weights,
        prune_reference,
    })
}

/// The ensemble, drawn now if missing; one drawn under another configuration is refused
/// (never silently replaced: the runs built on it may have cost hours) unless the command
/// may replace stale files (`--force`, or a run recorded under this configuration since).
pub fn load_or_run(cfg: &Resolved) -> Result<Ensemble> {
    if let (Some(it), true) = (&cfg.iteration, layout::ensemble_file(cfg).exists()) {
        // A later pass's ensemble is derived: drawn from its manifest, which changes only
        // when the passes before it were recomputed. Then it is drawn again.
        if let Ok(e) = load(cfg) {
            return Ok(e);
        }
        eprintln!(
            "N{} iteration {}: the ensemble on disk was drawn from another manifest (the passes before it changed): drawing it again",
            it.grains, it.number
        );
        return run(cfg).map(|(_, e)| e);
    }
    if layout::ensemble_file(cfg).exists() {
        match load(cfg) {
            Ok(e) => return Ok(e),
            Err(e) if !cfg.replace_stale => {
                return Err(Error::input(format!(
                    "{e}\n  (the run directory holds another calibration: pass --force to draw the ensemble anew under this configuration, or --run-dir DIR for a separate run)"
                )))
            }
            Err(_) => {}
        }
    }
    run(cfg).map(|(_, e)| e)
}
