//! The force pass in lanes, with the first grain's sums held in registers, gives the bytes of
//! the plain pass: each contact's law on one contact and its sums added to memory in pair order.

use super::*;
use crate::dem::laws::{HertzMindlin, LinearMoment};
use crate::dem::params::{MicroParams, MomentMode};
use crate::rng::Rng;

/// A jittered cubic lattice of 6^3 grains packed closer than their diameters, moving and
/// spinning at random, with the periodic cell shearing: every nearest neighbour overlaps. Pairs
/// are all those within 1.2 diameters (the neighbour list's skin), sorted by (i, j); a third
/// carry a bond, the others some tangential force and moments.
fn dense_state(seed: u64) -> (Grains, PeriodicCell, Vec<Pair>) {
    let mut rng = Rng::seed_from(seed);
    let (side, spacing) = (6, 1.98e-3);
    let mut pos = Vec::new();
    let mut radii = Vec::new();
    for ix in 0..side {
        for iy in 0..side {
            for iz in 0..side {
                let jitter = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 2e-5;
                pos.push(Vec3::new(ix as f64, iy as f64, iz as f64) * spacing + jitter);
                radii.push(1e-3 * rng.uniform_in(0.98, 1.03));
            }
        }
    }
    let mut grains = Grains::new(&radii, &pos, 2650.0).unwrap();
    for k in 0..grains.len() {
        grains.vel[k] = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 1e-3;
        grains.angvel[k] = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5;
    }
    let l = side as f64 * spacing;
    let cell = PeriodicCell::from_parts(
        Vec3::splat(l),
        Vec3::splat(1.0),
        Vec3::new(-0.01, 0.005, 0.005),
    )
    .unwrap();
    let mut pairs = Vec::new();
    for i in 0..grains.len() {
        for j in i + 1..grains.len() {
            let (d, image) = cell.min_image(grains.pos[j] - grains.pos[i]);
            if d.norm() < 1.2 * (radii[i] + radii[j]) {
                let mut p = Pair::new(i as u32, j as u32, image);
                if rng.uniform() < 0.5 {
                    p.touching = true;
                    p.hist.shear_force = Vec3::new(rng.normal(), rng.normal(), rng.normal());
                    p.hist.bend_moment = Vec3::new(rng.normal(), rng.normal(), 0.0) * 1e-4;
                    p.hist.twist_moment = 1e-4 * rng.normal();
                }
                if rng.uniform() < 0.33 {
                    p.hist.bond.adhesion = 0.5 * rng.uniform();
                    p.hist.bond.law_scalar = 1e-5;
                }
                pairs.push(p);
            }
        }
    }
    (grains, cell, pairs)
}

/// The pass done plainly: pass 1 as the engine's, then per touching pair the law on one
/// contact and every sum added to memory at once, in pair order.
fn plain_pass<L: ContactLaw, const STIFF: bool>(
    law: &L,
    grains: &mut Grains,
    cell: &PeriodicCell,
    pairs: &mut [Pair],
    dt: f64,
    prevent_ratcheting: bool,
    stiff: &mut StiffnessSums,
) -> ForcePass {
    let mut touches = Vec::new();
    find_touches(pairs, &grains.pos, &grains.radius, cell, &mut touches);
    let frame = Frame {
        lg: cell.vel_grad(),
        dt,
        prevent_ratcheting,
    };
    let mut out = ForcePass {
        contacts: touches.len(),
        volume: cell.volume(),
        ..ForcePass::default()
    };
    let g = &mut *grains;
    for t in &touches {
        let p = &mut pairs[t.pair as usize];
        let (i, j) = (p.i as usize, p.j as usize);
        let input = gather(t, p, &g.pos, &g.vel, &g.angvel, &g.radius, cell);
        let r = respond::<L, f64, STIFF>(law, &frame, &input, &mut p.hist);
        g.force[i] -= r.force;
        g.force[j] += r.force;
        g.torque[i] -= r.torque1;
        g.torque[j] += r.torque2;
        out.sum_contact_force += r.force_norm;
        out.fd_diag += r.fd;
        if r.overlap > out.max_overlap_ratio * r.mean_radius {
            out.max_overlap_ratio = r.overlap / r.mean_radius;
        }
        out.slip_dissipated += r.slip_dissipated;
        out.moment_dissipated += r.moment_dissipated;
        if STIFF && r.normal_force > 0.0 {
            stiff.trans[i] += r.stiff_trans;
            stiff.trans[j] += r.stiff_trans;
            stiff.rot[i] += r.stiff_rot1;
            stiff.rot[j] += r.stiff_rot2;
        }
    }
    out
}

/// Everything a pass wrote, printed exactly (`{:?}` of an f64 round-trips, and tells -0.0).
fn written(g: &Grains, pairs: &[Pair], stiff: &StiffnessSums, pass: &ForcePass) -> String {
    format!(
        "{:?}{:?}{:?}{:?}{:?}{:?}",
        g.force, g.torque, pairs, stiff.trans, stiff.rot, pass
    )
}

fn same_bytes<L: ContactLaw, const STIFF: bool>(law: &L, seed: u64, prevent_ratcheting: bool) {
    let (grains, cell, pairs) = dense_state(seed);
    let n = grains.len();
    let dt = 2e-6;
    let (mut g_plain, mut p_plain) = (grains.clone(), pairs.clone());
    let mut s_plain = StiffnessSums::default();
    s_plain.reset(n);
    let plain = plain_pass::<L, STIFF>(
        law,
        &mut g_plain,
        &cell,
        &mut p_plain,
        dt,
        prevent_ratcheting,
        &mut s_plain,
    );
    for code in [MachineCode::Portable, MachineCode::detect()] {
        let (mut g, mut p) = (grains.clone(), pairs.clone());
        let mut stiff = StiffnessSums::default();
        stiff.reset(n);
        let mut touches = Vec::new();
        let pass = contact_forces::<L, STIFF>(
            code,
            law,
            ForceInputs {
                grains: &mut g,
                cell: &cell,
                pairs: &mut p,
                dt,
                prevent_ratcheting,
                stiff: &mut stiff,
                touches: &mut touches,
            },
        );
        assert!(
            pass.contacts > 200 && pass.contacts % LANES != 0,
            "{} contacts",
            pass.contacts
        );
        assert!(pass.slip_dissipated > 0.0 && pass.moment_dissipated > 0.0);
        assert_eq!(
            written(&g, &p, &stiff, &pass),
            written(&g_plain, &p_plain, &s_plain, &plain),
            "{code:?}, stiffness sums {STIFF}, ratcheting guard {prevent_ratcheting}"
        );
    }
}

#[test]
fn the_pass_in_lanes_gives_the_bytes_of_the_plain_pass_hm() {
    for (mode, seed) in [(MomentMode::Scaled, 1), (MomentMode::YadeCompatible, 2)] {
        let law = HertzMindlin::new(&MicroParams::YADE_HM, mode);
        same_bytes::<_, true>(&law, seed, true);
        same_bytes::<_, false>(&law, seed, false);
    }
}

#[test]
fn the_pass_in_lanes_gives_the_bytes_of_the_plain_pass_cl() {
    let law = LinearMoment::new(&MicroParams::YADE_CL);
    same_bytes::<_, true>(&law, 3, false);
    same_bytes::<_, false>(&law, 4, true);
}
