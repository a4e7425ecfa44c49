//! `Simulation`: grains, cell, neighbour list with contacts, law, settings, time step and cell
//! control, advanced one DEM step at a time in a fixed order.
//!
//! One step mirrors YADE's engine list `ForceResetter, InsertionSortCollider, InteractionLoop,
//! GlobalStiffnessTimeStepper, PeriTriaxController, NewtonIntegrator` plus the prologue
//! `Cell::integrateAndUpdate` (core/Scene.cpp `moveToNextTimeStep`):
//! 1. rebuild the neighbour list if a contact could be missed (wraps positions);
//! 2. contact forces at the current positions, increments with the previous step's dt;
//! 3. new time step from the global stiffness;
//! 4. servo: cell strain rates from the Love-Weber stress of these forces;
//! 5. leapfrog with the new time step and the new cell strain rates, then the cell itself.

use std::time::Instant;

use super::broadphase::NeighborList;
use super::cell::PeriodicCell;
use super::contacts::{Bond, ContactRecord, Pair};
use super::failure::{DemFailure, FailureReason};
use super::forces::{self, ForceInputs, ForcePass, StiffnessSums, Touch};
use super::grains::Grains;
use super::integrator;
use super::laws::{ContactLaw, Law, PairGeometry};
use super::machine_code::MachineCode;
use super::math::Vec3;
use super::packing::Packing;
use super::params::{LawKind, MicroParams, MomentMode, Settings};
use super::servo::{Servo, ServoStatus};
use super::timestep::{self, TimeStepper};
use super::walls::Walls;

/// Overlap / min radius beyond which the motion is declared blown up (not a physical state).
pub const BLOWUP_OVERLAP_RATIO: f64 = 1.0;

/// How the cell's velocity gradient evolves.
#[derive(Clone, Debug, PartialEq, Default)]
pub enum CellControl {
    /// The velocity gradient stays as set (rigid cell when zero).
    #[default]
    Fixed,
    /// PeriTriaxController-like servo.
    Servo(Servo),
}

/// Running energy terms (only updated with `Settings::track_energy`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyLedger {
    /// Kinetic energy of the fluctuating motion at the last half step [J].
    pub kinetic: f64,
    /// Elastic energy stored in the contacts at the last force pass [J].
    pub elastic: f64,
    /// Energy dissipated by Coulomb sliding [J].
    pub slip_dissipated: f64,
    /// Energy dissipated at the rolling/twisting limits [J].
    pub moment_dissipated: f64,
    /// Energy removed by Cundall local damping [J].
    pub damping_dissipated: f64,
    /// Work done on the grains by the deforming cell [J] (-sum F.(L d) dt, trapezoidal).
    pub boundary_work: f64,
}

impl EnergyLedger {
    /// `kinetic + elastic + dissipated - boundary_work`: constant when the books close.
    pub fn balance(&self) -> f64 {
        self.kinetic
            + self.elastic
            + self.slip_dissipated
            + self.moment_dissipated
            + self.damping_dissipated
            - self.boundary_work
    }
}

/// Wall-clock time per phase (only measured with `Settings::profile`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// Neighbour-list checks and rebuilds [s].
    pub broad_phase_s: f64,
    /// Contact geometry and laws [s].
    pub laws_s: f64,
    /// Time step, servo and leapfrog [s].
    pub integration_s: f64,
}

/// A DEM simulation of spheres in a periodic cell.
#[derive(Clone, Debug)]
pub struct Simulation {
    pub(crate) grains: Grains,
    pub(crate) cell: PeriodicCell,
    pub(crate) neighbors: NeighborList,
    pub(crate) kind: LawKind,
    pub(crate) params: MicroParams,
    pub(crate) moment_mode: MomentMode,
    pub(crate) law: Law,
    pub(crate) settings: Settings,
    pub(crate) stepper: TimeStepper,
    pub(crate) control: CellControl,
    /// The rigid walls of `dem.boundary: walls` (None: the periodic cell is the boundary).
    pub(crate) walls: Option<Walls>,
    stiff: StiffnessSums,
    touches: Vec<Touch>,
    /// Time step of the last integration (the increments of the next force pass use it).
    pub(crate) dt: f64,
    pub(crate) step_count: u64,
    pub(crate) time: f64,
    pub(crate) last_pass: ForcePass,
    pub(crate) last_servo: Option<ServoStatus>,
    pub(crate) energy: EnergyLedger,
    /// dt L of the last integration, for the trapezoidal boundary work.
    pub(crate) pending_work_rate: Vec3,
    timers: PhaseTimes,
    /// Machine code of the force pass and the leapfrog (same bytes either way).
    machine_code: MachineCode,
}

impl Simulation {
    /// A simulation of the packing at rest, with a rigid cell and the given law and settings.
    pub fn from_packing(
        packing: &Packing,
        kind: LawKind,
        params: &MicroParams,
        moment_mode: MomentMode,
        settings: Settings,
    ) -> Result<Simulation, String> {
        packing.validate()?;
        Simulation::new(
            &packing.radii,
            &packing.positions,
            packing.cell_size,
            kind,
            params,
            moment_mode,
            settings,
        )
    }

    /// A simulation from radii, positions (need not be wrapped) and the cell size.
    pub fn new(
        radii: &[f64],
        positions: &[Vec3],
        cell_size: Vec3,
        kind: LawKind,
        params: &MicroParams,
        moment_mode: MomentMode,
        settings: Settings,
    ) -> Result<Simulation, String> {
        settings.validate()?;
        let law = Law::from_params(kind, params, moment_mode)?;
        let grains = Grains::new(radii, positions, settings.scaled_density())?;
        if grains.is_empty() {
            return Err("a simulation needs at least one grain".into());
        }
        let cell = PeriodicCell::new(cell_size)?;
        let skin = settings.skin_ratio * grains.mean_radius();
        let mut sim = Simulation {
            grains,
            cell,
            neighbors: NeighborList::new(skin),
            kind,
            params: *params,
            moment_mode,
            law,
            settings,
            stepper: TimeStepper::new(settings.timestep_safety, settings.timestep_interval),
            control: CellControl::Fixed,
            walls: None,
            stiff: StiffnessSums::default(),
            touches: Vec::new(),
            dt: 0.0,
            step_count: 0,
            time: 0.0,
            last_pass: ForcePass::default(),
            last_servo: None,
            energy: EnergyLedger::default(),
            pending_work_rate: Vec3::ZERO,
            timers: PhaseTimes::default(),
            machine_code: MachineCode::detect(),
        };
        sim.dt = sim.p_wave_dt();
        sim.neighbors.rebuild(&mut sim.grains, &sim.cell)?;
        Ok(sim)
    }

    fn p_wave_dt(&self) -> f64 {
        timestep::p_wave_dt(
            &self.grains,
            self.params.young_pa,
            self.settings.timestep_safety,
        )
    }

    /// Advances one DEM step.
    pub fn step(&mut self) -> Result<(), DemFailure> {
        let fail = |r: FailureReason, s: u64| DemFailure::new(r, s);
        let n = self.grains.len();
        let g = &self.grains;
        if [
            g.pos.len(),
            g.vel.len(),
            g.angvel.len(),
            g.mass.len(),
            g.inertia.len(),
            g.force.len(),
            g.torque.len(),
        ]
        .iter()
        .any(|&l| l != n)
        {
            return Err(fail(
                FailureReason::InvalidInput(
                    "grain arrays of different lengths: grains were resized".into(),
                ),
                self.step_count,
            ));
        }
        let profile = self.settings.profile;
        let t0 = if profile { Some(Instant::now()) } else { None };
        if self.neighbors.needs_rebuild(&self.grains, &self.cell) {
            self.neighbors
                .rebuild(&mut self.grains, &self.cell)
                .map_err(|e| fail(FailureReason::NonFinite(e), self.step_count))?;
        }
        let t1 = t0.map(|_| Instant::now());
        for f in self.grains.force.iter_mut() {
            *f = Vec3::ZERO;
        }
        for t in self.grains.torque.iter_mut() {
            *t = Vec3::ZERO;
        }
        let want_stiff = self.stepper.wants_update(self.step_count);
        if want_stiff {
            self.stiff.reset(self.grains.len());
        }
        let pass = self.force_pass(want_stiff);
        let mut max_overlap_ratio = pass.max_overlap_ratio;
        let (mut wall_slip, mut wall_moment) = (0.0, 0.0);
        if let Some(walls) = self.walls.as_mut() {
            let stiff = want_stiff.then_some((&mut self.stiff.trans[..], &mut self.stiff.rot[..]));
            let wp = walls
                .force_pass(&mut self.grains, self.dt, stiff)
                .map_err(|e| fail(FailureReason::BlowUp(e), self.step_count))?;
            if !wp.sum_contact_force.is_finite() {
                return Err(fail(
                    FailureReason::NonFinite("grain-wall forces are not finite".into()),
                    self.step_count,
                ));
            }
            max_overlap_ratio = max_overlap_ratio.max(wp.max_overlap_ratio);
            wall_slip = wp.slip_dissipated;
            wall_moment = wp.moment_dissipated;
        }
        let t2 = t0.map(|_| Instant::now());
        if !(pass.sum_contact_force.is_finite() && pass.fd_diag.is_finite()) {
            return Err(fail(
                FailureReason::NonFinite("contact forces are not finite".into()),
                self.step_count,
            ));
        }
        if max_overlap_ratio > BLOWUP_OVERLAP_RATIO {
            return Err(fail(
                FailureReason::BlowUp(format!(
                    "an overlap reached {:.2} times the mean radius of its pair (time step {:.3e} s)",
                    max_overlap_ratio, self.dt
                )),
                self.step_count,
            ));
        }
        self.last_pass = pass;
        let dt = if want_stiff {
            let pw = self.p_wave_dt();
            self.stepper.update(&self.grains, &self.stiff, pw)
        } else {
            self.stepper.fixed_dt.unwrap_or(self.stepper.dt)
        };
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(fail(
                FailureReason::NonFinite(format!("time step {dt}")),
                self.step_count,
            ));
        }
        let track = self.settings.track_energy;
        // The boundary's `sum F (x) d`: the pairs' for the cell, the walls' for walls.
        let boundary_fd = match &self.walls {
            Some(w) => w.stress_volume(),
            None => pass.fd_diag,
        };
        if track {
            self.energy.elastic = self.elastic_energy();
            self.energy.slip_dissipated += pass.slip_dissipated + wall_slip;
            self.energy.moment_dissipated += pass.moment_dissipated + wall_moment;
            self.energy.boundary_work -= 0.5 * self.pending_work_rate.dot(boundary_fd);
        }
        if let CellControl::Servo(servo) = &self.control {
            let mut lg = self.boundary_vel_grad();
            let st = servo.update(
                &mut lg,
                self.boundary_stress(),
                self.specimen_log_strain(),
                self.specimen_size(),
                dt,
            );
            match self.walls.as_mut() {
                Some(w) => w.set_vel_grad(lg),
                None => self.cell.set_vel_grad(lg),
            }
            self.last_servo = Some(st);
        }
        let rate = self.boundary_vel_grad() * dt;
        if track {
            self.energy.boundary_work -= 0.5 * rate.dot(boundary_fd);
            self.energy.damping_dissipated += integrator::leapfrog::<true>(
                self.machine_code,
                &mut self.grains,
                &self.cell,
                dt,
                self.settings.damping,
            );
            self.energy.kinetic = integrator::kinetic_energy(&self.grains);
        } else {
            integrator::leapfrog::<false>(
                self.machine_code,
                &mut self.grains,
                &self.cell,
                dt,
                self.settings.damping,
            );
        }
        self.pending_work_rate = rate;
        self.cell.advance(dt);
        if let Some(w) = self.walls.as_mut() {
            w.advance(dt);
        }
        if !(self.cell.volume().is_finite() && self.cell.volume() > 0.0) {
            return Err(fail(
                FailureReason::NonFinite("cell volume".into()),
                self.step_count,
            ));
        }
        self.dt = dt;
        self.step_count += 1;
        self.time += dt;
        if let (Some(t0), Some(t1), Some(t2)) = (t0, t1, t2) {
            let t3 = Instant::now();
            self.timers.broad_phase_s += (t1 - t0).as_secs_f64();
            self.timers.laws_s += (t2 - t1).as_secs_f64();
            self.timers.integration_s += (t3 - t2).as_secs_f64();
        }
        Ok(())
    }

    fn force_pass(&mut self, want_stiff: bool) -> ForcePass {
        let code = self.machine_code;
        let io = ForceInputs {
            grains: &mut self.grains,
            cell: &self.cell,
            pairs: &mut self.neighbors.pairs[..],
            dt: self.dt,
            prevent_ratcheting: self.settings.prevent_ratcheting,
            stiff: &mut self.stiff,
            touches: &mut self.touches,
        };
        match (&self.law, want_stiff) {
            (Law::Cl(l), true) => forces::contact_forces::<_, true>(code, l, io),
            (Law::Cl(l), false) => forces::contact_forces::<_, false>(code, l, io),
            (Law::Hm(l), true) => forces::contact_forces::<_, true>(code, l, io),
            (Law::Hm(l), false) => forces::contact_forces::<_, false>(code, l, io),
        }
    }

    /// Advances `n` steps (stops at the first failure).
    pub fn run(&mut self, n: u64) -> Result<(), DemFailure> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Puts the state in canonical form: positions wrapped into the cell and the neighbour list
    /// rebuilt (contacts in (i, j) order). Done at every loading-step boundary, so a run resumed
    /// from a snapshot taken there continues bit-identically.
    pub fn canonicalize(&mut self) -> Result<(), DemFailure> {
        self.neighbors
            .rebuild(&mut self.grains, &self.cell)
            .map_err(|e| DemFailure::new(FailureReason::NonFinite(e), self.step_count))
    }

    // ----------------------------------------------------------------- accessors

    /// The grains.
    pub fn grains(&self) -> &Grains {
        &self.grains
    }

    /// Mutable grains (e.g. to impose velocities); radii and masses must stay positive.
    pub fn grains_mut(&mut self) -> &mut Grains {
        &mut self.grains
    }

    /// The periodic cell.
    pub fn cell(&self) -> &PeriodicCell {
        &self.cell
    }

    /// Mutable cell (e.g. to set a velocity gradient with [`CellControl::Fixed`]).
    pub fn cell_mut(&mut self) -> &mut PeriodicCell {
        &mut self.cell
    }

    /// The contact law kind.
    pub fn law_kind(&self) -> LawKind {
        self.kind
    }

    /// The law with its derived constants.
    pub fn law(&self) -> &Law {
        &self.law
    }

    /// The micro-parameters in use.
    pub fn params(&self) -> &MicroParams {
        &self.params
    }

    /// The HM moment mode.
    pub fn moment_mode(&self) -> MomentMode {
        self.moment_mode
    }

    /// The engine settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Sets the friction angle of every contact, existing and new (YADE: setting
    /// `tangensOfFrictionAngle` of all interactions and the material's friction angle).
    pub fn set_friction_deg(&mut self, friction_deg: f64) -> Result<(), String> {
        let mut p = self.params;
        p.friction_deg = friction_deg;
        self.law = Law::from_params(self.kind, &p, self.moment_mode)?;
        self.params = p;
        Ok(())
    }

    /// Sets the local damping coefficient.
    pub fn set_damping(&mut self, damping: f64) -> Result<(), String> {
        if !(0.0..1.0).contains(&damping) {
            return Err(format!("damping must be in [0, 1), got {damping}"));
        }
        self.settings.damping = damping;
        Ok(())
    }

    /// Changes the density scaling factor: masses and inertias are recomputed (velocities kept),
    /// and a servo's cell mass scales with the total mass.
    pub fn set_density_scaling(&mut self, factor: f64) -> Result<(), String> {
        let mut s = self.settings;
        s.density_scaling = factor;
        s.validate()?;
        let m0 = self.grains.total_mass();
        self.settings = s;
        self.grains.set_density(s.scaled_density());
        let m = self.grains.total_mass();
        if let CellControl::Servo(servo) = &mut self.control {
            servo.mass *= m / m0;
        }
        Ok(())
    }

    /// Fixes the time step (None: back to the global-stiffness rule).
    pub fn set_fixed_dt(&mut self, dt: Option<f64>) -> Result<(), String> {
        if let Some(v) = dt {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("a fixed time step must be positive, got {v}"));
            }
            self.dt = v;
        }
        self.stepper.fixed_dt = dt;
        Ok(())
    }

    /// Energy tracking on or off (the ledger keeps its values).
    pub fn set_track_energy(&mut self, on: bool) {
        self.settings.track_energy = on;
    }

    /// Phase timing on or off.
    pub fn set_profile(&mut self, on: bool) {
        self.settings.profile = on;
    }

    /// The cell control.
    pub fn control(&self) -> &CellControl {
        &self.control
    }

    /// Replaces the cell control.
    pub fn set_control(&mut self, control: CellControl) {
        self.control = control;
        self.last_servo = None;
    }

    /// Mutable access to the servo, if the cell is servo-controlled.
    pub fn servo_mut(&mut self) -> Option<&mut Servo> {
        match &mut self.control {
            CellControl::Servo(s) => Some(s),
            CellControl::Fixed => None,
        }
    }

    /// Status of the servo at the last step (None before the first servo step).
    pub fn last_servo_status(&self) -> Option<&ServoStatus> {
        self.last_servo.as_ref()
    }

    /// Time step of the last integration [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// DEM steps done so far.
    pub fn step_count(&self) -> u64 {
        self.step_count
    }

    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Summary of the last force pass.
    pub fn last_pass(&self) -> &ForcePass {
        &self.last_pass
    }

    /// Energy terms (meaningful when tracking was on from the start).
    pub fn energy(&self) -> &EnergyLedger {
        &self.energy
    }

    /// Accumulated phase times.
    pub fn phase_times(&self) -> &PhaseTimes {
        &self.timers
    }

    /// The machine code the hot loops run in ([`MachineCode::detect`] at construction).
    pub fn machine_code(&self) -> MachineCode {
        self.machine_code
    }

    /// Run the hot loops in the portable machine code from now on (for benchmarks and the
    /// test that both give the same bytes). There is no way to ask for AVX2: only detection
    /// picks it.
    pub fn use_portable_code(&mut self) {
        self.machine_code = MachineCode::Portable;
    }

    /// Neighbour-list rebuilds so far.
    pub fn rebuilds(&self) -> u64 {
        self.neighbors.rebuilds
    }

    /// Candidate pairs in the neighbour list.
    pub fn pair_count(&self) -> usize {
        self.neighbors.pairs.len()
    }

    /// The touching pairs with their history, in canonical (i, j) order.
    pub fn contacts(&self) -> Vec<ContactRecord> {
        self.neighbors
            .pairs
            .iter()
            .filter(|p| p.touching)
            .map(|p| ContactRecord {
                i: p.i,
                j: p.j,
                image: p.image,
                hist: p.hist,
            })
            .collect()
    }

    /// Heap bytes held by the simulation (grains, pairs with contacts, scratch).
    pub fn heap_bytes(&self) -> usize {
        self.grains.heap_bytes()
            + self.neighbors.heap_bytes()
            + (self.stiff.trans.capacity() + self.stiff.rot.capacity())
                * std::mem::size_of::<Vec3>()
            + self.touches.capacity() * std::mem::size_of::<Touch>()
            + self.walls.as_ref().map_or(0, |w| w.heap_bytes())
    }

    /// Geometry of a pair at the current positions, or None when it does not overlap and has
    /// no bond holding it (a bonded pair pulled apart has a negative overlap and its bond's
    /// law scalar).
    pub fn pair_geometry(&self, p: &Pair) -> Option<(PairGeometry, Vec3)> {
        let (i, j) = (p.i as usize, p.j as usize);
        let d = self.grains.pos[j] + self.cell.image_shift(p.image) - self.grains.pos[i];
        let (r1, r2) = (self.grains.radius[i], self.grains.radius[j]);
        let dist = d.norm();
        let un = r1 + r2 - dist;
        let bonded = p.hist.bond.holds() && dist > 0.0;
        if !(un > 0.0 || bonded) {
            return None;
        }
        let law_scalar = p
            .hist
            .bond
            .pair_scalar(un, self.law.pair_scalar(r1, r2, un));
        Some((
            PairGeometry {
                normal: d * (1.0 / dist),
                overlap: un,
                r1,
                r2,
                law_scalar,
            },
            d,
        ))
    }

    /// Sets the cohesion C [Pa] that [`Simulation::form_bonds`] bonds with (checked as every
    /// parameter is).
    pub fn set_cohesion_pa(&mut self, cohesion_pa: f64) -> Result<(), String> {
        let mut p = self.params;
        p.cohesion_pa = cohesion_pa;
        p.validate(self.kind)?;
        self.params = p;
        Ok(())
    }

    /// Bonds every touching contact with the parameters' cohesion C: adhesion
    /// `C min(R1, R2)^2` in tension and in shear (YADE `setCohesionNow` on `CohFrictMat`s
    /// with `normalCohesion = shearCohesion = C`, `fragile`). Called at the end of the
    /// isotropic compaction; a bond never re-forms after it breaks. Returns the bonds formed
    /// (none when C is 0).
    pub fn form_bonds(&mut self) -> usize {
        let cohesion_pa = self.params.cohesion_pa;
        if cohesion_pa == 0.0 {
            return 0;
        }
        let mut formed = 0;
        for k in 0..self.neighbors.pairs.len() {
            let p = self.neighbors.pairs[k];
            if !p.touching {
                continue;
            }
            let Some((g, _)) = self.pair_geometry(&p) else {
                continue;
            };
            self.neighbors.pairs[k].hist.bond = Bond {
                adhesion: cohesion_pa * g.r1.min(g.r2).powi(2),
                law_scalar: g.law_scalar,
            };
            formed += 1;
        }
        formed
    }

    /// Contacts whose bond holds.
    pub fn bond_count(&self) -> usize {
        self.neighbors
            .pairs
            .iter()
            .filter(|p| p.touching && p.hist.bond.holds())
            .count()
    }

    /// Elastic energy stored in all touching contacts (grain-wall ones included) at the
    /// current positions [J].
    pub fn elastic_energy(&self) -> f64 {
        let mut e = self
            .walls
            .as_ref()
            .map_or(0.0, |w| w.elastic_energy(&self.grains));
        for p in self.neighbors.pairs.iter().filter(|p| p.touching) {
            if let Some((g, _)) = self.pair_geometry(p) {
                e += match &self.law {
                    Law::Cl(l) => l.elastic_energy(&g, &p.hist),
                    Law::Hm(l) => l.elastic_energy(&g, &p.hist),
                };
            }
        }
        e
    }

    pub(crate) fn pairs(&self) -> &[Pair] {
        &self.neighbors.pairs
    }

    pub(crate) fn pairs_mut(&mut self) -> &mut Vec<Pair> {
        &mut self.neighbors.pairs
    }
}
