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

use super::math::Vec3;

/// History carried by one contact between steps (incremental contact laws).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactHistory {
    /// Elastic tangential force on grain 2 (grain 1 gets the opposite) [N], in the contact plane.
    pub shear_force: Vec3,
    /// Bending (rolling-resistance) moment on grain 2 [N m], in the contact plane.
    pub bend_moment: Vec3,
    /// Twisting moment on grain 2 along the contact normal [N m].
    pub twist_moment: f64,
    /// The contact's cohesive bond, when it has one (see [`Bond`]).
    pub bond: Bond,
}

/// A fragile cohesive bond (YADE `CohFrictPhys` with `fragile = True`, formed by
/// `Ip2_CohFrictMat_CohFrictMat_CohFrictPhys.setCohesionNow`): normal and shear adhesion
/// `C min(R1, R2)^2`. While it holds, the contact resists tension up to `adhesion` and its
/// shear strength is `adhesion + tan(mu) Fn`; it breaks once, when either is exceeded, and
/// never re-forms. A bonded pair stays in contact when the spheres separate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Bond {
    /// Normal and shear adhesion [N]; 0 when the contact has no bond (or it broke).
    pub adhesion: f64,
    /// The law's pair scalar when the bond formed ([`crate::dem::laws::ContactLaw::pair_scalar`]):
    /// the stiffness of a bonded pair pulled apart (HM's contact radius vanishes at zero
    /// overlap, so its tensile stiffness is the tangent one at formation).
    pub law_scalar: f64,
}

impl Bond {
    /// Whether the bond holds.
    #[inline(always)]
    pub fn holds(&self) -> bool {
        self.adhesion > 0.0
    }

    /// The pair scalar of the contact at overlap `un`: the law's (`law_scalar`) while the
    /// spheres overlap, the one kept at bonding for a bonded pair pulled apart.
    #[inline(always)]
    pub fn pair_scalar(&self, un: f64, law_scalar: impl FnOnce() -> f64) -> f64 {
        if un <= 0.0 && self.holds() {
            self.law_scalar
        } else {
            law_scalar()
        }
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
