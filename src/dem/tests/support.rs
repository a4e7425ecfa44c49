//! Shared set-ups for the engine tests: pairs of spheres, random clouds, a compacted packing.

use std::sync::OnceLock;

use crate::dem::math::Vec3;
use crate::dem::packing::Packing;
use crate::dem::params::{LawKind, MicroParams, MomentMode, Settings};
use crate::dem::simulation::Simulation;
use crate::dem::triaxial::{self, LoadingRates, Tolerances};
use crate::rng::Rng;

/// Settings without damping, real density, for collision tests.
pub fn undamped() -> Settings {
    Settings {
        damping: 0.0,
        density_scaling: 1.0,
        ..Settings::default()
    }
}

/// Two spheres in a large periodic box (no image interactions).
pub fn pair_sim(
    kind: LawKind,
    params: &MicroParams,
    mode: MomentMode,
    settings: Settings,
    r: [f64; 2],
    x: [Vec3; 2],
) -> Simulation {
    Simulation::new(&r, &x, Vec3::splat(1.0), kind, params, mode, settings).expect("valid pair")
}

/// Random non-overlapping cloud (random sequential insertion) at the given porosity, radii
/// uniform in [0.8, 1.2] mm. Insertion jams near porosity 0.62: use 0.7 or more.
pub fn cloud(n: usize, porosity: f64, seed: u64) -> Packing {
    let mut rng = Rng::seed_from(seed);
    let radii: Vec<f64> = (0..n).map(|_| 1e-3 * rng.uniform_in(0.8, 1.2)).collect();
    let vs: f64 = radii
        .iter()
        .map(|&r| crate::dem::grains::sphere_volume(r))
        .sum();
    let l = (vs / (1.0 - porosity)).cbrt();
    let size = Vec3::new(l, l, l);
    let mut pos: Vec<Vec3> = Vec::with_capacity(n);
    for &r in &radii {
        'try_again: loop {
            let p = Vec3::new(rng.uniform() * l, rng.uniform() * l, rng.uniform() * l);
            for (q, &rq) in pos.iter().zip(&radii) {
                let mut d = p - *q;
                for a in 0..3 {
                    d[a] -= (d[a] / l).round() * l;
                }
                if d.norm2() < (r + rq) * (r + rq) {
                    continue 'try_again;
                }
            }
            pos.push(p);
            break;
        }
    }
    Packing {
        radii,
        positions: pos,
        cell_size: size,
    }
}

/// Soft CL parameters that compact quickly.
pub fn soft_cl() -> MicroParams {
    MicroParams {
        young_pa: 1e8,
        poisson: 0.3,
        rolling_stiffness: 0.1,
        rolling_strength: 0.1,
        friction_deg: 25.0,
        cohesion_pa: 0.0,
        initial_void_ratio: None,
        platen_friction_deg: 0.0,
        wall_rolling_strength: 0.0,
    }
}

/// A dense 250-grain CL packing: compacted to 100 kPa with 5 degrees of friction (as the
/// friction-reduction preparation does), then given 25 degrees; built once per test binary.
pub fn compacted_cl() -> Simulation {
    static SIM: OnceLock<Simulation> = OnceLock::new();
    SIM.get_or_init(|| {
        let pack = cloud(250, 0.7, 11);
        let mut sim = Simulation::from_packing(
            &pack,
            LawKind::Cl,
            &soft_cl(),
            MomentMode::Scaled,
            Settings::default(),
        )
        .expect("valid cloud");
        compact_dense(&mut sim);
        sim
    })
    .clone()
}

/// A dense 300-grain HM packing (YADE-compatible moments) at 100 kPa, built once.
pub fn compacted_hm() -> Simulation {
    static SIM: OnceLock<Simulation> = OnceLock::new();
    SIM.get_or_init(|| {
        let pack = cloud(300, 0.7, 12);
        let p = MicroParams {
            young_pa: 1e9,
            poisson: 0.2,
            rolling_stiffness: 0.148e-3,
            rolling_strength: 0.2,
            friction_deg: 30.0,
            cohesion_pa: 0.0,
            initial_void_ratio: None,
            platen_friction_deg: 0.0,
            wall_rolling_strength: 0.0,
        };
        let mut sim = Simulation::from_packing(
            &pack,
            LawKind::Hm,
            &p,
            MomentMode::YadeCompatible,
            Settings::default(),
        )
        .expect("valid cloud");
        compact_dense(&mut sim);
        sim
    })
    .clone()
}

/// Compacts to 100 kPa at 5 degrees of friction, then restores the friction and relaxes again.
fn compact_dense(sim: &mut Simulation) {
    let mu = sim.params().friction_deg;
    let tol = Tolerances {
        step_budget: 100_000,
        ..Tolerances::default()
    };
    sim.set_friction_deg(5.0).unwrap();
    triaxial::compact_isotropic(sim, 1e5, &LoadingRates::default(), &tol)
        .expect("compaction converges");
    sim.set_friction_deg(mu).unwrap();
    triaxial::compact_isotropic(sim, 1e5, &LoadingRates::default(), &tol)
        .expect("compaction converges");
}

/// Two 1 mm spheres along z at `overlap`, held kinematically: masses so large that contact
/// forces do not move the grains (a test drives their velocities); time step 1e-4 s.
pub fn kinematic_pair(
    kind: LawKind,
    p: &MicroParams,
    mode: MomentMode,
    overlap: f64,
) -> Simulation {
    let s = Settings {
        damping: 0.0,
        density_scaling: 1e15,
        ..Settings::default()
    };
    let x = [
        Vec3::new(0.5, 0.5, 0.5),
        Vec3::new(0.5, 0.5, 0.5 + 2.0 * 1e-3 - overlap),
    ];
    let mut sim = pair_sim(kind, p, mode, s, [1e-3, 1e-3], x);
    sim.set_fixed_dt(Some(1e-4)).unwrap();
    sim
}

/// Quasi-static tolerances with a generous step budget for the small test packings.
pub fn long_budget() -> Tolerances {
    Tolerances {
        step_budget: 100_000,
        ..Tolerances::default()
    }
}
