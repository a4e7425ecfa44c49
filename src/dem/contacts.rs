//! Persistent contacts and their history.
//!
//! Every candidate pair of the Verlet neighbour list carries the history slot of its contact, so
//! the hot loop streams one array and never looks anything up. A pair is *touching* while the
//! spheres overlap; when they separate the history is cleared, which is YADE's erasure of the
//! interaction (`Law2_ScGeom_MindlinPhys_Mindlin::go` returns false for `uN < 0`; the fragile
//! non-cohesive `Law2_ScGeom6D_CohFrictPhys_CohesionMoment` returns false on tension). A new
//! contact therefore starts with zero tangential force and moments (YADE `isFresh`).
//!
//! The history is what YADE keeps in `MindlinPhys`/`CohFrictPhys`: the elastic tangential force
//! (`shearElastic`/`shearForce`), the bending moment (`momentBend`/`moment_bending`) and the
//! twisting moment. The twisting moment is kept as a scalar along the normal (YADE stores the
//! vector `moment_twist`, which its first-order `ScGeom::rotate` keeps parallel to the normal).

use super::lanes::{Real, F4};
use super::math::Vec3;

/// History carried by one contact between steps (incremental contact laws); of several
/// contacts in lanes ([`Real`]) inside the force pass.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactHistory<R = f64> {
    /// Elastic tangential force on grain 2 (grain 1 gets the opposite) [N], in the contact plane.
    pub shear_force: Vec3<R>,
    /// Bending (rolling-resistance) moment on grain 2 [N m], in the contact plane.
    pub bend_moment: Vec3<R>,
    /// Twisting moment on grain 2 along the contact normal [N m].
    pub twist_moment: R,
    /// The contact's cohesive bond, when it has one (see [`Bond`]).
    pub bond: Bond<R>,
}

impl<R: Real> ContactHistory<R> {
    /// The history with the lanes where `m` holds cleared (a contact that ended).
    #[inline(always)]
    pub fn cleared_where(self, m: R::Mask) -> ContactHistory<R> {
        let zero = ContactHistory::default();
        ContactHistory {
            shear_force: Vec3::select(m, zero.shear_force, self.shear_force),
            bend_moment: Vec3::select(m, zero.bend_moment, self.bend_moment),
            twist_moment: R::select(m, zero.twist_moment, self.twist_moment),
            bond: self.bond.cleared_where(m),
        }
    }
}

impl ContactHistory<F4> {
    /// The history of lane `l`.
    #[inline(always)]
    pub fn lane(&self, l: usize) -> ContactHistory {
        ContactHistory {
            shear_force: self.shear_force.lane(l),
            bend_moment: self.bend_moment.lane(l),
            twist_moment: self.twist_moment.0[l],
            bond: Bond {
                adhesion: self.bond.adhesion.0[l],
                law_scalar: self.bond.law_scalar.0[l],
            },
        }
    }

    /// Sets lane `l` to `h`.
    #[inline(always)]
    pub fn set_lane(&mut self, l: usize, h: &ContactHistory) {
        self.shear_force.set_lane(l, h.shear_force);
        self.bend_moment.set_lane(l, h.bend_moment);
        self.twist_moment.0[l] = h.twist_moment;
        self.bond.adhesion.0[l] = h.bond.adhesion;
        self.bond.law_scalar.0[l] = h.bond.law_scalar;
    }
}

/// A fragile cohesive bond (YADE `CohFrictPhys` with `fragile = True`, formed by
/// `Ip2_CohFrictMat_CohFrictMat_CohFrictPhys.setCohesionNow`): normal and shear adhesion
/// `C min(R1, R2)^2`. While it holds, the contact resists tension up to `adhesion` and its
/// shear strength is `adhesion + tan(mu) Fn`; it breaks once, when either is exceeded, and
/// never re-forms. A bonded pair stays in contact when the spheres separate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Bond<R = f64> {
    /// Normal and shear adhesion [N]; 0 when the contact has no bond (or it broke).
    pub adhesion: R,
    /// The law's pair scalar when the bond formed ([`crate::dem::laws::ContactLaw::pair_scalar`]):
    /// the stiffness of a bonded pair pulled apart (HM's contact radius vanishes at zero
    /// overlap, so its tensile stiffness is the tangent one at formation).
    pub law_scalar: R,
}

impl<R: Real> Bond<R> {
    /// Whether the bond holds (per lane).
    #[inline(always)]
    pub fn holds(&self) -> R::Mask {
        self.adhesion.is_gt(R::splat(0.0))
    }

    /// The bond with the lanes where `m` holds cleared (broken, or no contact).
    #[inline(always)]
    pub fn cleared_where(self, m: R::Mask) -> Bond<R> {
        let zero = R::splat(0.0);
        Bond {
            adhesion: R::select(m, zero, self.adhesion),
            law_scalar: R::select(m, zero, self.law_scalar),
        }
    }

    /// The pair scalar of the contact at overlap `un`: the law's (`law_scalar`) while the
    /// spheres overlap, the one kept at bonding for a bonded pair pulled apart.
    #[inline(always)]
    pub fn pair_scalar(&self, un: R, law_scalar: R) -> R {
        R::select(
            un.is_le(R::splat(0.0)) & self.holds(),
            self.law_scalar,
            law_scalar,
        )
    }
}

/// A candidate pair of the neighbour list: grains `i < j`, the periodic image of `j` that is
/// near `i` (`x_j + H image - x_i` is the branch vector), and the contact history.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pair {
    /// First grain (smaller index).
    pub i: u32,
    /// Second grain (larger index).
    pub j: u32,
    /// Image of grain `j` in cell lengths per axis (each -1, 0 or 1).
    pub image: [i8; 3],
    /// Whether the spheres overlapped at the last force computation.
    pub touching: bool,
    /// Contact history (zero when not touching).
    pub hist: ContactHistory,
}

impl Pair {
    /// A pair that is not (yet) in contact.
    pub fn new(i: u32, j: u32, image: [i8; 3]) -> Pair {
        Pair {
            i,
            j,
            image,
            touching: false,
            hist: ContactHistory::default(),
        }
    }

    /// Sort key of the canonical contact order.
    #[inline(always)]
    pub fn key(&self) -> (u32, u32) {
        (self.i, self.j)
    }
}

/// A contact as stored in a snapshot or handed to measures: the pair and its history.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactRecord {
    /// First grain.
    pub i: u32,
    /// Second grain.
    pub j: u32,
    /// Periodic image of `j`.
    pub image: [i8; 3],
    /// History.
    pub hist: ContactHistory,
}
