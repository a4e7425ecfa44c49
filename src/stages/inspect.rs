//! `demcal inspect FILE [--json]`: what a demcal file is and what it holds.

use crate::error::Result;
use crate::store::{packing_file, Reader};
use serde_json::{json, Map, Value};
use std::path::Path;

/// A summary of any demcal file, as JSON (printed as text unless `--json`).
pub fn summarize(path: &Path) -> Result<Value> {
    if path.ends_with(super::recorded::FILE) {
        return recorded_summary(path);
    }
    if path.extension().is_some_and(|e| e == "json") {
        return manifest_summary(path);
    }
    let r = Reader::open_any(path)?;
    let mut out = Map::new();
    out.insert("file".into(), json!(path.display().to_string()));
    out.insert("stage".into(), json!(r.header.stage));
    out.insert("schema_version".into(), json!(crate::store::SCHEMA_VERSION));
    out.insert("demcal_version".into(), json!(r.demcal_version));
    out.insert("config_sha256".into(), json!(r.header.config_sha256));
    out.insert("inputs_sha256".into(), json!(r.header.inputs_sha256));
    out.insert("created_utc".into(), json!(r.header.created_utc));
    if r.header.stage == packing_file::STAGE {
        let p = packing_file::read_from(&r)?;
        let rmin = p.radii.iter().cloned().fold(f64::INFINITY, f64::min);
        let rmax = p.radii.iter().cloned().fold(0.0, f64::max);
        let mut pk = json!({
            "grains": p.grains(),
            "radius_min_m": rmin,
            "radius_max_m": rmax,
            "cell_size_m": p.cell_size_m,
            "porosity": p.porosity(),
            "void_ratio": p.void_ratio(),
            "origin": p.origin,
            "seed": p.seed,
        });
        if let Some(d) = &p.densification {
            pk["densification"] = json!({
                "void_ratio": d.void_ratio,
                "stress_pa": d.stress_pa,
                "friction_history_deg": d.friction_history_deg,
                "dem_steps": d.dem_steps,
            });
        }
        out.insert("packing".into(), pk);
    }
    match r.header.stage.as_str() {
        "filter" => {
            out.insert("filter".into(), filter_summary(&r, path)?);
        }
        "sample" => {
            let e = super::sample::read(&r)?;
            let d = e.names.len();
            let range = |k: usize| {
                let col: Vec<f64> = e.parameters.iter().map(|p| p[k]).collect();
                json!([
                    col.iter().cloned().fold(f64::INFINITY, f64::min),
                    col.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                ])
            };
            out.insert(
                "ensemble".into(),
                json!({
                    "iteration": r.u64_attr("", "iteration").unwrap_or(1),
                    "drawn_from": if r.u64_attr("", "iteration").unwrap_or(1) > 1 {
                        "the proposal of the iteration's manifest (calibration/N<g>/iteration_<k>.json); initial_log_weight = ln(prior/proposal)"
                    } else {
                        "the prior, with the low-discrepancy sampler"
                    },
                    "particles": e.parameters.len(),
                    "sampler": r.str_attr("", "sampler").unwrap_or_default(),
                    "parameters": e.names,
                    "ranges": (0..d).map(range).collect::<Vec<_>>(),
                }),
            );
        }
        "compact" | "shear" => {
            let o = super::records::read_outcomes(&r)?;
            let ok: Vec<_> = o.iter().filter_map(|x| x.record()).collect();
            let mean = |f: &dyn Fn(&crate::dem::triaxial::LoadingStepRecord) -> f64| {
                if ok.is_empty() {
                    f64::NAN
                } else {
                    ok.iter().map(|r| f(r)).sum::<f64>() / ok.len() as f64
                }
            };
            out.insert(
                "step".into(),
                json!({
                    "loading_step": r.u64_attr("", "step").unwrap_or(0),
                    "particles": o.len(),
                    "failed": o.iter().filter(|x| matches!(x, super::records::Outcome::Failed { .. })).count(),
                    "pruned": o.iter().filter(|x| matches!(x, super::records::Outcome::Pruned { .. })).count(),
                    "not_running": not_running(&o),
                    "mean_stress_ratio": mean(&|r| r.stress_ratio),
                    "mean_volumetric_strain": mean(&|r| r.volumetric_strain),
                    "mean_void_ratio": mean(&|r| r.void_ratio),
                    "dem_steps": ok.iter().map(|r| r.dem_steps).sum::<u64>(),
                }),
            );
        }
        super::iterations::pool::STAGE => {
            out.insert("posterior".into(), posterior_summary(&r)?);
        }
        _ => {}
    }
    out.insert("datasets".into(), Value::Array(datasets(&r, "")?));
    Ok(Value::Object(out))
}

/// Step, ESS, evidence, posterior mean +/- std and the top particles of a filter file (the
/// parameters come from the run's ensemble, found beside it).
fn filter_summary(r: &Reader, path: &Path) -> Result<Value> {
    let names = r.str_list("parameter_names")?;
    let mean = r.f64_array("posterior_mean")?.0;
    let std = r.f64_array("posterior_std")?.0;
    let weights = r.f64_array("weight")?.0;
    let mut order: Vec<usize> = (0..weights.len()).collect();
    order.sort_by(|&a, &b| weights[b].total_cmp(&weights[a]).then(a.cmp(&b)));
    let ensemble = path
        .parent()
        .and_then(|p| p.parent())
        .and_then(|p| p.parent())
        .map(|run| run.join("sample").join("ensemble.h5"))
        .and_then(|p| Reader::open_any(&p).ok())
        .and_then(|e| super::sample::read(&e).ok());
    let top: Vec<Value> = order
        .iter()
        .take(5)
        .map(|&i| {
            json!({
                "particle": i,
                "weight": weights[i],
                "parameters": ensemble.as_ref().and_then(|e| e.parameters.get(i).cloned()),
            })
        })
        .collect();
    Ok(json!({
        "loading_step": r.u64_attr("", "step")?,
        "masked": r.u64_attr("", "masked")? == 1,
        "ess": r.f64_attr("", "ess")?,
        "log_evidence": r.f64_attr("", "log_evidence")?,
        "log_evidence_increment": r.f64_attr("", "log_evidence_increment")?,
        "failed_particles": r.u64_attr("", "failed_particles")?,
        "posterior": names.iter().enumerate().map(|(k, n)| json!({"name": n, "mean": mean[k], "std": std[k]})).collect::<Vec<_>>(),
        "top_particles": top,
    }))
}

fn datasets(r: &Reader, group: &str) -> Result<Vec<Value>> {
    let mut v = Vec::new();
    for m in r.members(group)? {
        let full = if group.is_empty() {
            m.clone()
        } else {
            format!("{group}/{m}")
        };
        if let Ok(units) = r.units(&full) {
            let shape = r
                .f64_array(&full)
                .map(|(_, s)| s)
                .or_else(|_| r.i64_array(&full).map(|(_, s)| s));
            let shape = shape
                .unwrap_or_else(|_| r.str_list(&full).map(|l| vec![l.len()]).unwrap_or_default());
            v.push(json!({ "name": full, "shape": shape, "units": units }));
        } else {
            v.extend(datasets(r, &full)?);
        }
    }
    Ok(v)
}

/// The summary as the text a person reads.
pub fn render_text(s: &Value) -> String {
    let g = |k: &str| s.get(k).and_then(|v| v.as_str()).unwrap_or("").to_string();
    if g("stage") == "iteration manifest" || g("stage") == "resolved configuration" {
        let mut t = format!("{}\n", g("file"));
        for (k, v) in s.as_object().into_iter().flatten() {
            if k != "file" {
                t += &format!("  {k}: {v}\n");
            }
        }
        return t;
    }
    let mut t = format!(
        "{}\n  stage: {}   schema: {}   demcal {}\n  created (run start): {}\n  config sha256: {}\n  inputs sha256: {}\n",
        g("file"),
        g("stage"),
        s["schema_version"],
        g("demcal_version"),
        g("created_utc"),
        g("config_sha256"),
        g("inputs_sha256"),
    );
    if let Some(p) = s.get("packing") {
        let f = |k: &str| p[k].as_f64().unwrap_or(f64::NAN);
        let c = &p["cell_size_m"];
        t += &format!(
            "  packing: {} grains, radius {:.3} to {:.3} mm, cell {:.2} x {:.2} x {:.2} mm\n  porosity {:.4}, void ratio {:.4}\n  origin: {}\n",
            p["grains"],
            1e3 * f("radius_min_m"),
            1e3 * f("radius_max_m"),
            1e3 * c[0].as_f64().unwrap_or(f64::NAN),
            1e3 * c[1].as_f64().unwrap_or(f64::NAN),
            1e3 * c[2].as_f64().unwrap_or(f64::NAN),
            f("porosity"),
            f("void_ratio"),
            p["origin"].as_str().unwrap_or(""),
        );
        if let Some(d) = p.get("densification") {
            t += &format!(
                "  densified to e = {:.4} at {:.0} Pa in {} DEM steps; friction {} deg\n",
                d["void_ratio"].as_f64().unwrap_or(f64::NAN),
                d["stress_pa"].as_f64().unwrap_or(f64::NAN),
                d["dem_steps"],
                d["friction_history_deg"]
                    .as_array()
                    .map(|v| v
                        .iter()
                        .map(|x| format!("{:.2}", x.as_f64().unwrap_or(f64::NAN)))
                        .collect::<Vec<_>>()
                        .join(" -> "))
                    .unwrap_or_default()
            );
        }
    }
    if let Some(f) = s.get("filter") {
        let n = |k: &str| f[k].as_f64().unwrap_or(f64::NAN);
        t += &format!(
            "  loading step {}{}: ESS {:.2}, ln evidence {:.3} (increment {:.3}), {} failed\n  posterior:\n",
            f["loading_step"],
            if f["masked"].as_bool() == Some(true) { " (masked)" } else { "" },
            n("ess"),
            n("log_evidence"),
            n("log_evidence_increment"),
            f["failed_particles"]
        );
        for p in f["posterior"].as_array().into_iter().flatten() {
            t += &format!(
                "    {:<20} {:>12.5} +/- {:<12.5}\n",
                p["name"].as_str().unwrap_or(""),
                p["mean"].as_f64().unwrap_or(f64::NAN),
                p["std"].as_f64().unwrap_or(f64::NAN)
            );
        }
        t += "  top particles:\n";
        for p in f["top_particles"].as_array().into_iter().flatten() {
            t += &format!(
                "    #{:<5} weight {:.4}  {}\n",
                p["particle"],
                p["weight"].as_f64().unwrap_or(f64::NAN),
                p["parameters"]
            );
        }
    }
    for key in ["ensemble", "step", "posterior"] {
        if let Some(v) = s.get(key) {
            t += &format!("  {key}: {v}\n");
        }
    }
    if let Some(Value::Array(ds)) = s.get("datasets") {
        t += "  datasets:\n";
        for d in ds {
            t += &format!(
                "    {:<40} {:<14} [{}]\n",
                d["name"].as_str().unwrap_or(""),
                d["shape"].to_string(),
                d["units"].as_str().unwrap_or("")
            );
        }
    }
    t
}

/// The failed and pruned particles of an outcomes file, with their step and reason.
fn not_running(o: &[super::records::Outcome]) -> Vec<Value> {
    use super::records::Outcome;
    o.iter()
        .enumerate()
        .filter_map(|(i, x)| match x {
            Outcome::Ok(_) => None,
            Outcome::Failed {
                reason,
                loading_step,
            } => Some(json!({"particle": i, "status": "failed", "at_step": loading_step, "reason": reason})),
            Outcome::Pruned { after_step, reason } => Some(
                json!({"particle": i, "status": "pruned", "after_step": after_step, "reason": reason}),
            ),
        })
        .collect()
}

/// The pooled posterior of an iterative calibration: passes, ESS, evidence, best particle.
fn posterior_summary(r: &Reader) -> Result<Value> {
    let lw = r.f64_array("log_weight")?.0;
    let ln_l = r.f64_array("ln_likelihood")?.0;
    let it = r.i64_array("iteration")?.0;
    let particle = r.i64_array("particle")?.0;
    let status = r.i64_array("status")?.0;
    let (params, shape) = r.f64_array("parameters")?;
    let names = r.str_list("parameter_names")?;
    let d = shape.get(1).copied().unwrap_or(1).max(1);
    let best = (0..ln_l.len())
        .filter(|&i| ln_l[i].is_finite())
        .max_by(|&a, &b| ln_l[a].total_cmp(&ln_l[b]));
    let count = |c: i64| status.iter().filter(|&&s| s == c).count();
    Ok(json!({
        "what": "every particle of every iteration, weighted at the stated noise by deterministic-mixture importance weights (docs/calibration.md); weighting 'tempered' is GrainLearning's, for comparison",
        "iterations": r.u64_attr("", "iterations")?,
        "particles": lw.len(),
        "finished": count(0),
        "failed": count(1),
        "pruned": count(2),
        "weighting": r.str_attr("", "weighting")?,
        "tempering_exponent": r.f64_attr("", "tempering_exponent")?,
        "ess": r.f64_attr("", "ess")?,
        "log_evidence": r.f64_attr("", "log_evidence")?,
        "iteration_particles": r.i64_array("iteration_particles")?.0,
        "best": best.map(|i| json!({
            "iteration": it[i],
            "particle": particle[i],
            "ln_likelihood": ln_l[i],
            "weight": lw[i].exp(),
            "parameters": names.iter().cloned().zip(params[i * d..(i + 1) * d].iter().map(|v| json!(v))).collect::<Map<String, Value>>(),
        })),
    }))
}

/// A run's recorded configuration (`config/resolved.json`) and how its recording was put on
/// the loading steps (interpolated, masked or anchored before its first point).
fn recorded_summary(path: &Path) -> Result<Value> {
    let r = super::recorded::read_at(path)?
        .ok_or_else(|| crate::error::Error::input(format!("{}: no such file", path.display())))?;
    let e = &r.config.experiment;
    let rec = r.base_dir.join(&e.recording);
    let on_steps = match crate::experiment::load(&rec, e) {
        Ok(x) => x.grid,
        Err(m) => format!("cannot be read now: {m}"),
    };
    Ok(json!({
        "file": path.display().to_string(),
        "stage": "resolved configuration",
        "what": "the configuration every file of the run was made under; read-only commands use it when given none",
        "config_file": r.config_file.display().to_string(),
        "sets": r.sets,
        "config_sha256": r.config_sha256,
        "recording": rec.display().to_string(),
        "recording_on_steps": on_steps,
        "masked_steps": e.masked_steps,
        "demcal_version": r.demcal_version,
    }))
}

/// An iteration manifest (`calibration/N<g>/iteration_<k>.json`).
fn manifest_summary(path: &Path) -> Result<Value> {
    let bytes = std::fs::read(path)
        .map_err(|e| crate::error::Error::input(format!("{}: cannot read: {e}", path.display())))?;
    let m = super::iterations::manifest::read_bytes(path, &bytes)?;
    Ok(json!({
        "file": path.display().to_string(),
        "stage": "iteration manifest",
        "what": "written before the iteration's work starts: the proposal its particles are drawn from, fitted to the iterations before it, and the reference the pruning rule compares with",
        "iteration": m.iteration,
        "grains": m.grains,
        "particles": m.particles,
        "proposal": m.proposal.kind(),
        "proposal_components": match &m.proposal {
            crate::filter::Proposal::Mixture(x) => x
                .components
                .iter()
                .map(|c| json!({"role": c.role, "particles": c.particles}))
                .collect::<Vec<_>>(),
            _ => Vec::new(),
        },
        "proposal_beta": m.beta,
        "proposal_fit_ess": m.fit_ess,
        "posterior_ess_before": m.posterior_ess,
        "fitted_to": m.inputs.len(),
        "sha256": crate::digest::sha256_hex(&bytes),
    }))
}
