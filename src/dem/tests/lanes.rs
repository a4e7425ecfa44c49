//! The contact laws in lanes give the bytes of the laws on one contact (`dem::lanes`).
//!
//! Random contacts in every regime a law has (sticking, sliding, moments at their caps, a bond
//! holding, a bond breaking in shear or in tension, a fresh contact with no history), four at a
//! time: each lane's response and history must be the scalar law's, bit for bit.

use crate::dem::contacts::{Bond, ContactHistory};
use crate::dem::lanes::{F4, LANES};
use crate::dem::laws::PairMotion;
use crate::dem::laws::{ContactLaw, ContactResponse, HertzMindlin, LinearMoment, PairGeometry};
use crate::dem::math::Vec3;
use crate::dem::params::{MicroParams, MomentMode};
use crate::rng::Rng;

/// One random contact: radii around 1 mm, overlaps from separation (bonded pairs only) to 2 %,
/// motions from none to large enough to slide and to reach the moment caps.
fn random_contact(rng: &mut Rng, law_scalar: impl Fn(f64, f64, f64) -> f64) -> Case {
    let r1 = 1e-3 * rng.uniform_in(0.6, 1.4);
    let r2 = 1e-3 * rng.uniform_in(0.6, 1.4);
    let regime = (rng.uniform() * 6.0) as u32;
    let bonded = regime >= 3;
    let overlap = if regime == 4 {
        -1e-5 * rng.uniform() // a bonded pair pulled apart
    } else {
        2e-5 * rng.uniform()
    };
    let v = |rng: &mut Rng| Vec3::new(rng.normal(), rng.normal(), rng.normal());
    let normal = {
        let n = v(rng);
        n * (1.0 / n.norm())
    };
    let in_plane = |w: Vec3| w - normal * w.dot(normal);
    let scale = if regime == 0 {
        0.0
    } else {
        10f64.powf(-9.0 + 3.0 * regime as f64 / 5.0)
    };
    let motion = PairMotion {
        shear_increment: in_plane(v(rng)) * scale,
        rotation_increment: v(rng) * (scale * 1e3),
        normal_turn: v(rng) * (scale * 1e2),
        twist_turn: scale * 1e2 * (2.0 * rng.uniform() - 1.0),
    };
    let fresh = regime == 0;
    let hist = ContactHistory {
        shear_force: if fresh {
            Vec3::ZERO
        } else {
            in_plane(v(rng)) * 0.3
        },
        bend_moment: if fresh {
            Vec3::ZERO
        } else {
            in_plane(v(rng)) * 1e-4
        },
        twist_moment: if fresh { 0.0 } else { 1e-4 * rng.normal() },
        bond: if bonded {
            Bond {
                adhesion: 0.05 * rng.uniform(),
                law_scalar: law_scalar(r1, r2, 1e-6),
            }
        } else {
            Bond::default()
        },
    };
    let law_scalar = hist
        .bond
        .pair_scalar(overlap, law_scalar(r1, r2, overlap.max(0.0)));
    Case {
        geom: PairGeometry {
            normal,
            overlap,
            r1,
            r2,
            law_scalar,
        },
        motion,
        hist,
    }
}

struct Case {
    geom: PairGeometry,
    motion: PairMotion,
    hist: ContactHistory,
}

fn lanes_of(cases: &[Case]) -> (PairGeometry<F4>, PairMotion<F4>, ContactHistory<F4>) {
    let f = |g: &dyn Fn(&Case) -> f64| F4(std::array::from_fn(|l| g(&cases[l])));
    let v = |g: &dyn Fn(&Case) -> Vec3| {
        let mut out = Vec3::<F4>::default();
        for (l, c) in cases.iter().enumerate() {
            out.set_lane(l, g(c));
        }
        out
    };
    let geom = PairGeometry {
        normal: v(&|c| c.geom.normal),
        overlap: f(&|c| c.geom.overlap),
        r1: f(&|c| c.geom.r1),
        r2: f(&|c| c.geom.r2),
        law_scalar: f(&|c| c.geom.law_scalar),
    };
    let motion = PairMotion {
        shear_increment: v(&|c| c.motion.shear_increment),
        rotation_increment: v(&|c| c.motion.rotation_increment),
        normal_turn: v(&|c| c.motion.normal_turn),
        twist_turn: f(&|c| c.motion.twist_turn),
    };
    let mut hist = ContactHistory::<F4>::default();
    for (l, c) in cases.iter().enumerate() {
        hist.set_lane(l, &c.hist);
    }
    (geom, motion, hist)
}

/// Bits of every number, so that -0.0 and 0.0 (or two NaNs) are told apart.
fn bits(r: &ContactResponse, h: &ContactHistory) -> Vec<u64> {
    let v = |x: Vec3| [x.x.to_bits(), x.y.to_bits(), x.z.to_bits()];
    let mut b = Vec::new();
    b.extend(v(r.force));
    b.extend(v(r.moment));
    for x in [
        r.normal_force,
        r.kn,
        r.ks,
        r.kr,
        r.ktw,
        r.slip_dissipated,
        r.moment_dissipated,
        h.twist_moment,
        h.bond.adhesion,
        h.bond.law_scalar,
    ] {
        b.push(x.to_bits());
    }
    b.extend(v(h.shear_force));
    b.extend(v(h.bend_moment));
    b
}

/// Runs `quads` groups of four random contacts through the law in lanes and one by one;
/// returns how many contacts slid, reached a moment cap and lost their bond, so the caller can
/// check that every regime was exercised.
fn lanes_match_scalar<L: ContactLaw>(law: &L, quads: usize, seed: u64) -> [usize; 3] {
    let mut rng = Rng::seed_from(seed);
    let mut seen = [0; 3];
    for _ in 0..quads {
        let cases: Vec<Case> = (0..LANES)
            .map(|_| random_contact(&mut rng, |r1, r2, un| law.pair_scalar(r1, r2, un)))
            .collect();
        let (geom, motion, mut hist) = lanes_of(&cases);
        let lanes = law.interact(&geom, &motion, &mut hist);
        for (l, c) in cases.iter().enumerate() {
            let mut h = c.hist;
            let one = law.interact(&c.geom, &c.motion, &mut h);
            assert_eq!(
                bits(&lanes.lane(l), &hist.lane(l)),
                bits(&one, &h),
                "lane {l} differs from the scalar law for {:?}",
                c.geom
            );
            seen[0] += (one.slip_dissipated != 0.0) as usize;
            seen[1] += (one.moment_dissipated != 0.0) as usize;
            seen[2] += (c.hist.bond.adhesion > 0.0 && h.bond.adhesion == 0.0) as usize;
        }
    }
    seen
}

fn every_regime(seen: [usize; 3]) {
    assert!(
        seen.iter().all(|&k| k > 20),
        "slid, capped, broke: {seen:?}"
    );
}

#[test]
fn hm_in_lanes_gives_the_bytes_of_hm_on_one_contact_in_both_moment_laws() {
    let p = MicroParams::YADE_HM;
    for (mode, seed) in [(MomentMode::Scaled, 1), (MomentMode::YadeCompatible, 2)] {
        every_regime(lanes_match_scalar(&HertzMindlin::new(&p, mode), 500, seed));
    }
}

#[test]
fn cl_in_lanes_gives_the_bytes_of_cl_on_one_contact() {
    let law = LinearMoment::new(&MicroParams::YADE_CL);
    every_regime(lanes_match_scalar(&law, 500, 3));
}
