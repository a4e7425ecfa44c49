//! Contact laws behind one trait.
//!
//! The engine computes the contact geometry and the relative motion of the step (shared by every
//! law, as YADE's `Ig2_Sphere_Sphere_ScGeom` is) and hands them to a [`ContactLaw`], which
//! updates the contact history and returns the force, the moment, its tangent stiffnesses (for
//! the time step) and what it dissipated.
//!
//! Adding a law (cohesion, breakage, ...) is a new file with a type implementing
//! [`ContactLaw`], plus one variant in [`Law`] and its arm in [`Law::dispatch`]-style matches
//! (`Law::name`, `Law::from_params`): the hot loop is generic over the law, so each law is
//! compiled into its own monomorphic loop without dynamic dispatch per contact.

pub mod hertz_mindlin;
pub mod linear;

pub use hertz_mindlin::HertzMindlin;
pub use linear::LinearMoment;

use super::contacts::{Bond, ContactHistory};
use super::lanes::{Real, F4};
use super::math::Vec3;
use super::params::{LawKind, MicroParams, MomentMode};

/// Geometry of a touching pair at the current positions (YADE `ScGeom`), of one contact or of
/// several in lanes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairGeometry<R = f64> {
    /// Unit normal from grain 1 to grain 2.
    pub normal: Vec3<R>,
    /// Overlap `r1 + r2 - distance` [m], > 0.
    pub overlap: R,
    /// Radius of grain 1 [m].
    pub r1: R,
    /// Radius of grain 2 [m].
    pub r2: R,
    /// The law's own per-contact scalar from [`ContactLaw::pair_scalar`].
    pub law_scalar: R,
}

/// Relative motion of the pair during the last step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairMotion<R = f64> {
    /// Tangential relative displacement of grain 2 with respect to grain 1 at the contact point
    /// during the step [m] (YADE `ScGeom::shearIncrement`, ratcheting-free form).
    pub shear_increment: Vec3<R>,
    /// Relative rotation `(w2 - w1) dt` [rad] (YADE `ScGeom::getRelAngVel` times dt).
    pub rotation_increment: Vec3<R>,
    /// Rotation of the contact normal during the step, `n_old x n_new` [rad]
    /// (YADE `ScGeom::orthonormal_axis`).
    pub normal_turn: Vec3<R>,
    /// Spin of the contact frame about the normal, `dt/2 n.(w1 + w2)` [rad]
    /// (YADE `ScGeom::twist_axis` is this times the normal).
    pub twist_turn: R,
}

/// What a law returns for one touching pair (or for each lane).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactResponse<R = f64> {
    /// Contact force on grain 2, normal plus tangential [N]; grain 1 gets the opposite.
    pub force: Vec3<R>,
    /// Magnitude of the normal force [N] (>= 0, no tension).
    pub normal_force: R,
    /// Contact moment on grain 2 (bending plus twisting) [N m]; grain 1 gets the opposite.
    pub moment: Vec3<R>,
    /// Tangent normal stiffness [N/m] (for the time step).
    pub kn: R,
    /// Tangent tangential stiffness [N/m].
    pub ks: R,
    /// Bending stiffness [N m/rad].
    pub kr: R,
    /// Twisting stiffness [N m/rad].
    pub ktw: R,
    /// Energy dissipated this step by sliding at the Coulomb limit [J].
    pub slip_dissipated: R,
    /// Energy dissipated this step at the rolling and twisting limits [J].
    pub moment_dissipated: R,
}

impl<R: Real> ContactResponse<R> {
    /// The response with the lanes where `m` holds zeroed (a contact that ended this step).
    #[inline(always)]
    pub fn zeroed_where(self, m: R::Mask) -> ContactResponse<R> {
        let z = R::splat(0.0);
        let zv = Vec3::splat(z);
        ContactResponse {
            force: Vec3::select(m, zv, self.force),
            normal_force: R::select(m, z, self.normal_force),
            moment: Vec3::select(m, zv, self.moment),
            kn: R::select(m, z, self.kn),
            ks: R::select(m, z, self.ks),
            kr: R::select(m, z, self.kr),
            ktw: R::select(m, z, self.ktw),
            slip_dissipated: R::select(m, z, self.slip_dissipated),
            moment_dissipated: R::select(m, z, self.moment_dissipated),
        }
    }
}

impl ContactResponse<F4> {
    /// The response of lane `l`.
    pub fn lane(&self, l: usize) -> ContactResponse {
        ContactResponse {
            force: self.force.lane(l),
            normal_force: self.normal_force.0[l],
            moment: self.moment.lane(l),
            kn: self.kn.0[l],
            ks: self.ks.0[l],
            kr: self.kr.0[l],
            ktw: self.ktw.0[l],
            slip_dissipated: self.slip_dissipated.0[l],
            moment_dissipated: self.moment_dissipated.0[l],
        }
    }
}

/// A contact law: history update, force and moment for one touching pair.
///
/// [`ContactLaw::pair_scalar`], [`ContactLaw::interact`] and [`ContactLaw::normal_force`] are
/// generic over [`Real`]: the force pass runs them on four contacts at once, everything else on
/// one. They must therefore be branch-free in the values (branches become masks and
/// [`Real::select`]).
pub trait ContactLaw {
    /// A scalar of the pair the law needs, computed by the engine with the distance, where its
    /// divisions and square roots run in lanes (e.g. HM's contact radius `sqrt(R* un)`, CL's
    /// `kn`). Handed back in [`PairGeometry::law_scalar`].
    fn pair_scalar<R: Real>(&self, r1: R, r2: R, overlap: R) -> R;

    /// Updates `hist` for the step and returns the contact response.
    fn interact<R: Real>(
        &self,
        g: &PairGeometry<R>,
        m: &PairMotion<R>,
        hist: &mut ContactHistory<R>,
    ) -> ContactResponse<R>;

    /// Elastic energy stored in the contact (normal, tangential, bending, twisting) [J].
    fn elastic_energy(&self, g: &PairGeometry, hist: &ContactHistory) -> f64;

    /// Normal force magnitude at this geometry [N] (for measures outside the force pass).
    fn normal_force<R: Real>(&self, g: &PairGeometry<R>) -> R;
}

/// Carries a tangent-plane vector of the contact history with the rotating contact frame.
///
/// YADE's `ScGeom::rotate` applies the rotation `theta = n_old x n_new + dt/2 n.(w1 + w2) n`
/// to first order (`v -= v x orthonormal_axis; v -= v x twist_axis`), which lengthens the vector
/// by a factor 1 + theta^2/2 per step. Here the same rotation is applied to second order,
/// `v + theta x v + 1/2 theta x (theta x v)` (length kept to O(theta^4)), and the result is
/// projected onto the current contact plane, so a pair in rigid rotation carries its tangential
/// force without spurious growth or normal component.
#[inline(always)]
pub fn carry_in_plane<R: Real>(v: Vec3<R>, normal: Vec3<R>, m: &PairMotion<R>) -> Vec3<R> {
    let theta = m.normal_turn + normal * m.twist_turn;
    let tv = theta.cross(v);
    let w = v + tv + theta.cross(tv) * R::splat(0.5);
    w - normal * w.dot(normal)
}

/// Scales `v` back to length `max` when it is longer (`|v|^2 > max^2`); returns where it did.
#[inline(always)]
pub fn cap_length<R: Real>(v: &mut Vec3<R>, max: R) -> R::Mask {
    let l2 = v.norm2();
    let over = l2.is_gt(max * max);
    *v = Vec3::select(over, *v * (max / l2.sqrt()), *v);
    over
}

/// The incremental elastic-plastic rolling and twisting moments both laws share (YADE
/// `Law2_ScGeom6D_CohFrictPhys_CohesionMoment` and `Law2_ScGeom_MindlinPhys_Mindlin` with
/// moments): the bending moment is carried in the contact plane and grows by -kr times the
/// relative bending rotation, the twisting moment by -ktw times the twist, each capped at its
/// limit (`f64::INFINITY`: uncapped). Updates `h`; returns the energy the caps dissipated.
#[inline(always)]
pub fn elastic_plastic_moments<R: Real>(
    h: &mut ContactHistory<R>,
    n: Vec3<R>,
    m: &PairMotion<R>,
    kr: R,
    ktw: R,
    bend_cap: R,
    twist_cap: R,
) -> R {
    let zero = R::splat(0.0);
    let d_twist = m.rotation_increment.dot(n);
    let d_bend = m.rotation_increment - n * d_twist;
    let mut mb = carry_in_plane(h.bend_moment, n, m) - d_bend * kr;
    let mt = h.twist_moment - ktw * d_twist;
    let bent = cap_length(&mut mb, bend_cap);
    let dissipated = R::select(
        bent,
        spring_dissipation(h.bend_moment, mb, d_bend, kr),
        zero,
    );
    let twisted = mt.abs().is_gt(twist_cap);
    let capped = twist_cap.copysign(mt);
    let twist_dissipated = spring_dissipation(
        Vec3::new(h.twist_moment, zero, zero),
        Vec3::new(capped, zero, zero),
        Vec3::new(d_twist, zero, zero),
        ktw,
    );
    h.bend_moment = mb;
    h.twist_moment = R::select(twisted, capped, mt);
    R::select(twisted, dissipated + twist_dissipated, dissipated)
}

/// Coulomb slip of a contact that may carry a bond (YADE
/// `Law2_ScGeom6D_CohFrictPhys_CohesionMoment::go`, `fragile`): caps the trial tangential
/// force `fs` at `max(0, adhesion + tan(mu) Fn)`. When that is exceeded a holding bond breaks
/// and the cap falls to the frictional `max(0, tan(mu) Fn)`; a pair in tension then gets no
/// normal force in this step (YADE zeroes it). Returns where the contact slipped and the
/// normal force to apply. Without a bond (`Fn >= 0`, adhesion 0) this is [`cap_length`] at
/// `tan(mu) Fn`, to the bit.
#[inline(always)]
pub fn slip_with_bond<R: Real>(
    fs: &mut Vec3<R>,
    fn_: R,
    tan_friction: R,
    bond: &mut Bond<R>,
) -> (R::Mask, R) {
    let zero = R::splat(0.0);
    let cap = (bond.adhesion + fn_ * tan_friction).max(zero);
    let slips = !fs.norm2().is_le(cap * cap);
    let breaks = slips & bond.holds();
    *bond = bond.cleared_where(breaks);
    // Where it does not slip, |fs| <= cap and the cap changes nothing.
    cap_length(fs, R::select(breaks, (fn_ * tan_friction).max(zero), cap));
    (slips, R::select(slips, fn_.max(zero), fn_))
}

/// The tangential force both laws share (YADE's incremental form): the elastic force carried
/// with the contact frame, incremented by `-ks dus`, capped at Coulomb's limit with any bond
/// ([`slip_with_bond`]). Updates `h.shear_force` and `h.bond`; returns the normal force to apply
/// and the energy slip dissipated.
#[inline(always)]
pub fn tangential_force<R: Real>(
    h: &mut ContactHistory<R>,
    n: Vec3<R>,
    m: &PairMotion<R>,
    ks: R,
    fn_: R,
    tan_friction: R,
) -> (R, R) {
    let mut fs = carry_in_plane(h.shear_force, n, m) - m.shear_increment * ks;
    let (slipped, fn_) = slip_with_bond(&mut fs, fn_, tan_friction, &mut h.bond);
    let slip_dissipated = R::select(
        slipped,
        spring_dissipation(h.shear_force, fs, m.shear_increment, ks),
        R::splat(0.0),
    );
    h.shear_force = fs;
    (fn_, slip_dissipated)
}

/// Where a bonded pair pulled apart (`Fn < 0`) has exceeded its bond's tensile strength;
/// the contact is then gone (YADE's `return false`): the law clears its history and returns
/// no force.
#[inline(always)]
pub fn breaks_in_tension<R: Real>(fn_: R, bond: &Bond<R>) -> R::Mask {
    fn_.is_lt(R::splat(0.0)) & (-fn_).is_gt(bond.adhesion)
}

/// Energy a spring of stiffness `k` dissipated in a step where its force went from `old` to
/// `new` while the relative displacement grew by `du` (force law `new = old - k du` when
/// elastic): stored energy lost, `(|old|^2 - |new|^2)/(2k)`, plus the work done on it,
/// `-(old + new).du/2` (trapezoidal, with the forces actually applied). Zero for an elastic
/// step; the plastic work at the Coulomb or moment limit otherwise.
#[inline(always)]
pub fn spring_dissipation<R: Real>(old: Vec3<R>, new: Vec3<R>, du: Vec3<R>, k: R) -> R {
    let work = (old + new).dot(du) * R::splat(0.5);
    let stored = (old.norm2() - new.norm2()) / (R::splat(2.0) * k);
    R::select(k.is_gt(R::splat(0.0)), stored - work, -work)
}

/// The law of a simulation, chosen at run time; each variant runs its own monomorphic loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Law {
    /// Classical linear with moments.
    Cl(LinearMoment),
    /// Hertz-Mindlin with moments.
    Hm(HertzMindlin),
}

impl Law {
    /// Builds the law of `kind` from the micro-parameters (validated).
    pub fn from_params(
        kind: LawKind,
        p: &MicroParams,
        moment_mode: MomentMode,
    ) -> Result<Law, String> {
        p.validate(kind)?;
        Ok(match kind {
            LawKind::Cl => Law::Cl(LinearMoment::new(p)),
            LawKind::Hm => Law::Hm(HertzMindlin::new(p, moment_mode)),
        })
    }

    /// The kind of this law.
    pub fn kind(&self) -> LawKind {
        match self {
            Law::Cl(_) => LawKind::Cl,
            Law::Hm(_) => LawKind::Hm,
        }
    }

    /// Elastic energy of one contact (dispatches on the law).
    pub fn elastic_energy(&self, g: &PairGeometry, hist: &ContactHistory) -> f64 {
        match self {
            Law::Cl(l) => l.elastic_energy(g, hist),
            Law::Hm(l) => l.elastic_energy(g, hist),
        }
    }

    /// The law's per-pair scalar (dispatches on the law).
    pub fn pair_scalar<R: Real>(&self, r1: R, r2: R, overlap: R) -> R {
        match self {
            Law::Cl(l) => l.pair_scalar(r1, r2, overlap),
            Law::Hm(l) => l.pair_scalar(r1, r2, overlap),
        }
    }

    /// Normal force of one contact (dispatches on the law).
    pub fn normal_force(&self, g: &PairGeometry) -> f64 {
        match self {
            Law::Cl(l) => l.normal_force(g),
            Law::Hm(l) => l.normal_force(g),
        }
    }

    /// One contact interaction (dispatches on the law; the engine's hot loop does not use this).
    pub fn interact(
        &self,
        g: &PairGeometry,
        m: &PairMotion,
        hist: &mut ContactHistory,
    ) -> ContactResponse {
        match self {
            Law::Cl(l) => l.interact(g, m, hist),
            Law::Hm(l) => l.interact(g, m, hist),
        }
    }
}
