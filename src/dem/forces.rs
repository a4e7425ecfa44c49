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

/// A touching pair found by the geometry pass: its index in the pair list, the distance (its
/// square until the second loop), the inverse distance and the law's scalar. Kept small (32
/// bytes): on large packings the force pass is limited by memory traffic.
#[derive(Clone, Copy, Debug, Default)]
pub struct Touch {
    pair: u32,
    dist: f64,
    inv: f64,
    scalar: f64,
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
/// Two passes: the first finds the touching pairs and their distances (independent square roots
/// and divisions, so the processor overlaps them), the second runs the law on each contact in
/// pair order. `touches` is scratch space reused between calls.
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
    let size = cell.size();
    let lg = cell.vel_grad();
    let mut out = ForcePass {
        volume: cell.volume(),
        ..ForcePass::default()
    };
    let Grains {
        pos,
        vel,
        angvel,
        radius,
        force,
        torque,
        ..
    } = grains;
    // Pass 1: geometry.
    touches.clear();
    for (k, p) in pairs.iter_mut().enumerate() {
        let (i, j) = (p.i as usize, p.j as usize);
        let mut d = pos[j] - pos[i];
        if p.image != [0, 0, 0] {
            d += Vec3::new(
                p.image[0] as f64 * size.x,
                p.image[1] as f64 * size.y,
                p.image[2] as f64 * size.z,
            );
        }
        let rsum = radius[i] + radius[j];
        let dist2 = d.norm2();
        // A bonded pair stays in contact when the spheres separate (its law breaks it).
        if dist2 < rsum * rsum || p.hist.bond.holds() {
            p.touching = true;
            touches.push(Touch {
                pair: k as u32,
                dist: dist2,
                inv: 0.0,
                scalar: 0.0,
            });
        } else if p.touching {
            p.touching = false;
            p.hist = ContactHistory::default();
        }
    }
    for t in touches.iter_mut() {
        let dist = t.dist.sqrt();
        t.dist = dist;
        t.inv = 1.0 / dist;
        let p = &pairs[t.pair as usize];
        let (r1, r2) = (radius[p.i as usize], radius[p.j as usize]);
        let un = r1 + r2 - dist;
        t.scalar = p.hist.bond.pair_scalar(un, || law.pair_scalar(r1, r2, un));
    }
    // Pass 2: kinematics, law, accumulation (the branch vector is recomputed: cheaper than
    // storing it).
    let mut sum_f = 0.0;
    for t in touches.iter() {
        let p = &mut pairs[t.pair as usize];
        let (i, j) = (p.i as usize, p.j as usize);
        let (r1, r2) = (radius[i], radius[j]);
        let rsum = r1 + r2;
        let mut d = pos[j] - pos[i];
        if p.image != [0, 0, 0] {
            d += Vec3::new(
                p.image[0] as f64 * size.x,
                p.image[1] as f64 * size.y,
                p.image[2] as f64 * size.z,
            );
        }
        let (dist, inv) = (t.dist, t.inv);
        let n = d * inv;
        let un = rsum - dist;
        let (w1, w2) = (angvel[i], angvel[j]);
        // Relative centre velocity including the mean field across the branch.
        let vc = vel[j] - vel[i] + lg.mul_elem(d);
        let (alpha, b1, b2) = if prevent_ratcheting {
            (rsum * inv, r1, r2)
        } else {
            (1.0, r1 - 0.5 * un, r2 - 0.5 * un)
        };
        let rel = vc * alpha - (w2 * b2 + w1 * b1).cross(n);
        let rel_t = rel - n * rel.dot(n);
        let motion = PairMotion {
            shear_increment: rel_t * dt,
            rotation_increment: (w2 - w1) * dt,
            normal_turn: n.cross(vc) * (dt * inv),
            twist_turn: 0.5 * dt * n.dot(w1 + w2),
        };
        let geom = PairGeometry {
            normal: n,
            overlap: un,
            r1,
            r2,
            law_scalar: t.scalar,
        };
        let resp = law.interact(&geom, &motion, &mut p.hist);
        let f = resp.force;
        // Torque of the tangential force about each centre (arm r - un/2 along the normal).
        let nxf = n.cross(f);
        force[i] -= f;
        force[j] += f;
        torque[i] -= nxf * (r1 - 0.5 * un) + resp.moment;
        torque[j] += resp.moment - nxf * (r2 - 0.5 * un);
        sum_f += f.norm();
        out.fd_diag += f.mul_elem(d);
        // Largest overlap ratio without a division per contact.
        let rmean = 0.5 * rsum;
        if un > out.max_overlap_ratio * rmean {
            out.max_overlap_ratio = un / rmean;
        }
        out.slip_dissipated += resp.slip_dissipated;
        out.moment_dissipated += resp.moment_dissipated;
        if STIFF && resp.normal_force > 0.0 {
            let nn = n.mul_elem(n);
            let t = nn * (resp.kn - resp.ks) + Vec3::splat(resp.ks);
            let rr = (Vec3::splat(1.0) - nn) * resp.ks;
            let mm = nn * (resp.ktw - resp.kr) + Vec3::splat(resp.kr);
            stiff.trans[i] += t;
            stiff.trans[j] += t;
            stiff.rot[i] += rr * (r1 * r1) + mm;
            stiff.rot[j] += rr * (r2 * r2) + mm;
        }
    }
    out.sum_contact_force = sum_f;
    out.contacts = touches.len();
    out
}
