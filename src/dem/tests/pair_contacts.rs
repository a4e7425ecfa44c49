//! Two-sphere tests: head-on collisions (CL period and restitution, HM force law and contact
//! time), Coulomb sliding, rigid rotation of a loaded pair, rolling and twisting moments.

use super::support::{kinematic_pair, pair_sim, undamped};
use crate::dem::laws::{HertzMindlin, Law};
use crate::dem::math::Vec3;
use crate::dem::params::{LawKind, MicroParams, MomentMode};
use crate::dem::simulation::Simulation;

const R: f64 = 1e-3;

/// Runs a head-on collision of two equal spheres; returns (contact duration, restitution).
fn collide(kind: LawKind, p: &MicroParams, v0: f64, dt: f64) -> (f64, f64) {
    let x = [
        Vec3::new(0.5 - R - 1e-6, 0.5, 0.5),
        Vec3::new(0.5 + R + 1e-6, 0.5, 0.5),
    ];
    let mut sim = pair_sim(kind, p, MomentMode::Scaled, undamped(), [R, R], x);
    sim.set_fixed_dt(Some(dt)).unwrap();
    sim.grains_mut().vel[0] = Vec3::new(0.5 * v0, 0.0, 0.0);
    sim.grains_mut().vel[1] = Vec3::new(-0.5 * v0, 0.0, 0.0);
    let (mut t_in, mut t_out) = (None, None);
    for _ in 0..2_000_000 {
        sim.step().unwrap();
        let touching = sim.last_pass().contacts > 0;
        match (touching, t_in, t_out) {
            (true, None, _) => t_in = Some(sim.step_count()),
            (false, Some(_), None) => {
                t_out = Some(sim.step_count());
                break;
            }
            _ => {}
        }
    }
    let n = (t_out.expect("separated") - t_in.expect("touched")) as f64;
    let g = sim.grains();
    (n * dt, (g.vel[1].x - g.vel[0].x) / v0)
}

#[test]
fn cl_head_on_collision_lasts_half_a_period_with_restitution_one() {
    let p = MicroParams {
        young_pa: 1e8,
        poisson: 0.3,
        rolling_stiffness: 0.1,
        rolling_strength: 0.1,
        friction_deg: 30.0,
        cohesion_pa: 0.0,
        initial_void_ratio: None,
        platen_friction_deg: 0.0,
        wall_rolling_strength: 0.0,
    };
    let kn = 2.0 * p.young_pa * R * R / (2.0 * R);
    let m = 2650.0 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let mstar = 0.5 * m;
    let t_c = std::f64::consts::PI * (mstar / kn).sqrt();
    let dt = t_c / 4000.0;
    let (dur, e) = collide(LawKind::Cl, &p, 0.1, dt);
    assert!(
        (dur - t_c).abs() < 2.0 * dt,
        "duration {dur} vs pi sqrt(m*/kn) = {t_c}"
    );
    assert!((e - 1.0).abs() < 1e-3, "restitution {e}");
}

#[test]
fn hm_force_follows_hertz_and_collision_lasts_the_hertz_time() {
    let p = MicroParams {
        young_pa: 1e9,
        poisson: 0.25,
        rolling_stiffness: 0.0,
        rolling_strength: 0.0,
        friction_deg: 30.0,
        cohesion_pa: 0.0,
        initial_void_ratio: None,
        platen_friction_deg: 0.0,
        wall_rolling_strength: 0.0,
    };
    let law = HertzMindlin::new(&p, MomentMode::Scaled);
    let kno = law.kno(R, R);
    // Hertz constant: 4/3 E* sqrt(R*), E* = E / (2 (1 - nu^2)).
    let want_kno = 4.0 / 3.0 * (p.young_pa / (2.0 * (1.0 - 0.0625))) * (0.5 * R).sqrt();
    assert!((kno - want_kno).abs() < 1e-12 * kno);
    let v0 = 0.2;
    let m = 2650.0 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let mstar = 0.5 * m;
    let d_max = (5.0 * mstar * v0 * v0 / (4.0 * kno)).powf(0.4);
    // t = 2 (d_max / v0) int_0^1 dx / sqrt(1 - x^2.5) = 2.9432 d_max / v0.
    let t_hertz = 2.9432 * d_max / v0;
    let dt = t_hertz / 5000.0;
    // Force against overlap along the collision, straight from the engine.
    let x = [
        Vec3::new(0.5 - R - 1e-7, 0.5, 0.5),
        Vec3::new(0.5 + R + 1e-7, 0.5, 0.5),
    ];
    let mut sim = pair_sim(LawKind::Hm, &p, MomentMode::Scaled, undamped(), [R, R], x);
    sim.set_fixed_dt(Some(dt)).unwrap();
    sim.grains_mut().vel[0] = Vec3::new(0.5 * v0, 0.0, 0.0);
    sim.grains_mut().vel[1] = Vec3::new(-0.5 * v0, 0.0, 0.0);
    let (mut t_in, mut t_out, mut checked) = (None, None, 0);
    for _ in 0..1_000_000 {
        let un = 2.0 * R - (sim.grains().pos[1].x - sim.grains().pos[0].x);
        sim.step().unwrap();
        let touching = sim.last_pass().contacts > 0;
        if touching && un > 1e-3 * d_max {
            let f = sim.grains().force[1].x;
            let want = kno * un.powf(1.5);
            assert!(
                (f - want).abs() <= 1e-9 * want,
                "F = {f}, kno un^1.5 = {want}"
            );
            checked += 1;
        }
        match (touching, t_in, t_out) {
            (true, None, _) => t_in = Some(sim.step_count()),
            (false, Some(_), None) => {
                t_out = Some(sim.step_count());
                break;
            }
            _ => {}
        }
    }
    assert!(checked > 1000);
    let dur = (t_out.unwrap() - t_in.unwrap()) as f64 * dt;
    assert!(
        (dur - t_hertz).abs() < 0.002 * t_hertz,
        "contact time {dur} vs Hertz {t_hertz}"
    );
    let g = sim.grains();
    let e = (g.vel[1].x - g.vel[0].x) / v0;
    assert!((e - 1.0).abs() < 1e-3, "restitution {e}");
}

#[test]
fn oblique_contact_slides_at_exactly_tan_mu_times_fn() {
    for kind in [LawKind::Cl, LawKind::Hm] {
        let p = MicroParams {
            young_pa: 1e8,
            poisson: 0.3,
            rolling_stiffness: 0.0,
            rolling_strength: 0.0,
            friction_deg: 20.0,
            cohesion_pa: 0.0,
            initial_void_ratio: None,
            platen_friction_deg: 0.0,
            wall_rolling_strength: 0.0,
        };
        let mut sim = kinematic_pair(kind, &p, MomentMode::Scaled, 1e-6);
        let v = Vec3::new(1e-4, 0.0, 0.0);
        let mut prev = 0.0;
        let mut slid = false;
        for k in 0..400 {
            sim.grains_mut().vel[1] = v;
            let d = sim.grains().pos[1] - sim.grains().pos[0];
            let n = d * (1.0 / d.norm2().sqrt());
            sim.step().unwrap();
            let f = sim.grains().force[1];
            let fn_ = f.dot(n);
            let ftv = f - n * fn_;
            let ft = ftv.norm();
            let cap = 20f64.to_radians().tan() * fn_;
            assert!(
                ft <= cap * (1.0 + 1e-12),
                "step {k}: Ft {ft} above tan(mu) Fn {cap}"
            );
            if (ft - cap).abs() <= 1e-12 * cap {
                slid = true;
            } else {
                assert!(!slid, "left the Coulomb limit while still sliding");
                assert!(ft > prev, "elastic phase: the tangential force grows");
            }
            prev = ft;
            assert!(
                ftv.x < 0.0,
                "tangential force opposes the motion of grain 2"
            );
        }
        assert!(slid, "{kind:?}: the contact must reach sliding");
    }
}

#[test]
fn rigid_rotation_of_a_loaded_pair_carries_the_tangential_force_without_spurious_growth() {
    for kind in [LawKind::Cl, LawKind::Hm] {
        let p = MicroParams {
            young_pa: 1e8,
            poisson: 0.3,
            rolling_stiffness: 0.0,
            rolling_strength: 0.0,
            friction_deg: 40.0,
            cohesion_pa: 0.0,
            initial_void_ratio: None,
            platen_friction_deg: 0.0,
            wall_rolling_strength: 0.0,
        };
        let un = 2e-6;
        let mut sim = kinematic_pair(kind, &p, MomentMode::Scaled, un);
        // Load the tangential spring a little along x (elastic, below the Coulomb limit).
        for _ in 0..5 {
            sim.grains_mut().vel[1] = Vec3::new(2e-6, 0.0, 0.0);
            sim.step().unwrap();
        }
        let h0 = sim.contacts()[0].hist;
        let fs0 = h0.shear_force;
        assert!(fs0.x < 0.0 && fs0.norm() < 0.5 * sim.grains().force[1].z);
        // Rigid rotation about y through the pair's centre, by 90 degrees in 2000 steps: at
        // step k the pair sits at angle k w dt, reached with the rigid-body velocities.
        let dt = sim.dt();
        let steps = 2000;
        let omega = Vec3::new(0.0, std::f64::consts::FRAC_PI_2 / (steps as f64 * dt), 0.0);
        let half = 0.5 * (2.0 * R - un);
        let c = Vec3::new(0.5, 0.5, 0.5 + half);
        for k in 1..=steps {
            let a = omega.y * dt * k as f64;
            let arm = Vec3::new(a.sin(), 0.0, a.cos()) * half;
            let g = sim.grains_mut();
            g.pos[0] = c - arm;
            g.pos[1] = c + arm;
            g.vel[0] = omega.cross(-arm);
            g.vel[1] = omega.cross(arm);
            g.angvel[0] = omega;
            g.angvel[1] = omega;
            sim.step().unwrap();
        }
        let fs = sim.contacts()[0].hist.shear_force;
        // The normal is now +x; rotating x by +90 degrees about y gives -z.
        let want = Vec3::new(0.0, 0.0, -fs0.x);
        assert!(
            (fs - want).norm() < 1e-5 * fs0.norm(),
            "{kind:?}: {fs:?} vs {want:?}"
        );
        assert!(
            fs.x.abs() < 1e-9 * fs0.norm(),
            "{kind:?}: tangential force stays in the contact plane"
        );
        assert!(
            (fs.norm() - fs0.norm()).abs() < 1e-6 * fs0.norm(),
            "{kind:?}: no spurious growth"
        );
    }
}

/// Opposite spins (pure relative rotation without slip) about an axis through the contact.
fn spin_pair(sim: &mut Simulation, w: Vec3, steps: usize) -> Vec<Vec3> {
    let mut moments = vec![];
    for _ in 0..steps {
        let g = sim.grains_mut();
        g.angvel[0] = -w;
        g.angvel[1] = w;
        g.vel[0] = Vec3::ZERO;
        g.vel[1] = Vec3::ZERO;
        sim.step().unwrap();
        let p = sim.contacts()[0];
        moments.push(p.hist.bend_moment + Vec3::new(0.0, 0.0, p.hist.twist_moment));
    }
    moments
}

#[test]
fn rolling_and_twisting_moments_grow_with_their_stiffness_and_cap_at_the_eta_limit() {
    let p = MicroParams {
        young_pa: 1e8,
        poisson: 0.3,
        rolling_stiffness: 0.2,
        rolling_strength: 0.05,
        friction_deg: 30.0,
        cohesion_pa: 0.0,
        initial_void_ratio: None,
        platen_friction_deg: 0.0,
        wall_rolling_strength: 0.0,
    };
    let un = 1e-6;
    for (kind, mode) in [
        (LawKind::Cl, MomentMode::Scaled),
        (LawKind::Hm, MomentMode::Scaled),
        (LawKind::Hm, MomentMode::YadeCompatible),
    ] {
        let law = Law::from_params(kind, &p, mode).unwrap();
        let g = crate::dem::laws::PairGeometry {
            normal: Vec3::new(0.0, 0.0, 1.0),
            overlap: un,
            r1: R,
            r2: R,
            law_scalar: law.pair_scalar(R, R, un),
        };
        let fn_ = law.normal_force(&g);
        let ks = match &law {
            Law::Cl(l) => p.poisson * l.kn(R, R),
            Law::Hm(l) => l.shear_coeff * (0.5 * R * un).sqrt(),
        };
        let (kr, roll_cap, twist_cap) = match mode {
            MomentMode::Scaled => (0.2 * ks * R * R, 0.05 * R * fn_, Some(0.05 * R * fn_)),
            MomentMode::YadeCompatible => (0.2, 0.05 * R * fn_, None),
        };
        for (axis, cap) in [
            (Vec3::new(1.0, 0.0, 0.0), roll_cap),
            (Vec3::new(0.0, 0.0, 1.0), twist_cap.unwrap_or(f64::INFINITY)),
        ] {
            let mut sim = kinematic_pair(kind, &p, mode, un);
            // Relative rotation rate 2w; elastic slope kr per radian, until the cap.
            let dt = sim.dt();
            let theta_cap = if cap.is_finite() { cap / kr } else { 1e-3 };
            let w = axis * (theta_cap / (2.0 * 200.0 * dt));
            let m = spin_pair(&mut sim, w, 400);
            let comp = |v: Vec3| v.dot(axis);
            // Elastic: after k steps the moment is -kr * 2 w k dt (the first step has no history).
            let k = 50;
            let want = -kr * 2.0 * w.norm() * dt * k as f64;
            assert!(
                (comp(m[k - 1]) - want).abs() < 1e-9 * want.abs(),
                "{kind:?} {mode:?} axis {axis:?}: elastic moment {} vs {want}",
                comp(m[k - 1])
            );
            let last = comp(m[399]);
            if cap.is_finite() {
                assert!(
                    (last.abs() - cap).abs() < 1e-9 * cap,
                    "{kind:?} {mode:?}: capped at {cap}, got {last}"
                );
            } else {
                // YADE's Mindlin law does not cap twisting: still growing linearly.
                let want = -kr * 2.0 * w.norm() * dt * 400.0;
                assert!(
                    (last - want).abs() < 1e-9 * want.abs(),
                    "{kind:?} {mode:?}: uncapped twist {last} vs {want}"
                );
            }
        }
    }
}
