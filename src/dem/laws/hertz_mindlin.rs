//! HM: Hertz normal force, Mindlin no-slip tangential stiffness, Coulomb slip, and rolling and
//! twisting resistance.
//!
//! Matches YADE 2023.02a `Ip2_FrictMat_FrictMat_MindlinPhys::go` and
//! `Law2_ScGeom_MindlinPhys_Mindlin::go` (pkg/dem/HertzMindlin.cpp) without adhesion and without
//! viscous damping (`betan = betas = 0`), one material for all grains:
//! - `E* = E / (2 (1 - nu^2))` (YADE: `Ea Eb / ((1 - Va^2) Eb + (1 - Vb^2) Ea)`),
//!   `G = E / (2 (1 + nu))`, `R* = R1 R2 / (R1 + R2)`;
//! - `Fn = kno un^1.5` with `kno = 4/3 E* sqrt(R*)`; tangent `kn = 3/2 kno sqrt(un)` (what YADE
//!   hands to GlobalStiffnessTimeStepper);
//! - `ks = kso sqrt(un)` with `kso = 2 sqrt(4 R*) G / (2 - nu)`;
//! - incremental tangential force `Fs <- rotate(Fs) - ks dus`, capped at `tan(mu) |Fn|`;
//! - moments (`includeMoment=True`): `Mb <- rotate(Mb) - kr dtheta_bend`,
//!   `Mt <- rotate(Mt) - ktw dtheta_twist`. In [`MomentMode::YadeCompatible`] `kr = krot`,
//!   `ktw = ktwist` are the absolute constants `beta_m`, only `Mb` is capped, at
//!   `maxBendPl |Fn|` with `maxBendPl = eta Rmean`, `Rmean = (R1 + R2)/2`, and not at all when
//!   eta = 0 (`if (MomentMax > 0)`). In [`MomentMode::Scaled`] (demcal's default) the moments
//!   follow the CL definitions with the current Mindlin `ks`: `kr = ktw = beta_m ks R1 R2`, both
//!   capped at `eta_m min(R1, R2) Fn`.
//! - cohesive bonds (demcal's, YADE's HM has none): the rules of CL's `CohFrictMat` bonds
//!   (adhesion `C min(R1, R2)^2` in tension and in shear, fragile). A bonded pair pulled apart
//!   is a linear spring with the Hertz and Mindlin tangent stiffnesses it had when the bond
//!   formed (`kn = 2 E* a_b`, `ks = 4 G/(2 - nu) a_b`, `a_b` the contact radius then), since the
//!   Hertz stiffness vanishes at zero overlap. Moment caps use |Fn|, as YADE's cohesive law.

use super::{
    breaks_in_tension, elastic_plastic_moments, tangential_force, ContactLaw, ContactResponse,
    PairGeometry, PairMotion,
};
use crate::dem::contacts::ContactHistory;
use crate::dem::lanes::Real;
use crate::dem::params::{MicroParams, MomentMode};

/// The HM law.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HertzMindlin {
    /// Effective modulus E* = E / (2 (1 - nu^2)) [Pa].
    pub e_star: f64,
    /// 4 G / (2 - nu) [Pa], so that ks = this times the contact radius sqrt(R* un).
    pub shear_coeff: f64,
    /// beta_m.
    pub beta_m: f64,
    /// eta_m.
    pub eta_m: f64,
    /// tan(mu).
    pub tan_friction: f64,
    /// Moment law definition.
    pub moment_mode: MomentMode,
}

impl HertzMindlin {
    /// The HM law for the given micro-parameters (assumed validated).
    pub fn new(p: &MicroParams, moment_mode: MomentMode) -> HertzMindlin {
        let nu = p.poisson;
        let g = p.young_pa / (2.0 * (1.0 + nu));
        HertzMindlin {
            e_star: p.young_pa / (2.0 * (1.0 - nu * nu)),
            shear_coeff: 4.0 * g / (2.0 - nu),
            beta_m: p.rolling_stiffness,
            eta_m: p.rolling_strength,
            tan_friction: p.friction_deg.to_radians().tan(),
            moment_mode,
        }
    }

    /// Hertz coefficient kno = 4/3 E* sqrt(R*) of a pair [N/m^1.5] (Fn = kno un^1.5).
    pub fn kno(&self, r1: f64, r2: f64) -> f64 {
        4.0 / 3.0 * self.e_star * (r1 * r2 / (r1 + r2)).sqrt()
    }

    /// (kr, ktw, bending cap, twisting cap) for the given tangential stiffness and normal force;
    /// a cap of +infinity means uncapped.
    #[inline(always)]
    fn moment_constants<R: Real>(&self, g: &PairGeometry<R>, ks: R, fn_: R) -> (R, R, R, R) {
        match self.moment_mode {
            MomentMode::YadeCompatible => {
                let cap = R::splat(self.eta_m * 0.5) * (g.r1 + g.r2) * fn_.abs();
                let cap = R::select(cap.is_gt(R::splat(0.0)), cap, R::splat(f64::INFINITY));
                let beta = R::splat(self.beta_m);
                (beta, beta, cap, R::splat(f64::INFINITY))
            }
            MomentMode::Scaled => {
                let kr = R::splat(self.beta_m) * ks * g.r1 * g.r2;
                let cap = R::splat(self.eta_m) * g.r1.min(g.r2) * fn_.abs();
                (kr, kr, cap, cap)
            }
        }
    }
}

impl ContactLaw for HertzMindlin {
    #[inline(always)]
    fn pair_scalar<R: Real>(&self, r1: R, r2: R, overlap: R) -> R {
        (r1 * r2 / (r1 + r2) * overlap).sqrt()
    }

    #[inline(always)]
    fn interact<R: Real>(
        &self,
        g: &PairGeometry<R>,
        m: &PairMotion<R>,
        h: &mut ContactHistory<R>,
    ) -> ContactResponse<R> {
        let n = g.normal;
        // For a bonded pair pulled apart, `a` is the contact radius when the bond formed.
        let a = g.law_scalar;
        let fn_ = self.normal_force(g);
        let broken = breaks_in_tension(fn_, &h.bond);
        let kn = R::splat(2.0 * self.e_star) * a;
        let ks = R::splat(self.shear_coeff) * a;
        let tan_friction = R::splat(self.tan_friction);
        let (fn_, slip_dissipated) = tangential_force(h, n, m, ks, fn_, tan_friction);
        let (kr, ktw, bend_cap, twist_cap) = self.moment_constants(g, ks, fn_);
        let moment_dissipated = elastic_plastic_moments(h, n, m, kr, ktw, bend_cap, twist_cap);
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
        let hertz = R::splat(4.0 / 3.0 * self.e_star) * g.law_scalar * g.overlap;
        // A bond's tension: the tangent stiffness at formation.
        let tension = R::splat(2.0 * self.e_star) * g.law_scalar * g.overlap;
        R::select(g.overlap.is_ge(R::splat(0.0)), hertz, tension)
    }

    fn elastic_energy(&self, g: &PairGeometry, h: &ContactHistory) -> f64 {
        // Normal: integral of kno u^1.5 = 2/5 kno un^2.5 = 2/5 Fn un (YADE normElastEnergy).
        // Tangential and moments: F^2/(2k) with the current tangent stiffnesses (YADE integrates
        // the tangential energy incrementally instead; both agree while ks changes slowly).
        let a = g.law_scalar;
        let fn_ = self.normal_force(g);
        let ks = self.shear_coeff * a;
        // Hertz: 2/5 Fn un; a bond's linear tension: Fn un / 2.
        let mut e = if g.overlap >= 0.0 { 0.4 } else { 0.5 } * fn_ * g.overlap;
        if ks > 0.0 {
            e += 0.5 * h.shear_force.norm2() / ks;
        }
        let (kr, ktw, _, _) = self.moment_constants(g, ks, fn_);
        if kr > 0.0 {
            e += 0.5 * h.bend_moment.norm2() / kr;
        }
        if ktw > 0.0 {
            e += 0.5 * h.twist_moment * h.twist_moment / ktw;
        }
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::math::Vec3;

    #[test]
    fn hertz_force_and_mindlin_stiffness_match_yade_formulas() {
        let p = MicroParams::YADE_HM;
        let law = HertzMindlin::new(&p, MomentMode::YadeCompatible);
        let (r1, r2, un) = (0.002, 0.004, 3e-6);
        let g = PairGeometry {
            normal: Vec3::new(1.0, 0.0, 0.0),
            overlap: un,
            r1,
            r2,
            law_scalar: law.pair_scalar(r1, r2, un),
        };
        let m = PairMotion {
            shear_increment: Vec3::ZERO,
            rotation_increment: Vec3::ZERO,
            normal_turn: Vec3::ZERO,
            twist_turn: 0.0,
        };
        let r = law.interact(&g, &m, &mut ContactHistory::default());
        // YADE: E = Ea Eb / ((1-Va^2) Eb + (1-Vb^2) Ea), Kno = 4/3 E sqrt(R), Kso = 2 sqrt(4R) G/(2-V).
        let e = p.young_pa * p.young_pa / (2.0 * (1.0 - p.poisson * p.poisson) * p.young_pa);
        let rs = r1 * r2 / (r1 + r2);
        let kno = 4.0 / 3.0 * e * rs.sqrt();
        let gmod = p.young_pa / (2.0 * (1.0 + p.poisson));
        let kso = 2.0 * (4.0 * rs).sqrt() * gmod / (2.0 - p.poisson);
        assert!((r.normal_force - kno * un.powf(1.5)).abs() < 1e-12 * r.normal_force);
        assert!((r.kn - 1.5 * kno * un.sqrt()).abs() < 1e-12 * r.kn);
        assert!((r.ks - kso * un.sqrt()).abs() < 1e-12 * r.ks);
        assert_eq!(r.kr, 0.148);
        assert_eq!(r.ktw, 0.148);
    }
}
