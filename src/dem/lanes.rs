//! Arithmetic on one contact or on [`LANES`] contacts at once, behind one trait.
//!
//! The contact laws are written once, generic over [`Real`]: instantiated at `f64` they treat one
//! contact (measures, tests, the remainder of the force pass), at [`F4`] four contacts in
//! structure-of-arrays form, which the compiler turns into packed vector instructions (AVX2:
//! one `ymm` register per quantity). A law's branches (Coulomb slip, the moment caps, a bond
//! breaking) become masks and [`Real::select`]: both sides are computed and each lane keeps
//! its own. Every lane runs the same IEEE operations in the same order as the scalar code, with
//! no fused multiply-add and no reassociation, so both instantiations give the same bytes
//! (`dem::tests::lanes` checks the laws lane by lane).

use std::fmt::Debug;
use std::ops::{Add, BitAnd, Div, Mul, Neg, Not, Sub};

/// Contacts treated at once by [`F4`].
pub const LANES: usize = 4;

/// A lane mask: which lanes a comparison held in (`bool` for one contact).
pub trait Mask: Copy + Debug + BitAnd<Output = Self> + Not<Output = Self> {}

/// A real number, or several in lanes: what a contact law computes with.
pub trait Real:
    Copy
    + Debug
    + Default
    + PartialEq
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// The mask of a comparison.
    type Mask: Mask;
    /// `v` in every lane.
    fn splat(v: f64) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// `f64::max` per lane.
    fn max(self, o: Self) -> Self;
    /// `f64::min` per lane.
    fn min(self, o: Self) -> Self;
    /// `f64::copysign` per lane: the magnitude of `self` with the sign of `sign`.
    fn copysign(self, sign: Self) -> Self;
    /// `self < o` per lane.
    fn is_lt(self, o: Self) -> Self::Mask;
    /// `self <= o` per lane.
    fn is_le(self, o: Self) -> Self::Mask;
    /// `self > o` per lane.
    fn is_gt(self, o: Self) -> Self::Mask;
    /// `self >= o` per lane.
    fn is_ge(self, o: Self) -> Self::Mask;
    /// `a` where `m` holds, `b` elsewhere.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
}

impl Mask for bool {}

impl Real for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(v: f64) -> f64 {
        v
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> f64 {
        f64::abs(self)
    }
    #[inline(always)]
    fn max(self, o: f64) -> f64 {
        f64::max(self, o)
    }
    #[inline(always)]
    fn min(self, o: f64) -> f64 {
        f64::min(self, o)
    }
    #[inline(always)]
    fn copysign(self, sign: f64) -> f64 {
        f64::copysign(self, sign)
    }
    #[inline(always)]
    fn is_lt(self, o: f64) -> bool {
        self < o
    }
    #[inline(always)]
    fn is_le(self, o: f64) -> bool {
        self <= o
    }
    #[inline(always)]
    fn is_gt(self, o: f64) -> bool {
        self > o
    }
    #[inline(always)]
    fn is_ge(self, o: f64) -> bool {
        self >= o
    }
    #[inline(always)]
    fn select(m: bool, a: f64, b: f64) -> f64 {
        if m {
            a
        } else {
            b
        }
    }
}

/// Four f64 lanes, one contact each (aligned for packed loads).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(32))]
pub struct F4(pub [f64; LANES]);

/// The mask of an [`F4`] comparison.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct M4(pub [bool; LANES]);

#[inline(always)]
fn map1(a: F4, f: impl Fn(f64) -> f64) -> F4 {
    F4([f(a.0[0]), f(a.0[1]), f(a.0[2]), f(a.0[3])])
}

#[inline(always)]
fn map2(a: F4, b: F4, f: impl Fn(f64, f64) -> f64) -> F4 {
    F4([
        f(a.0[0], b.0[0]),
        f(a.0[1], b.0[1]),
        f(a.0[2], b.0[2]),
        f(a.0[3], b.0[3]),
    ])
}

#[inline(always)]
fn compare(a: F4, b: F4, f: impl Fn(f64, f64) -> bool) -> M4 {
    M4([
        f(a.0[0], b.0[0]),
        f(a.0[1], b.0[1]),
        f(a.0[2], b.0[2]),
        f(a.0[3], b.0[3]),
    ])
}

impl Mask for M4 {}

impl BitAnd for M4 {
    type Output = M4;
    #[inline(always)]
    fn bitand(self, o: M4) -> M4 {
        M4(std::array::from_fn(|l| self.0[l] & o.0[l]))
    }
}

impl Not for M4 {
    type Output = M4;
    #[inline(always)]
    fn not(self) -> M4 {
        M4(std::array::from_fn(|l| !self.0[l]))
    }
}

impl Add for F4 {
    type Output = F4;
    #[inline(always)]
    fn add(self, o: F4) -> F4 {
        map2(self, o, |a, b| a + b)
    }
}

impl Sub for F4 {
    type Output = F4;
    #[inline(always)]
    fn sub(self, o: F4) -> F4 {
        map2(self, o, |a, b| a - b)
    }
}

impl Mul for F4 {
    type Output = F4;
    #[inline(always)]
    fn mul(self, o: F4) -> F4 {
        map2(self, o, |a, b| a * b)
    }
}

impl Div for F4 {
    type Output = F4;
    #[inline(always)]
    fn div(self, o: F4) -> F4 {
        map2(self, o, |a, b| a / b)
    }
}

impl Neg for F4 {
    type Output = F4;
    #[inline(always)]
    fn neg(self) -> F4 {
        map1(self, |a| -a)
    }
}

impl Real for F4 {
    type Mask = M4;
    #[inline(always)]
    fn splat(v: f64) -> F4 {
        F4([v; LANES])
    }
    #[inline(always)]
    fn sqrt(self) -> F4 {
        map1(self, f64::sqrt)
    }
    #[inline(always)]
    fn abs(self) -> F4 {
        map1(self, f64::abs)
    }
    #[inline(always)]
    fn max(self, o: F4) -> F4 {
        map2(self, o, f64::max)
    }
    #[inline(always)]
    fn min(self, o: F4) -> F4 {
        map2(self, o, f64::min)
    }
    #[inline(always)]
    fn copysign(self, sign: F4) -> F4 {
        map2(self, sign, f64::copysign)
    }
    #[inline(always)]
    fn is_lt(self, o: F4) -> M4 {
        compare(self, o, |a, b| a < b)
    }
    #[inline(always)]
    fn is_le(self, o: F4) -> M4 {
        compare(self, o, |a, b| a <= b)
    }
    #[inline(always)]
    fn is_gt(self, o: F4) -> M4 {
        compare(self, o, |a, b| a > b)
    }
    #[inline(always)]
    fn is_ge(self, o: F4) -> M4 {
        compare(self, o, |a, b| a >= b)
    }
    #[inline(always)]
    fn select(m: M4, a: F4, b: F4) -> F4 {
        F4(std::array::from_fn(
            |l| if m.0[l] { a.0[l] } else { b.0[l] },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_follow_the_scalar_operations_bit_for_bit() {
        let a = F4([1.5, -0.0, 2.0e-300, f64::INFINITY]);
        let b = F4([-2.25, 0.0, 3.0, 1.0]);
        type LaneOp = fn(F4, F4) -> F4;
        type ScalarOp = fn(f64, f64) -> f64;
        let ops: [(LaneOp, ScalarOp); 6] = [
            (|a, b| a + b, |a, b| a + b),
            (|a, b| a - b, |a, b| a - b),
            (|a, b| a * b, |a, b| a * b),
            (|a, b| a / b, |a, b| a / b),
            (Real::max, f64::max),
            (Real::copysign, f64::copysign),
        ];
        for (lanes, scalar) in ops {
            let r = lanes(a, b);
            for l in 0..LANES {
                assert_eq!(r.0[l].to_bits(), scalar(a.0[l], b.0[l]).to_bits());
            }
        }
        let m = a.is_gt(b);
        assert_eq!(m, M4([true, false, false, true]));
        assert_eq!(F4::select(m, a, b), F4([1.5, 0.0, 3.0, f64::INFINITY]));
        assert_eq!(!m, M4([false, true, true, false]));
        assert_eq!(m & !m, M4([false; LANES]));
    }
}
