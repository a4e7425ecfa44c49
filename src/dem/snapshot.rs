//! The full simulation state as named plain arrays, for storage without knowledge of DEM.
//!
//! A [`Snapshot`] holds everything [`Simulation::restore`] needs to continue exactly: grains,
//! contacts with their history, the cell and its velocity gradient, the servo, the time-step
//! state, the parameters, settings and counters. f64 values are stored as they are, so a
//! stored-and-read snapshot restores the same bits. Take snapshots after
//! [`Simulation::canonicalize`] (the loading functions of `triaxial` end every loading step
//! with it): a run restored there continues bit-identically to one that never stopped.

use super::contacts::{Bond, ContactHistory};
use super::laws::Law;
use super::math::Vec3;
use super::params::{LawKind, MicroParams, MomentMode, Settings};
use super::servo::{AxisGoal, Servo};
use super::simulation::{CellControl, EnergyLedger, Simulation};
use super::walls::{WallContact, Walls};

/// Version of the snapshot layout.
pub const SNAPSHOT_FORMAT: i64 = 1;

/// Array payload.
#[derive(Clone, Debug, PartialEq)]
pub enum ArrayData {
    /// 64-bit floats.
    F64(Vec<f64>),
    /// 64-bit integers.
    I64(Vec<i64>),
}

/// A named array with its unit and shape (row-major data).
#[derive(Clone, Debug, PartialEq)]
pub struct NamedArray {
    /// Dataset name.
    pub name: String,
    /// SI unit ("1" when dimensionless).
    pub unit: String,
    /// Shape; the data length is the product.
    pub shape: Vec<usize>,
    /// Values.
    pub data: ArrayData,
}

/// A named integer counter or code.
#[derive(Clone, Debug, PartialEq)]
pub struct Counter {
    /// Name.
    pub name: String,
    /// Value.
    pub value: i64,
}

/// A named f64 scalar with its unit.
#[derive(Clone, Debug, PartialEq)]
pub struct Scalar {
    /// Name.
    pub name: String,
    /// SI unit ("1" when dimensionless).
    pub unit: String,
    /// Value.
    pub value: f64,
}

/// The state of a simulation as plain named data.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Snapshot {
    /// Arrays (grains, contacts, cell vectors).
    pub arrays: Vec<NamedArray>,
    /// Integer counters and codes.
    pub counters: Vec<Counter>,
    /// f64 scalars.
    pub scalars: Vec<Scalar>,
}

impl Snapshot {
    fn push_f64(&mut self, name: &str, unit: &str, shape: Vec<usize>, data: Vec<f64>) {
        self.arrays.push(NamedArray {
            name: name.into(),
            unit: unit.into(),
            shape,
            data: ArrayData::F64(data),
        });
    }

    fn push_i64(&mut self, name: &str, shape: Vec<usize>, data: Vec<i64>) {
        self.arrays.push(NamedArray {
            name: name.into(),
            unit: "1".into(),
            shape,
            data: ArrayData::I64(data),
        });
    }

    fn push_counter(&mut self, name: &str, value: i64) {
        self.counters.push(Counter {
            name: name.into(),
            value,
        });
    }

    fn push_scalar(&mut self, name: &str, unit: &str, value: f64) {
        self.scalars.push(Scalar {
            name: name.into(),
            unit: unit.into(),
            value,
        });
    }

    /// The array called `name`.
    pub fn array(&self, name: &str) -> Option<&NamedArray> {
        self.arrays.iter().find(|a| a.name == name)
    }

    /// The counter called `name`.
    pub fn counter(&self, name: &str) -> Option<i64> {
        self.counters
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.value)
    }

    /// The scalar called `name`.
    pub fn scalar(&self, name: &str) -> Option<f64> {
        self.scalars
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.value)
    }

    fn need_counter(&self, name: &str) -> Result<i64, String> {
        self.counter(name)
            .ok_or_else(|| format!("snapshot lacks the counter '{name}'"))
    }

    fn need_scalar(&self, name: &str) -> Result<f64, String> {
        self.scalar(name)
            .ok_or_else(|| format!("snapshot lacks the scalar '{name}'"))
    }

    fn need_f64(&self, name: &str, shape: &[usize]) -> Result<&[f64], String> {
        let a = self
            .array(name)
            .ok_or_else(|| format!("snapshot lacks the array '{name}'"))?;
        if a.shape != shape {
            return Err(format!(
                "snapshot array '{name}' has shape {:?}, expected {:?}",
                a.shape, shape
            ));
        }
        match &a.data {
            ArrayData::F64(v) if v.len() == shape.iter().product::<usize>() => {
                if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                    return Err(format!(
                        "snapshot array '{name}' has a non-finite value at {k}"
                    ));
                }
                Ok(v)
            }
            _ => Err(format!(
                "snapshot array '{name}' is not f64 data of its shape"
            )),
        }
    }

    fn need_i64(&self, name: &str, shape: &[usize]) -> Result<&[i64], String> {
        let a = self
            .array(name)
            .ok_or_else(|| format!("snapshot lacks the array '{name}'"))?;
        if a.shape != shape {
            return Err(format!(
                "snapshot array '{name}' has shape {:?}, expected {:?}",
                a.shape, shape
            ));
        }
        match &a.data {
            ArrayData::I64(v) if v.len() == shape.iter().product::<usize>() => Ok(v),
            _ => Err(format!(
                "snapshot array '{name}' is not i64 data of its shape"
            )),
        }
    }

    fn need_vec3(&self, name: &str) -> Result<Vec3, String> {
        let v = self.need_f64(name, &[3])?;
        Ok(Vec3::new(v[0], v[1], v[2]))
    }
}

fn flat3(v: &[Vec3]) -> Vec<f64> {
    v.iter().flat_map(|p| p.to_array()).collect()
}

fn unflat3(v: &[f64]) -> Vec<Vec3> {
    v.chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect()
}

impl Simulation {
    /// The full state as plain named arrays (see the module doc for when to take it).
    pub fn snapshot(&self) -> Snapshot {
        let mut s = Snapshot::default();
        let n = self.grains.len();
        let g = &self.grains;
        s.push_counter("format_version", SNAPSHOT_FORMAT);
        s.push_counter("law_kind", self.kind.code());
        s.push_counter("moment_mode", self.moment_mode.code());
        s.push_counter("grain_count", n as i64);
        s.push_counter("dem_step", self.step_count as i64);
        s.push_counter("neighbor_rebuilds", self.neighbors.rebuilds as i64);
        s.push_counter("timestep_interval", self.settings.timestep_interval as i64);
        s.push_counter("timestep_computed_once", self.stepper.computed_once as i64);
        s.push_counter("timestep_fixed", self.stepper.fixed_dt.is_some() as i64);
        s.push_counter(
            "prevent_ratcheting",
            self.settings.prevent_ratcheting as i64,
        );
        s.push_counter("track_energy", self.settings.track_energy as i64);
        s.push_counter("profile", self.settings.profile as i64);
        let p = &self.params;
        s.push_scalar("young_pa", "Pa", p.young_pa);
        s.push_scalar("poisson", "1", p.poisson);
        s.push_scalar("rolling_stiffness", "1", p.rolling_stiffness);
        s.push_scalar("rolling_strength", "1", p.rolling_strength);
        s.push_scalar("friction_deg", "deg", p.friction_deg);
        if p.cohesion_pa != 0.0 {
            s.push_scalar("cohesion_pa", "Pa", p.cohesion_pa);
        }
        if let Some(e) = p.initial_void_ratio {
            s.push_scalar("initial_void_ratio", "1", e);
        }
        if p.platen_friction_deg != 0.0 {
            s.push_scalar("platen_friction_deg", "deg", p.platen_friction_deg);
        }
        if p.wall_rolling_strength != 0.0 {
            s.push_scalar("wall_rolling_strength", "1", p.wall_rolling_strength);
        }
        let st = &self.settings;
        s.push_scalar("damping", "1", st.damping);
        s.push_scalar("grain_density", "kg/m^3", st.grain_density_kg_m3);
        s.push_scalar("density_scaling", "1", st.density_scaling);
        s.push_scalar("timestep_safety", "1", st.timestep_safety);
        s.push_scalar("skin_ratio", "1", st.skin_ratio);
        s.push_scalar("skin", "m", self.neighbors.skin());
        s.push_scalar("dt", "s", self.dt);
        s.push_scalar(
            "timestep_previous_dt",
            "s",
            if self.stepper.dt.is_finite() {
                self.stepper.dt
            } else {
                -1.0
            },
        );
        s.push_scalar(
            "timestep_fixed_dt",
            "s",
            self.stepper.fixed_dt.unwrap_or(-1.0),
        );
        s.push_scalar("time", "s", self.time);
        let e = &self.energy;
        s.push_scalar("energy_kinetic", "J", e.kinetic);
        s.push_scalar("energy_elastic", "J", e.elastic);
        s.push_scalar("energy_slip_dissipated", "J", e.slip_dissipated);
        s.push_scalar("energy_moment_dissipated", "J", e.moment_dissipated);
        s.push_scalar("energy_damping_dissipated", "J", e.damping_dissipated);
        s.push_scalar("energy_boundary_work", "J", e.boundary_work);
        s.push_f64("position", "m", vec![n, 3], flat3(&g.pos));
        s.push_f64("velocity", "m/s", vec![n, 3], flat3(&g.vel));
        s.push_f64("angular_velocity", "rad/s", vec![n, 3], flat3(&g.angvel));
        s.push_f64("radius", "m", vec![n], g.radius.clone());
        s.push_f64(
            "cell_size",
            "m",
            vec![3],
            self.cell.size().to_array().to_vec(),
        );
        s.push_f64(
            "cell_deformation_gradient",
            "1",
            vec![3],
            self.cell.trsf().to_array().to_vec(),
        );
        s.push_f64(
            "cell_velocity_gradient",
            "1/s",
            vec![3],
            self.cell.vel_grad().to_array().to_vec(),
        );
        s.push_f64(
            "pending_work_rate",
            "1",
            vec![3],
            self.pending_work_rate.to_array().to_vec(),
        );
        match &self.control {
            CellControl::Fixed => s.push_counter("cell_control", 0),
            CellControl::Servo(sv) => {
                s.push_counter("cell_control", 1);
                let kinds: Vec<i64> = sv
                    .goals
                    .iter()
                    .map(|g| match g {
                        AxisGoal::Stress(_) => 0,
                        AxisGoal::Strain(_) => 1,
                    })
                    .collect();
                let vals: Vec<f64> = sv
                    .goals
                    .iter()
                    .map(|g| match g {
                        AxisGoal::Stress(v) | AxisGoal::Strain(v) => *v,
                    })
                    .collect();
                s.push_i64("servo_goal_kind", vec![3], kinds);
                s.push_f64("servo_goal", "Pa or 1", vec![3], vals);
                s.push_f64(
                    "servo_max_strain_rate",
                    "1/s",
                    vec![3],
                    sv.max_strain_rate.to_array().to_vec(),
                );
                s.push_scalar("servo_grow_damping", "1", sv.grow_damping);
                s.push_scalar("servo_mass", "kg", sv.mass);
                s.push_scalar("servo_rel_stress_tol", "1", sv.rel_stress_tol);
                s.push_scalar("servo_abs_stress_tol", "Pa", sv.abs_stress_tol);
                s.push_scalar("servo_min_cell_edge", "m", sv.min_cell_edge);
            }
        }
        if let Some(w) = &self.walls {
            push_walls(&mut s, w);
        }
        let contacts = self.contacts();
        let nc = contacts.len();
        s.push_counter("contact_count", nc as i64);
        s.push_i64(
            "contact_pair",
            vec![nc, 2],
            contacts
                .iter()
                .flat_map(|c| [c.i as i64, c.j as i64])
                .collect(),
        );
        s.push_i64(
            "contact_image",
            vec![nc, 3],
            contacts
                .iter()
                .flat_map(|c| c.image.map(|k| k as i64))
                .collect(),
        );
        s.push_f64(
            "contact_shear_force",
            "N",
            vec![nc, 3],
            contacts
                .iter()
                .flat_map(|c| c.hist.shear_force.to_array())
                .collect(),
        );
        s.push_f64(
            "contact_bend_moment",
            "N m",
            vec![nc, 3],
            contacts
                .iter()
                .flat_map(|c| c.hist.bend_moment.to_array())
                .collect(),
        );
        s.push_f64(
            "contact_twist_moment",
            "N m",
            vec![nc],
            contacts.iter().map(|c| c.hist.twist_moment).collect(),
        );
        // Bonds only where there are any: a state without cohesion has the bytes it had
        // before bonds existed.
        if contacts.iter().any(|c| c.hist.bond.holds()) {
            s.push_f64(
                "contact_bond_adhesion",
                "N",
                vec![nc],
                contacts.iter().map(|c| c.hist.bond.adhesion).collect(),
            );
            s.push_f64(
                "contact_bond_law_scalar",
                "law's",
                vec![nc],
                contacts.iter().map(|c| c.hist.bond.law_scalar).collect(),
            );
        }
        s
    }

    /// Rebuilds a simulation from a snapshot; errors name what is missing or inconsistent.
    pub fn restore(s: &Snapshot) -> Result<Simulation, String> {
        let ver = s.need_counter("format_version")?;
        if ver != SNAPSHOT_FORMAT {
            return Err(format!(
                "snapshot format {ver} is not the supported {SNAPSHOT_FORMAT}"
            ));
        }
        let kind = LawKind::from_code(s.need_counter("law_kind")?)
            .ok_or("snapshot has an unknown law_kind")?;
        let mode = MomentMode::from_code(s.need_counter("moment_mode")?)
            .ok_or("snapshot has an unknown moment_mode")?;
        let n =
            usize::try_from(s.need_counter("grain_count")?).map_err(|_| "negative grain_count")?;
        let params = MicroParams {
            young_pa: s.need_scalar("young_pa")?,
            poisson: s.need_scalar("poisson")?,
            rolling_stiffness: s.need_scalar("rolling_stiffness")?,
            rolling_strength: s.need_scalar("rolling_strength")?,
            friction_deg: s.need_scalar("friction_deg")?,
            cohesion_pa: s.scalar("cohesion_pa").unwrap_or(0.0),
            initial_void_ratio: s.scalar("initial_void_ratio"),
            platen_friction_deg: s.scalar("platen_friction_deg").unwrap_or(0.0),
            wall_rolling_strength: s.scalar("wall_rolling_strength").unwrap_or(0.0),
        };
        let interval = u32::try_from(s.need_counter("timestep_interval")?)
            .map_err(|_| "bad timestep_interval")?;
        let settings = Settings {
            damping: s.need_scalar("damping")?,
            grain_density_kg_m3: s.need_scalar("grain_density")?,
            density_scaling: s.need_scalar("density_scaling")?,
            timestep_safety: s.need_scalar("timestep_safety")?,
            timestep_interval: interval,
            skin_ratio: s.need_scalar("skin_ratio")?,
            prevent_ratcheting: s.need_counter("prevent_ratcheting")? != 0,
            track_energy: s.need_counter("track_energy")? != 0,
            profile: s.need_counter("profile")? != 0,
        };
        let pos = unflat3(s.need_f64("position", &[n, 3])?);
        let radius = s.need_f64("radius", &[n])?.to_vec();
        let cell_size = s.need_vec3("cell_size")?;
        let mut sim = Simulation::new(&radius, &pos, cell_size, kind, &params, mode, settings)?;
        // Simulation::new wrapped the positions; a canonical snapshot is already wrapped.
        if sim.grains.pos != pos {
            return Err("snapshot positions are not wrapped into the cell: take snapshots after canonicalize()".into());
        }
        let skin = s.need_scalar("skin")?;
        if skin != sim.neighbors.skin() {
            return Err(format!(
                "snapshot skin {skin} differs from the one its settings give"
            ));
        }
        sim.grains.vel = unflat3(s.need_f64("velocity", &[n, 3])?);
        sim.grains.angvel = unflat3(s.need_f64("angular_velocity", &[n, 3])?);
        sim.cell = super::cell::PeriodicCell::from_parts(
            cell_size,
            s.need_vec3("cell_deformation_gradient")?,
            s.need_vec3("cell_velocity_gradient")?,
        )?;
        sim.pending_work_rate = s.need_vec3("pending_work_rate")?;
        sim.step_count =
            u64::try_from(s.need_counter("dem_step")?).map_err(|_| "negative dem_step")?;
        sim.neighbors.rebuilds = u64::try_from(s.need_counter("neighbor_rebuilds")?)
            .map_err(|_| "bad neighbor_rebuilds")?;
        sim.time = s.need_scalar("time")?;
        sim.dt = s.need_scalar("dt")?;
        let prev = s.need_scalar("timestep_previous_dt")?;
        sim.stepper.dt = if prev > 0.0 { prev } else { f64::INFINITY };
        sim.stepper.computed_once = s.need_counter("timestep_computed_once")? != 0;
        if s.need_counter("timestep_fixed")? != 0 {
            sim.stepper.fixed_dt = Some(s.need_scalar("timestep_fixed_dt")?);
        }
        sim.energy = EnergyLedger {
            kinetic: s.need_scalar("energy_kinetic")?,
            elastic: s.need_scalar("energy_elastic")?,
            slip_dissipated: s.need_scalar("energy_slip_dissipated")?,
            moment_dissipated: s.need_scalar("energy_moment_dissipated")?,
            damping_dissipated: s.need_scalar("energy_damping_dissipated")?,
            boundary_work: s.need_scalar("energy_boundary_work")?,
        };
        sim.control = match s.need_counter("cell_control")? {
            0 => CellControl::Fixed,
            1 => {
                let kinds = s.need_i64("servo_goal_kind", &[3])?;
                let vals = s.need_f64("servo_goal", &[3])?;
                let mut goals = [AxisGoal::Stress(0.0); 3];
                for a in 0..3 {
                    goals[a] = match kinds[a] {
                        0 => AxisGoal::Stress(vals[a]),
                        1 => AxisGoal::Strain(vals[a]),
                        k => {
                            return Err(format!(
                                "snapshot servo_goal_kind {k} is neither 0 (stress) nor 1 (strain)"
                            ))
                        }
                    };
                }
                CellControl::Servo(Servo {
                    goals,
                    max_strain_rate: s.need_vec3("servo_max_strain_rate")?,
                    grow_damping: s.need_scalar("servo_grow_damping")?,
                    mass: s.need_scalar("servo_mass")?,
                    rel_stress_tol: s.need_scalar("servo_rel_stress_tol")?,
                    abs_stress_tol: s.need_scalar("servo_abs_stress_tol")?,
                    min_cell_edge: s.need_scalar("servo_min_cell_edge")?,
                })
            }
            k => {
                return Err(format!(
                    "snapshot cell_control {k} is neither 0 (fixed) nor 1 (servo)"
                ))
            }
        };
        // Contacts: attach the stored history to the rebuilt pairs (both sorted by (i, j)).
        let nc = usize::try_from(s.need_counter("contact_count")?)
            .map_err(|_| "negative contact_count")?;
        let pairs_ij = s.need_i64("contact_pair", &[nc, 2])?;
        let images = s.need_i64("contact_image", &[nc, 3])?;
        let shear = unflat3(s.need_f64("contact_shear_force", &[nc, 3])?);
        let bend = unflat3(s.need_f64("contact_bend_moment", &[nc, 3])?);
        let twist = s.need_f64("contact_twist_moment", &[nc])?;
        let bonds = match s.array("contact_bond_adhesion") {
            None => None,
            Some(_) => Some((
                s.need_f64("contact_bond_adhesion", &[nc])?,
                s.need_f64("contact_bond_law_scalar", &[nc])?,
            )),
        };
        let pairs = sim.pairs_mut();
        let mut o = 0usize;
        let mut last: Option<(i64, i64)> = None;
        for c in 0..nc {
            let key = (pairs_ij[2 * c], pairs_ij[2 * c + 1]);
            if last.is_some_and(|l| l >= key) {
                return Err(format!(
                    "snapshot contacts are not in strictly increasing (i, j) order at {c}"
                ));
            }
            last = Some(key);
            while o < pairs.len() && ((pairs[o].i as i64, pairs[o].j as i64) < key) {
                o += 1;
            }
            if o >= pairs.len() || (pairs[o].i as i64, pairs[o].j as i64) != key {
                return Err(format!(
                    "snapshot contact ({}, {}) is not a neighbour pair of the stored positions",
                    key.0, key.1
                ));
            }
            let img = [images[3 * c], images[3 * c + 1], images[3 * c + 2]];
            if img != pairs[o].image.map(|k| k as i64) {
                return Err(format!(
                    "snapshot contact ({}, {}) has image {:?}, positions give {:?}",
                    key.0, key.1, img, pairs[o].image
                ));
            }
            pairs[o].touching = true;
            pairs[o].hist = ContactHistory {
                shear_force: shear[c],
                bend_moment: bend[c],
                twist_moment: twist[c],
                bond: bonds.map_or(Bond::default(), |(a, l)| Bond {
                    adhesion: a[c],
                    law_scalar: l[c],
                }),
            };
        }
        // The law is rebuilt from the stored parameters (set_friction_deg may have changed them).
        sim.law = Law::from_params(kind, &params, mode)?;
        if s.counter("wall_contact_count").is_some() {
            sim.walls = Some(restore_walls(s, kind, &params, mode)?);
        }
        Ok(sim)
    }
}

/// The walls' state: planes, stretch, rate, the platens' friction and the grain-wall
/// contacts with their history (only in a snapshot of a specimen between walls).
fn push_walls(s: &mut Snapshot, w: &Walls) {
    s.push_f64("wall_lower", "m", vec![3], w.lower().to_array().to_vec());
    s.push_f64("wall_upper", "m", vec![3], w.upper().to_array().to_vec());
    s.push_f64(
        "wall_stretch",
        "1",
        vec![3],
        w.stretch().to_array().to_vec(),
    );
    s.push_f64(
        "wall_velocity_gradient",
        "1/s",
        vec![3],
        w.vel_grad().to_array().to_vec(),
    );
    let c = &w.contacts;
    s.push_counter("wall_contact_count", c.len() as i64);
    s.push_i64(
        "wall_contact",
        vec![c.len(), 2],
        c.iter()
            .flat_map(|c| [c.grain as i64, c.wall as i64])
            .collect(),
    );
    s.push_f64(
        "wall_contact_shear_force",
        "N",
        vec![c.len(), 3],
        c.iter()
            .flat_map(|c| c.hist.shear_force.to_array())
            .collect(),
    );
    s.push_f64(
        "wall_contact_bend_moment",
        "N m",
        vec![c.len(), 3],
        c.iter()
            .flat_map(|c| c.hist.bend_moment.to_array())
            .collect(),
    );
    s.push_f64(
        "wall_contact_twist_moment",
        "N m",
        vec![c.len()],
        c.iter().map(|c| c.hist.twist_moment).collect(),
    );
}

fn restore_walls(
    s: &Snapshot,
    kind: LawKind,
    params: &MicroParams,
    mode: MomentMode,
) -> Result<Walls, String> {
    let lo = s.need_vec3("wall_lower")?;
    let hi = s.need_vec3("wall_upper")?;
    let mut w = Walls::new(lo, hi, kind, params, mode)?;
    w.set_motion(
        s.need_vec3("wall_stretch")?,
        s.need_vec3("wall_velocity_gradient")?,
    );
    let nc = usize::try_from(s.need_counter("wall_contact_count")?)
        .map_err(|_| "negative wall_contact_count")?;
    let ids = s.need_i64("wall_contact", &[nc, 2])?;
    let shear = unflat3(s.need_f64("wall_contact_shear_force", &[nc, 3])?);
    let bend = unflat3(s.need_f64("wall_contact_bend_moment", &[nc, 3])?);
    let twist = s.need_f64("wall_contact_twist_moment", &[nc])?;
    let mut contacts = Vec::with_capacity(nc);
    for c in 0..nc {
        let (grain, wall) = (ids[2 * c], ids[2 * c + 1]);
        contacts.push(WallContact {
            grain: u32::try_from(grain).map_err(|_| format!("wall contact {c}: grain {grain}"))?,
            wall: u8::try_from(wall).map_err(|_| format!("wall contact {c}: wall {wall}"))?,
            hist: ContactHistory {
                shear_force: shear[c],
                bend_moment: bend[c],
                twist_moment: twist[c],
                bond: Bond::default(),
            },
        });
    }
    w.set_contacts(contacts)?;
    Ok(w)
}
