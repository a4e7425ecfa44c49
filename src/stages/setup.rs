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
/// A parameter of a mechanism the engine models beyond the paper's five. It is calibrated, a
/// parameter of the ensemble after the base five in [`MODEL_PARAMS`]' order, when its prior
/// (`priors.<name>`) is given, and fixed at `dem.<name>` otherwise.
pub struct ModelParam {
    /// The ensemble's name, and its key in `priors` and in `dem`.
    pub name: &'static str,
    /// The unit as sampled.
    pub unit: &'static str,
    /// Its name for `triax --param`.
    pub short: &'static str,
    /// What it is, in messages.
    what: &'static str,
    prior: fn(&crate::config::Priors) -> Option<&crate::config::PriorBounds>,
    fixed: fn(&crate::config::Dem) -> Option<f64>,
    get: fn(&MicroParams) -> Option<f64>,
    set: fn(&mut MicroParams, Option<f64>),
}

impl ModelParam {
    /// Its prior, when the configuration calibrates it.
    pub fn prior<'a>(&self, cfg: &'a Resolved) -> Option<&'a crate::config::PriorBounds> {
        (self.prior)(&cfg.config.priors)
    }

    /// Its value in `p` (None: an initial void ratio left to the packing).
    pub fn get(&self, p: &MicroParams) -> Option<f64> {
        (self.get)(p)
    }

    /// Sets it in `p`.
    pub fn set(&self, p: &mut MicroParams, v: Option<f64>) {
        (self.set)(p, v)
    }

    /// Its fixed value, `dem.<name>`.
    pub fn fixed(&self, d: &crate::config::Dem) -> Option<f64> {
        (self.fixed)(d)
    }

    /// A value as messages show it, with its unit.
    fn shown(&self, v: Option<f64>) -> String {
        match (v, self.unit) {
            (None, _) => "the packing's own".into(),
            (Some(x), "1") => x.to_string(),
            (Some(x), u) => format!("{x} {u}"),
        }
    }
}

/// The mechanisms' parameters, in ensemble order: the bonds' cohesion C [Pa], the void ratio
/// e0 a specimen is prepared to, and between rigid walls the platens' friction angle phi_p
/// [deg] and the grains' rolling strength against them eta_w.
pub const MODEL_PARAMS: [ModelParam; 4] = [
    ModelParam {
        name: COHESION,
        unit: "Pa",
        short: "C",
        what: "the cohesion",
        prior: |p| p.cohesion_pa.as_ref(),
        fixed: |d| Some(d.cohesion_pa),
        get: |p| Some(p.cohesion_pa),
        set: |p, v| p.cohesion_pa = v.unwrap_or_default(),
    },
    ModelParam {
        name: INITIAL_VOID_RATIO,
        unit: "1",
        short: "e0",
        what: "the initial void ratio",
        prior: |p| p.initial_void_ratio.as_ref(),
        fixed: |d| d.initial_void_ratio,
        get: |p| p.initial_void_ratio,
        set: |p, v| p.initial_void_ratio = v,
    },
    ModelParam {
        name: PLATEN_FRICTION,
        unit: "deg",
        short: "phi_p",
        what: "the platens' friction",
        prior: |p| p.platen_friction_deg.as_ref(),
        fixed: |d| Some(d.platen_friction_deg),
        get: |p| Some(p.platen_friction_deg),
        set: |p, v| p.platen_friction_deg = v.unwrap_or_default(),
    },
    ModelParam {
        name: WALL_ROLLING,
        unit: "1",
        short: "eta_w",
        what: "the rolling strength at the platens",
        prior: |p| p.wall_rolling_strength.as_ref(),
        fixed: |d| Some(d.wall_rolling_strength),
        get: |p| Some(p.wall_rolling_strength),
        set: |p, v| p.wall_rolling_strength = v.unwrap_or_default(),
    },
];

/// The bonds' cohesion [Pa] ([`MODEL_PARAMS`]).
pub const COHESION: &str = "cohesion_pa";
/// The void ratio a specimen is prepared to ([`MODEL_PARAMS`]).
pub const INITIAL_VOID_RATIO: &str = "initial_void_ratio";
/// The platens' friction angle between rigid walls [deg] ([`MODEL_PARAMS`]).
pub const PLATEN_FRICTION: &str = "platen_friction_deg";
/// The grains' rolling strength against the platens ([`MODEL_PARAMS`]).
pub const WALL_ROLLING: &str = "wall_rolling_strength";

/// The mechanisms' parameters the configuration calibrates (their priors given), in ensemble
/// order.
pub fn calibrated_model_params(cfg: &Resolved) -> impl Iterator<Item = &'static ModelParam> + '_ {
    MODEL_PARAMS.iter().filter(|m| m.prior(cfg).is_some())
}

/// The ensemble's parameters with their units: the base five, then the mechanisms'
/// parameters the configuration calibrates.
fn params_with_units(cfg: &Resolved) -> Vec<(&'static str, &'static str)> {
    BASE_PARAM_NAMES
        .into_iter()
        .zip(BASE_PARAM_UNITS)
        .chain(calibrated_model_params(cfg).map(|m| (m.name, m.unit)))
        .collect()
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
    let mut p = MicroParams {
        young_pa: 10f64.powf(get("log10_young_pa").unwrap_or(f64::NAN)),
        poisson: get("poisson").unwrap_or(f64::NAN),
        rolling_stiffness: get("rolling_stiffness").unwrap_or(f64::NAN),
        rolling_strength: get("rolling_strength").unwrap_or(f64::NAN),
        friction_deg: get("friction_deg").unwrap_or(f64::NAN),
        // The mechanisms' parameters, each set below.
        ..MicroParams::YADE_HM
    };
    for m in &MODEL_PARAMS {
        m.set(&mut p, get(m.name).or(m.fixed(fixed)));
    }
    p
}

/// A parameter set as a particle of the configuration's ensemble, by name (the inverse of
/// [`micro_params`]). A cohesion or an initial void ratio the ensemble does not calibrate
/// must be the configuration's (`dem`).
pub fn particle_of(cfg: &Resolved, p: &MicroParams) -> std::result::Result<Vec<f64>, String> {
    let names = param_names(cfg);
    for m in &MODEL_PARAMS {
        let (given, fixed) = (m.get(p), m.fixed(&cfg.config.dem));
        if m.prior(cfg).is_none() && given != fixed {
            return Err(format!(
                "{} = {}: this configuration fixes {} at dem.{} = {}; set dem.{} (or give \
                 priors.{} to calibrate it)",
                m.short,
                m.shown(given),
                m.what,
                m.name,
                m.shown(fixed),
                m.name,
                m.name
            ));
        }
        if m.prior(cfg).is_some() && given.is_none() {
            return Err(format!(
                "this configuration calibrates {} (priors.{}): give one, e.g. --param {}=...",
                m.what, m.name, m.short
            ));
        }
    }
    Ok(names
        .iter()
        .map(|n| match *n {
            "log10_young_pa" => p.young_pa.log10(),
            "poisson" => p.poisson,
            "rolling_stiffness" => p.rolling_stiffness,
            "rolling_strength" => p.rolling_strength,
            "friction_deg" => p.friction_deg,
            other => MODEL_PARAMS
                .iter()
                .find(|m| m.name == other)
                .and_then(|m| m.get(p))
                .unwrap_or_default(),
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
    bounds.extend(calibrated_model_params(cfg).filter_map(|m| m.prior(cfg)));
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

    /// Each mechanism's parameter, given by name, reaches its own field of the engine's
    /// parameters and no other; left out, it is its fixed `dem` value.
    #[test]
    fn each_model_parameter_is_its_own_field_by_name_and_fixed_otherwise() {
        let fixed = crate::config::Dem {
            cohesion_pa: 7.0,
            initial_void_ratio: Some(0.6),
            platen_friction_deg: 3.0,
            wall_rolling_strength: 0.2,
            ..Default::default()
        };
        let base = [9.0, 0.25, 0.1, 0.2, 30.0];
        let all_fixed = named_micro_params(&BASE_PARAM_NAMES, &base, &fixed);
        for (k, m) in MODEL_PARAMS.iter().enumerate() {
            assert_eq!(m.get(&all_fixed), m.fixed(&fixed), "{}", m.name);
            let names: Vec<&str> = BASE_PARAM_NAMES.iter().copied().chain([m.name]).collect();
            let value = 0.5 + k as f64;
            let p = named_micro_params(&names, &[&base[..], &[value]].concat(), &fixed);
            assert_eq!(m.get(&p), Some(value), "{}", m.name);
            for other in MODEL_PARAMS.iter().filter(|o| o.name != m.name) {
                assert_eq!(
                    other.get(&p),
                    other.get(&all_fixed),
                    "{} moved {}",
                    m.name,
                    other.name
                );
            }
        }
        let names: Vec<&str> = MODEL_PARAMS.iter().map(|m| m.name).collect();
        assert_eq!(
            names.len(),
            names
                .iter()
                .collect::<std::collections::BTreeSet<_>>()
                .len()
        );
    }
}
