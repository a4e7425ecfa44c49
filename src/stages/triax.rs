//! `demcal triax`: one full drained triaxial simulation of one parameter set (compaction, then
//! the loading steps), one row per step: how a user looks at a single curve, and how demcal is
//! compared with YADE (`bench/yade/`).

use super::setup;
use super::specimen::{self, CompactionFailure};
use crate::config::Resolved;
use crate::dem::params::{LawKind, MicroParams, MomentMode};
use crate::dem::triaxial::{self, LoadingStepRecord};
use crate::error::{Error, Result};
use crate::packing::{yade_text, Packing};
use crate::store::{packing_file, write_atomically, Reader};
use serde_json::json;
use std::path::Path;
use std::time::Instant;

/// What one simulation gave.
pub struct TriaxRun {
    pub compaction: LoadingStepRecord,
    /// One record per loading step, with its wall time (s).
    pub steps: Vec<(LoadingStepRecord, f64)>,
    pub compaction_wall_s: f64,
    /// The loading step it failed at and why, if it did.
    pub failure: Option<(usize, String)>,
    /// Density scaling factor used (fixed, or from `dem.adaptive_density`).
    pub density_scaling: f64,
    /// Inertial number of the axial loading, `rate d_mean sqrt(rho_scaled / sigma_c)`.
    pub inertial_number: f64,
    /// The void ratio the preparation reached before the compaction, with an initial void
    /// ratio in the parameters.
    pub prepared_void_ratio: Option<f64>,
    /// Cohesive bonds holding after the compaction, then after each loading step (empty
    /// without cohesion).
    pub bonds: Vec<usize>,
}

/// The law (`--law`, else the configuration's) and its parameters from `--param` arguments.
pub fn law_and_params(
    cfg: &Resolved,
    law: Option<&str>,
    given: &[String],
) -> Result<(LawKind, MicroParams)> {
    let law = match law {
        Some(l) => LawKind::parse(l).map_err(Error::input)?,
        None => setup::law(cfg),
    };
    Ok((law, parse_params(cfg, law, given)?))
}

/// Parse `--param NAME=VALUE` (names: Ec, nu, mu, beta_m, eta_m, C, e0, phi_p, eta_w, or
/// the ensemble names) over YADE's set for `law`, with the configuration's
/// `dem.cohesion_pa`, `dem.initial_void_ratio`, `dem.platen_friction_deg` and
/// `dem.wall_rolling_strength`.
pub fn parse_params(cfg: &Resolved, law: LawKind, given: &[String]) -> Result<MicroParams> {
    let mut p = match law {
        LawKind::Cl => MicroParams::YADE_CL,
        LawKind::Hm => MicroParams::YADE_HM,
    };
    for m in &setup::MODEL_PARAMS {
        m.set(&mut p, m.fixed(&cfg.config.dem));
    }
    for g in given {
        let (k, v) = g.split_once('=').ok_or_else(|| {
            Error::input(format!(
                "--param {g}: expected NAME=VALUE, e.g. --param Ec=4.12e9"
            ))
        })?;
        let v: f64 = v
            .trim()
            .parse()
            .ok()
            .filter(|x: &f64| x.is_finite())
            .ok_or_else(|| Error::input(format!("--param {g}: expected a number after '='")))?;
        match k.trim() {
            "Ec" | "young_pa" | "E" => p.young_pa = v,
            "log10_young_pa" | "log10_Ec" => p.young_pa = 10f64.powf(v),
            "nu" | "poisson" | "nu_c" => p.poisson = v,
            "mu" | "friction_deg" => p.friction_deg = v,
            "beta_m" | "rolling_stiffness" => p.rolling_stiffness = v,
            "eta_m" | "rolling_strength" => p.rolling_strength = v,
            other => {
                let m = setup::MODEL_PARAMS
                    .iter()
                    .find(|m| m.short == other || m.name == other)
                    .ok_or_else(|| {
                        let shorts: Vec<&str> =
                            setup::MODEL_PARAMS.iter().map(|m| m.short).collect();
                        Error::input(format!(
                            "--param {g}: unknown parameter '{other}'; expected Ec, nu, mu, \
                             beta_m, eta_m, {}",
                            shorts.join(", ")
                        ))
                    })?;
                m.set(&mut p, Some(v));
            }
        }
    }
    // The configuration's own values were checked against the boundary; a given one is here.
    let at_platens = p.platen_friction_deg != 0.0 || p.wall_rolling_strength != 0.0;
    if at_platens && cfg.config.dem.boundary != crate::config::Boundary::Walls {
        return Err(Error::input(
            "--param phi_p / eta_w: platens exist only between rigid walls; add \
             --set dem.boundary=walls",
        ));
    }
    p.validate(law)
        .map_err(|e| Error::input(format!("--param: {e}")))?;
    Ok(p)
}

/// Read a packing: a demcal packing file (.h5) or a YADE text packing.
pub fn read_packing(path: &Path) -> Result<Packing> {
    if path.extension().is_some_and(|e| e == "h5") {
        let r = Reader::open_any(path)?;
        return packing_file::read_from(&r);
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::input(format!("{}: cannot read: {e}", path.display())))?;
    yade_text::parse(&text, &path.display().to_string()).map_err(Error::input)
}

/// Run compaction and `steps` loading steps of the configuration's loading program; a
/// failure ends the run but keeps what was done. In a joint calibration the steps run on
/// through the later tests, each compacted afresh from the packing at its own stress (as the
/// stages do); `compaction`, `density_scaling` and `inertial_number` are the first test's.
pub fn run(
    cfg: &Resolved,
    packing: &Packing,
    law: LawKind,
    mode: MomentMode,
    params: &MicroParams,
    steps: usize,
) -> Result<TriaxRun> {
    let sigma = cfg.program.tests[0].confining_stress_pa;
    let t0 = Instant::now();
    let first = compacted(cfg, packing, (law, mode), params, sigma)?;
    let mut sim = first.sim;
    let compaction_wall_s = t0.elapsed().as_secs_f64();
    let mut out = TriaxRun {
        compaction: first.record,
        steps: Vec::new(),
        compaction_wall_s,
        failure: None,
        density_scaling: first.density_scaling,
        inertial_number: first.inertial_number,
        prepared_void_ratio: first.prepared_void_ratio,
        bonds: Vec::new(),
    };
    let cohesive = params.cohesion_pa > 0.0;
    if cohesive {
        out.bonds.push(sim.bond_count());
    }
    let (rates, tol) = (setup::rates(cfg), setup::tolerances(cfg));
    for t in 1..=steps {
        let t1 = Instant::now();
        if let Some(next) = cfg.program.starts_later_test(t) {
            match compacted(cfg, packing, (law, mode), params, next.confining_stress_pa) {
                Ok(c) => sim = c.sim,
                Err(e) => {
                    out.failure = Some((t, format!("compaction of test {}: {e}", next.label)));
                    break;
                }
            }
        }
        let test = cfg.program.test_of(t);
        match triaxial::shear_increment(
            &mut sim,
            test.axial_strain_per_step,
            test.confining_stress_pa,
            &rates,
            &tol,
        ) {
            Ok(r) => {
                out.steps.push((r, t1.elapsed().as_secs_f64()));
                if cohesive {
                    out.bonds.push(sim.bond_count());
                }
            }
            Err(e) => {
                out.failure = Some((t, e.to_string()));
                break;
            }
        }
    }
    Ok(out)
}

/// The specimen compacted at `sigma`, a failure as the user's error.
fn compacted(
    cfg: &Resolved,
    packing: &Packing,
    modes: (LawKind, MomentMode),
    params: &MicroParams,
    sigma: f64,
) -> Result<specimen::Compacted> {
    specimen::compacted(cfg, packing, modes, params, sigma).map_err(|e| match e {
        CompactionFailure::InvalidParameters(r) => {
            Error::input(format!("cannot set up the simulation: {r}"))
        }
        other => Error::failed(other.to_string()),
    })
}

/// The CSV of a run: a units line, a header, one row per loading step (fractions, compression positive).
pub fn csv(run: &TriaxRun) -> String {
    let mut s = String::from(
        "# units: strains as fractions (compression positive), stresses in Pa, time_step and wall_s in s\n",
    );
    s += "step,axial_strain,stress_ratio,radial_strain,volumetric_strain,p,q,void_ratio,coordination,unbalanced_force,mean_overlap_ratio,max_overlap_ratio,dem_steps,time_step,wall_s\n";
    let mut wall = 0.0;
    for (i, (r, w)) in run.steps.iter().enumerate() {
        wall += w;
        s += &format!(
            "{},{:.8e},{:.8e},{:.8e},{:.8e},{:.6e},{:.6e},{:.6e},{:.4},{:.3e},{:.4e},{:.4e},{},{:.6e},{:.3}\n",
            i + 1,
            r.axial_strain,
            r.stress_ratio,
            r.radial_strain,
            r.volumetric_strain,
            r.p_pa,
            r.q_pa,
            r.void_ratio,
            r.coordination,
            r.unbalanced,
            r.mean_overlap_ratio,
            r.max_overlap_ratio,
            r.dem_steps,
            r.dt_s,
            wall
        );
    }
    s
}

/// The JSON summary: peak stress ratio, strain at peak, final eps_v, DEM steps, wall time.
pub fn summary(run: &TriaxRun) -> serde_json::Value {
    let peak = run
        .steps
        .iter()
        .map(|(r, _)| r)
        .fold(None::<&LoadingStepRecord>, |b, r| match b {
            Some(b) if b.stress_ratio >= r.stress_ratio => Some(b),
            _ => Some(r),
        });
    let last = run.steps.last().map(|(r, _)| r);
    let contraction = run
        .steps
        .iter()
        .map(|(r, _)| r.volumetric_strain)
        .fold(0.0, f64::max);
    json!({
        "prepared_void_ratio": run.prepared_void_ratio,
        "void_ratio_after_compaction": run.compaction.void_ratio,
        "density_scaling": run.density_scaling,
        "inertial_number": run.inertial_number,
        "compaction_dem_steps": run.compaction.dem_steps,
        "compaction_wall_s": run.compaction_wall_s,
        "loading_steps": run.steps.len(),
        "peak_stress_ratio": peak.map(|r| r.stress_ratio),
        "axial_strain_at_peak": peak.map(|r| r.axial_strain),
        "max_contraction": contraction,
        "final_volumetric_strain": last.map(|r| r.volumetric_strain),
        "final_axial_strain": last.map(|r| r.axial_strain),
        "shear_dem_steps": run.steps.iter().map(|(r, _)| r.dem_steps).sum::<u64>(),
        "shear_wall_s": run.steps.iter().map(|(_, w)| w).sum::<f64>(),
        "failure": run.failure.as_ref().map(|(t, why)| json!({"loading_step": t, "reason": why})),
        "bonds": (!run.bonds.is_empty()).then_some(&run.bonds),
    })
}

/// Write the CSV (atomically) when asked.
pub fn write_csv(path: &Path, run: &TriaxRun) -> Result<()> {
    write_atomically(path, csv(run).as_bytes())
}
