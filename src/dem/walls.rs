//! Rigid walls around the specimen (`dem.boundary: walls`): a cuboid between six flat walls,
//! as a laboratory cell and YADE's `TriaxialStressController` with six `Box` bodies have it.
//!
//! - Wall `w` is axis `w / 2`, side `w % 2` (0: the lower wall, whose inward normal is `+e_a`;
//!   1: the upper one, `-e_a`). The z walls are the platens ([`AXIAL`]).
//! - A grain touches a wall when its centre is nearer the plane than its radius. The contact is
//!   YADE's `Ig2_Box_Sphere_ScGeom`: the wall acts as a virtual sphere of the grain's own radius
//!   mirrored behind the plane (both radii `R`, so HM's contact radius is `sqrt(R/2 un)`), the
//!   normal is the wall's, and a flat wall never turns it. The relative velocity at the contact
//!   is the grain's less the wall's, with the grain's spin about the contact point (YADE's
//!   outside-the-box branch, no anti-ratcheting factor).
//! - The wall material is the grains' (same E and nu) with its own friction: 0 on the four
//!   lateral walls, `platen_friction_deg` on the platens. No rolling or twisting resistance
//!   by default (a rigid flat surface has no grain to roll against); `wall_rolling_strength`
//!   gives the platens one, eta_w with the grains' beta_m, as the grains' law defines it (the
//!   shape of angular grains resisting rolling on a flat platen).
//! - Walls move along their normal only, symmetrically about the specimen's centre: a box
//!   strain rate `L_a` moves the lower wall at `-L_a l_a / 2` and the upper at `+L_a l_a / 2`.
//!   The servo that drives the periodic cell drives this rate, from the wall stress.
//! - What is measured is what a laboratory measures: stress = mean normal force of the two
//!   walls of an axis over their current area, strain = `ln(l_a / l_a0)` of the wall spacing,
//!   volume = the box between the walls.
//!
//! The periodic cell stays, rigid and large enough that no grain meets another's image: it
//! only serves the broad phase, which is unchanged.

use super::contacts::ContactHistory;
use super::grains::Grains;
use super::laws::{ContactLaw, HertzMindlin, Law, LinearMoment, PairGeometry, PairMotion};
use super::math::Vec3;
use super::params::{LawKind, MicroParams, MomentMode};

/// Number of walls.
pub const WALL_COUNT: usize = 6;

/// The axis of the platens (the axial direction of the triaxial test).
pub const AXIAL: usize = 2;

/// A grain touching a wall, with the contact's history.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallContact {
    /// The grain.
    pub grain: u32,
    /// The wall (`2 axis + side`).
    pub wall: u8,
    /// Tangential force and moments carried between steps.
    pub hist: ContactHistory,
}

/// What one wall pass measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WallPass {
    /// Normal force each wall receives from the grains [N], compression positive.
    pub normal_force: [f64; WALL_COUNT],
    /// Grain-wall contacts.
    pub contacts: usize,
    /// Sum of |F| over the grain-wall contacts [N].
    pub sum_contact_force: f64,
    /// Largest overlap / grain radius over the grain-wall contacts.
    pub max_overlap_ratio: f64,
    /// Energy dissipated by sliding on the walls in this pass [J].
    pub slip_dissipated: f64,
    /// Energy dissipated at the platens' rolling and twisting limits in this pass [J].
    pub moment_dissipated: f64,
}

/// The two wall materials, in the grains' law.
#[derive(Clone, Copy, Debug)]
enum WallLaws {
    Cl {
        lateral: LinearMoment,
        platen: LinearMoment,
    },
    Hm {
        lateral: HertzMindlin,
        platen: HertzMindlin,
    },
}

/// The six walls: positions, motion, material and contacts.
#[derive(Clone, Debug)]
pub struct Walls {
    /// Planes of the lower walls per axis [m].
    lo: Vec3,
    /// Planes of the upper walls per axis [m].
    hi: Vec3,
    /// Wall spacing over its value at the strain reference, per axis.
    stretch: Vec3,
    /// Box strain rate per axis [1/s].
    vel_grad: Vec3,
    laws: WallLaws,
    pub(crate) contacts: Vec<WallContact>,
    scratch: Vec<WallContact>,
    pub(crate) last: WallPass,
}

/// The material of a wall: the grains' elasticity, friction `friction_deg`, no cohesion, and
/// rolling resistance of strength `rolling_strength` with the grains' rolling stiffness (none
/// when the strength is 0: then no moment at all, the same bytes as a wall without it).
fn wall_material(grains: &MicroParams, friction_deg: f64, rolling_strength: f64) -> MicroParams {
    MicroParams {
        friction_deg,
        platen_friction_deg: 0.0,
        wall_rolling_strength: 0.0,
        rolling_stiffness: if rolling_strength > 0.0 {
            grains.rolling_stiffness
        } else {
            0.0
        },
        rolling_strength,
        cohesion_pa: 0.0,
        ..*grains
    }
}

impl Walls {
    /// Walls with planes `lo` and `hi`, at rest, as the strain reference, of the grains'
    /// material with the platens' friction angle (`platen_friction_deg` of `grains`).
    pub fn new(
        lo: Vec3,
        hi: Vec3,
        kind: LawKind,
        grains: &MicroParams,
        moment_mode: MomentMode,
    ) -> Result<Walls, String> {
        if !(lo.is_finite() && hi.is_finite() && (0..3).all(|a| hi[a] > lo[a])) {
            return Err(format!(
                "the walls' planes must enclose a box (lower {lo:?}, upper {hi:?})"
            ));
        }
        // The platens' friction angle and rolling strength are checked with the platen's
        // material (`Law::from_params`).
        let lateral = wall_material(grains, 0.0, 0.0);
        let platen = wall_material(
            grains,
            grains.platen_friction_deg,
            grains.wall_rolling_strength,
        );
        let laws = match (
            Law::from_params(kind, &lateral, moment_mode)?,
            Law::from_params(kind, &platen, moment_mode)?,
        ) {
            (Law::Cl(lateral), Law::Cl(platen)) => WallLaws::Cl { lateral, platen },
            (Law::Hm(lateral), Law::Hm(platen)) => WallLaws::Hm { lateral, platen },
            _ => return Err("the two wall materials must share one law".into()),
        };
        Ok(Walls {
            lo,
            hi,
            stretch: Vec3::splat(1.0),
            vel_grad: Vec3::ZERO,
            laws,
            contacts: Vec::new(),
            scratch: Vec::new(),
            last: WallPass::default(),
        })
    }

    /// Planes of the lower walls [m].
    pub fn lower(&self) -> Vec3 {
        self.lo
    }

    /// Planes of the upper walls [m].
    pub fn upper(&self) -> Vec3 {
        self.hi
    }

    /// Wall spacing per axis [m].
    pub fn size(&self) -> Vec3 {
        self.hi - self.lo
    }

    /// Volume between the walls [m3].
    pub fn volume(&self) -> f64 {
        let s = self.size();
        s.x * s.y * s.z
    }

    /// Wall spacing over its reference value, per axis.
    pub fn stretch(&self) -> Vec3 {
        self.stretch
    }

    /// Logarithmic strain of the wall spacing since the reference, extension positive.
    pub fn log_strain(&self) -> Vec3 {
        Vec3::new(
            self.stretch.x.ln(),
            self.stretch.y.ln(),
            self.stretch.z.ln(),
        )
    }

    /// The current spacing becomes the strain reference.
    pub fn reset_reference(&mut self) {
        self.stretch = Vec3::splat(1.0);
    }

    /// Box strain rate per axis [1/s].
    pub fn vel_grad(&self) -> Vec3 {
        self.vel_grad
    }

    /// Sets the box strain rate per axis [1/s].
    pub fn set_vel_grad(&mut self, l: Vec3) {
        self.vel_grad = l;
    }

    /// The last pass.
    pub fn last_pass(&self) -> &WallPass {
        &self.last
    }

    /// Diagonal stress on the walls [Pa], tension positive: minus the mean normal force of
    /// the two walls of each axis over their current area.
    pub fn stress(&self) -> Vec3 {
        let s = self.size();
        let area = Vec3::new(s.y * s.z, s.x * s.z, s.x * s.y);
        let f = &self.last.normal_force;
        Vec3::new(
            -0.5 * (f[0] + f[1]) / area.x,
            -0.5 * (f[2] + f[3]) / area.y,
            -0.5 * (f[4] + f[5]) / area.z,
        )
    }

    /// The walls' counterpart of the Love-Weber `sum F (x) d` of the pairs: minus the stress
    /// times the volume [N m] (what the boundary work is formed with).
    pub fn stress_volume(&self) -> Vec3 {
        self.stress() * (-self.volume())
    }

    /// Moves the walls by one step of the box strain rate (`l <- (1 + dt L) l`, symmetric).
    pub fn advance(&mut self, dt: f64) {
        let f = Vec3::splat(1.0) + self.vel_grad * dt;
        let half = (self.size().mul_elem(f) - self.size()) * 0.5;
        self.lo -= half;
        self.hi += half;
        self.stretch = self.stretch.mul_elem(f);
    }

    /// Velocity of wall `w` along its axis [m/s].
    fn speed(&self, w: usize) -> f64 {
        let a = w / 2;
        let v = 0.5 * self.vel_grad[a] * (self.hi[a] - self.lo[a]);
        if w % 2 == 0 {
            -v
        } else {
            v
        }
    }

    /// The overlap of grain `k` with wall `w` (`radius - distance to the plane`; negative when
    /// apart) and the distance itself.
    fn gap(&self, w: usize, x: Vec3, r: f64) -> (f64, f64) {
        let a = w / 2;
        let h = if w % 2 == 0 {
            x[a] - self.lo[a]
        } else {
            self.hi[a] - x[a]
        };
        (r - h, h)
    }

    /// Elastic energy stored in the grain-wall contacts at the current positions [J].
    pub fn elastic_energy(&self, grains: &Grains) -> f64 {
        let mut e = 0.0;
        for c in &self.contacts {
            let k = c.grain as usize;
            let w = c.wall as usize;
            let r = grains.radius[k];
            let (un, _) = self.gap(w, grains.pos[k], r);
            if un <= 0.0 {
                continue;
            }
            e += match &self.laws {
                WallLaws::Cl { lateral, platen } => {
                    let l = if w / 2 == AXIAL { platen } else { lateral };
                    l.elastic_energy(&geometry(l, w, r, un), &c.hist)
                }
                WallLaws::Hm { lateral, platen } => {
                    let l = if w / 2 == AXIAL { platen } else { lateral };
                    l.elastic_energy(&geometry(l, w, r, un), &c.hist)
                }
            };
        }
        e
    }

    /// The grain-wall forces at the current positions, added to the grains' forces and
    /// torques (and to their time-step stiffness sums when given), with the last step's wall
    /// and grain velocities. Contacts come in (grain, wall) order, so the sums are the same
    /// bytes every run. Fails when a grain's centre has left the box.
    pub fn force_pass(
        &mut self,
        grains: &mut Grains,
        dt: f64,
        stiff: Option<(&mut [Vec3], &mut [Vec3])>,
    ) -> Result<WallPass, String> {
        // A copy (a few constants), so the pass can borrow the walls mutably.
        let laws = self.laws;
        match &laws {
            WallLaws::Cl { lateral, platen } => self.pass(lateral, platen, grains, dt, stiff),
            WallLaws::Hm { lateral, platen } => self.pass(lateral, platen, grains, dt, stiff),
        }
    }

    fn pass<L: ContactLaw>(
        &mut self,
        lateral: &L,
        platen: &L,
        grains: &mut Grains,
        dt: f64,
        mut stiff: Option<(&mut [Vec3], &mut [Vec3])>,
    ) -> Result<WallPass, String> {
        let mut out = WallPass::default();
        let mut next = std::mem::take(&mut self.scratch);
        next.clear();
        let old = std::mem::take(&mut self.contacts);
        let mut cursor = 0usize;
        let speeds: [f64; WALL_COUNT] = std::array::from_fn(|w| self.speed(w));
        for k in 0..grains.len() {
            let x = grains.pos[k];
            let r = grains.radius[k];
            for w in 0..WALL_COUNT {
                let (un, h) = self.gap(w, x, r);
                if !(h > 0.0) {
                    self.contacts = old;
                    self.scratch = next;
                    return Err(format!(
                        "grain {k} left the box through wall {w} (its centre is {:.3e} m beyond it)",
                        -h
                    ));
                }
                let key = (k as u32, w as u8);
                while cursor < old.len() && (old[cursor].grain, old[cursor].wall) < key {
                    cursor += 1;
                }
                if !(un > 0.0) {
                    continue;
                }
                let mut hist = match old.get(cursor) {
                    Some(c) if (c.grain, c.wall) == key => c.hist,
                    _ => ContactHistory::default(),
                };
                let law = if w / 2 == AXIAL { platen } else { lateral };
                let g = geometry(law, w, r, un);
                let n = g.normal;
                let b = r - 0.5 * un;
                let wv = grains.angvel[k];
                let mut rel = grains.vel[k];
                rel[w / 2] -= speeds[w];
                let rel = rel - wv.cross(n) * b;
                let motion = PairMotion {
                    shear_increment: (rel - n * rel.dot(n)) * dt,
                    rotation_increment: wv * dt,
                    normal_turn: Vec3::ZERO,
                    twist_turn: 0.5 * dt * n.dot(wv),
                };
                let resp = law.interact(&g, &motion, &mut hist);
                let f = resp.force;
                grains.force[k] += f;
                grains.torque[k] += resp.moment - n.cross(f) * b;
                out.normal_force[w] += f.dot(n);
                out.contacts += 1;
                out.sum_contact_force += f.norm();
                out.max_overlap_ratio = out.max_overlap_ratio.max(un / r);
                out.slip_dissipated += resp.slip_dissipated;
                out.moment_dissipated += resp.moment_dissipated;
                if let Some((trans, rot)) = stiff.as_mut() {
                    if resp.normal_force > 0.0 {
                        let nn = n.mul_elem(n);
                        trans[k] += nn * (resp.kn - resp.ks) + Vec3::splat(resp.ks);
                        let mm = nn * (resp.ktw - resp.kr) + Vec3::splat(resp.kr);
                        rot[k] += (Vec3::splat(1.0) - nn) * (resp.ks * r * r) + mm;
                    }
                }
                next.push(WallContact {
                    grain: k as u32,
                    wall: w as u8,
                    hist,
                });
            }
        }
        self.scratch = old;
        self.contacts = next;
        self.last = out;
        Ok(out)
    }

    /// Heap bytes held (contacts and scratch).
    pub fn heap_bytes(&self) -> usize {
        (self.contacts.capacity() + self.scratch.capacity()) * std::mem::size_of::<WallContact>()
    }

    /// Attaches stored contacts (in strictly increasing (grain, wall) order).
    pub(crate) fn set_contacts(&mut self, contacts: Vec<WallContact>) -> Result<(), String> {
        for (i, c) in contacts.iter().enumerate() {
            if c.wall as usize >= WALL_COUNT {
                return Err(format!("wall contact {i} names wall {}", c.wall));
            }
            if i > 0 && (contacts[i - 1].grain, contacts[i - 1].wall) >= (c.grain, c.wall) {
                return Err(format!(
                    "wall contacts are not in strictly increasing (grain, wall) order at {i}"
                ));
            }
        }
        self.contacts = contacts;
        Ok(())
    }

    /// Restores the motion state: stretch since the reference and box strain rate.
    pub(crate) fn set_motion(&mut self, stretch: Vec3, vel_grad: Vec3) {
        self.stretch = stretch;
        self.vel_grad = vel_grad;
    }
}

/// The virtual-sphere geometry of a grain of radius `r` overlapping wall `w` by `un`.
fn geometry<L: ContactLaw>(law: &L, w: usize, r: f64, un: f64) -> PairGeometry {
    let mut normal = Vec3::ZERO;
    normal[w / 2] = if w % 2 == 0 { 1.0 } else { -1.0 };
    PairGeometry {
        normal,
        overlap: un,
        r1: r,
        r2: r,
        law_scalar: law.pair_scalar(r, r, un),
    }
}
