//! Many-grain tests: energy balance, momentum conservation, periodic images, determinism.

use super::support::{cloud, compacted_cl, compacted_hm, soft_cl};
use crate::dem::math::Vec3;
use crate::dem::measures;
use crate::dem::params::{LawKind, MicroParams, MomentMode, Settings};
use crate::dem::simulation::{CellControl, Simulation};
use crate::rng::Rng;

/// Runs 1e4 steps of a dense packing sheared by a fixed velocity gradient with energy tracking
/// on; returns (balance drift, boundary work, total dissipation, elastic energy at the end).
fn energy_run(mut sim: Simulation, rate: Vec3) -> (f64, f64, f64, f64) {
    sim.set_control(CellControl::Fixed);
    sim.cell_mut().set_vel_grad(rate);
    sim.set_track_energy(true);
    // One step to initialise the ledger from the current state.
    sim.step().unwrap();
    let b0 = sim.energy().balance();
    let w0 = sim.energy().boundary_work;
    let d0 = sim.energy().slip_dissipated
        + sim.energy().moment_dissipated
        + sim.energy().damping_dissipated;
    sim.run(10_000).unwrap();
    let e = *sim.energy();
    let d = e.slip_dissipated + e.moment_dissipated + e.damping_dissipated - d0;
    (e.balance() - b0, e.boundary_work - w0, d, e.elastic)
}

#[test]
fn energy_balance_of_a_dense_packing_closes_within_one_percent_over_1e4_steps() {
    for (name, sim) in [("CL", compacted_cl()), ("HM", compacted_hm())] {
        // Axial compression with lateral extension: frictional sliding, rolling and damping all
        // work; the cell does work on the packing.
        let dt = sim.dt();
        let eps_total = 0.01;
        let rate = eps_total / (10_000.0 * dt);
        let (drift, work, dissipated, elastic) =
            energy_run(sim, Vec3::new(0.5 * rate, 0.5 * rate, -rate));
        assert!(
            work > 0.0,
            "{name}: the cell does work on the packing ({work})"
        );
        assert!(
            dissipated > 0.05 * work,
            "{name}: the run dissipates ({dissipated} of {work})"
        );
        assert!(
            drift.abs() < 0.01 * work,
            "{name}: energy books off by {drift:.3e} J of {work:.3e} J work (elastic {elastic:.3e}, dissipated {dissipated:.3e})"
        );
    }
}

#[test]
fn linear_and_angular_momentum_are_conserved_without_damping_in_a_rigid_cell() {
    // A 4x4x4 cluster of grains thrown at its centre, in the middle of a big rigid cell.
    let mut rng = Rng::seed_from(21);
    let mut radii = vec![];
    let mut pos: Vec<Vec3> = vec![];
    for i in 0..4 {
        for j in 0..4 {
            for k in 0..4 {
                radii.push(1e-3 * rng.uniform_in(0.85, 1.0));
                pos.push(
                    Vec3::new(0.5, 0.5, 0.5)
                        + Vec3::new(i as f64 - 1.5, j as f64 - 1.5, k as f64 - 1.5) * 2.1e-3,
                );
            }
        }
    }
    let n = pos.len();
    let s = Settings {
        damping: 0.0,
        ..Settings::default()
    };
    let mut sim = Simulation::new(
        &radii,
        &pos,
        Vec3::splat(1.0),
        LawKind::Hm,
        &MicroParams::YADE_HM,
        MomentMode::Scaled,
        s,
    )
    .unwrap();
    for k in 0..n {
        let g = sim.grains_mut();
        g.vel[k] = (Vec3::splat(0.5) - g.pos[k]) * 30.0
            + Vec3::new(
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
            ) * 0.05;
        g.angvel[k] = Vec3::new(
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
        ) * 20.0;
    }
    let p0 = measures::linear_momentum(&sim);
    let l0 = measures::angular_momentum(&sim);
    let scale_p: f64 = sim
        .grains()
        .mass
        .iter()
        .zip(&sim.grains().vel)
        .map(|(m, v)| m * v.norm())
        .sum();
    let scale_l: f64 = (0..n)
        .map(|k| {
            let g = sim.grains();
            (g.pos[k].cross(g.vel[k] * g.mass[k])).norm() + (g.angvel[k] * g.inertia[k]).norm()
        })
        .sum();
    let mut contacts_seen = 0;
    for _ in 0..5000 {
        sim.step().unwrap();
        contacts_seen += sim.last_pass().contacts;
    }
    assert!(
        contacts_seen > 1000,
        "the grains must collide ({contacts_seen} contact-steps)"
    );
    let p1 = measures::linear_momentum(&sim);
    let l1 = measures::angular_momentum(&sim);
    assert!(
        (p1 - p0).norm() < 1e-12 * scale_p,
        "linear momentum drift {:?}",
        p1 - p0
    );
    assert!(
        (l1 - l0).norm() < 1e-10 * scale_l,
        "angular momentum drift {:?}",
        l1 - l0
    );
}

#[test]
fn a_contact_across_the_periodic_boundary_gives_the_same_force_as_in_the_middle() {
    // The same pair, once in the middle of the cell, once straddling the x and z boundaries,
    // approaching, sliding and spinning while the cell deforms.
    let r = [1e-3, 1.3e-3];
    let l = Vec3::new(0.02, 0.03, 0.025);
    let rel = Vec3::new(2.25e-3, 0.2e-3, 0.3e-3);
    let run = |x0: Vec3| -> Vec<Vec3> {
        let x = [x0, x0 + rel];
        let mut sim = Simulation::new(
            &r,
            &x,
            l,
            LawKind::Hm,
            &MicroParams::YADE_HM,
            MomentMode::Scaled,
            Settings::default(),
        )
        .unwrap();
        sim.cell_mut().set_vel_grad(Vec3::new(0.01, -0.02, 0.005));
        sim.set_fixed_dt(Some(2e-6)).unwrap();
        let g = sim.grains_mut();
        g.vel[0] = Vec3::new(0.01, 0.004, 0.0);
        g.vel[1] = Vec3::new(-0.01, -0.003, 0.002);
        g.angvel[1] = Vec3::new(1.0, -2.0, 3.0);
        let mut f = vec![];
        for _ in 0..300 {
            sim.step().unwrap();
            f.push(sim.grains().force[1]);
            f.push(sim.grains().torque[1]);
        }
        f
    };
    let middle = run(Vec3::new(0.009, 0.014, 0.012));
    let across = run(Vec3::new(0.0195, 0.014, 0.0249));
    let fmax = middle.iter().fold(0.0f64, |a, v| a.max(v.norm()));
    assert!(fmax > 0.0);
    for (k, (a, b)) in middle.iter().zip(&across).enumerate() {
        assert!((*a - *b).norm() < 1e-7 * fmax, "sample {k}: {a:?} vs {b:?}");
    }
}

#[test]
fn two_runs_give_identical_bits() {
    let run = || {
        let pack = cloud(120, 0.7, 5);
        let mut sim = Simulation::from_packing(
            &pack,
            LawKind::Cl,
            &soft_cl(),
            MomentMode::Scaled,
            Settings::default(),
        )
        .unwrap();
        sim.cell_mut().set_vel_grad(Vec3::new(-0.5, -0.5, -0.5));
        sim.run(1500).unwrap();
        sim.snapshot()
    };
    let a = run();
    let b = run();
    assert!(a.counter("contact_count").unwrap() > 100);
    assert_eq!(a, b);
}
