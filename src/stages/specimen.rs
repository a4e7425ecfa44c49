//! A particle's specimen, from the packing to the state that shears: its simulation, the
//! density band, the preparation to its initial void ratio when the model has one, the
//! isotropic compaction and the shear's servo. One place for the stages' compaction
//! (`dem_steps`) and `demcal triax` (and through it diagnose's DEM runs).

use super::{densify, setup};
use crate::config::{Boundary, Resolved};
use crate::dem::failure::DemFailure;
use crate::dem::params::{LawKind, MicroParams, MomentMode};
use crate::dem::simulation::Simulation;
use crate::dem::triaxial::{self, LoadingStepRecord};
use crate::packing::Packing;

/// A specimen compacted isotropically, its servo set for the shear.
pub struct Compacted {
    pub sim: Simulation,
    /// The state at the end of the isotropic compaction; its DEM steps include the
    /// preparation's.
    pub record: LoadingStepRecord,
    /// Density scaling factor used (fixed, or from `dem.adaptive_density`).
    pub density_scaling: f64,
    /// Inertial number of the axial loading at the confining stress.
    pub inertial_number: f64,
    /// The void ratio the preparation reached, when the parameters have an initial one.
    pub prepared_void_ratio: Option<f64>,
}

/// Why [`compacted`] gave no specimen.
#[derive(Debug)]
pub enum CompactionFailure {
    /// The engine refused the parameters.
    InvalidParameters(String),
    /// `dem.adaptive_density` found no density scaling.
    DensityScaling(String),
    /// The preparation or the compaction failed in the DEM.
    Dem(DemFailure),
}

impl std::fmt::Display for CompactionFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CompactionFailure::InvalidParameters(r) => write!(f, "invalid parameters: {r}"),
            CompactionFailure::DensityScaling(r) => write!(f, "density scaling: {r}"),
            CompactionFailure::Dem(e) => write!(f, "isotropic compaction failed: {e}"),
        }
    }
}

/// The specimen of `params` from `packing`, compacted to `sigma_pa`. With an initial void
/// ratio in `params`, the specimen is first prepared to it at the packing's preparation
/// stress ([`setup::preparation_stress_pa`], the same for every test of a joint
/// calibration, as one specimen preparation), by the authors' friction reduction with the
/// particle's own material ([`triaxial::prepare_void_ratio`]).
pub fn compacted(
    cfg: &Resolved,
    packing: &Packing,
    (law, mode): (LawKind, MomentMode),
    params: &MicroParams,
    sigma_pa: f64,
) -> Result<Compacted, CompactionFailure> {
    let mut sim = setup::simulation(cfg, packing, law, mode, params)
        .map_err(CompactionFailure::InvalidParameters)?;
    if cfg.config.dem.boundary == Boundary::Walls {
        sim.enclose_in_walls()
            .map_err(CompactionFailure::InvalidParameters)?;
    }
    let density_scaling = setup::apply_density_band(cfg, &mut sim, sigma_pa)
        .map_err(CompactionFailure::DensityScaling)?;
    let (rates, tol) = (setup::rates(cfg), setup::tolerances(cfg));
    let inertial_number = triaxial::inertial_number(&sim, rates.axial_per_s, sigma_pa);
    let preparation = match params.initial_void_ratio {
        Some(target) => Some(
            triaxial::prepare_void_ratio(
                &mut sim,
                target,
                setup::preparation_stress_pa(cfg),
                cfg.config.dem.preparation_friction_factor,
                densify::MIN_FRICTION_DEG,
                &rates,
                &tol,
            )
            .map_err(CompactionFailure::Dem)?,
        ),
        None => None,
    };
    let mut record = triaxial::compact_isotropic(&mut sim, sigma_pa, &rates, &tol)
        .map_err(CompactionFailure::Dem)?;
    // The preparation is the specimen's cost too: its steps count as the compaction's.
    record.dem_steps += preparation.as_ref().map_or(0, |p| p.dem_steps);
    let prepared_void_ratio = preparation.map(|p| p.void_ratio);
    triaxial::begin_shear(&mut sim, sigma_pa, &rates, &tol);
    Ok(Compacted {
        sim,
        record,
        density_scaling,
        inertial_number,
        prepared_void_ratio,
    })
}
