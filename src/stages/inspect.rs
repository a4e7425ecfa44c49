//! `demcal inspect FILE [--json]`: what a demcal file is and what it holds.

use crate::error::Result;
use crate::store::{packing_file, Reader};
use serde_json::{json, Map, Value};
use std::path::Path;

/// A summary of any demcal file, as JSON (printed as text unless `--json`).
pub fn summarize(path: &Path) -> Result<Value> {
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
    out.insert("datasets".into(), Value::Array(datasets(&r, "")?));
    Ok(Value::Object(out))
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
