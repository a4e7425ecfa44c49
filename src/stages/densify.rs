//! Densifying the loose cloud to the target void ratio by the authors' protocol
//! (`../shared/peers/yade/RESULTS.md`): isotropic compression to 0.1 sigma_c with the
//! preparation friction; at each equilibrium with e above target, friction x factor.

use super::setup;
use crate::config::Resolved;
use crate::dem::params::MicroParams;
use crate::dem::triaxial::{self, Tolerances};
use crate::error::{Error, Result};
use crate::packing::{Densification, Packing};

/// Friction below which the protocol stops even if e is still above target (deg).
pub const MIN_FRICTION_DEG: f64 = 0.05;

/// The preparation material: the authors' CL defaults (RESULTS.md) with the configured law
/// and preparation friction. One material for all particles: every particle of the ensemble
/// starts from the same stress-free packing, as in the paper.
pub fn preparation_params(cfg: &Resolved) -> MicroParams {
    let base = match setup::law(cfg) {
        crate::dem::params::LawKind::Cl => MicroParams::YADE_CL,
        crate::dem::params::LawKind::Hm => MicroParams::YADE_HM,
    };
    MicroParams {
        friction_deg: cfg.config.dem.preparation_friction_deg,
        ..base
    }
}

/// Densify `cloud` in place of a copy; the result records e, the friction history and steps.
pub fn densify(cfg: &Resolved, cloud: &Packing) -> Result<Packing> {
    let params = preparation_params(cfg);
    let mut sim = setup::simulation(
        cfg,
        cloud,
        setup::law(cfg),
        setup::moment_mode(cfg),
        &params,
    )
    .map_err(|e| Error::input(format!("densification: {e}")))?;
    let stress = setup::preparation_stress_pa(cfg);
    let tol = Tolerances {
        step_budget: cfg.config.dem.step_budget.max(1_000_000),
        ..Tolerances::preparation()
    };
    let rec = triaxial::densify_by_friction_reduction(
        &mut sim,
        cfg.config.packings.target_void_ratio,
        stress,
        cfg.config.dem.preparation_friction_factor,
        triaxial::PREPARATION_DAMPING,
        MIN_FRICTION_DEG,
        &setup::rates(cfg),
        &tol,
    )
    .map_err(|e| {
        Error::failed(format!(
            "densification of the {}-grain cloud: {e}",
            cloud.grains()
        ))
    })?;
    let g = sim.grains();
    let size = sim.cell().size();
    Ok(Packing {
        radii: g.radius.clone(),
        positions: g.pos.iter().map(|p| [p.x, p.y, p.z]).collect(),
        cell_size_m: [size.x, size.y, size.z],
        seed: cloud.seed,
        origin: format!(
            "{}, densified by friction reduction (demcal prepare)",
            cloud.origin
        ),
        densification: Some(Densification {
            void_ratio: rec.void_ratio,
            stress_pa: stress,
            friction_history_deg: rec.friction_history_deg,
            dem_steps: rec.dem_steps,
        }),
    })
}
