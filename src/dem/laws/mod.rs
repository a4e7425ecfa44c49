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
use super::math::Vec3;
use super::params::{LawKind, MicroParams, MomentMode};

/// Geometry of a touching pair at the current positions (YADE `ScGeom`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairGeometry {
    /// Unit normal from grain 1 to grain 2.
    pub normal: Vec3,
    /// Overlap `r1 + r2 - distance` [m], > 0.
    pub overlap: f64,
    /// Radius of grain 1 [m].
    pub r1: f64,
    /// Radius of grain 2 [m].
    pub r2: f64,
    /// The law's own per-contact scalar from [`ContactLaw::pair_scalar`].
    pub law_scalar: f64,
}

/// Relative motion of the pair during the last step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairMotion {
    /// Tangential relative displacement of grain 2 with respect to grain 1 at the contact point
    /// during the step [m] (YADE `ScGeom::shearIncrement`, ratcheting-free form).
    pub shear_increment: Vec3,
    /// Relative rotation `(w2 - w1) dt` [rad] (YADE `ScGeom::getRelAngVel` times dt).
    pub rotation_increment: Vec3,
    /// Rotation of the contact normal during the step, `n_old x n_new` [rad]
    /// (YADE `ScGeom::orthonormal_axis`).
    pub normal_turn: Vec3,
    /// Spin of the contact frame about the normal, `dt/2 n.(w1 + w2)` [rad]
    /// (YADE `ScGeom::twist_axis` is this times the normal).
    pub twist_turn: f64,
}

/// What a law returns for one touching pair.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactResponse {
    /// Contact force on grain 2, normal plus tangential [N]; grain 1 gets the opposite.
    pub force: Vec3,
    /// Magnitude of the normal force [N] (>= 0, no tension).
    pub normal_force: f64,
    /// Contact moment on grain 2 (bending plus twisting) [N m]; grain 1 gets the opposite.
    pub moment: Vec3,
    /// Tangent normal stiffness [N/m] (for the time step).
    pub kn: f64,
    /// Tangent tangential stiffness [N/m].
    pub ks: f64,
    /// Bending stiffness [N m/rad].
    pub kr: f64,
    /// Twisting stiffness [N m/rad].
    pub ktw: f64,
    /// Energy dissipated this step by sliding at the Coulomb limit [J].
    pub slip_dissipated: f64,
    /// Energy dissipated this step at the rolling and twisting limits [J].
    pub moment_dissipated: f64,
}

/// A contact law: history update, force and moment for one touching pair.
pub trait ContactLaw {
    /// A scalar of the pair the law needs, computed by the engine in a separate pass over all
    /// contacts where its divisions and square roots overlap (e.g. HM's contact radius
    /// `sqrt(R* un)`, CL's `kn`). Handed back in [`PairGeometry::law_scalar`].
    fn pair_scalar(&self, r1: f64, r2: f64, overlap: f64) -> f64;

    /// Updates `hist` for the step and returns the contact response.
    fn interact(
        &self,
        g: &PairGeometry,
        m: &PairMotion,
        hist: &mut ContactHistory,
    ) -> ContactResponse;

    /// Elastic energy stored in the contact (normal, tangential, bending, twisting) [J].
    fn elastic_energy(&self, g: &PairGeometry, hist: &ContactHistory) -> f64;

    /// Normal force magnitude at this geometry [N] (for measures outside the force pass).
    fn normal_force(&self, g: &PairGeometry) -> f64;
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
pub fn carry_in_plane(v: Vec3, normal: Vec3, m: &PairMotion) -> Vec3 {
    let theta = m.normal_turn + normal * m.twist_turn;
    let tv = theta.cross(v);
    let w = v + tv + theta.cross(tv) * 0.5;
    w - normal * w.dot(normal)
}

/// Scales `v` back to length `max` when it is longer (`|v|^2 > max^2`); returns whether it did.
#[inline(always)]
pub fn cap_length(v: &mut Vec3, max: f64) -> bool {
    let l2 = v.norm2();
    if l2 > max * max {
        *v *= max / l2.sqrt();
        true
    } else {
        false
    }
}

/// The incremental elastic-plastic rolling and twisting moments both laws share (YADE
/// `Law2_ScGeom6D_CohFrictPhys_CohesionMoment` and `Law2_ScGeom_MindlinPhys_Mindlin` with
/// moments): the bending moment is carried in the contact plane and grows by -kr times the
/// relative bending rotation, the twisting moment by -ktw times the twist, each capped at its
/// limit (`f64::INFINITY`: uncapped). Updates `h`; returns the energy the caps dissipated.
#[inline(always)]
pub fn elastic_plastic_moments(
    h: &mut ContactHistory,
    n: Vec3,
    m: &PairMotion,
    kr: f64,
    ktw: f64,
    bend_cap: f64,
    twist_cap: f64,
) -> f64 {
    let d_twist = m.rotation_increment.dot(n);
    let d_bend = m.rotation_increment - n * d_twist;
    let mut mb = carry_in_plane(h.bend_moment, n, m) - d_bend * kr;
    let mut mt = h.twist_moment - ktw * d_twist;
    let mut dissipated = if cap_length(&mut mb, bend_cap) {
        spring_dissipation(h.bend_moment, mb, d_bend, kr)
    } else {
        0.0
    };
    if mt.abs() > twist_cap {
        let capped = twist_cap.copysign(mt);
        dissipated += spring_dissipation(
            Vec3::new(h.twist_moment, 0.0, 0.0),
            Vec3::new(capped, 0.0, 0.0),
            Vec3::new(d_twist, 0.0, 0.0),
            ktw,
        );
        mt = capped;
    }
    h.bend_moment = mb;
    h.twist_moment = mt;
    dissipated
}

/// Coulomb slip of a contact that may carry a bond (YADE
/// `Law2_ScGeom6D_CohFrictPhys_CohesionMoment::go`, `fragile`): caps the trial tangential
/// force `fs` at `max(0, adhesion + tan(mu) Fn)`. When that is exceeded a holding bond breaks
/// and the cap falls to the frictional `max(0, tan(mu) Fn)`; a pair in tension then gets no
/// normal force in this step (YADE zeroes it). Returns whether the contact slipped and the
/// normal force to apply. Without a bond (`Fn >= 0`, adhesion 0) this is [`cap_length`] at
/// `tan(mu) Fn`, to the bit.
#[inline(always)]
pub fn slip_with_bond(fs: &mut Vec3, fn_: f64, tan_friction: f64, bond: &mut Bond) -> (bool, f64) {
    let cap = (bond.adhesion + fn_ * tan_friction).max(0.0);
    if fs.norm2() <= cap * cap {
        return (false, fn_);
    }
    let cap = if bond.holds() {
        *bond = Bond::default();
        (fn_ * tan_friction).max(0.0)
    } else {
        cap
    };
    cap_length(fs, cap);
    (true, fn_.max(0.0))
}

/// Whether a bonded pair pulled apart (`Fn < 0`) has exceeded its bond's tensile strength;
/// the contact is then gone (YADE's `return false`): the caller clears its history.
#[inline(always)]
pub fn breaks_in_tension(fn_: f64, bond: &Bond) -> bool {
    fn_ < 0.0 && -fn_ > bond.adhesion
}

/// Energy a spring of stiffness `k` dissipated in a step where its force went from `old` to
/// `new` while the relative displacement grew by `du` (force law `new = old - k du` when
/// elastic): stored energy lost, `(|old|^2 - |new|^2)/(2k)`, plus the work done on it,
/// `-(old + new).du/2` (trapezoidal, with the forces actually applied). Zero for an elastic
/// step; the plastic work at the Coulomb or moment limit otherwise.
#[inline(always)]
pub fn spring_dissipation(old: Vec3, new: Vec3, du: Vec3, k: f64) -> f64 {
    if k > 0.0 {
        (old.norm2() - new.norm2()) / (2.0 * k) - (old + new).dot(du) * 0.5
    } else {
        -(old + new).dot(du) * 0.5
    }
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
    pub fn pair_scalar(&self, r1: f64, r2: f64, overlap: f64) -> f64 {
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
