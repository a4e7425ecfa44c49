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

/// Names of the paper's five micro-parameters, first in every ensemble, in this order.
pub const BASE_PARAM_NAMES: [&str; 5] = [
    "log10_young_pa",
    "poisson",
    "rolling_stiffness",
    "rolling_strength",
    "friction_deg",
];
/// Units of the base parameters as sampled.
const BASE_PARAM_UNITS: [&str; 5] = ["log10(Pa)", "1", "1", "1", "deg"];
/// The cohesion of the bonds, a parameter of the ensemble when `priors.cohesion_pa` is given.
pub const COHESION: &str = "cohesion_pa";
/// The void ratio a specimen is prepared to, a parameter of the ensemble when
/// `priors.initial_void_ratio` is given.
pub const INITIAL_VOID_RATIO: &str = "initial_void_ratio";
/// The platens' friction angle between rigid walls, a parameter of the ensemble when
/// `priors.platen_friction_deg` is given.
pub const PLATEN_FRICTION: &str = "platen_friction_deg";
/// The grains' rolling strength against the platens, a parameter of the ensemble when
/// `priors.wall_rolling_strength` is given.
pub const WALL_ROLLING: &str = "wall_rolling_strength";

/// The ensemble's parameters with their units: the base five, then the mechanisms'
/// parameters the configuration calibrates (their priors given).
fn params_with_units(cfg: &Resolved) -> Vec<(&'static str, &'static str)> {
    let mut p: Vec<_> = BASE_PARAM_NAMES.into_iter().zip(BASE_PARAM_UNITS).collect();
    if cfg.config.priors.cohesion_pa.is_some() {
        p.push((COHESION, "Pa"));
    }
    if cfg.config.priors.initial_void_ratio.is_some() {
        p.push((INITIAL_VOID_RATIO, "1"));
    }
    if cfg.config.priors.platen_friction_deg.is_some() {
        p.push((PLATEN_FRICTION, "deg"));
    }
    if cfg.config.priors.wall_rolling_strength.is_some() {
        p.push((WALL_ROLLING, "1"));
    }
    p
}

/// Names of the ensemble's parameters, in ensemble order.
pub fn param_names(cfg: &Resolved) -> Vec<&'static str> {
    params_with_units(cfg).into_iter().map(|(n, _)| n).collect()
}

/// [`param_names`] as owned strings (for files and results).
pub fn param_name_strings(cfg: &Resolved) -> Vec<String> {
    param_names(cfg).iter().map(|s| s.to_string()).collect()
}

/// Units of [`param_names`], in the same order.
pub fn param_units(cfg: &Resolved) -> Vec<&'static str> {
    params_with_units(cfg).into_iter().map(|(_, u)| u).collect()
}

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

/// A particle's parameters as the engine's, read by name ([`param_names`]); a parameter
/// the ensemble does not calibrate takes its fixed value from `dem` (the cohesion, the
/// initial void ratio).
pub fn micro_params(cfg: &Resolved, theta: &[f64]) -> MicroParams {
    named_micro_params(&param_names(cfg), theta, &cfg.config.dem)
}

/// [`micro_params`] for parameters named `names` (a stored ensemble's own names), the
/// mechanisms' parameters `names` lacks fixed as in `fixed`. A base parameter missing from
/// `names` is NaN, which the engine refuses with its name.
pub fn named_micro_params(
    names: &[&str],
    theta: &[f64],
    fixed: &crate::config::Dem,
) -> MicroParams {
    let get = |name: &str| {
        names
            .iter()
            .position(|n| *n == name)
            .and_then(|k| theta.get(k).copied())
    };
    MicroParams {
        young_pa: 10f64.powf(get("log10_young_pa").unwrap_or(f64::NAN)),
        poisson: get("poisson").unwrap_or(f64::NAN),
        rolling_stiffness: get("rolling_stiffness").unwrap_or(f64::NAN),
        rolling_strength: get("rolling_strength").unwrap_or(f64::NAN),
        friction_deg: get("friction_deg").unwrap_or(f64::NAN),
        cohesion_pa: get(COHESION).unwrap_or(fixed.cohesion_pa),
        initial_void_ratio: get(INITIAL_VOID_RATIO).or(fixed.initial_void_ratio),
        platen_friction_deg: get(PLATEN_FRICTION).unwrap_or(fixed.platen_friction_deg),
        wall_rolling_strength: get(WALL_ROLLING).unwrap_or(fixed.wall_rolling_strength),
    }
}

/// A parameter set as a particle of the configuration's ensemble, by name (the inverse of
/// [`micro_params`]). A cohesion or an initial void ratio the ensemble does not calibrate
/// must be the configuration's (`dem`).
pub fn particle_of(cfg: &Resolved, p: &MicroParams) -> std::result::Result<Vec<f64>, String> {
    let names = param_names(cfg);
    if !names.contains(&COHESION) && p.cohesion_pa != cfg.config.dem.cohesion_pa {
        return Err(format!(
            "C = {} Pa: this configuration fixes the cohesion at dem.cohesion_pa = {} Pa; \
             set dem.cohesion_pa (or give priors.cohesion_pa to calibrate it)",
            p.cohesion_pa, cfg.config.dem.cohesion_pa
        ));
    }
    let fixed_e0 = cfg.config.dem.initial_void_ratio;
    if !names.contains(&INITIAL_VOID_RATIO) && p.initial_void_ratio != fixed_e0 {
        let shown = |e: Option<f64>| e.map_or("the packing's own".to_string(), |e| e.to_string());
        return Err(format!(
            "e0 = {}: this configuration fixes the initial void ratio at \
             dem.initial_void_ratio = {}; set dem.initial_void_ratio (or give \
             priors.initial_void_ratio to calibrate it)",
            shown(p.initial_void_ratio),
            shown(fixed_e0)
        ));
    }
    if !names.contains(&PLATEN_FRICTION)
        && p.platen_friction_deg != cfg.config.dem.platen_friction_deg
    {
        return Err(format!(
            "phi_p = {} deg: this configuration fixes the platens' friction at \
             dem.platen_friction_deg = {} deg; set dem.platen_friction_deg (or give \
             priors.platen_friction_deg to calibrate it)",
            p.platen_friction_deg, cfg.config.dem.platen_friction_deg
        ));
    }
    if !names.contains(&WALL_ROLLING)
        && p.wall_rolling_strength != cfg.config.dem.wall_rolling_strength
    {
        return Err(format!(
            "eta_w = {}: this configuration fixes the rolling strength at the platens at \
             dem.wall_rolling_strength = {}; set dem.wall_rolling_strength (or give \
             priors.wall_rolling_strength to calibrate it)",
            p.wall_rolling_strength, cfg.config.dem.wall_rolling_strength
        ));
    }
    if names.contains(&INITIAL_VOID_RATIO) && p.initial_void_ratio.is_none() {
        return Err(
            "this configuration calibrates the initial void ratio (priors.initial_void_ratio): \
             give one, e.g. --param e0=0.62"
                .into(),
        );
    }
    Ok(names
        .iter()
        .map(|n| match *n {
            "log10_young_pa" => p.young_pa.log10(),
            "poisson" => p.poisson,
            "rolling_stiffness" => p.rolling_stiffness,
            "rolling_strength" => p.rolling_strength,
            "friction_deg" => p.friction_deg,
            INITIAL_VOID_RATIO => p.initial_void_ratio.unwrap_or_default(),
            PLATEN_FRICTION => p.platen_friction_deg,
            WALL_ROLLING => p.wall_rolling_strength,
            // COHESION, the only other name param_names gives.
            _ => p.cohesion_pa,
        })
        .collect())
}

/// The prior of the configuration, in ensemble order.
pub fn prior(cfg: &Resolved) -> Result<Prior> {
    let p = &cfg.config.priors;
    let mut bounds = vec![
        &p.log10_young_pa,
        &p.poisson,
        &p.rolling_stiffness,
        &p.rolling_strength,
        &p.friction_deg,
    ];
    bounds.extend(p.cohesion_pa.as_ref());
    bounds.extend(p.initial_void_ratio.as_ref());
    bounds.extend(p.platen_friction_deg.as_ref());
    bounds.extend(p.wall_rolling_strength.as_ref());
    let params = param_names(cfg)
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

/// The noise model over `filter.observables` of each test of the loading program (one for
/// a single test): `filter.noise`, with a test's own `noise` terms in place.
pub fn noise_model(cfg: &Resolved) -> Result<Vec<NoiseModel>> {
    (0..cfg.program.tests.len())
        .map(|i| noise_model_of(cfg, &cfg.test_noise(i), &cfg.test_noise_key(i)))
        .collect()
}

fn noise_model_of(cfg: &Resolved, n: &crate::config::Noise, key: &str) -> Result<NoiseModel> {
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
        .map_err(|e| cfg.key_error(key, &e.to_string()))?;
    Ok(model)
}

/// The noise covariance at 0-based row `row` of the recording's `observed` rows, under the
/// noise of that row's test (`noise`: [`noise_model`]'s, one per test), taken within the
/// rows of that test: a noise relative to a maximum is relative to its own test's in a
/// joint calibration.
pub fn covariance_at(
    cfg: &Resolved,
    noise: &[NoiseModel],
    observed: &[Vec<f64>],
    row: usize,
) -> std::result::Result<crate::filter::Covariance, crate::filter::FilterError> {
    let (rows, local) = cfg.program.rows_of(row);
    let within = observed.get(rows.clone()).ok_or_else(|| {
        crate::filter::FilterError::InvalidInput(format!(
            "noise model: steps {}..={} of a test asked, the recording has {} steps",
            rows.start + 1,
            rows.end,
            observed.len()
        ))
    })?;
    let test = cfg.program.test_index_of(row + 1);
    let model = noise.get(test).ok_or_else(|| {
        crate::filter::FilterError::InvalidInput(format!("no noise model for test {test}"))
    })?;
    model.covariance(within, local)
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

/// The stress a packing is prepared at, and a specimen to its initial void ratio: 0.1 x the
/// first test's confining stress (the authors' protocol).
pub fn preparation_stress_pa(cfg: &Resolved) -> f64 {
    0.1 * cfg.program.tests[0].confining_stress_pa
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
/// inertial number at `dem.strain_rate_per_s` and the confining stress `sigma_pa`. Returns
/// the factor used.
pub fn apply_density_band(
    cfg: &Resolved,
    sim: &mut Simulation,
    sigma_pa: f64,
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
        sigma_pa,
    )?;
    sim.set_density_scaling(f)?;
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dem_with_cohesion(cohesion_pa: f64) -> crate::config::Dem {
        crate::config::Dem {
            cohesion_pa,
            ..Default::default()
        }
    }

    #[test]
    fn parameters_are_read_by_name_in_any_order() {
        let names = [
            COHESION,
            "friction_deg",
            "rolling_strength",
            "rolling_stiffness",
            "poisson",
            "log10_young_pa",
        ];
        let p = named_micro_params(
            &names,
            &[5e4, 30.0, 0.2, 0.1, 0.25, 9.0],
            &dem_with_cohesion(7.0),
        );
        assert_eq!(
            (
                p.young_pa,
                p.poisson,
                p.rolling_stiffness,
                p.rolling_strength
            ),
            (1e9, 0.25, 0.1, 0.2)
        );
        assert_eq!((p.friction_deg, p.cohesion_pa), (30.0, 5e4));
        // Not calibrated: the fixed cohesion.
        let p = named_micro_params(
            &BASE_PARAM_NAMES,
            &[9.0, 0.25, 0.1, 0.2, 30.0],
            &dem_with_cohesion(7.0),
        );
        assert_eq!(p.cohesion_pa, 7.0);
        // A base parameter missing from the names is refused by the engine, by name.
        let p = named_micro_params(
            &BASE_PARAM_NAMES[..4],
            &[9.0, 0.25, 0.1, 0.2],
            &dem_with_cohesion(0.0),
        );
        let e = p.validate(LawKind::Cl).unwrap_err();
        assert!(e.contains("friction"), "{e}");
    }
}
