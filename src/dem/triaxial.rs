//! The drained triaxial programme of the paper, run as the authors' YADE script does
//! (`../shared/peers/yade/triax.py`): densification by friction reduction, isotropic
//! compression to sigma_c, then axial strain increments with the lateral stress held, each
//! relaxed to quasi-static equilibrium.
//!
//! A loading step ends when the servo goals are met (strain goal, stresses within the relative
//! tolerance) and the unbalanced force ratio is below its tolerance, checked after every DEM
//! step (YADE checks in `PeriTriaxController`'s `doneHook`). Every loading step then
//! canonicalises the state, so a snapshot taken after it resumes bit-identically. Failures are
//! returned as [`DemFailure`], never panics.
//!
//! Sign convention of the records: soil mechanics, compression positive; strains are
//! logarithmic (`-ln F_aa`) from the reference set at the start of compaction or shear.

use super::failure::{DemFailure, FailureReason};
use super::math::Vec3;
use super::measures;
use super::servo::{AxisGoal, Servo};
use super::simulation::{CellControl, Simulation};

/// Equilibrium criteria and limits of a loading step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// Unbalanced force ratio below which the packing is in equilibrium (YADE `maxUnbalanced`).
    pub unbalanced: f64,
    /// Relative tolerance on the controlled stresses (YADE `relStressTol`).
    pub rel_stress: f64,
    /// Absolute tolerance on the controlled stresses [Pa] (YADE `absStressTol`).
    pub abs_stress_pa: f64,
    /// DEM steps allowed for one loading step before it is declared failed.
    pub step_budget: u64,
    /// Physical validity: largest *mean* overlap / ((r1 + r2)/2) over the contacts accepted at
    /// the end of a loading step (the 5 % of the radius). The mean is used because the
    /// largest overlap belongs to one strong force chain: with the authors' HM posterior it
    /// reaches 5 % at the peak stress while the mean stays near 1.5 %, whereas the soft end of
    /// the prior (Ec = 1e7 Pa) gives mean overlaps of tens of percent.
    pub mean_overlap_bound: f64,
}

impl Default for Tolerances {
    /// The paper's: unbalanced force and stress within 1e-3, 1 kPa absolute, 2e5 steps, 5 %.
    fn default() -> Tolerances {
        Tolerances {
            unbalanced: 1e-3,
            rel_stress: 1e-3,
            abs_stress_pa: 1e3,
            step_budget: 200_000,
            mean_overlap_bound: 0.05,
        }
    }
}

impl Tolerances {
    /// The looser criteria of the one-time preparation in RESULTS.md (1e-2 and 1 %).
    pub fn preparation() -> Tolerances {
        Tolerances {
            unbalanced: 1e-2,
            rel_stress: 1e-2,
            ..Tolerances::default()
        }
    }

    fn validate(&self) -> Result<(), String> {
        if !(self.unbalanced > 0.0 && self.rel_stress > 0.0 && self.abs_stress_pa > 0.0) {
            return Err(format!("tolerances must be positive: {self:?}"));
        }
        if self.step_budget == 0 {
            return Err("step budget must be at least one DEM step".into());
        }
        if !(self.mean_overlap_bound > 0.0) {
            return Err(format!(
                "mean overlap bound must be > 0, got {}",
                self.mean_overlap_bound
            ));
        }
        Ok(())
    }
}

/// Loading rates and servo gain (YADE `maxStrainRate`: lateral 10x the axial rate).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadingRates {
    /// Axial strain rate cap during shear [1/s] (the authors: 0.1).
    pub axial_per_s: f64,
    /// Strain rate cap of stress-controlled axes, and of all axes during compaction [1/s].
    pub lateral_per_s: f64,
    /// Cell mass of the servo as a fraction of the total grain mass (YADE: 1). A lighter cell
    /// corrects the lateral stress faster: after each axial increment YADE's servo spends most
    /// of the relaxation bringing the lateral stress within 0.1 %; with 0.1 the loading steps
    /// need about a quarter fewer DEM steps for the same equilibrium criteria.
    pub cell_mass_factor: f64,
}

impl Default for LoadingRates {
    /// The authors' set-up: 0.1/s axial, 1/s lateral, YADE's cell mass.
    fn default() -> LoadingRates {
        LoadingRates {
            axial_per_s: 0.1,
            lateral_per_s: 1.0,
            cell_mass_factor: 1.0,
        }
    }
}

impl LoadingRates {
    /// demcal's faster relaxation: the authors' rates with a cell of 0.1 the grain mass.
    pub fn fast_servo() -> LoadingRates {
        LoadingRates {
            cell_mass_factor: 0.1,
            ..LoadingRates::default()
        }
    }

    fn validate(&self) -> Result<(), String> {
        let ok = |v: f64| v > 0.0 && v.is_finite();
        if !(ok(self.axial_per_s) && ok(self.lateral_per_s) && ok(self.cell_mass_factor)) {
            return Err(format!(
                "loading rates and cell mass factor must be positive and finite: {self:?}"
            ));
        }
        Ok(())
    }
}

/// The measured state at the end of a loading step (compression positive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadingStepRecord {
    /// Axial (z) log strain since the reference.
    pub axial_strain: f64,
    /// Radial log strain (mean of x and y) since the reference.
    pub radial_strain: f64,
    /// Volumetric log strain (sum of the three) since the reference.
    pub volumetric_strain: f64,
    /// sigma_a / sigma_r = 2 s_zz / (s_xx + s_yy).
    pub stress_ratio: f64,
    /// Axial stress [Pa].
    pub sigma_a_pa: f64,
    /// Radial stress, mean of x and y [Pa].
    pub sigma_r_pa: f64,
    /// Mean stress p [Pa].
    pub p_pa: f64,
    /// Deviator q = sigma_a - sigma_r [Pa].
    pub q_pa: f64,
    /// Void ratio.
    pub void_ratio: f64,
    /// Coordination number 2 Nc / N.
    pub coordination: f64,
    /// Unbalanced force ratio.
    pub unbalanced: f64,
    /// Mean overlap / ((r1 + r2)/2) over the contacts.
    pub mean_overlap_ratio: f64,
    /// Largest overlap / ((r1 + r2)/2).
    pub max_overlap_ratio: f64,
    /// DEM steps of this loading step.
    pub dem_steps: u64,
    /// DEM steps since the simulation started.
    pub total_dem_steps: u64,
    /// Time step at the end [s].
    pub dt_s: f64,
}

/// Result of the densification by friction reduction.
#[derive(Clone, Debug, PartialEq)]
pub struct DensifyRecord {
    /// Void ratio reached.
    pub void_ratio: f64,
    /// Whether the void ratio reached the target (else the friction floor stopped it).
    pub reached_target: bool,
    /// Friction angle of each cycle [deg], starting with the initial one.
    pub friction_history_deg: Vec<f64>,
    /// DEM steps used.
    pub dem_steps: u64,
    /// The state at the end.
    pub final_state: LoadingStepRecord,
}

/// Measures the current state as a record (`dem_steps` of the loading step given).
pub fn record(sim: &Simulation, dem_steps: u64) -> LoadingStepRecord {
    let s = measures::stress_diagonal(sim);
    let eps = sim.specimen_log_strain();
    let (mean_ov, max_ov) = measures::overlap_ratios(sim);
    let sigma_a = -s.z;
    let sigma_r = -0.5 * (s.x + s.y);
    LoadingStepRecord {
        axial_strain: -eps.z,
        radial_strain: -0.5 * (eps.x + eps.y),
        volumetric_strain: -(eps.x + eps.y + eps.z),
        stress_ratio: if s.x + s.y != 0.0 {
            2.0 * s.z / (s.x + s.y)
        } else {
            f64::NAN
        },
        sigma_a_pa: sigma_a,
        sigma_r_pa: sigma_r,
        p_pa: -(s.x + s.y + s.z) / 3.0,
        q_pa: sigma_a - sigma_r,
        void_ratio: measures::void_ratio(sim),
        coordination: measures::coordination_number(sim),
        unbalanced: measures::unbalanced_force(sim),
        mean_overlap_ratio: mean_ov,
        max_overlap_ratio: max_ov,
        dem_steps,
        total_dem_steps: sim.step_count(),
        dt_s: sim.dt(),
    }
}

fn invalid(sim: &Simulation, msg: String) -> DemFailure {
    DemFailure::new(FailureReason::InvalidInput(msg), sim.step_count())
}

/// Largest relative error of the stress-controlled axes at the last servo step.
fn stress_error(sim: &Simulation) -> f64 {
    let (Some(st), CellControl::Servo(sv)) = (sim.last_servo_status(), sim.control()) else {
        return f64::NAN;
    };
    let mut e: f64 = 0.0;
    for a in 0..3 {
        if let AxisGoal::Stress(g) = sv.goals[a] {
            if g != 0.0 {
                e = e.max(((st.stress[a] - g) / g).abs());
            }
        }
    }
    e
}

/// Steps until the servo goals are met with the unbalanced force below tolerance; returns the
/// DEM steps used.
fn relax(sim: &mut Simulation, tol: &Tolerances) -> Result<u64, DemFailure> {
    let mut last_unb = f64::INFINITY;
    for k in 1..=tol.step_budget {
        sim.step()?;
        if sim.last_servo_status().is_some_and(|s| s.goals_met) {
            last_unb = measures::unbalanced_force(sim);
            if last_unb < tol.unbalanced {
                return Ok(k);
            }
        }
    }
    Err(DemFailure::new(
        FailureReason::NoEquilibrium {
            budget: tol.step_budget,
            unbalanced: if last_unb.is_finite() {
                last_unb
            } else {
                measures::unbalanced_force(sim)
            },
            stress_error: stress_error(sim),
        },
        sim.step_count(),
    ))
}

fn check_overlap(
    sim: &Simulation,
    rec: &LoadingStepRecord,
    tol: &Tolerances,
) -> Result<(), DemFailure> {
    if rec.mean_overlap_ratio > tol.mean_overlap_bound {
        return Err(DemFailure::new(
            FailureReason::OverlapBeyondBound {
                mean_ratio: rec.mean_overlap_ratio,
                max_ratio: rec.max_overlap_ratio,
                bound: tol.mean_overlap_bound,
            },
            sim.step_count(),
        ));
    }
    Ok(())
}

fn set_servo(
    sim: &mut Simulation,
    goals: [AxisGoal; 3],
    rates: Vec3,
    mass_factor: f64,
    tol: &Tolerances,
) {
    let mass = mass_factor * sim.grains().total_mass();
    let min_edge = 2.1 * 2.0 * sim.grains().max_radius();
    let mut servo = Servo::new(goals, rates, mass, min_edge);
    servo.rel_stress_tol = tol.rel_stress;
    servo.abs_stress_tol = tol.abs_stress_pa;
    sim.set_control(CellControl::Servo(servo));
}

/// Isotropic compression to `sigma_c_pa` (confining stress, > 0) with all axes
/// stress-controlled at the lateral rate cap, relaxed to the tolerances (YADE `stressMask=7`).
/// Strains of the record are counted from the state at the call. With a cohesion in the
/// parameters, the contacts at the end are bonded ([`Simulation::form_bonds`]).
pub fn compact_isotropic(
    sim: &mut Simulation,
    sigma_c_pa: f64,
    rates: &LoadingRates,
    tol: &Tolerances,
) -> Result<LoadingStepRecord, DemFailure> {
    if !(sigma_c_pa > 0.0 && sigma_c_pa.is_finite()) {
        return Err(invalid(
            sim,
            format!("confining stress must be > 0 Pa, got {sigma_c_pa}"),
        ));
    }
    tol.validate().map_err(|e| invalid(sim, e))?;
    rates.validate().map_err(|e| invalid(sim, e))?;
    sim.reset_strain_reference();
    set_servo(
        sim,
        [AxisGoal::Stress(-sigma_c_pa); 3],
        Vec3::splat(rates.lateral_per_s),
        rates.cell_mass_factor,
        tol,
    );
    let steps = relax(sim, tol)?;
    sim.canonicalize()?;
    // The contacts present now are the ones cohesion bonds (YADE `setCohesionNow`).
    sim.form_bonds();
    let rec = record(sim, steps);
    check_overlap(sim, &rec, tol)?;
    Ok(rec)
}

/// Starts shearing: the current shape becomes the strain reference and the cell stops
/// (YADE `O.cell.trsf = Identity; O.cell.velGrad = Zero; setRefSe3()`), x and y are held at
/// `sigma_r_pa`, z is strain-controlled with goal 0 (YADE `stressMask=3`).
pub fn begin_shear(sim: &mut Simulation, sigma_r_pa: f64, rates: &LoadingRates, tol: &Tolerances) {
    sim.reset_strain_reference();
    sim.stop_boundary();
    set_servo(
        sim,
        [
            AxisGoal::Stress(-sigma_r_pa),
            AxisGoal::Stress(-sigma_r_pa),
            AxisGoal::Strain(0.0),
        ],
        Vec3::new(rates.lateral_per_s, rates.lateral_per_s, rates.axial_per_s),
        rates.cell_mass_factor,
        tol,
    );
}

/// True when the cell is in the shear configuration (x, y stress, z strain).
pub fn is_shearing(sim: &Simulation) -> bool {
    matches!(
        sim.control(),
        CellControl::Servo(s) if matches!(s.goals, [AxisGoal::Stress(_), AxisGoal::Stress(_), AxisGoal::Strain(_)])
    )
}

/// One axial strain increment (compression, > 0) with the radial stress held at `sigma_r_pa`,
/// relaxed to equilibrium (YADE: `goal[2] -= dstrain` in the doneHook). Calls
/// [`begin_shear`] first when the cell is not yet shearing.
pub fn shear_increment(
    sim: &mut Simulation,
    axial_strain_increment: f64,
    sigma_r_pa: f64,
    rates: &LoadingRates,
    tol: &Tolerances,
) -> Result<LoadingStepRecord, DemFailure> {
    if !(axial_strain_increment > 0.0 && axial_strain_increment < 0.5) {
        return Err(invalid(
            sim,
            format!("axial strain increment must be in (0, 0.5), got {axial_strain_increment}"),
        ));
    }
    if !(sigma_r_pa > 0.0 && sigma_r_pa.is_finite()) {
        return Err(invalid(
            sim,
            format!("radial stress must be > 0 Pa, got {sigma_r_pa}"),
        ));
    }
    tol.validate().map_err(|e| invalid(sim, e))?;
    rates.validate().map_err(|e| invalid(sim, e))?;
    if !is_shearing(sim) {
        begin_shear(sim, sigma_r_pa, rates, tol);
    }
    if let Some(servo) = sim.servo_mut() {
        if let AxisGoal::Strain(g) = servo.goals[2] {
            servo.goals[2] = AxisGoal::Strain(g - axial_strain_increment);
        }
        servo.goals[0] = AxisGoal::Stress(-sigma_r_pa);
        servo.goals[1] = AxisGoal::Stress(-sigma_r_pa);
        servo.rel_stress_tol = tol.rel_stress;
        servo.abs_stress_tol = tol.abs_stress_pa;
    }
    let steps = relax(sim, tol)?;
    sim.canonicalize()?;
    let rec = record(sim, steps);
    check_overlap(sim, &rec, tol)?;
    Ok(rec)
}

/// The authors' preparation: isotropic compression to `stress_pa` (0.1 sigma_c) with damping
/// 0.2 until the first equilibrium and `calm_damping` (0.9) after it; each time equilibrium is
/// reached with the void ratio above `target_void_ratio`, the friction angle is multiplied by
/// `mu_factor` (all contacts) and the compression goes on. Stops when the target is reached or
/// the friction angle falls below `min_friction_deg`. Leaves the last friction angle in place.
#[allow(clippy::too_many_arguments)]
pub fn densify_by_friction_reduction(
    sim: &mut Simulation,
    target_void_ratio: f64,
    stress_pa: f64,
    mu_factor: f64,
    calm_damping: f64,
    min_friction_deg: f64,
    rates: &LoadingRates,
    tol: &Tolerances,
) -> Result<DensifyRecord, DemFailure> {
    if !(mu_factor > 0.0 && mu_factor < 1.0) {
        return Err(invalid(
            sim,
            format!("friction factor must be in (0, 1), got {mu_factor}"),
        ));
    }
    if !(target_void_ratio > 0.0 && stress_pa > 0.0) {
        return Err(invalid(
            sim,
            "target void ratio and stress must be > 0".into(),
        ));
    }
    tol.validate().map_err(|e| invalid(sim, e))?;
    rates.validate().map_err(|e| invalid(sim, e))?;
    let start = sim.step_count();
    sim.reset_strain_reference();
    set_servo(
        sim,
        [AxisGoal::Stress(-stress_pa); 3],
        Vec3::splat(rates.lateral_per_s),
        rates.cell_mass_factor,
        tol,
    );
    let mut history = vec![sim.params().friction_deg];
    let reached;
    loop {
        relax(sim, tol)?;
        sim.set_damping(calm_damping).map_err(|e| invalid(sim, e))?;
        let e = measures::void_ratio(sim);
        if e <= target_void_ratio {
            reached = true;
            break;
        }
        let mu = sim.params().friction_deg * mu_factor;
        if mu < min_friction_deg {
            reached = false;
            break;
        }
        sim.set_friction_deg(mu).map_err(|e| invalid(sim, e))?;
        history.push(mu);
    }
    sim.canonicalize()?;
    let steps = sim.step_count() - start;
    let final_state = record(sim, steps);
    Ok(DensifyRecord {
        void_ratio: final_state.void_ratio,
        reached_target: reached,
        friction_history_deg: history,
        dem_steps: steps,
        final_state,
    })
}

/// The preparation of a specimen to the initial void ratio `target` from its packing: the
/// authors' protocol ([`densify_by_friction_reduction`], friction times `mu_factor` at each
/// equilibrium above target, damping 0.9 after the first) run with the specimen's own
/// material at the packing's preparation stress `stress_pa`, then the material's friction
/// and the damping restored, so the compaction and the shear see the calibrated material.
///
/// Friction reduction only densifies: a packing already at or below `target` is refused, as
/// is a target the friction floor (`min_friction_deg`) stops short of. It stops at the first
/// equilibrium at or below `target`, so the void ratio reached is `target` less at most one
/// friction cycle's densification (the record's `void_ratio`).
#[allow(clippy::too_many_arguments)]
pub fn prepare_void_ratio(
    sim: &mut Simulation,
    target: f64,
    stress_pa: f64,
    mu_factor: f64,
    min_friction_deg: f64,
    rates: &LoadingRates,
    tol: &Tolerances,
) -> Result<DensifyRecord, DemFailure> {
    let packed = measures::void_ratio(sim);
    if packed <= target {
        return Err(invalid(
            sim,
            format!(
                "the initial void ratio {target:.4} is looser than the packing's {packed:.4}: \
                 friction reduction only densifies (prepare a looser packing, \
                 packings.target_void_ratio, or lower the bound)"
            ),
        ));
    }
    let (friction_deg, damping) = (sim.params().friction_deg, sim.settings().damping);
    let rec = densify_by_friction_reduction(
        sim,
        target,
        stress_pa,
        mu_factor,
        PREPARATION_DAMPING,
        min_friction_deg,
        rates,
        tol,
    )?;
    if !rec.reached_target {
        return Err(invalid(
            sim,
            format!(
                "the preparation stopped at void ratio {:.4} with friction {:.3} deg, short of \
                 the initial void ratio {target:.4}",
                rec.void_ratio,
                rec.friction_history_deg.last().copied().unwrap_or(f64::NAN)
            ),
        ));
    }
    sim.set_friction_deg(friction_deg)
        .and_then(|_| sim.set_damping(damping))
        .map_err(|e| invalid(sim, e))?;
    Ok(rec)
}

/// Damping of the preparation after its first equilibrium (the authors' protocol; RESULTS.md
/// found 0.9 from the start never settles).
pub const PREPARATION_DAMPING: f64 = 0.9;

/// The density scaling factor that gives the inertial number `target_i` at the loading rate
/// `strain_rate_per_s` and mean stress `pressure_pa`:
/// `rho_grain f = p (I / (rate d_mean))^2`, d_mean the mean grain diameter.
///
/// Why an inertial-number target and nothing else (issue 8, "Speed"): the equations of motion,
/// the time step (`dt ~ sqrt(m / k)`), the servo (cell mass proportional to the grain mass), the
/// local damping and the equilibrium criteria are invariant under scaling every mass by lambda
/// with time by sqrt(lambda), so a density change at a fixed rate cap is the rate cap scaled by
/// sqrt(lambda) at the old density: only I changes. Any density that changes I changes the
/// curve unless the test is quasi-static at that I, and at equal I the DEM steps are the same.
/// The factor does not depend on the contact stiffness, so it is the same for every parameter
/// set on one packing. Apply it with [`Simulation::set_density_scaling`].
pub fn density_scaling_for_inertial_number(
    sim: &Simulation,
    target_i: f64,
    strain_rate_per_s: f64,
    pressure_pa: f64,
) -> Result<f64, String> {
    let ok = |v: f64| v > 0.0 && v.is_finite();
    if !(ok(target_i) && ok(strain_rate_per_s) && ok(pressure_pa)) {
        return Err(format!(
            "inertial number, strain rate and pressure must be positive and finite, got \
             I = {target_i}, rate = {strain_rate_per_s}/s, p = {pressure_pa} Pa"
        ));
    }
    let d = 2.0 * sim.grains().mean_radius();
    let rho = pressure_pa * (target_i / (strain_rate_per_s * d)).powi(2);
    let f = rho / sim.settings().grain_density_kg_m3;
    if !ok(f) {
        return Err(format!(
            "density scaling {f} from I = {target_i} is not usable"
        ));
    }
    Ok(f)
}

/// Inertial number of the current loading: `rate d_mean sqrt(rho_scaled / p)`.
pub fn inertial_number(sim: &Simulation, strain_rate_per_s: f64, pressure_pa: f64) -> f64 {
    strain_rate_per_s
        * 2.0
        * sim.grains().mean_radius()
        * (sim.settings().scaled_density() / pressure_pa).sqrt()
}
