//! Loading-programme tests: servo compaction, exact strain increments, a small triaxial run,
//! failure reporting, and bit-identical resume from a snapshot.

use super::support::{cloud, compacted_cl, compacted_hm, soft_cl};
use crate::dem::failure::FailureReason;
use crate::dem::measures;
use crate::dem::params::{LawKind, MomentMode, Settings};
use crate::dem::simulation::Simulation;
use crate::dem::snapshot::Snapshot;
use crate::dem::triaxial::{self, LoadingRates, Tolerances};

use super::support::long_budget as tol;

#[test]
fn servo_compacts_isotropically_to_sigma_c_within_tolerance() {
    let sim = compacted_cl();
    let s = measures::stress_diagonal(&sim);
    for a in 0..3 {
        assert!(
            ((-s[a] - 1e5) / 1e5).abs() <= 1e-3,
            "axis {a}: stress {} vs goal 1e5 Pa",
            -s[a]
        );
    }
    assert!(measures::unbalanced_force(&sim) < 1e-3);
    let rec = triaxial::record(&sim, 0);
    assert!(
        rec.void_ratio < 0.9,
        "dense after compaction, e = {}",
        rec.void_ratio
    );
    assert!(rec.coordination > 3.5, "coordination {}", rec.coordination);
}

#[test]
fn a_strain_controlled_step_moves_the_cell_by_exactly_the_increment() {
    let mut sim = compacted_cl();
    let rates = LoadingRates::default();
    let r1 = triaxial::shear_increment(&mut sim, 0.002, 1e5, &rates, &tol()).unwrap();
    assert!(
        (r1.axial_strain - 0.002).abs() < 1e-12,
        "first increment: {}",
        r1.axial_strain
    );
    let r2 = triaxial::shear_increment(&mut sim, 0.002, 1e5, &rates, &tol()).unwrap();
    assert!(
        (r2.axial_strain - 0.004).abs() < 1e-12,
        "second increment: {}",
        r2.axial_strain
    );
    assert!(
        ((r2.sigma_r_pa - 1e5) / 1e5).abs() <= 1e-3,
        "lateral stress held: {}",
        r2.sigma_r_pa
    );
    assert!(r2.unbalanced < 1e-3);
    // The increment cannot be met faster than the axial rate cap allows.
    let min_steps = (0.002 / (rates.axial_per_s * sim.dt())).floor() as u64;
    assert!(
        r2.dem_steps >= min_steps * 9 / 10,
        "{} steps for a capped rate",
        r2.dem_steps
    );
}

#[test]
fn a_small_triaxial_run_behaves_like_a_dense_sand() {
    let mut sim = compacted_hm();
    let rates = LoadingRates::default();
    let mut recs = vec![];
    for _ in 0..8 {
        recs.push(triaxial::shear_increment(&mut sim, 0.0025, 1e5, &rates, &tol()).unwrap());
    }
    let q: Vec<f64> = recs.iter().map(|r| r.stress_ratio).collect();
    assert!(q[0] > 1.05, "stress ratio rises at once: {q:?}");
    assert!(
        q.iter().cloned().fold(0.0, f64::max) > 1.8,
        "mobilised friction: {q:?}"
    );
    assert!(q[1] > q[0], "hardening at small strain: {q:?}");
    for r in &recs {
        assert!(((r.sigma_r_pa - 1e5) / 1e5).abs() <= 1e-3);
        // Volume change stays of the order of the axial strain (no collapse, no explosion).
        assert!(
            r.volumetric_strain.abs() < 2.0 * r.axial_strain + 1e-3,
            "{r:?}"
        );
    }
    // Contraction first (compression positive), as dense sand does at small strain.
    assert!(
        recs[0].volumetric_strain > 0.0,
        "initial contraction: {:?}",
        recs[0]
    );
}

#[test]
fn an_unstable_time_step_is_reported_as_a_failure_not_a_panic() {
    let pack = cloud(150, 0.7, 3);
    let s = Settings {
        timestep_safety: 8.0,
        ..Settings::default()
    };
    let mut sim =
        Simulation::from_packing(&pack, LawKind::Cl, &soft_cl(), MomentMode::Scaled, s).unwrap();
    let err =
        triaxial::compact_isotropic(&mut sim, 1e5, &LoadingRates::default(), &tol()).unwrap_err();
    assert!(
        matches!(
            err.reason,
            FailureReason::BlowUp(_) | FailureReason::NonFinite(_)
        ),
        "{err}"
    );
    assert!(err.dem_step > 0 && err.dem_step < 100_000);
    // And a budget that is too small is a NoEquilibrium failure.
    let mut sim = Simulation::from_packing(
        &pack,
        LawKind::Cl,
        &soft_cl(),
        MomentMode::Scaled,
        Settings::default(),
    )
    .unwrap();
    let small = Tolerances {
        step_budget: 50,
        ..tol()
    };
    let err =
        triaxial::compact_isotropic(&mut sim, 1e5, &LoadingRates::default(), &small).unwrap_err();
    assert!(
        matches!(err.reason, FailureReason::NoEquilibrium { budget: 50, .. }),
        "{err}"
    );
}

fn shear_records(sim: &mut Simulation, n: usize) -> Vec<triaxial::LoadingStepRecord> {
    (0..n)
        .map(|_| {
            triaxial::shear_increment(sim, 0.001, 1e5, &LoadingRates::default(), &tol()).unwrap()
        })
        .collect()
}

#[test]
fn restore_then_continue_is_bit_identical_to_never_stopping() {
    for base in [compacted_cl(), compacted_hm()] {
        let mut straight = base.clone();
        let all = shear_records(&mut straight, 4);
        let mut first = base.clone();
        let head = shear_records(&mut first, 2);
        let snap: Snapshot = first.snapshot();
        drop(first);
        let mut resumed = Simulation::restore(&snap).unwrap();
        assert_eq!(resumed.snapshot(), snap, "restore reproduces the snapshot");
        let tail = shear_records(&mut resumed, 2);
        let joined: Vec<_> = head.into_iter().chain(tail).collect();
        assert_eq!(joined, all, "observations");
        assert_eq!(resumed.snapshot(), straight.snapshot(), "states");
    }
}

#[test]
fn restore_refuses_a_damaged_snapshot() {
    let sim = compacted_cl();
    let mut s = sim.snapshot();
    s.counters.retain(|c| c.name != "law_kind");
    assert!(Simulation::restore(&s).unwrap_err().contains("law_kind"));
    let mut s = sim.snapshot();
    if let Some(a) = s.arrays.iter_mut().find(|a| a.name == "radius") {
        a.shape = vec![1];
    }
    assert!(Simulation::restore(&s).unwrap_err().contains("radius"));
}

#[test]
fn densification_by_friction_reduction_reaches_the_target_void_ratio() {
    let pack = cloud(200, 0.72, 8);
    let mut sim = Simulation::from_packing(
        &pack,
        LawKind::Cl,
        &soft_cl(),
        MomentMode::Scaled,
        Settings::default(),
    )
    .unwrap();
    let prep = Tolerances {
        step_budget: 100_000,
        ..Tolerances::preparation()
    };
    // A first compaction at full friction tells how loose the packing stays.
    let mut probe = sim.clone();
    let loose =
        triaxial::compact_isotropic(&mut probe, 2e4, &LoadingRates::default(), &prep).unwrap();
    let target = loose.void_ratio - 0.04;
    let rec = triaxial::densify_by_friction_reduction(
        &mut sim,
        target,
        2e4,
        0.5,
        0.9,
        0.5,
        &LoadingRates::default(),
        &prep,
    )
    .unwrap();
    assert!(rec.reached_target, "{rec:?}");
    assert!(
        rec.void_ratio <= target,
        "e = {} for target {target}",
        rec.void_ratio
    );
    assert!(
        rec.friction_history_deg.len() >= 2,
        "friction was reduced: {:?}",
        rec.friction_history_deg
    );
    assert!(rec
        .friction_history_deg
        .windows(2)
        .all(|w| (w[1] - 0.5 * w[0]).abs() < 1e-12));
    assert_eq!(
        sim.params().friction_deg,
        *rec.friction_history_deg.last().unwrap()
    );
    assert_eq!(rec.dem_steps, sim.step_count());
}

/// Issue 15, the initial state: a specimen prepared to an initial void ratio from its packing
/// (friction reduction with its own material) ends at or below it within one friction cycle,
/// with its own friction and damping back for the shear, and compacts denser than the
/// unprepared specimen at the same stress; a target the packing is already below is refused.
#[test]
fn a_specimen_prepared_to_an_initial_void_ratio_reaches_it_with_its_own_material_back() {
    let pack = cloud(200, 0.72, 8);
    let material = soft_cl();
    let settings = Settings::default();
    let sim0 =
        Simulation::from_packing(&pack, LawKind::Cl, &material, MomentMode::Scaled, settings)
            .unwrap();
    let prep = Tolerances {
        step_budget: 100_000,
        ..Tolerances::preparation()
    };
    let rates = LoadingRates::default();
    let mut unprepared = sim0.clone();
    let loose = triaxial::compact_isotropic(&mut unprepared, 2e4, &rates, &prep).unwrap();
    let target = loose.void_ratio - 0.03;

    let mut sim = sim0.clone();
    let rec =
        triaxial::prepare_void_ratio(&mut sim, target, 2e3, 0.75, 0.05, &rates, &prep).unwrap();
    assert!(rec.reached_target && rec.void_ratio <= target, "{rec:?}");
    // Stopped at the first equilibrium at or below the target: one friction cycle short of
    // it, the void ratio was above.
    assert!(rec.friction_history_deg.len() >= 2, "{rec:?}");
    assert!(
        rec.void_ratio > target - 0.03,
        "e = {} overshoots the target {target}",
        rec.void_ratio
    );
    assert_eq!(sim.params().friction_deg, material.friction_deg);
    assert_eq!(sim.settings().damping, settings.damping);
    let prepared = triaxial::compact_isotropic(&mut sim, 2e4, &rates, &prep).unwrap();
    assert!(
        prepared.void_ratio < loose.void_ratio - 0.02,
        "prepared e = {} against the unprepared {}",
        prepared.void_ratio,
        loose.void_ratio
    );

    let looser = measures::void_ratio(&sim0) + 0.01;
    let e = triaxial::prepare_void_ratio(&mut sim0.clone(), looser, 2e3, 0.75, 0.05, &rates, &prep)
        .unwrap_err();
    assert!(e.to_string().contains("looser than the packing"), "{e}");
}

/// Issue 8, "Speed": the density scaling for an inertial-number target gives exactly that
/// inertial number, is the same for every stiffness on one packing, and refuses bad input.
#[test]
fn density_scaling_for_an_inertial_number_hits_it_for_every_stiffness() {
    let pack = cloud(300, 0.7, 12);
    let mut factors = vec![];
    for young_pa in [1e7, 4.12e9, 1e11] {
        let p = crate::dem::params::MicroParams {
            young_pa,
            ..super::support::soft_cl()
        };
        let mut sim = Simulation::from_packing(
            &pack,
            LawKind::Hm,
            &p,
            MomentMode::Scaled,
            Settings::default(),
        )
        .unwrap();
        let f = triaxial::density_scaling_for_inertial_number(&sim, 1e-3, 0.1, 2e5).unwrap();
        sim.set_density_scaling(f).unwrap();
        let i = triaxial::inertial_number(&sim, 0.1, 2e5);
        assert!((i - 1e-3).abs() < 1e-12, "I = {i} for Ec = {young_pa}");
        factors.push(f);
    }
    assert!(
        factors.iter().all(|&f| f == factors[0]),
        "one factor per packing: {factors:?}"
    );
    // Four times the inertial number needs sixteen times the density.
    let sim = compacted_hm();
    let f1 = triaxial::density_scaling_for_inertial_number(&sim, 1e-3, 0.1, 1e5).unwrap();
    let f4 = triaxial::density_scaling_for_inertial_number(&sim, 4e-3, 0.1, 1e5).unwrap();
    assert!((f4 / f1 - 16.0).abs() < 1e-12, "{f1} {f4}");
    for (i, r, p) in [(0.0, 0.1, 1e5), (1e-3, -0.1, 1e5), (1e-3, 0.1, f64::NAN)] {
        assert!(triaxial::density_scaling_for_inertial_number(&sim, i, r, p).is_err());
    }
}

/// The property the density scaling rests on: masses x lambda with every strain-rate cap
/// x 1/sqrt(lambda) (and the velocities alike) is the same DEM-step trajectory, so the curve
/// depends on the density only through the inertial number. The same density change at the
/// unscaled caps is a different loading (a lower inertial number) and must differ more.
#[test]
fn a_density_change_with_rates_scaled_by_its_root_leaves_the_loading_steps_unchanged() {
    let lambda: f64 = 1.0 / 9.0;
    let base = compacted_hm();
    let run = |mut sim: Simulation, rates: LoadingRates| {
        (0..3)
            .map(|_| triaxial::shear_increment(&mut sim, 0.0025, 1e5, &rates, &tol()).unwrap())
            .collect::<Vec<_>>()
    };
    let scaled = |rates: LoadingRates| {
        let mut sim = base.clone();
        let f = sim.settings().density_scaling * lambda;
        sim.set_density_scaling(f).unwrap();
        let s = 1.0 / lambda.sqrt();
        for v in sim
            .grains
            .vel
            .iter_mut()
            .chain(sim.grains.angvel.iter_mut())
        {
            *v *= s;
        }
        run(sim, rates)
    };
    let rates = LoadingRates::default();
    let a = run(base.clone(), rates);
    let b = scaled(LoadingRates {
        axial_per_s: rates.axial_per_s / lambda.sqrt(),
        lateral_per_s: rates.lateral_per_s / lambda.sqrt(),
        ..rates
    });
    let c = scaled(rates);
    let mut gap_b: f64 = 0.0;
    let mut gap_c: f64 = 0.0;
    for ((a, b), c) in a.iter().zip(&b).zip(&c) {
        gap_b = gap_b.max((a.stress_ratio - b.stress_ratio).abs());
        gap_c = gap_c.max((a.stress_ratio - c.stress_ratio).abs());
        let rel = (a.dem_steps as f64 - b.dem_steps as f64).abs() / a.dem_steps as f64;
        assert!(rel < 0.02, "DEM steps {} vs {}", a.dem_steps, b.dem_steps);
        assert!(
            (b.dt_s / a.dt_s - lambda.sqrt()).abs() < 1e-3,
            "dt {} vs {}",
            a.dt_s,
            b.dt_s
        );
    }
    eprintln!("stress-ratio gap: scaled rates {gap_b:.2e}, unscaled rates {gap_c:.2e}");
    assert!(gap_b < 1e-3, "same trajectory expected, gap {gap_b}");
    assert!(
        gap_c > 10.0 * gap_b,
        "unscaled rates: gap {gap_c} vs {gap_b}"
    );
}
