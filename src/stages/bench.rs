//! `demcal bench`: grain-steps per second of the DEM engine on a confined packing, with the
//! time split between broad phase, contact laws and integration (`dem::bench`).

use super::setup;
use crate::config::Resolved;
use crate::dem::bench::{self as engine, BenchConfig, BenchReport};
use crate::dem::params::{LawKind, MicroParams};
use crate::error::{Error, Result};
use crate::packing::{cloud, Packing};

/// A dense packing of `grains` grains made now (cloud + densification), not written anywhere.
pub fn fresh_packing(cfg: &Resolved, grains: usize) -> Result<Packing> {
    let k = &cfg.config.packings;
    let spec = cloud::CloudSpec {
        grains,
        sieve_diameters: k.grading.sieve_diameters_mm.clone(),
        cumulative_mass_fraction: k.grading.cumulative_mass_fraction.clone(),
        specimen_size_m: k.specimen_size_m,
        target_void_ratio: k.target_void_ratio,
        cloud_solid_fraction: k.cloud_solid_fraction,
        seed: k.seed,
    };
    let c = cloud::make_cloud(&spec).map_err(Error::input)?;
    super::densify::densify(cfg, &c)
}

/// Time `steps` DEM steps of `packing` confined at the configuration's stress (in the
/// portable machine code with `portable_code`).
pub fn run(
    cfg: &Resolved,
    packing: &Packing,
    law: LawKind,
    params: MicroParams,
    steps: u64,
    portable_code: bool,
) -> Result<BenchReport> {
    let bc = BenchConfig {
        packing: packing.to_engine(),
        law,
        params,
        moment_mode: setup::moment_mode(cfg),
        settings: setup::settings(cfg),
        sigma_c_pa: cfg.config.experiment.confining_stress_pa,
        compaction: setup::tolerances(cfg),
        steps,
        portable_code,
    };
    engine::run(&bc).map_err(|e| Error::failed(format!("bench: {e}")))
}
