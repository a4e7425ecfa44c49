//! `demcal prepare`: one stress-free packing per grain count, written to
//! `<run>/prepare/packing_N<Ng>.h5`, made by random sequential addition or read from YADE.

use crate::config::Resolved;
use crate::digest::sha256_hex;
use crate::error::{Error, Result};
use crate::packing::{cloud, yade_text, Packing};
use crate::store::packing_file;
use crate::store::Header;
use std::path::{Path, PathBuf};

fn packing_header(cfg: &Resolved, grains: usize, imported_sha256: Option<&str>) -> Result<Header> {
    let key = super::layout::packing_key(cfg, grains, imported_sha256);
    super::header(cfg, packing_file::STAGE, &key)
}

/// What `prepare` made: one entry per grain count.
pub struct Prepared {
    pub path: PathBuf,
    pub packing: Packing,
}

/// Make (or import) every packing of the configuration.
pub fn run(cfg: &Resolved, from_yade: Option<&Path>) -> Result<Vec<Prepared>> {
    if from_yade.is_none() && cfg.config.packings.from_yade.is_some() {
        return run_all_configured(cfg);
    }
    let k = &cfg.config.packings;
    let grading = Some((
        k.grading.sieve_diameters_mm.as_slice(),
        k.grading.cumulative_mass_fraction.as_slice(),
    ));
    if let Some(file) = from_yade {
        let bytes = std::fs::read(file).map_err(|e| {
            Error::input(format!(
                "{}: cannot read the YADE packing: {e}",
                file.display()
            ))
        })?;
        let text = String::from_utf8_lossy(&bytes);
        let packing = yade_text::parse(&text, &file.display().to_string()).map_err(Error::input)?;
        let n = packing.grains();
        if !k.grains.contains(&n) {
            return Err(Error::input(format!(
                "{}: holds {n} grains, but packings.grains is {:?}; add {n} there (or --set packings.grains=[{n}])",
                file.display(),
                k.grains
            )));
        }
        let (overlap, pair) = packing.max_overlap_ratio();
        if overlap > cfg.config.dem.mean_overlap_bound {
            let (i, j) = pair.unwrap_or((0, 0));
            return Err(Error::input(format!(
                "{}: grains {} and {} overlap by {:.1} % of the smaller radius (bound: dem.mean_overlap_bound = {})",
                file.display(),
                i + 1,
                j + 1,
                100.0 * overlap,
                cfg.config.dem.mean_overlap_bound
            )));
        }
        let imported = sha256_hex(&bytes);
        let dest = packing_file::path(&cfg.root_dir, n);
        let key = super::layout::packing_key(cfg, n, Some(&imported));
        // Another file imported under the same configuration is no leftover: --force only.
        super::check_replace(&dest, &key, cfg.force, "demcal prepare")?;
        let hdr = packing_header(cfg, n, Some(&imported))?;
        let path = packing_file::write(&dest, &hdr, &packing, None)?;
        return Ok(vec![Prepared { path, packing }]);
    }
    // Every packing is checked before the first is made: densifying takes minutes.
    for &n in &k.grains {
        let key = super::layout::packing_key(cfg, n, None);
        super::check_replace(
            &packing_file::path(&cfg.root_dir, n),
            &key,
            cfg.replace_stale,
            "demcal prepare",
        )?;
    }
    let mut out = Vec::new();
    for &n in &k.grains {
        let hdr = packing_header(cfg, n, None)?;
        let spec = cloud::CloudSpec {
            grains: n,
            sieve_diameters: k.grading.sieve_diameters_mm.clone(),
            cumulative_mass_fraction: k.grading.cumulative_mass_fraction.clone(),
            specimen_size_m: k.specimen_size_m,
            target_void_ratio: k.target_void_ratio,
            cloud_solid_fraction: k.cloud_solid_fraction,
            seed: k.seed,
        };
        let packing = cloud::make_cloud(&spec)
            .map_err(|e| Error::input(format!("packings (N = {n}): {e}")))?;
        let packing = if k.densify {
            super::densify::densify(cfg, &packing)?
        } else {
            packing
        };
        let packing = spatially_sorted(packing);
        let path = packing_file::write(
            &packing_file::path(&cfg.root_dir, n),
            &hdr,
            &packing,
            grading,
        )?;
        out.push(Prepared { path, packing });
    }
    Ok(out)
}

/// `demcal prepare` with `packings.from_yade`: import that file, make the other grain counts.
fn run_all_configured(cfg: &Resolved) -> Result<Vec<Prepared>> {
    let file = cfg
        .base_dir
        .join(cfg.config.packings.from_yade.as_deref().unwrap_or_default());
    let mut out = run(cfg, Some(&file))?;
    let n = out.first().map(|p| p.packing.grains());
    let mut rest = cfg.clone();
    rest.config.packings.from_yade = None;
    rest.config.packings.grains.retain(|&g| Some(g) != n);
    if !rest.config.packings.grains.is_empty() {
        out.extend(run(&rest, None)?);
    }
    Ok(out)
}

/// The packing file `prepare` wrote for `grains`, checked against the configuration.
pub fn load(cfg: &Resolved, grains: usize) -> Result<Packing> {
    let path = packing_file::path(&cfg.root_dir, grains);
    // A YADE import hashes the imported file too, so only the stage is checked here and the
    // packing section separately below.
    let p = packing_file::read(&path, None)?;
    if p.grains() != grains {
        return Err(Error::input(format!(
            "{}: holds {} grains, expected {grains}; rerun `demcal prepare`",
            path.display(),
            p.grains()
        )));
    }
    Ok(p)
}

/// Make the packings that are missing or were made under another `packings` section; keep
/// the others (densification is expensive). With `packings.from_yade`, its grain count is
/// imported from that file. Returns what was made.
pub fn run_missing(cfg: &Resolved) -> Result<Vec<Prepared>> {
    let mut out = Vec::new();
    let mut imported = None;
    if let Some(f) = &cfg.config.packings.from_yade {
        let file = cfg.base_dir.join(f);
        let bytes = std::fs::read(&file).map_err(|e| {
            cfg.key_error(
                "packings.from_yade",
                &format!("{}: cannot read the YADE packing: {e}", file.display()),
            )
        })?;
        let n = yade_text::parse(
            &String::from_utf8_lossy(&bytes),
            &file.display().to_string(),
        )
        .map_err(|e| cfg.key_error("packings.from_yade", &e))?
        .grains();
        let key = super::layout::packing_key(cfg, n, Some(&sha256_hex(&bytes)));
        if packing_file::read(&packing_file::path(&cfg.root_dir, n), Some(&key)).is_err() {
            out.extend(run(cfg, Some(&file))?);
        }
        imported = Some(n);
    }
    let missing: Vec<usize> = cfg
        .config
        .packings
        .grains
        .iter()
        .cloned()
        .filter(|&n| Some(n) != imported)
        .filter(|&n| {
            let key = super::layout::packing_key(cfg, n, None);
            packing_file::read(&packing_file::path(&cfg.root_dir, n), Some(&key)).is_err()
        })
        .collect();
    if missing.is_empty() {
        return Ok(out);
    }
    let mut only = cfg.clone();
    only.config.packings.grains = missing;
    only.config.packings.from_yade = None;
    out.extend(run(&only, None)?);
    Ok(out)
}

/// The grains renumbered along a space-filling order, so that neighbours sit near each other
/// in memory: every particle's simulation starts from this packing and runs faster for it.
fn spatially_sorted(p: Packing) -> Packing {
    let (sorted, _) = p.to_engine().spatially_sorted();
    Packing {
        radii: sorted.radii,
        positions: sorted.positions.iter().map(|v| [v.x, v.y, v.z]).collect(),
        ..p
    }
}
