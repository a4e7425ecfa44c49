//! DEM-level mechanisms of `demcal diagnose`: the engine's parameter behind each one, and
//! the recalibration port that calibrates base + mechanism through the ordinary stage
//! pipeline, in a run directory of its own under `<run>/diagnose/N<g>/extend_<mechanism>/`
//! (resumable, iterative like the main calibration, its own `summary.json`), and hands the
//! result back to diagnose as a stored ensemble.

use super::diagnose_dem;
use super::setup;
use crate::config::{Boundary, Resolved};
use crate::diagnose::ensemble::Ensemble;
use crate::diagnose::extend::RecalibrationPort;
use crate::diagnose::mechanisms::{self, bonds};
use crate::diagnose::noise::FrozenNoise;
use crate::diagnose::DiagnoseError;
use crate::error::{Error, Result};
use crate::packing::Packing;
use crate::store::packing_file;
use std::path::PathBuf;

/// How a mechanism's parameter is the engine's.
pub enum DemScale {
    /// The engine's value is this factor times the mechanism's (bonds: Pa per MPa).
    Factor(f64),
    /// The engine's value is the packing's void ratio less the mechanism's (a densification
    /// below the packing: the initial void ratio the specimen is prepared to).
    BelowPackingVoidRatio,
}

impl DemScale {
    /// The engine's value of mechanism value `v` on a packing of void ratio `packing_e`.
    pub fn to_engine(&self, v: f64, packing_e: f64) -> f64 {
        match self {
            DemScale::Factor(f) => v * f,
            DemScale::BelowPackingVoidRatio => packing_e - v,
        }
    }

    /// The inverse of [`DemScale::to_engine`].
    pub fn from_engine(&self, x: f64, packing_e: f64) -> f64 {
        match self {
            DemScale::Factor(f) => x / f,
            DemScale::BelowPackingVoidRatio => packing_e - x,
        }
    }
}

/// A model-level catalogue mechanism the engine implements: its parameter, the engine's
/// parameter (ensemble name, `priors` key), how one is the other, and whether a
/// configuration already has it (calibrated or fixed) or cannot take it.
pub struct DemMechanism {
    pub mechanism: &'static str,
    pub param: &'static str,
    pub dem_param: &'static str,
    pub prior_key: &'static str,
    pub scale: DemScale,
    pub configured: fn(&Resolved) -> bool,
}

/// Every mechanism the DEM implements.
pub const DEM_MECHANISMS: [DemMechanism; 4] = [
    DemMechanism {
        mechanism: "bonds",
        param: "bonds.c_mpa",
        dem_param: setup::COHESION,
        prior_key: "priors.cohesion_pa",
        scale: DemScale::Factor(bonds::PA_PER_UNIT),
        configured: |cfg| {
            cfg.config.priors.cohesion_pa.is_some() || cfg.config.dem.cohesion_pa != 0.0
        },
    },
    DemMechanism {
        mechanism: "initial_density",
        param: "initial_density.de0",
        dem_param: setup::INITIAL_VOID_RATIO,
        prior_key: "priors.initial_void_ratio",
        scale: DemScale::BelowPackingVoidRatio,
        // Between walls the specimen is far looser than its periodic packing (the voids
        // along the walls), so a densification below the packing's void ratio means nothing
        // there: the mechanism is for the periodic cell.
        configured: |cfg| {
            cfg.config.priors.initial_void_ratio.is_some()
                || cfg.config.dem.initial_void_ratio.is_some()
                || cfg.config.dem.boundary == Boundary::Walls
        },
    },
    DemMechanism {
        mechanism: "platen_friction",
        param: "platen_friction.phi_p",
        dem_param: setup::PLATEN_FRICTION,
        prior_key: "priors.platen_friction_deg",
        scale: DemScale::Factor(1.0),
        configured: |cfg| {
            at_the_platens(
                cfg,
                cfg.config.priors.platen_friction_deg.is_some(),
                cfg.config.dem.platen_friction_deg,
            )
        },
    },
    DemMechanism {
        mechanism: "wall_rolling",
        param: "wall_rolling.eta_w",
        dem_param: setup::WALL_ROLLING,
        prior_key: "priors.wall_rolling_strength",
        scale: DemScale::Factor(1.0),
        configured: |cfg| {
            at_the_platens(
                cfg,
                cfg.config.priors.wall_rolling_strength.is_some(),
                cfg.config.dem.wall_rolling_strength,
            )
        },
    },
];

/// Whether a mechanism at the platens is already in `cfg` (calibrated, or fixed off its null
/// value 0) or cannot be added at all (a periodic cell has no platens).
fn at_the_platens(cfg: &Resolved, calibrated: bool, fixed: f64) -> bool {
    cfg.config.dem.boundary != Boundary::Walls || calibrated || fixed != 0.0
}

impl DemMechanism {
    /// The catalogue's null value of this mechanism's parameter (the value that switches it
    /// off).
    pub fn null_value(&self) -> Option<f64> {
        let m = mechanisms::find(self.mechanism).ok()?;
        m.params()
            .into_iter()
            .find(|p| format!("{}.{}", self.mechanism, p.name) == self.param)
            .map(|p| p.null_value)
    }
}

/// The engine's entry for mechanism `name`.
pub fn dem_mechanism(name: &str) -> Option<&'static DemMechanism> {
    DEM_MECHANISMS.iter().find(|m| m.mechanism == name)
}

/// Whether the engine can take mechanism `name` as an extension of `cfg`'s model: it
/// implements it and the configuration neither calibrates nor fixes its parameter already.
pub fn extends(cfg: &Resolved, name: &str) -> bool {
    dem_mechanism(name).is_some_and(|m| !(m.configured)(cfg))
}

/// The engine's parameters of a particle whose parameters `values` are named `names`
/// (an ensemble's, possibly with mechanisms' parameters such as `bonds.c_mpa`), on
/// `packing`. A mechanism at its null value is left to the configuration's fixed value (off:
/// [`extends`] holds), so the null initial density prepares nothing.
pub fn micro_params(
    cfg: &Resolved,
    packing: &Packing,
    names: &[String],
    values: &[f64],
) -> crate::dem::params::MicroParams {
    let packing_e = packing.void_ratio();
    let mut dem_names: Vec<&str> = Vec::with_capacity(names.len());
    let mut dem_values = Vec::with_capacity(values.len());
    for (n, v) in names.iter().zip(values) {
        match DEM_MECHANISMS.iter().find(|m| m.param == n) {
            Some(m) if Some(*v) == m.null_value() => {}
            Some(m) => {
                dem_names.push(m.dem_param);
                dem_values.push(m.scale.to_engine(*v, packing_e));
            }
            None => {
                dem_names.push(n.as_str());
                dem_values.push(*v);
            }
        }
    }
    setup::named_micro_params(&dem_names, &dem_values, &cfg.config.dem)
}

/// The recalibration's run directory.
pub fn run_dir(cfg: &Resolved, grains: usize, mechanisms: &[&str]) -> PathBuf {
    diagnose_dem::out_dir(cfg, grains).join(format!("extend_{}", mechanisms.join("+")))
}

/// The part of the base prior the recalibration searches: per base parameter, an interval
/// [a, b] of its unit cube around the base posterior (its 1-99 % weighted quantiles under the
/// likelihood tempered to an ESS of 3p, `sensitivity::regression_weights`, widened on each
/// side by half its width and at least 0.1, within [0, 1]).
///
/// Why: a calibration of base + mechanism from the whole prior does not get as close as the
/// base's own did with the same budget (a 1 MPa bonds twin, 200 grains: RMSE 0.29 against the
/// base's 0.155 in stress ratio after 12 passes), so its evidence would be the sampler's, not
/// the model's. The base parameters move once the mechanism is added, hence the margin. The
/// recalibration's prior is the base prior truncated to this box, and its evidence is put
/// back on the whole prior by the box's prior mass, prod (b - a): exact when the likelihood
/// outside the box is negligible (checked: [`edge_mass`]).
pub fn search_box(base: &Ensemble) -> Result<Vec<[f64; 2]>> {
    let p = base.param_names.len();
    let (w, _) = crate::diagnose::sensitivity::regression_weights(base, p)
        .map_err(|e| Error::failed(format!("diagnose: the search box: {e}")))?;
    (0..p)
        .map(|j| {
            let u: Vec<f64> = base.unit.iter().map(|u| u[j]).collect();
            let quantile = |q| crate::diagnose::stats::weighted_quantile(&u, &w, q);
            let (lo, hi) = (quantile(0.01), quantile(0.99));
            let margin = (0.5 * (hi - lo)).max(0.1);
            Ok([(lo - margin).max(0.0), (hi + margin).min(1.0)])
        })
        .collect()
}

/// Posterior mass of `e` (unit coordinates of the box's own prior) within 2 % of the box's
/// width from a face of `bx` that is not a face of the whole prior: the evidence's
/// truncation is negligible only when this is.
pub fn edge_mass(e: &Ensemble, bx: &[[f64; 2]]) -> f64 {
    let w = e.weights();
    e.unit
        .iter()
        .zip(&w)
        .filter(|(u, _)| {
            bx.iter()
                .zip(u.iter())
                .any(|([a, b], x)| (*a > 0.0 && *x < 0.02) || (*b < 1.0 && *x > 0.98))
        })
        .map(|(_, w)| w)
        .sum()
}

/// The configuration of the recalibration: the diagnosis's, with the base prior truncated to
/// `bx` ([`search_box`]) and each mechanism's parameter calibrated on the mechanism's
/// admissible range (as `--set` overrides, so the run's record and a scheduler's jobs carry
/// them), one grain count, in [`run_dir`].
pub fn extension_config(
    cfg: &Resolved,
    grains: usize,
    names: &[&str],
    (bx, packing_e): (&[[f64; 2]], f64),
) -> Result<Resolved> {
    let mut sets = vec![format!("packings.grains=[{grains}]")];
    let prior = setup::prior(cfg)?;
    let lows: Vec<f64> = bx.iter().map(|b| b[0]).collect();
    let highs: Vec<f64> = bx.iter().map(|b| b[1]).collect();
    let (lo, hi) = prior
        .from_unit(&lows)
        .and_then(|l| prior.from_unit(&highs).map(|h| (l, h)))
        .map_err(|e| Error::failed(format!("diagnose: the search box: {e}")))?;
    for (j, q) in prior.params().iter().enumerate() {
        let kind = serde_json::to_value(q.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        sets.push(format!(
            "priors.{}={{kind: {kind}, lower: {:e}, upper: {:e}}}",
            q.name, lo[j], hi[j]
        ));
    }
    for n in names {
        let m = dem_mechanism(n)
            .filter(|_| extends(cfg, n))
            .ok_or_else(|| {
                Error::failed(format!(
                    "diagnose: the DEM cannot be extended with '{n}' under this configuration"
                ))
            })?;
        let mech = mechanisms::find(n).map_err(|e| Error::failed(e.to_string()))?;
        let p = mech
            .params()
            .into_iter()
            .find(|p| format!("{n}.{}", p.name) == m.param)
            .ok_or_else(|| Error::failed(format!("internal: {n} has no parameter {}", m.param)))?;
        let (a, b) = (
            m.scale.to_engine(p.lower, packing_e),
            m.scale.to_engine(p.upper, packing_e),
        );
        sets.push(format!(
            "{}={{kind: uniform, lower: {:e}, upper: {:e}}}",
            m.prior_key,
            a.min(b),
            a.max(b)
        ));
    }
    let root = run_dir(cfg, grains, names);
    sets.push(format!("run.dir={}", root.display()));
    cfg.derived(&sets, &root)
}

/// The port: calibrations of base + DEM-level mechanisms through the stage pipeline, read
/// back under the diagnosis's frozen noise.
pub struct PipelinePort<'a> {
    pub cfg: &'a Resolved,
    pub grains: usize,
    pub noise: FrozenNoise,
    /// The base calibration (pooled), whose posterior bounds the search ([`search_box`]).
    pub base: &'a Ensemble,
}

impl PipelinePort<'_> {
    fn run(&self, names: &[&str]) -> Result<Ensemble> {
        if self.base.param_names != setup::param_name_strings(self.cfg) {
            return Err(Error::failed(format!(
                "diagnose: the base ensemble's parameters {:?} are not the configuration's",
                self.base.param_names
            )));
        }
        let bx = search_box(self.base)?;
        let packing_e = super::prepare::load(self.cfg, self.grains)?.void_ratio();
        let sub = extension_config(self.cfg, self.grains, names, (&bx, packing_e))?;
        std::fs::create_dir_all(&sub.root_dir)
            .map_err(|e| Error::failed(format!("{}: {e}", sub.root_dir.display())))?;
        let _lock = super::lock_run_dir(&sub, crate::store::Access::Exclusive, "demcal diagnose")?;
        // The diagnosis's own folder: a calibration under another recording or prior is
        // replaced as its stages reach it.
        let sub = super::recorded::claim(&sub, true)?;
        super::recorded::flush()?;
        // The same packing (its key does not depend on the priors): copied, not prepared again.
        let (from, to) = (
            packing_file::path(&self.cfg.root_dir, self.grains),
            packing_file::path(&sub.root_dir, self.grains),
        );
        if !to.exists() {
            let bytes = std::fs::read(&from)
                .map_err(|e| Error::failed(format!("{}: {e}", from.display())))?;
            if let Some(dir) = to.parent() {
                std::fs::create_dir_all(dir)
                    .map_err(|e| Error::failed(format!("{}: {e}", dir.display())))?;
            }
            crate::store::write_atomically(&to, &bytes)?;
        }
        super::prepare::run_missing(&sub)?;
        eprintln!(
            "diagnose N{}: recalibrating the model with {} in {} (the stage pipeline; an \
             interrupted diagnosis resumes there)",
            self.grains,
            names.join(" + "),
            sub.root_dir.display()
        );
        let results = super::iterations::run(&sub, None, None)?;
        super::iterations::summary::write(&sub, &results)?;
        let steps = sub.program.steps();
        let passes = super::iterations::read_calibration(&sub, self.grains, steps)?;
        let (mut e, _failed) =
            diagnose_dem::stored_ensemble(&sub, self.grains, &self.noise, (&passes.0, &passes.1))?;
        let near_edge = edge_mass(&e, &bx);
        if near_edge > 0.01 {
            eprintln!(
                "diagnose N{}: {:.0} % of the recalibration's posterior lies at a face of its \
                 search box: its evidence may be too low",
                self.grains,
                100.0 * near_edge
            );
        }
        // Back on the whole base prior: unit coordinates, and the box's prior mass in the
        // evidence and in every particle's ln(prior / proposal).
        let ln_mass: f64 = bx.iter().map(|[a, b]| (b - a).ln()).sum();
        for u in &mut e.unit {
            for (x, [a, b]) in u.iter_mut().zip(&bx) {
                *x = a + *x * (b - a);
            }
        }
        e.log_evidence += ln_mass;
        for l in &mut e.initial_log_weights {
            *l += ln_mass;
        }
        // Back to the mechanisms' names and units.
        for m in DEM_MECHANISMS
            .iter()
            .filter(|m| names.contains(&m.mechanism))
        {
            let j = e
                .param_names
                .iter()
                .position(|n| n == m.dem_param)
                .ok_or_else(|| {
                    Error::failed(format!(
                        "internal: no {} in {}",
                        m.dem_param,
                        sub.root_dir.display()
                    ))
                })?;
            e.param_names[j] = m.param.to_string();
            for p in &mut e.params {
                p[j] = m.scale.from_engine(p[j], packing_e);
            }
        }
        Ok(e)
    }
}

impl RecalibrationPort for PipelinePort<'_> {
    fn recalibrate(&self, mechanisms: &[&str]) -> std::result::Result<Ensemble, DiagnoseError> {
        self.run(mechanisms)
            .map_err(|e| DiagnoseError::Model(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 40 particles on a 5-parameter unit cube, their one-row histories fitting the
    /// recording best near u = 0.3 in every parameter.
    fn ensemble() -> Ensemble {
        let mut rng = crate::rng::Rng::seed_from(7);
        let unit: Vec<Vec<f64>> = (0..40)
            .map(|_| (0..5).map(|_| rng.uniform()).collect())
            .collect();
        let histories = unit
            .iter()
            .map(|u| {
                let d: f64 = u.iter().map(|x| (x - 0.3).powi(2)).sum();
                Some(vec![vec![1.0 + d, 0.0]])
            })
            .collect();
        let noise = FrozenNoise {
            ratio_sd: 0.1,
            eps_v_sd: 0.01,
        };
        Ensemble::from_prior_samples(
            (0..5).map(|j| format!("p{j}")).collect(),
            unit.clone(),
            unit,
            histories,
            &[vec![1.0, 0.0]],
            vec![false],
            &noise,
        )
        .unwrap()
    }

    #[test]
    fn the_search_box_holds_the_posterior_with_a_margin() {
        let e = ensemble();
        let bx = search_box(&e).unwrap();
        assert_eq!(bx.len(), 5);
        let w = e.weights();
        for (j, [a, b]) in bx.iter().enumerate() {
            assert!(0.0 <= *a && a < b && *b <= 1.0, "{j}: [{a}, {b}]");
            assert!(
                b - a >= 0.2 - 1e-12 || *a == 0.0 || *b == 1.0,
                "{j}: margin"
            );
            assert!(
                (a..=b).contains(&&0.3),
                "{j}: [{a}, {b}] misses the best point"
            );
            // The particles carrying the (untempered) posterior are inside.
            let heavy = e.unit.iter().zip(&w).filter(|(_, w)| **w > 0.05);
            for (u, _) in heavy {
                assert!((a..=b).contains(&&u[j]), "{j}: {} outside [{a}, {b}]", u[j]);
            }
        }
    }

    #[test]
    fn edge_mass_counts_only_the_faces_inside_the_prior() {
        let mut e = ensemble();
        // Every weight on one particle at the box's lower face in parameter 0.
        e.unit[0][0] = 0.01;
        e.log_weights = vec![f64::NEG_INFINITY; e.len()];
        e.log_weights[0] = 0.0;
        let inner = vec![[0.2, 0.8]; 5];
        assert_eq!(edge_mass(&e, &inner), 1.0);
        // The same face on the prior's own bound truncates nothing.
        let mut on_prior = inner.clone();
        on_prior[0] = [0.0, 0.8];
        e.unit[0].iter_mut().skip(1).for_each(|x| *x = 0.5);
        assert_eq!(edge_mass(&e, &on_prior), 0.0);
    }
}
