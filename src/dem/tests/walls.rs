//! The rigid-wall boundary: the grain-wall contact against its formulas, the platens' friction
//! and the smooth sides, the energy books, the servo on the walls, exact resume.

use std::sync::OnceLock;

use super::support::{cloud, long_budget};
use crate::dem::grains::Grains;
use crate::dem::math::Vec3;
use crate::dem::params::{LawKind, MicroParams, MomentMode, Settings};
use crate::dem::simulation::Simulation;
use crate::dem::snapshot::Snapshot;
use crate::dem::triaxial::{self, LoadingRates};
use crate::dem::walls::{Walls, AXIAL};

const R: f64 = 1e-3;

fn hm() -> MicroParams {
    MicroParams {
        young_pa: 1e9,
        poisson: 0.2,
        rolling_stiffness: 0.3,
        rolling_strength: 0.4,
        friction_deg: 30.0,
        cohesion_pa: 0.0,
        initial_void_ratio: None,
        platen_friction_deg: 0.0,
        wall_rolling_strength: 0.0,
    }
}

/// One grain at `x` in a 10 mm box whose platens have friction `phi_deg`.
fn one_grain(kind: LawKind, phi_deg: f64, x: Vec3) -> (Grains, Walls) {
    let grains = Grains::new(&[R], &[x], 2650.0).unwrap();
    let p = MicroParams {
        platen_friction_deg: phi_deg,
        ..hm()
    };
    let walls = Walls::new(
        Vec3::ZERO,
        Vec3::splat(10.0 * R),
        kind,
        &p,
        MomentMode::Scaled,
    )
    .unwrap();
    (grains, walls)
}

#[test]
fn a_grain_on_a_platen_feels_the_force_of_its_virtual_sphere() {
    let un: f64 = 2e-6;
    let p = hm();
    let e_star = p.young_pa / (2.0 * (1.0 - p.poisson * p.poisson));
    // YADE's Box-Sphere geometry: a virtual sphere of the grain's radius, so R* = R/2 (HM)
    // and kn = 2 E R R / (R + R) = E R (CL).
    let cases = [
        (
            LawKind::Hm,
            4.0 / 3.0 * e_star * (0.5 * R).sqrt() * un.powf(1.5),
        ),
        (LawKind::Cl, p.young_pa * R * un),
    ];
    for (kind, want) in cases {
        for (w, x) in [
            (2 * AXIAL, Vec3::new(5.0 * R, 5.0 * R, R - un)),
            (2 * AXIAL + 1, Vec3::new(5.0 * R, 5.0 * R, 9.0 * R + un)),
        ] {
            let (mut g, mut walls) = one_grain(kind, 20.0, x);
            let pass = walls.force_pass(&mut g, 1e-6, None).unwrap();
            let sign = if w % 2 == 0 { 1.0 } else { -1.0 };
            let f = g.force[0];
            assert!(
                ((f.z * sign - want) / want).abs() < 1e-12,
                "{kind:?} wall {w}: {f:?}, want {want}"
            );
            assert_eq!((f.x, f.y), (0.0, 0.0));
            assert_eq!(pass.normal_force[w], f.z * sign);
            assert_eq!(pass.contacts, 1);
            // The stress on the platens: the mean of the two walls' forces over their area.
            let s = walls.stress();
            assert!((s.z + 0.5 * want / (100.0 * R * R)).abs() < 1e-9 * want / (R * R));
            assert_eq!((s.x, s.y), (0.0, 0.0));
        }
    }
}

#[test]
fn sliding_on_a_platen_is_capped_by_its_friction_and_the_sides_are_smooth() {
    // A grain in the corner of the lower platen and the lower x wall, sliding along y.
    let un: f64 = 2e-6;
    let phi: f64 = 20.0;
    let (mut g, mut walls) = one_grain(LawKind::Hm, phi, Vec3::new(R - un, 5.0 * R, R - un));
    g.vel[0] = Vec3::new(0.0, 1e-3, 0.0);
    let mut f = Vec3::ZERO;
    for _ in 0..2000 {
        g.force[0] = Vec3::ZERO;
        g.torque[0] = Vec3::ZERO;
        walls.force_pass(&mut g, 1e-6, None).unwrap();
        f = g.force[0];
    }
    // 2000 steps of 1 nm: the Mindlin spring (about 0.55 um to the cap here) has reached it.
    let fn_platen = f.z;
    assert!(fn_platen > 0.0);
    assert!(
        ((-f.y - phi.to_radians().tan() * fn_platen) / f.y).abs() < 1e-12,
        "the platen's friction caps the tangential force: {f:?}"
    );
    // The x wall pushes along x only (frictionless), as much as the platen pushes along z.
    assert!(((f.x - fn_platen) / fn_platen).abs() < 1e-12, "{f:?}");
    assert_eq!(walls.last_pass().normal_force[0], f.x);
    // The friction's torque about the centre: arm (R - un/2) along -z, force along -y.
    let t = g.torque[0];
    assert!(
        (t.x - (R - 0.5 * un) * f.y).abs() < 1e-12 * f.y.abs(),
        "{t:?}"
    );
    assert!(walls.last_pass().slip_dissipated > 0.0);
}

/// The platens' rolling strength eta_w: a grain rolling on a platen meets a bending moment
/// capped at eta_w R Fn (the grains' law, beta_m's stiffness); without it no moment at all.
#[test]
fn rolling_on_a_platen_is_resisted_by_eta_w_and_free_without() {
    let un: f64 = 2e-6;
    let b = R - 0.5 * un;
    let moment_after_rolling = |eta_w: f64| -> (Vec3, f64, f64) {
        let grains = Grains::new(&[R], &[Vec3::new(5.0 * R, 5.0 * R, R - un)], 2650.0).unwrap();
        let p = MicroParams {
            platen_friction_deg: 20.0,
            wall_rolling_strength: eta_w,
            ..hm()
        };
        let mut walls = Walls::new(
            Vec3::ZERO,
            Vec3::splat(10.0 * R),
            LawKind::Hm,
            &p,
            MomentMode::Scaled,
        )
        .unwrap();
        let mut g = grains;
        g.angvel[0] = Vec3::new(1.0, 0.0, 0.0);
        for _ in 0..5000 {
            g.force[0] = Vec3::ZERO;
            g.torque[0] = Vec3::ZERO;
            walls.force_pass(&mut g, 1e-6, None).unwrap();
        }
        let (f, t) = (g.force[0], g.torque[0]);
        // The torque less that of the contact force about the centre is the contact moment.
        let n = Vec3::new(0.0, 0.0, 1.0);
        (t + n.cross(f) * b, f.z, walls.last_pass().moment_dissipated)
    };
    let (m, fn_, dissipated) = moment_after_rolling(0.5);
    let cap = 0.5 * R * fn_;
    // At the cap every rotation of the step (1 rad/s for 1 us) is plastic: cap x 1e-6 rad.
    assert!(
        ((dissipated - cap * 1e-6) / (cap * 1e-6)).abs() < 1e-6,
        "{dissipated} against {}",
        cap * 1e-6
    );
    assert!(
        ((m.norm() - cap) / cap).abs() < 1e-9,
        "{m:?} against the cap {cap}"
    );
    assert!(
        m.x < 0.0 && m.y.abs() < 1e-12 * cap,
        "opposes the rolling: {m:?}"
    );
    // Without it, nothing but the rounding of taking the force's torque back out.
    let (m, _, _) = moment_after_rolling(0.0);
    assert!(m.norm() < 1e-12 * cap, "{m:?}");
}

#[test]
fn a_grain_that_leaves_the_box_is_a_failure_not_a_panic() {
    let (mut g, mut walls) = one_grain(LawKind::Hm, 0.0, Vec3::new(5.0 * R, 5.0 * R, -R));
    let err = walls.force_pass(&mut g, 1e-6, None).unwrap_err();
    assert!(err.contains("left the box through wall 4"), "{err}");
}

/// A 300-grain specimen between walls (platens of 20 degrees), compacted to 100 kPa at 5
/// degrees of friction, then relaxed with its own.
fn walled_specimen(kind: LawKind) -> Simulation {
    let mut sim = Simulation::from_packing(
        &cloud(300, 0.7, 12),
        kind,
        &MicroParams {
            platen_friction_deg: 20.0,
            ..hm()
        },
        MomentMode::Scaled,
        Settings::default(),
    )
    .unwrap();
    sim.enclose_in_walls().unwrap();
    assert!(sim.enclose_in_walls().is_err(), "walls once");
    let rates = LoadingRates::default();
    sim.set_friction_deg(5.0).unwrap();
    triaxial::compact_isotropic(&mut sim, 1e5, &rates, &long_budget()).unwrap();
    sim.set_friction_deg(30.0).unwrap();
    triaxial::compact_isotropic(&mut sim, 1e5, &rates, &long_budget()).unwrap();
    sim
}

/// The HM specimen, built once.
fn walled() -> Simulation {
    static SIM: OnceLock<Simulation> = OnceLock::new();
    SIM.get_or_init(|| walled_specimen(LawKind::Hm)).clone()
}

#[test]
fn the_walls_hold_the_confining_stress_and_the_platens_move_by_the_increment() {
    let mut sim = walled();
    let rates = LoadingRates::default();
    let tol = long_budget();
    let w = sim.walls().unwrap();
    for a in 0..3 {
        let s = -w.stress()[a];
        assert!(((s - 1e5) / 1e5).abs() <= 1e-3, "axis {a}: {s} Pa");
    }
    let v0 = sim.specimen_volume();
    let mut prev: Option<triaxial::LoadingStepRecord> = None;
    for k in 1..=3 {
        let rec = triaxial::shear_increment(&mut sim, 0.002, 1e5, &rates, &tol).unwrap();
        assert!(
            (rec.axial_strain - 0.002 * k as f64).abs() < 1e-6,
            "{rec:?}"
        );
        assert!(((rec.sigma_r_pa - 1e5) / 1e5).abs() <= 1e-3, "{rec:?}");
        // The volumetric strain is the box's.
        let ev = -(sim.specimen_volume() / v0).ln();
        assert!((rec.volumetric_strain - ev).abs() < 1e-12, "{rec:?}");
        if let Some(p) = prev {
            assert!(rec.stress_ratio > p.stress_ratio, "hardening: {rec:?}");
        }
        prev = Some(rec);
    }
    // The grains stay inside, and the periodic container never deformed.
    let w = sim.walls().unwrap();
    for x in &sim.grains().pos {
        for a in 0..3 {
            assert!(x[a] > w.lower()[a] && x[a] < w.upper()[a]);
        }
    }
    assert_eq!(sim.cell().vel_grad(), Vec3::ZERO);
}

/// CL, whose springs store exactly the work done on them: the books close to 0.05 % here.
/// (HM's incremental Mindlin spring, whose stiffness follows the overlap, is not exactly
/// conservative: the same run with HM is off by about 1 %, as between periodic images.)
#[test]
fn energy_books_close_between_walls() {
    let mut sim = walled_specimen(LawKind::Cl);
    sim.set_track_energy(true);
    let rates = LoadingRates::default();
    let tol = long_budget();
    triaxial::shear_increment(&mut sim, 0.001, 1e5, &rates, &tol).unwrap();
    let e0 = *sim.energy();
    for _ in 0..3 {
        triaxial::shear_increment(&mut sim, 0.003, 1e5, &rates, &tol).unwrap();
    }
    let e = *sim.energy();
    let work = e.boundary_work - e0.boundary_work;
    let dissipated = (e.slip_dissipated + e.moment_dissipated + e.damping_dissipated)
        - (e0.slip_dissipated + e0.moment_dissipated + e0.damping_dissipated);
    let drift = e.balance() - e0.balance();
    assert!(work > 0.0, "the platens do work on the specimen: {work}");
    assert!(dissipated > 0.05 * work, "{dissipated} of {work}");
    assert!(
        drift.abs() < 0.002 * work,
        "books off by {drift:.3e} J of {work:.3e} J"
    );
}

#[test]
fn a_walled_specimen_restores_bit_identically() {
    let rates = LoadingRates::default();
    let tol = long_budget();
    let shear = |sim: &mut Simulation, n: usize| -> Vec<triaxial::LoadingStepRecord> {
        (0..n)
            .map(|_| triaxial::shear_increment(sim, 0.001, 1e5, &rates, &tol).unwrap())
            .collect()
    };
    let mut straight = walled();
    let all = shear(&mut straight, 4);
    let mut first = walled();
    let head = shear(&mut first, 2);
    let snap: Snapshot = first.snapshot();
    assert!(snap.counter("wall_contact_count").unwrap() > 0);
    drop(first);
    let mut resumed = Simulation::restore(&snap).unwrap();
    assert_eq!(resumed.snapshot(), snap, "restore reproduces the snapshot");
    let tail = shear(&mut resumed, 2);
    let joined: Vec<_> = head.into_iter().chain(tail).collect();
    assert_eq!(joined, all, "observations");
    assert_eq!(resumed.snapshot(), straight.snapshot(), "states");
}
