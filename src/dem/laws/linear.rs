//! CL: the classical linear law with rolling and twisting resistance, and the optional fragile
//! cohesive bonds of YADE's `CohFrictMat`.
//!
//! Matches YADE 2023.02a `Ip2_CohFrictMat_CohFrictMat_CohFrictPhys::go` and
//! `Law2_ScGeom6D_CohFrictPhys_CohesionMoment::go` (pkg/dem/CohesiveFrictionalContactLaw.cpp)
//! with `isCohesive=False`, `momentRotationLaw=True`, `always_use_moment_law=True`,
//! `useIncrementalForm=True`, one material for all grains:
//! - `kn = 2 E R1 R2 / (R1 + R2)` (YADE: harmonic average `2 Ea Da Eb Db / (Ea Da + Eb Db)`);
//! - `ks = nu kn` (nu is the ks/kn ratio, YADE's `poisson` as this Ip2 reads it);
//! - `kr = ktw = beta_m ks R1 R2` (`alphaKr`, `alphaKtw`);
//! - `Fn = kn un`; without a bond, tension ends the contact, which the engine does by dropping
//!   pairs that stop overlapping; a bonded pair (`isCohesive=True`, `setCohesionNow` at the end
//!   of the compaction) holds tension up to its adhesion `C min(R1, R2)^2`, and its shear
//!   strength is adhesion + `tan(mu) Fn`; exceeding either breaks the bond for good
//!   ([`super::slip_with_bond`], [`super::breaks_in_tension`]);
//! - incremental tangential force `Fs <- rotate(Fs) - ks dus`, capped at `tan(mu) Fn`;
//! - incremental bending `Mb <- rotate(Mb) - kr dtheta_bend`, twisting `Mt <- Mt - ktw
//!   dtheta_twist`, each capped at `eta_m min(R1, R2) |Fn|` (`maxRollPl = min(etaRoll Da,
//!   etaRoll Db)`, `maxTwistPl` likewise; YADE takes the norm of the normal force).

use super::{
    breaks_in_tension, carry_in_plane, elastic_plastic_moments, slip_with_bond, spring_dissipation,
    ContactLaw, ContactResponse, PairGeometry, PairMotion,
};
use crate::dem::contacts::ContactHistory;
use crate::dem::params::MicroParams;

/// The CL law (linear normal and tangential springs, Coulomb slip, rolling/twisting springs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearMoment {
    /// Young's modulus E [Pa].
    pub young_pa: f64,
    /// ks/kn.
    pub stiffness_ratio: f64,
    /// beta_m (dimensionless).
    pub beta_m: f64,
    /// eta_m (dimensionless).
    pub eta_m: f64,
    /// tan(mu).
    pub tan_friction: f64,
}

impl LinearMoment {
    /// The CL law for the given micro-parameters (assumed validated).
    pub fn new(p: &MicroParams) -> LinearMoment {
        LinearMoment {
            young_pa: p.young_pa,
            stiffness_ratio: p.poisson,
            beta_m: p.rolling_stiffness,
            eta_m: p.rolling_strength,
            tan_friction: p.friction_deg.to_radians().tan(),
        }
    }

    /// Normal stiffness of a pair [N/m].
    #[inline(always)]
    pub fn kn(&self, r1: f64, r2: f64) -> f64 {
        2.0 * self.young_pa * r1 * r2 / (r1 + r2)
    }
}

impl ContactLaw for LinearMoment {
    #[inline(always)]
    fn pair_scalar(&self, r1: f64, r2: f64, _overlap: f64) -> f64 {
        self.kn(r1, r2)
    }

    #[inline(always)]
    fn interact(
        &self,
        g: &PairGeometry,
        m: &PairMotion,
        h: &mut ContactHistory,
    ) -> ContactResponse {
        let n = g.normal;
        let kn = g.law_scalar;
        let ks = self.stiffness_ratio * kn;
        // Negative only for a bonded pair pulled apart.
        let fn_ = kn * g.overlap;
        if breaks_in_tension(fn_, &h.bond) {
            *h = ContactHistory::default();
            return ContactResponse::default();
        }
        // Tangential force: carry with the contact frame, add the elastic increment, cap.
        let mut fs = carry_in_plane(h.shear_force, n, m) - m.shear_increment * ks;
        let (slipped, fn_) = slip_with_bond(&mut fs, fn_, self.tan_friction, &mut h.bond);
        let slip_dissipated = if slipped {
            spring_dissipation(h.shear_force, fs, m.shear_increment, ks)
        } else {
            0.0
        };
        h.shear_force = fs;
        // Moments (always on for CL: always_use_moment_law).
        let kr = self.beta_m * ks * g.r1 * g.r2;
        let ktw = kr;
        let m_max = self.eta_m * g.r1.min(g.r2) * fn_.abs();
        let moment_dissipated = elastic_plastic_moments(h, n, m, kr, ktw, m_max, m_max);
        ContactResponse {
            force: n * fn_ + fs,
            normal_force: fn_,
            moment: h.bend_moment + n * h.twist_moment,
            kn,
            ks,
            kr,
            ktw,
            slip_dissipated,
            moment_dissipated,
        }
    }

    fn normal_force(&self, g: &PairGeometry) -> f64 {
        self.kn(g.r1, g.r2) * g.overlap
    }

    fn elastic_energy(&self, g: &PairGeometry, h: &ContactHistory) -> f64 {
        // YADE Law2_ScGeom6D_CohFrictPhys_CohesionMoment::totalElastEnergy: F^2/(2k) per spring.
        let kn = self.kn(g.r1, g.r2);
        let ks = self.stiffness_ratio * kn;
        let kr = self.beta_m * ks * g.r1 * g.r2;
        let fn_ = kn * g.overlap;
        let mut e = 0.5 * fn_ * g.overlap; // also a bond's tension: kn un^2 / 2
        if ks > 0.0 {
            e += 0.5 * h.shear_force.norm2() / ks;
        }
        if kr > 0.0 {
            e += 0.5 * (h.bend_moment.norm2() + h.twist_moment * h.twist_moment) / kr;
        }
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::math::Vec3;

    fn geom(overlap: f64) -> PairGeometry {
        let law = LinearMoment::new(&MicroParams::YADE_CL);
        PairGeometry {
            normal: Vec3::new(0.0, 0.0, 1.0),
            overlap,
            r1: 0.002,
            r2: 0.003,
            law_scalar: law.pair_scalar(0.002, 0.003, overlap),
        }
    }

    fn still() -> PairMotion {
        PairMotion {
            shear_increment: Vec3::ZERO,
            rotation_increment: Vec3::ZERO,
            normal_turn: Vec3::ZERO,
            twist_turn: 0.0,
        }
    }

    #[test]
    fn normal_force_is_kn_times_overlap_with_yade_kn() {
        let law = LinearMoment::new(&MicroParams::YADE_CL);
        let mut h = ContactHistory::default();
        let r = law.interact(&geom(1e-6), &still(), &mut h);
        let kn = 2.0 * 4e9 * 0.002 * 0.003 / 0.005;
        assert!((r.kn - kn).abs() < 1e-6 * kn);
        assert!((r.normal_force - kn * 1e-6).abs() < 1e-9 * kn);
        assert!((r.ks - 0.33 * kn).abs() < 1e-6 * kn);
        assert!((r.kr - 0.13 * 0.33 * kn * 0.002 * 0.003).abs() < 1e-9 * r.kr);
        assert_eq!(r.force, Vec3::new(0.0, 0.0, kn * 1e-6));
    }

    #[test]
    fn twisting_is_capped_at_eta_min_radius_fn_and_dissipates() {
        let law = LinearMoment::new(&MicroParams::YADE_CL);
        let mut h = ContactHistory::default();
        let g = geom(1e-6);
        let mut m = still();
        m.rotation_increment = Vec3::new(0.0, 0.0, 1e-3);
        let mut total_d = 0.0;
        let mut last = ContactResponse::default();
        for _ in 0..200 {
            last = law.interact(&g, &m, &mut h);
            total_d += last.moment_dissipated;
        }
        let cap = 0.13 * 0.002 * last.normal_force;
        assert!(
            (h.twist_moment + cap).abs() < 1e-12 * cap,
            "{} vs {}",
            h.twist_moment,
            cap
        );
        assert!(total_d > 0.0);
    }
}
