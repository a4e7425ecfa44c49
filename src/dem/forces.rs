//! The force pass: contact geometry, relative motion, law, and accumulation on the grains.
//!
//! Geometry and kinematics follow YADE `Ig2_Sphere_Sphere_ScGeom::go` and `ScGeom::precompute`
//! (pkg/dem/Ig2_Sphere_Sphere_ScGeom.cpp, pkg/dem/ScGeom.cpp):
//! - branch `d = x2 + H k - x1`, normal `n = d/|d|`, overlap `un = r1 + r2 - |d|`;
//! - relative velocity at the contact, ratcheting-free (`avoidGranularRatcheting`, YADE's
//!   default): `alpha (v2 - v1 + L d) + w2 x (-r2 n) - w1 x (r1 n)` with
//!   `alpha = (r1 + r2)/(r1 + r2 - un)`; `v2 - v1 + L d` is YADE's `v2 + shiftVel - v1` written
//!   with fluctuation velocities;
//! - shear increment: tangential part of that velocity times dt;
//! - the contact frame turns by `n_old x n_new`, obtained here from the centre motion of the
//!   step, `n x (dt (v2 - v1 + L d)) / |d|` (the same first-order quantity YADE gets from the
//!   stored previous normal), and spins by `dt/2 n.(w1 + w2)`.
//!
//! Forces and torques are applied as YADE's periodic branch of
//! `Law2_ScGeom_MindlinPhys_Mindlin::go` (and `applyForceAtContactPoint` for CL, which is the
//! same for spheres): force `-F` on 1, `+F` on 2, torque `(r_k - un/2) n x (-F)` on both, and the
//! contact moment `-M` on 1, `+M` on 2.

use super::cell::PeriodicCell;
use super::contacts::{ContactHistory, Pair};
use super::grains::Grains;
use super::lanes::{Real, F4, LANES};
use super::laws::{ContactLaw, PairGeometry, PairMotion};
use super::machine_code::MachineCode;
use super::math::Vec3;

/// What one force pass measured on the way (plain sums in pair order).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ForcePass {
    /// Touching pairs.
    pub contacts: usize,
    /// Sum over contacts of |F| [N] (denominator of YADE's unbalanced force).
    pub sum_contact_force: f64,
    /// Diagonal of `sum_c F_c (x) d_c` [N m] (positive in compression); the Love-Weber stress
    /// is minus this over the volume (tension positive, as YADE's `Shop::getStress`).
    pub fd_diag: Vec3,
    /// Largest overlap / ((r1 + r2)/2) over contacts (the pair's mean radius: a large grain
    /// pressing on a small one is not judged by the small radius alone).
    pub max_overlap_ratio: f64,
    /// Energy dissipated by Coulomb sliding in this pass [J].
    pub slip_dissipated: f64,
    /// Energy dissipated at the rolling/twisting limits in this pass [J].
    pub moment_dissipated: f64,
    /// Cell volume at the pass [m3].
    pub volume: f64,
}

/// Per-grain diagonal stiffness sums for the time step (YADE GlobalStiffnessTimeStepper).
#[derive(Clone, Debug, Default)]
pub struct StiffnessSums {
    /// Translational stiffness diagonal per grain [N/m].
    pub trans: Vec<Vec3>,
    /// Rotational stiffness diagonal per grain [N m/rad].
    pub rot: Vec<Vec3>,
}

impl StiffnessSums {
    /// Zeroed sums for `n` grains.
    pub fn reset(&mut self, n: usize) {
        self.trans.clear();
        self.trans.resize(n, Vec3::ZERO);
        self.rot.clear();
        self.rot.resize(n, Vec3::ZERO);
    }
}

/// A touching pair found by the geometry pass: its index in the pair list and the squared
/// distance. Kept small: on large packings the force pass is limited by memory traffic.
#[derive(Clone, Copy, Debug, Default)]
pub struct Touch {
    pair: u32,
    dist2: f64,
}

/// What the force pass reads and writes: the grains (forces and torques must be zero on
/// entry), the cell, the candidate pairs with their contact history, the time step, YADE's
/// anti-ratcheting switch, the stiffness sums and the scratch list of touching pairs.
pub struct ForceInputs<'a> {
    pub grains: &'a mut Grains,
    pub cell: &'a PeriodicCell,
    pub pairs: &'a mut [Pair],
    pub dt: f64,
    pub prevent_ratcheting: bool,
    pub stiff: &'a mut StiffnessSums,
    pub touches: &'a mut Vec<Touch>,
}

/// Computes all contact forces at the current positions. `STIFF` also accumulates the
/// time-step stiffness sums (YADE `GlobalStiffnessTimeStepper::computeStiffnesses`, which skips
/// contacts with zero force).
///
/// Two passes: the first finds the touching pairs, the second runs the kinematics and the law on
/// four contacts at a time in lanes ([`crate::dem::lanes`]; distances, square roots and
/// divisions included), then adds the results to the grains contact by contact in pair order.
/// `touches` is scratch space reused between calls.
///
/// `code` picks the machine code ([`MachineCode`]); the results are the same bytes.
pub fn contact_forces<L: ContactLaw, const STIFF: bool>(
    code: MachineCode,
    law: &L,
    io: ForceInputs,
) -> ForcePass {
    match code {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `MachineCode::Avx2` is only chosen where the processor reports AVX2
        // (`MachineCode::detect`).
        MachineCode::Avx2 => unsafe { contact_forces_avx2::<L, STIFF>(law, io) },
        _ => contact_forces_body::<L, STIFF>(law, io),
    }
}

/// [`contact_forces_body`] compiled with AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn contact_forces_avx2<L: ContactLaw, const STIFF: bool>(
    law: &L,
    io: ForceInputs,
) -> ForcePass {
    contact_forces_body::<L, STIFF>(law, io)
}

/// The force pass itself, inlined into each machine code's copy.
#[inline(always)]
fn contact_forces_body<L: ContactLaw, const STIFF: bool>(law: &L, io: ForceInputs) -> ForcePass {
    let ForceInputs {
        grains,
        cell,
        pairs,
        dt,
        prevent_ratcheting,
        stiff,
        touches,
    } = io;
    let lg = cell.vel_grad();
    let Grains {
        pos,
        vel,
        angvel,
        radius,
        force,
        torque,
        ..
    } = grains;
    find_touches(pairs, pos, radius, cell, touches);
    // Pass 2: kinematics and law, four contacts at a time in lanes; then the accumulation on
    // the grains, contact by contact in pair order (so the sums keep their order and bytes).
    let frame = Frame {
        lg,
        dt,
        prevent_ratcheting,
    };
    let mut acc = Accumulator {
        force,
        torque,
        stiff,
        sum_f: 0.0,
        fd_diag: Vec3::ZERO,
        max_overlap_ratio: 0.0,
        slip_dissipated: 0.0,
        moment_dissipated: 0.0,
        first: None,
    };
    let mut quads = touches.chunks_exact(LANES);
    for quad in &mut quads {
        let mut input = PairInput::<F4>::default();
        let mut hist = ContactHistory::<F4>::default();
        for (l, t) in quad.iter().enumerate() {
            let p = &pairs[t.pair as usize];
            input.set_lane(l, &gather(t, p, pos, vel, angvel, radius, cell));
            hist.set_lane(l, &p.hist);
        }
        let result = respond::<L, F4, STIFF>(law, &frame, &input, &mut hist);
        for (l, t) in quad.iter().enumerate() {
            let p = &mut pairs[t.pair as usize];
            p.hist = hist.lane(l);
            acc.add::<STIFF>(p.i as usize, p.j as usize, &result.lane(l));
        }
    }
    for t in quads.remainder() {
        let p = &mut pairs[t.pair as usize];
        let input = gather(t, p, pos, vel, angvel, radius, cell);
        let result = respond::<L, f64, STIFF>(law, &frame, &input, &mut p.hist);
        acc.add::<STIFF>(p.i as usize, p.j as usize, &result);
    }
    acc.write_back::<STIFF>();
    ForcePass {
        contacts: touches.len(),
        sum_contact_force: acc.sum_f,
        fd_diag: acc.fd_diag,
        max_overlap_ratio: acc.max_overlap_ratio,
        slip_dissipated: acc.slip_dissipated,
        moment_dissipated: acc.moment_dissipated,
        volume: cell.volume(),
    }
}

/// The step's quantities every contact shares.
struct Frame {
    /// Velocity gradient of the cell (its diagonal) [1/s].
    lg: Vec3,
    /// Time step [s].
    dt: f64,
    /// YADE's `avoidGranularRatcheting`.
    prevent_ratcheting: bool,
}

/// One touching pair's data gathered from the grains: branch vector, its squared length,
/// radii, relative centre velocity (without the mean field) and spins.
#[derive(Clone, Copy, Debug, Default)]
struct PairInput<R = f64> {
    d: Vec3<R>,
    dist2: R,
    r1: R,
    r2: R,
    dv: Vec3<R>,
    w1: Vec3<R>,
    w2: Vec3<R>,
}

/// What the accumulation adds to the grains and the pass for one pair.
#[derive(Clone, Copy, Debug, Default)]
struct PairResult<R = f64> {
    /// Force on grain 2 (grain 1 gets the opposite).
    force: Vec3<R>,
    /// Torque subtracted from grain 1 and added to grain 2.
    torque1: Vec3<R>,
    torque2: Vec3<R>,
    force_norm: R,
    /// `F (x) d` diagonal.
    fd: Vec3<R>,
    overlap: R,
    mean_radius: R,
    normal_force: R,
    slip_dissipated: R,
    moment_dissipated: R,
    /// Time-step stiffness terms (only with `STIFF`): translational, rotational of 1 and 2.
    stiff_trans: Vec3<R>,
    stiff_rot1: Vec3<R>,
    stiff_rot2: Vec3<R>,
}

/// Pass 1, the geometry: lists the touching pairs with their squared distances, and clears the
/// history of pairs that stopped touching (YADE's erasure of the interaction).
#[inline(always)]
pub(super) fn find_touches(
    pairs: &mut [Pair],
    pos: &[Vec3],
    radius: &[f64],
    cell: &PeriodicCell,
    touches: &mut Vec<Touch>,
) {
    touches.clear();
    for (k, p) in pairs.iter_mut().enumerate() {
        let (i, j) = (p.i as usize, p.j as usize);
        let rsum = radius[i] + radius[j];
        let dist2 = branch(p, pos, cell).norm2();
        // A bonded pair stays in contact when the spheres separate (its law breaks it).
        if dist2 < rsum * rsum || p.hist.bond.holds() {
            p.touching = true;
            touches.push(Touch {
                pair: k as u32,
                dist2,
            });
        } else if p.touching {
            p.touching = false;
            p.hist = ContactHistory::default();
        }
    }
}

/// The branch vector `x_j + H image - x_i` of a pair (no shift added for the home image).
#[inline(always)]
fn branch(p: &Pair, pos: &[Vec3], cell: &PeriodicCell) -> Vec3 {
    let mut d = pos[p.j as usize] - pos[p.i as usize];
    if p.image != [0, 0, 0] {
        d += cell.image_shift(p.image);
    }
    d
}

/// The pair's data, read from the grains (the periodic image shifts the branch vector).
#[inline(always)]
fn gather(
    t: &Touch,
    p: &Pair,
    pos: &[Vec3],
    vel: &[Vec3],
    angvel: &[Vec3],
    radius: &[f64],
    cell: &PeriodicCell,
) -> PairInput {
    let (i, j) = (p.i as usize, p.j as usize);
    PairInput {
        // Recomputed: cheaper than storing it in pass 1.
        d: branch(p, pos, cell),
        dist2: t.dist2,
        r1: radius[i],
        r2: radius[j],
        dv: vel[j] - vel[i],
        w1: angvel[i],
        w2: angvel[j],
    }
}

/// Kinematics, law and the terms to accumulate, for one pair or for lanes of pairs.
#[inline(always)]
fn respond<L: ContactLaw, R: Real, const STIFF: bool>(
    law: &L,
    frame: &Frame,
    c: &PairInput<R>,
    hist: &mut ContactHistory<R>,
) -> PairResult<R> {
    let half = R::splat(0.5);
    let dt = R::splat(frame.dt);
    let (r1, r2) = (c.r1, c.r2);
    let rsum = r1 + r2;
    let dist = c.dist2.sqrt();
    let inv = R::splat(1.0) / dist;
    let n = c.d * inv;
    let un = rsum - dist;
    let law_scalar = hist.bond.pair_scalar(un, law.pair_scalar(r1, r2, un));
    let (w1, w2) = (c.w1, c.w2);
    // Relative centre velocity including the mean field across the branch.
    let lg = Vec3::new(
        R::splat(frame.lg.x),
        R::splat(frame.lg.y),
        R::splat(frame.lg.z),
    );
    let vc = c.dv + lg.mul_elem(c.d);
    let (alpha, b1, b2) = if frame.prevent_ratcheting {
        (rsum * inv, r1, r2)
    } else {
        (R::splat(1.0), r1 - half * un, r2 - half * un)
    };
    let rel = vc * alpha - (w2 * b2 + w1 * b1).cross(n);
    let rel_t = rel - n * rel.dot(n);
    let motion = PairMotion {
        shear_increment: rel_t * dt,
        rotation_increment: (w2 - w1) * dt,
        normal_turn: n.cross(vc) * (dt * inv),
        twist_turn: R::splat(0.5 * frame.dt) * n.dot(w1 + w2),
    };
    let geom = PairGeometry {
        normal: n,
        overlap: un,
        r1,
        r2,
        law_scalar,
    };
    let resp = law.interact(&geom, &motion, hist);
    let f = resp.force;
    // Torque of the tangential force about each centre (arm r - un/2 along the normal).
    let nxf = n.cross(f);
    let mut result = PairResult {
        force: f,
        torque1: nxf * (r1 - half * un) + resp.moment,
        torque2: resp.moment - nxf * (r2 - half * un),
        force_norm: f.norm(),
        fd: f.mul_elem(c.d),
        overlap: un,
        mean_radius: half * rsum,
        normal_force: resp.normal_force,
        slip_dissipated: resp.slip_dissipated,
        moment_dissipated: resp.moment_dissipated,
        ..PairResult::default()
    };
    if STIFF {
        let nn = n.mul_elem(n);
        let rr = (Vec3::splat(R::splat(1.0)) - nn) * resp.ks;
        let mm = nn * (resp.ktw - resp.kr) + Vec3::splat(resp.kr);
        result.stiff_trans = nn * (resp.kn - resp.ks) + Vec3::splat(resp.ks);
        result.stiff_rot1 = rr * (r1 * r1) + mm;
        result.stiff_rot2 = rr * (r2 * r2) + mm;
    }
    result
}

/// Adds each pair's result to the grains and the pass, in pair order.
///
/// The pairs come sorted by (i, j) with i < j, so the contacts of one first grain are
/// consecutive: its sums (`first`) stay in registers while it lasts instead of going through
/// memory once per contact. Each grain still receives its terms in pair order, so the sums are
/// the same bytes; a pair whose second grain is the held one (not produced by the neighbour
/// list, handled all the same) writes the held sums back first.
struct Accumulator<'a> {
    force: &'a mut [Vec3],
    torque: &'a mut [Vec3],
    stiff: &'a mut StiffnessSums,
    /// The pass's sums, held here (not behind a reference) so they stay in registers.
    sum_f: f64,
    fd_diag: Vec3,
    max_overlap_ratio: f64,
    slip_dissipated: f64,
    moment_dissipated: f64,
    first: Option<FirstGrain>,
}

/// The sums of the first grain of the current run of pairs.
#[derive(Clone, Copy)]
struct FirstGrain {
    index: usize,
    force: Vec3,
    torque: Vec3,
    trans: Vec3,
    rot: Vec3,
}

impl Accumulator<'_> {
    #[inline(always)]
    fn add<const STIFF: bool>(&mut self, i: usize, j: usize, r: &PairResult) {
        if self.first.is_some_and(|g| g.index != i || g.index == j) {
            self.write_back::<STIFF>();
        }
        let g = self.first.get_or_insert_with(|| FirstGrain {
            index: i,
            force: self.force[i],
            torque: self.torque[i],
            trans: if STIFF {
                self.stiff.trans[i]
            } else {
                Vec3::ZERO
            },
            rot: if STIFF { self.stiff.rot[i] } else { Vec3::ZERO },
        });
        g.force -= r.force;
        self.force[j] += r.force;
        g.torque -= r.torque1;
        self.torque[j] += r.torque2;
        self.sum_f += r.force_norm;
        self.fd_diag += r.fd;
        // Largest overlap ratio without a division per contact.
        if r.overlap > self.max_overlap_ratio * r.mean_radius {
            self.max_overlap_ratio = r.overlap / r.mean_radius;
        }
        self.slip_dissipated += r.slip_dissipated;
        self.moment_dissipated += r.moment_dissipated;
        if STIFF && r.normal_force > 0.0 {
            g.trans += r.stiff_trans;
            self.stiff.trans[j] += r.stiff_trans;
            g.rot += r.stiff_rot1;
            self.stiff.rot[j] += r.stiff_rot2;
        }
    }

    /// Stores the held grain's sums.
    #[inline(always)]
    fn write_back<const STIFF: bool>(&mut self) {
        if let Some(g) = self.first.take() {
            self.force[g.index] = g.force;
            self.torque[g.index] = g.torque;
            if STIFF {
                self.stiff.trans[g.index] = g.trans;
                self.stiff.rot[g.index] = g.rot;
            }
        }
    }
}

impl PairInput<F4> {
    #[inline(always)]
    fn set_lane(&mut self, l: usize, c: &PairInput) {
        self.d.set_lane(l, c.d);
        self.dist2.0[l] = c.dist2;
        self.r1.0[l] = c.r1;
        self.r2.0[l] = c.r2;
        self.dv.set_lane(l, c.dv);
        self.w1.set_lane(l, c.w1);
        self.w2.set_lane(l, c.w2);
    }
}

impl PairResult<F4> {
    #[inline(always)]
    fn lane(&self, l: usize) -> PairResult {
        PairResult {
            force: self.force.lane(l),
            torque1: self.torque1.lane(l),
            torque2: self.torque2.lane(l),
            force_norm: self.force_norm.0[l],
            fd: self.fd.lane(l),
            overlap: self.overlap.0[l],
            mean_radius: self.mean_radius.0[l],
            normal_force: self.normal_force.0[l],
            slip_dissipated: self.slip_dissipated.0[l],
            moment_dissipated: self.moment_dissipated.0[l],
            stiff_trans: self.stiff_trans.lane(l),
            stiff_rot1: self.stiff_rot1.lane(l),
            stiff_rot2: self.stiff_rot2.lane(l),
        }
    }
}

#[cfg(test)]
mod tests;
