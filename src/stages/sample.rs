//! `demcal sample`: the ensemble of parameter vectors ("particles"), drawn from the prior
//! with a low-discrepancy sequence, written to `<run>/sample/ensemble.h5`.

use super::layout;
use super::setup::{self, PARAM_NAMES, PARAM_UNITS};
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
}

/// Draw the ensemble and write it.
pub fn run(cfg: &Resolved) -> Result<(PathBuf, Ensemble)> {
    let prior = setup::prior(cfg)?;
    let f = &cfg.config.filter;
    let unit = crate::filter::sample_unit(setup::sampler(cfg), f.particles, prior.dim(), f.seed)
        .map_err(|e| cfg.key_error("filter.sampler", &e.to_string()))?;
    let parameters = prior
        .map_unit_samples(&unit)
        .map_err(|e| Error::failed(e.to_string()))?;
    let e = Ensemble {
        names: PARAM_NAMES.iter().map(|s| s.to_string()).collect(),
        unit,
        parameters,
    };
    let path = layout::ensemble_file(cfg);
    let w = Writer::create(
        &path,
        &super::header(cfg, STAGE, &layout::ensemble_key(cfg))?,
    )?;
    let root = w.root();
    let (n, d) = (e.parameters.len(), e.names.len());
    root.u64_attr("particles", n as u64)?;
    root.u64_attr("iteration", 1)?;
    root.u64_attr("seed", f.seed)?;
    root.str_attr("sampler", &format!("{:?}", f.sampler).to_lowercase())?;
    root.str_list(
        "parameter_names",
        &e.names,
        "parameter order of the columns",
    )?;
    let units: Vec<String> = PARAM_UNITS.iter().map(|s| s.to_string()).collect();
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
    Ok(Ensemble {
        names,
        unit: rows(u),
        parameters: rows(p),
    })
}

/// The ensemble, drawn now if missing; one drawn under another configuration is refused
/// (never silently replaced: the runs built on it may have cost hours).
pub fn load_or_run(cfg: &Resolved) -> Result<Ensemble> {
    if layout::ensemble_file(cfg).exists() {
        return load(cfg).map_err(|e| {
            Error::input(format!(
                "{e}\n  (the run directory holds another calibration: use --run-dir, or delete it)"
            ))
        });
    }
    run(cfg).map(|(_, e)| e)
}
