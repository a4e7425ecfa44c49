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
    breaks_in_tension, elastic_plastic_moments, tangential_force, ContactLaw, ContactResponse,
    PairGeometry, PairMotion,
};
use crate::dem::contacts::ContactHistory;
use crate::dem::lanes::Real;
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
    pub fn kn<R: Real>(&self, r1: R, r2: R) -> R {
        R::splat(2.0 * self.young_pa) * r1 * r2 / (r1 + r2)
    }
}

impl ContactLaw for LinearMoment {
    #[inline(always)]
    fn pair_scalar<R: Real>(&self, r1: R, r2: R, _overlap: R) -> R {
        self.kn(r1, r2)
    }

    #[inline(always)]
    fn interact<R: Real>(
        &self,
        g: &PairGeometry<R>,
        m: &PairMotion<R>,
        h: &mut ContactHistory<R>,
    ) -> ContactResponse<R> {
        let n = g.normal;
        let kn = g.law_scalar;
        let ks = R::splat(self.stiffness_ratio) * kn;
        // Negative only for a bonded pair pulled apart.
        let fn_ = kn * g.overlap;
        let broken = breaks_in_tension(fn_, &h.bond);
        let tan_friction = R::splat(self.tan_friction);
        let (fn_, slip_dissipated) = tangential_force(h, n, m, ks, fn_, tan_friction);
        // Moments (always on for CL: always_use_moment_law).
        let kr = R::splat(self.beta_m) * ks * g.r1 * g.r2;
        let ktw = kr;
        let m_max = R::splat(self.eta_m) * g.r1.min(g.r2) * fn_.abs();
        let moment_dissipated = elastic_plastic_moments(h, n, m, kr, ktw, m_max, m_max);
        let response = ContactResponse {
            force: n * fn_ + h.shear_force,
            normal_force: fn_,
            moment: h.bend_moment + n * h.twist_moment,
            kn,
            ks,
            kr,
            ktw,
            slip_dissipated,
            moment_dissipated,
        };
        *h = h.cleared_where(broken);
        response.zeroed_where(broken)
    }

    #[inline(always)]
    fn normal_force<R: Real>(&self, g: &PairGeometry<R>) -> R {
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
