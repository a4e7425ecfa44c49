//! From the configuration to the engine's and the filter's own types.

use crate::config::{
    ContactLawChoice, MomentLawChoice, NoiseKind as CfgNoise, Observable, PriorShape, Resolved,
    SamplerChoice,
};
use crate::dem::math::Vec3;
use crate::dem::params::{LawKind, MicroParams, MomentMode, Settings};
use crate::dem::simulation::Simulation;
use crate::dem::triaxial::{LoadingRates, Tolerances};
use crate::error::Result;
use crate::filter::{
    NoiseKind, NoiseModel, ObservableNoise, ParamPrior, Prior, PriorKind, SamplerKind,
};
use crate::packing::Packing;

/// Names of the five micro-parameters, in ensemble order.
pub const PARAM_NAMES: [&str; 5] = [
    "log10_young_pa",
    "poisson",
    "rolling_stiffness",
    "rolling_strength",
    "friction_deg",
];
/// Units of the parameters as sampled.
pub const PARAM_UNITS: [&str; 5] = ["log10(Pa)", "1", "1", "1", "deg"];

pub fn law(cfg: &Resolved) -> LawKind {
    match cfg.config.dem.contact_law {
        ContactLawChoice::Cl => LawKind::Cl,
        ContactLawChoice::Hm => LawKind::Hm,
    }
}

pub fn moment_mode(cfg: &Resolved) -> MomentMode {
    match cfg.config.dem.moment_law {
        MomentLawChoice::Scaled => MomentMode::Scaled,
        MomentLawChoice::Yade => MomentMode::YadeCompatible,
    }
}

pub fn settings(cfg: &Resolved) -> Settings {
    let d = &cfg.config.dem;
    Settings {
        damping: d.damping,
        grain_density_kg_m3: d.density_kg_m3,
        density_scaling: d.density_scaling,
        timestep_safety: d.timestep_safety,
        ..Settings::default()
    }
}

pub fn tolerances(cfg: &Resolved) -> Tolerances {
    let d = &cfg.config.dem;
    Tolerances {
        unbalanced: d.unbalanced_tolerance,
        rel_stress: d.stress_tolerance,
        step_budget: d.step_budget,
        mean_overlap_bound: d.mean_overlap_bound,
        ..Tolerances::default()
    }
}

pub fn rates(cfg: &Resolved) -> LoadingRates {
    let r = cfg.config.dem.strain_rate_per_s;
    LoadingRates {
        axial_per_s: r,
        lateral_per_s: 10.0 * r,
        cell_mass_factor: cfg.config.dem.servo_cell_mass_factor,
    }
}

/// A particle's parameter vector (ensemble order) as the engine's parameters.
pub fn micro_params(theta: &[f64]) -> MicroParams {
    MicroParams {
        young_pa: 10f64.powf(theta[0]),
        poisson: theta[1],
        rolling_stiffness: theta[2],
        rolling_strength: theta[3],
        friction_deg: theta[4],
    }
}

/// The prior of the configuration, in ensemble order.
pub fn prior(cfg: &Resolved) -> Result<Prior> {
    let p = &cfg.config.priors;
    let bounds = [
        &p.log10_young_pa,
        &p.poisson,
        &p.rolling_stiffness,
        &p.rolling_strength,
        &p.friction_deg,
    ];
    let params = PARAM_NAMES
        .iter()
        .zip(bounds)
        .map(|(name, b)| ParamPrior {
            name: name.to_string(),
            kind: match b.kind {
                PriorShape::Uniform => PriorKind::Uniform,
                PriorShape::LogUniform => PriorKind::LogUniform,
            },
            lower: b.lower,
            upper: b.upper,
        })
        .collect();
    Prior::new(params).map_err(|e| cfg.key_error("priors", &e.to_string()))
}

pub fn sampler(cfg: &Resolved) -> SamplerKind {
    match cfg.config.filter.sampler {
        SamplerChoice::Halton => SamplerKind::Halton,
        SamplerChoice::ScrambledHalton => SamplerKind::ScrambledHalton,
        SamplerChoice::Sobol => SamplerKind::Sobol,
        SamplerChoice::Lhs => SamplerKind::LatinHypercube,
    }
}

/// The noise model over `filter.observables`, frozen for every model compared.
pub fn noise_model(cfg: &Resolved) -> Result<NoiseModel> {
    let n = &cfg.config.filter.noise;
    let observables = cfg
        .config
        .filter
        .observables
        .iter()
        .map(|o| {
            let t = match o {
                Observable::StressRatio => &n.stress_ratio,
                Observable::VolumetricStrain => &n.volumetric_strain,
                Observable::RadialStrain => &n.radial_strain,
            };
            ObservableNoise {
                model_error: t.model_error,
                ..ObservableNoise::new(match t.kind {
                    CfgNoise::Absolute => NoiseKind::Absolute(t.value),
                    CfgNoise::RelativeToMeasurement => NoiseKind::RelativeToMeasurement(t.value),
                    CfgNoise::RelativeToMax => NoiseKind::RelativeToMax(t.value),
                })
            }
        })
        .collect();
    let correlation = n.correlation.clone();
    let model = NoiseModel::PerObservable {
        observables,
        correlation,
    };
    model
        .validate()
        .map_err(|e| cfg.key_error("filter.noise", &e.to_string()))?;
    Ok(model)
}

/// The recording's observables of `filter.observables`, one row per loading step.
pub fn observed(cfg: &Resolved) -> Vec<Vec<f64>> {
    let r = &cfg.recording;
    (0..r.stress_ratio.len())
        .map(|t| {
            cfg.config
                .filter
                .observables
                .iter()
                .map(|o| match o {
                    Observable::StressRatio => r.stress_ratio[t],
                    Observable::VolumetricStrain => r.volumetric_strain[t],
                    Observable::RadialStrain => r.radial_strain[t],
                })
                .collect()
        })
        .collect()
}

/// A simulation of `packing` with the configuration's DEM settings.
pub fn simulation(
    cfg: &Resolved,
    packing: &Packing,
    law: LawKind,
    mode: MomentMode,
    params: &MicroParams,
) -> std::result::Result<Simulation, String> {
    let positions: Vec<Vec3> = packing
        .positions
        .iter()
        .map(|x| Vec3::new(x[0], x[1], x[2]))
        .collect();
    let [x, y, z] = packing.cell_size_m;
    Simulation::new(
        &packing.radii,
        &positions,
        Vec3::new(x, y, z),
        law,
        params,
        mode,
        settings(cfg),
    )
}

/// Apply `dem.adaptive_density` to a fresh simulation: the density scaling that gives its
/// inertial number at `dem.strain_rate_per_s` and the confining stress. Returns the factor used.
pub fn apply_density_band(
    cfg: &Resolved,
    sim: &mut Simulation,
) -> std::result::Result<f64, String> {
    let Some(target) = cfg
        .config
        .dem
        .adaptive_density
        .as_ref()
        .and_then(|a| a.inertial_number)
    else {
        return Ok(sim.settings().density_scaling);
    };
    let f = crate::dem::triaxial::density_scaling_for_inertial_number(
        sim,
        target,
        cfg.config.dem.strain_rate_per_s,
        cfg.config.experiment.confining_stress_pa,
    )?;
    sim.set_density_scaling(f)?;
    Ok(f)
}
