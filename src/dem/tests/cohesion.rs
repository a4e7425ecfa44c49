//! Fragile cohesive bonds (YADE `CohFrictMat` with `setCohesionNow`): the tensile and shear
//! strengths of one bond against their formulas, no re-forming, a snapshot that keeps the
//! bonds, and the effect on a triaxial test.

use super::support::{compacted_cl, kinematic_pair, long_budget};
use crate::dem::math::Vec3;
use crate::dem::params::{LawKind, MicroParams, MomentMode};
use crate::dem::simulation::Simulation;
use crate::dem::triaxial::{self, LoadingRates};

const R: f64 = 1e-3;
const YOUNG_PA: f64 = 1e8;
const POISSON: f64 = 0.3;
const FRICTION_DEG: f64 = 20.0;

fn params() -> MicroParams {
    MicroParams {
        young_pa: YOUNG_PA,
        poisson: POISSON,
        rolling_stiffness: 0.0,
        rolling_strength: 0.0,
        friction_deg: FRICTION_DEG,
        cohesion_pa: 0.0,
        initial_void_ratio: None,
        platen_friction_deg: 0.0,
        wall_rolling_strength: 0.0,
    }
}

/// [`kinematic_pair`] with [`params`], stepped once so that the contact exists.
fn held_pair(kind: LawKind, overlap: f64) -> Simulation {
    let mut sim = kinematic_pair(kind, &params(), MomentMode::Scaled, overlap);
    sim.step().unwrap();
    assert_eq!(sim.last_pass().contacts, 1);
    sim
}

/// Drives grain 2 at `vel` for one step; returns the contact force on grain 2 split along the
/// branch vector (normal, positive in compression; tangential magnitude) and the overlap, all
/// at the positions the forces were computed at (before the move).
fn drive(sim: &mut Simulation, vel: Vec3) -> (f64, f64, f64) {
    sim.grains_mut().vel[1] = vel;
    let g = sim.grains();
    let d = g.pos[1] - g.pos[0];
    let n = d * (1.0 / d.norm());
    let un = 2.0 * R - d.norm();
    sim.step().unwrap();
    let f = sim.grains().force[1];
    let fn_ = f.dot(n);
    (fn_, (f - n * fn_).norm(), un)
}

/// The stiffness of a bonded pair in tension: CL's kn; HM's tangent stiffness `2 E* a` with
/// the contact radius `a` at the overlap where the bond formed.
fn tensile_stiffness(kind: LawKind, overlap_at_bond: f64) -> f64 {
    match kind {
        LawKind::Cl => 2.0 * YOUNG_PA * R * R / (2.0 * R),
        LawKind::Hm => {
            let e_star = YOUNG_PA / (2.0 * (1.0 - POISSON * POISSON));
            2.0 * e_star * (0.5 * R * overlap_at_bond).sqrt()
        }
    }
}

#[test]
fn a_bonded_pair_pulled_apart_holds_kn_un_until_c_r2_then_breaks_for_good() {
    for kind in [LawKind::Cl, LawKind::Hm] {
        let overlap0 = 1e-6;
        let mut sim = held_pair(kind, overlap0);
        let kt = tensile_stiffness(kind, overlap0);
        // A strength reached at a separation of 10 um, ten times the overlap at bonding.
        let cohesion_pa = kt * 1e-5 / (R * R);
        let adhesion = cohesion_pa * R * R;
        sim.set_cohesion_pa(cohesion_pa).unwrap();
        assert_eq!(sim.form_bonds(), 1);
        assert_eq!(sim.bond_count(), 1);
        let pull = Vec3::new(0.0, 0.0, 1e-3);
        let (mut max_tension, mut broke_at) = (0.0f64, None);
        for k in 0..2000 {
            let (fn_, _, un) = drive(&mut sim, pull);
            if sim.bond_count() == 0 {
                broke_at = Some((k, un));
                assert_eq!(fn_, 0.0, "{kind:?}: no force once the bond broke");
                break;
            }
            if un < 0.0 {
                let expected = kt * un;
                assert!(
                    (fn_ - expected).abs() <= 1e-9 * expected.abs(),
                    "{kind:?} step {k}: tension {fn_} N, expected kn un = {expected} N"
                );
                max_tension = max_tension.max(-fn_);
            }
        }
        let (_, un_break) = broke_at.unwrap_or_else(|| panic!("{kind:?}: the bond never broke"));
        // It broke in the first step whose tension exceeds the adhesion, not before.
        assert!(
            max_tension <= adhesion,
            "{kind:?}: held {max_tension} N > {adhesion} N"
        );
        assert!(
            kt * -un_break > adhesion,
            "{kind:?}: broke below its strength"
        );
        let step_tension = kt * pull.z * 1e-4;
        assert!(
            max_tension > adhesion - 1.01 * step_tension,
            "{kind:?}: broke at {max_tension} N, within one step of {adhesion} N expected"
        );
        // Pushed back into contact and pulled again: no bond re-forms, no tension.
        for _ in 0..200 {
            drive(&mut sim, -pull);
        }
        assert!(
            drive(&mut sim, Vec3::ZERO).0 > 0.0,
            "{kind:?}: back in compression"
        );
        for _ in 0..400 {
            let (fn_, _, _) = drive(&mut sim, pull);
            assert!(
                fn_ >= 0.0,
                "{kind:?}: a broken bond carries no tension ({fn_} N)"
            );
        }
        assert_eq!(sim.bond_count(), 0);
    }
}

#[test]
fn a_bond_adds_its_adhesion_to_the_shear_strength_once_then_friction_alone_holds() {
    for kind in [LawKind::Cl, LawKind::Hm] {
        let mut sim = held_pair(kind, 1e-6);
        let (fn0, _, _) = drive(&mut sim, Vec3::ZERO);
        let tan_mu = FRICTION_DEG.to_radians().tan();
        // An adhesion of about the frictional strength, so that both parts show.
        let cohesion_pa = tan_mu * fn0 / (R * R);
        let adhesion = cohesion_pa * R * R;
        sim.set_cohesion_pa(cohesion_pa).unwrap();
        sim.form_bonds();
        let slide = Vec3::new(1e-4, 0.0, 0.0);
        let (mut max_bonded, mut broke) = (0.0f64, false);
        for k in 0..1000 {
            let (fn_, ft, _) = drive(&mut sim, slide);
            if sim.bond_count() == 1 {
                assert!(!broke, "{kind:?}: a bond re-formed at step {k}");
                assert!(
                    ft <= (adhesion + tan_mu * fn_) * (1.0 + 1e-12),
                    "{kind:?} step {k}: Ft {ft} N above adhesion + tan(mu) Fn"
                );
                max_bonded = max_bonded.max(ft);
            } else {
                broke = true;
                let cap = tan_mu * fn_;
                assert!(
                    (ft - cap).abs() <= 1e-12 * cap,
                    "{kind:?} step {k}: after the break Ft {ft} N, expected tan(mu) Fn = {cap} N"
                );
            }
        }
        assert!(broke, "{kind:?}: the bond never broke in shear");
        assert!(
            max_bonded > 1.9 * tan_mu * fn0 * 0.98,
            "{kind:?}: the bonded strength {max_bonded} N shows the adhesion (2x friction here)"
        );
    }
}

#[test]
fn no_cohesion_forms_no_bond_and_a_negative_one_is_refused() {
    let mut sim = held_pair(LawKind::Cl, 1e-6);
    assert_eq!(sim.form_bonds(), 0);
    assert_eq!(sim.bond_count(), 0);
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let e = sim.set_cohesion_pa(bad).unwrap_err();
        assert!(e.contains("cohesion"), "{e}");
    }
    assert_eq!(sim.params().cohesion_pa, 0.0, "a refused value is not kept");
}

#[test]
fn bonds_survive_a_snapshot_and_resume_bit_identically() {
    let mut base = compacted_cl();
    base.set_cohesion_pa(2e5).unwrap();
    let formed = base.form_bonds();
    assert!(formed > 200, "bonds on the packing's contacts: {formed}");
    let rates = LoadingRates::default();
    let mut straight = base.clone();
    let all: Vec<_> = (0..3)
        .map(|_| {
            triaxial::shear_increment(&mut straight, 0.002, 1e5, &rates, &long_budget()).unwrap()
        })
        .collect();
    let mut first = base.clone();
    let head = triaxial::shear_increment(&mut first, 0.002, 1e5, &rates, &long_budget()).unwrap();
    let snap = first.snapshot();
    assert!(snap.array("contact_bond_adhesion").is_some());
    let mut resumed = Simulation::restore(&snap).unwrap();
    assert_eq!(resumed.bond_count(), first.bond_count());
    assert_eq!(resumed.snapshot(), snap);
    let tail: Vec<_> = (0..2)
        .map(|_| {
            triaxial::shear_increment(&mut resumed, 0.002, 1e5, &rates, &long_budget()).unwrap()
        })
        .collect();
    assert_eq!(vec![head].into_iter().chain(tail).collect::<Vec<_>>(), all);
    assert_eq!(resumed.snapshot(), straight.snapshot());
    // A state without bonds writes no bond arrays (its bytes are those of older versions).
    assert!(compacted_cl()
        .snapshot()
        .array("contact_bond_adhesion")
        .is_none());
}

#[test]
fn cohesion_raises_the_early_strength_and_its_bonds_break_as_the_sample_shears() {
    let rates = LoadingRates::default();
    let run = |cohesion_pa: f64| {
        let mut sim = compacted_cl();
        sim.set_cohesion_pa(cohesion_pa).unwrap();
        let formed = sim.form_bonds();
        let mut ratio = vec![];
        let mut bonds = vec![formed];
        for _ in 0..6 {
            let r =
                triaxial::shear_increment(&mut sim, 0.0025, 1e5, &rates, &long_budget()).unwrap();
            ratio.push(r.stress_ratio);
            bonds.push(sim.bond_count());
            assert!(
                ((r.sigma_r_pa - 1e5) / 1e5).abs() <= 1e-3,
                "lateral stress held"
            );
        }
        (ratio, bonds)
    };
    let (plain, none) = run(0.0);
    assert!(none.iter().all(|&b| b == 0));
    // C R^2 of the mean grain against its mean contact force at 100 kPa (~ sigma d^2 / 4 ~ 0.1 N).
    let (bonded, bonds) = run(2e5);
    let peak = |q: &[f64]| q.iter().cloned().fold(0.0, f64::max);
    assert!(
        peak(&bonded) > peak(&plain) + 0.1,
        "bonded peak {} vs {}",
        peak(&bonded),
        peak(&plain)
    );
    assert!(
        bonds.windows(2).all(|w| w[1] <= w[0]),
        "bonds only break: {bonds:?}"
    );
    assert!(bonds[6] < bonds[0], "some bonds break in shear: {bonds:?}");
}
