//! Small fixed-size linear algebra for the DEM engine: `Vec3` and `Mat3` (f64, `Copy`; `Vec3`
//! also of [`Real`] lanes, for the contact laws).
//!
//! Hand-written instead of a general crate so the hot loops see plain `f64` arithmetic in a
//! fixed order (no hidden SIMD reductions whose order could change between builds).

use std::ops::{Add, AddAssign, Index, IndexMut, Mul, MulAssign, Neg, Sub, SubAssign};

use super::lanes::{Real, F4};

/// A 3-vector of f64, or of [`Real`] lanes (one vector per contact of a
/// [`crate::dem::lanes::F4`]) in the contact laws.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3<R = f64> {
    pub x: R,
    pub y: R,
    pub z: R,
}

impl<R: Real> Vec3<R> {
    /// Builds a vector from its components.
    #[inline(always)]
    pub const fn new(x: R, y: R, z: R) -> Vec3<R> {
        Vec3 { x, y, z }
    }

    /// All three components equal to `v`.
    #[inline(always)]
    pub const fn splat(v: R) -> Vec3<R> {
        Vec3 { x: v, y: v, z: v }
    }

    /// Scalar product.
    #[inline(always)]
    pub fn dot(self, o: Vec3<R>) -> R {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// Vector product `self x o`.
    #[inline(always)]
    pub fn cross(self, o: Vec3<R>) -> Vec3<R> {
        Vec3 {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }

    /// Squared Euclidean norm.
    #[inline(always)]
    pub fn norm2(self) -> R {
        self.dot(self)
    }

    /// Euclidean norm.
    #[inline(always)]
    pub fn norm(self) -> R {
        self.norm2().sqrt()
    }

    /// Component-wise product.
    #[inline(always)]
    pub fn mul_elem(self, o: Vec3<R>) -> Vec3<R> {
        Vec3::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }

    /// `a` in the lanes where `m` holds, `b` elsewhere.
    #[inline(always)]
    pub fn select(m: R::Mask, a: Vec3<R>, b: Vec3<R>) -> Vec3<R> {
        Vec3::new(
            R::select(m, a.x, b.x),
            R::select(m, a.y, b.y),
            R::select(m, a.z, b.z),
        )
    }
}

impl Vec3<f64> {
    /// The zero vector.
    pub const ZERO: Vec3 = Vec3 {
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };

    /// Component-wise quotient.
    #[inline(always)]
    pub fn div_elem(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x / o.x, self.y / o.y, self.z / o.z)
    }

    /// Component-wise absolute value.
    #[inline(always)]
    pub fn abs(self) -> Vec3 {
        Vec3::new(self.x.abs(), self.y.abs(), self.z.abs())
    }

    /// Largest component.
    #[inline(always)]
    pub fn max_elem(self) -> f64 {
        self.x.max(self.y).max(self.z)
    }

    /// Smallest component.
    #[inline(always)]
    pub fn min_elem(self) -> f64 {
        self.x.min(self.y).min(self.z)
    }

    /// True when every component is finite.
    #[inline(always)]
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }

    /// Components as an array.
    #[inline(always)]
    pub fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }

    /// Vector from an array.
    #[inline(always)]
    pub fn from_array(a: [f64; 3]) -> Vec3 {
        Vec3::new(a[0], a[1], a[2])
    }
}

impl Vec3<F4> {
    /// The vector of lane `l`.
    #[inline(always)]
    pub fn lane(&self, l: usize) -> Vec3 {
        Vec3::new(self.x.0[l], self.y.0[l], self.z.0[l])
    }

    /// Sets lane `l` to `v`.
    #[inline(always)]
    pub fn set_lane(&mut self, l: usize, v: Vec3) {
        self.x.0[l] = v.x;
        self.y.0[l] = v.y;
        self.z.0[l] = v.z;
    }
}

impl<R: Real> Add for Vec3<R> {
    type Output = Vec3<R>;
    #[inline(always)]
    fn add(self, o: Vec3<R>) -> Vec3<R> {
        Vec3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl<R: Real> Sub for Vec3<R> {
    type Output = Vec3<R>;
    #[inline(always)]
    fn sub(self, o: Vec3<R>) -> Vec3<R> {
        Vec3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl<R: Real> Neg for Vec3<R> {
    type Output = Vec3<R>;
    #[inline(always)]
    fn neg(self) -> Vec3<R> {
        Vec3::new(-self.x, -self.y, -self.z)
    }
}

impl<R: Real> Mul<R> for Vec3<R> {
    type Output = Vec3<R>;
    #[inline(always)]
    fn mul(self, s: R) -> Vec3<R> {
        Vec3::new(self.x * s, self.y * s, self.z * s)
    }
}

impl Mul<Vec3> for f64 {
    type Output = Vec3;
    #[inline(always)]
    fn mul(self, v: Vec3) -> Vec3 {
        Vec3::new(self * v.x, self * v.y, self * v.z)
    }
}

impl<R: Real> AddAssign for Vec3<R> {
    #[inline(always)]
    fn add_assign(&mut self, o: Vec3<R>) {
        self.x = self.x + o.x;
        self.y = self.y + o.y;
        self.z = self.z + o.z;
    }
}

impl<R: Real> SubAssign for Vec3<R> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Vec3<R>) {
        self.x = self.x - o.x;
        self.y = self.y - o.y;
        self.z = self.z - o.z;
    }
}

impl<R: Real> MulAssign<R> for Vec3<R> {
    #[inline(always)]
    fn mul_assign(&mut self, s: R) {
        self.x = self.x * s;
        self.y = self.y * s;
        self.z = self.z * s;
    }
}

impl Index<usize> for Vec3 {
    type Output = f64;
    #[inline(always)]
    fn index(&self, i: usize) -> &f64 {
        match i {
            0 => &self.x,
            1 => &self.y,
            _ => &self.z,
        }
    }
}

impl IndexMut<usize> for Vec3 {
    #[inline(always)]
    fn index_mut(&mut self, i: usize) -> &mut f64 {
        match i {
            0 => &mut self.x,
            1 => &mut self.y,
            _ => &mut self.z,
        }
    }
}

/// A 3x3 matrix of f64, stored by rows (`m[row][col]`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mat3 {
    pub m: [[f64; 3]; 3],
}

impl Mat3 {
    /// The zero matrix.
    pub const ZERO: Mat3 = Mat3 { m: [[0.0; 3]; 3] };

    /// The identity matrix.
    pub const IDENTITY: Mat3 = Mat3 {
        m: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };

    /// Matrix from rows.
    pub const fn from_rows(m: [[f64; 3]; 3]) -> Mat3 {
        Mat3 { m }
    }

    /// Diagonal matrix.
    pub fn diag(d: Vec3) -> Mat3 {
        Mat3 {
            m: [[d.x, 0.0, 0.0], [0.0, d.y, 0.0], [0.0, 0.0, d.z]],
        }
    }

    /// Outer product `a b^T`.
    #[inline(always)]
    pub fn outer(a: Vec3, b: Vec3) -> Mat3 {
        Mat3 {
            m: [
                [a.x * b.x, a.x * b.y, a.x * b.z],
                [a.y * b.x, a.y * b.y, a.y * b.z],
                [a.z * b.x, a.z * b.y, a.z * b.z],
            ],
        }
    }

    /// The diagonal as a vector.
    pub fn diagonal(&self) -> Vec3 {
        Vec3::new(self.m[0][0], self.m[1][1], self.m[2][2])
    }

    /// Row `i` as a vector.
    pub fn row(&self, i: usize) -> Vec3 {
        Vec3::from_array(self.m[i])
    }

    /// Transpose.
    pub fn transpose(&self) -> Mat3 {
        let m = &self.m;
        Mat3 {
            m: [
                [m[0][0], m[1][0], m[2][0]],
                [m[0][1], m[1][1], m[2][1]],
                [m[0][2], m[1][2], m[2][2]],
            ],
        }
    }

    /// Trace.
    pub fn trace(&self) -> f64 {
        self.m[0][0] + self.m[1][1] + self.m[2][2]
    }

    /// Determinant.
    pub fn det(&self) -> f64 {
        let m = &self.m;
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    }

    /// Inverse, or `None` when the matrix is singular (|det| below 1e-300).
    pub fn inverse(&self) -> Option<Mat3> {
        let d = self.det();
        if !(d.abs() > 1e-300) {
            return None;
        }
        let m = &self.m;
        let inv_d = 1.0 / d;
        let c = |a: f64, b: f64, e: f64, f: f64| (a * f - b * e) * inv_d;
        Some(Mat3 {
            m: [
                [
                    c(m[1][1], m[1][2], m[2][1], m[2][2]),
                    c(m[0][2], m[0][1], m[2][2], m[2][1]),
                    c(m[0][1], m[0][2], m[1][1], m[1][2]),
                ],
                [
                    c(m[1][2], m[1][0], m[2][2], m[2][0]),
                    c(m[0][0], m[0][2], m[2][0], m[2][2]),
                    c(m[0][2], m[0][0], m[1][2], m[1][0]),
                ],
                [
                    c(m[1][0], m[1][1], m[2][0], m[2][1]),
                    c(m[0][1], m[0][0], m[2][1], m[2][0]),
                    c(m[0][0], m[0][1], m[1][0], m[1][1]),
                ],
            ],
        })
    }

    /// Double contraction `A : B = sum_ij A_ij B_ij`.
    pub fn ddot(&self, o: &Mat3) -> f64 {
        let mut s = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                s += self.m[i][j] * o.m[i][j];
            }
        }
        s
    }

    /// Symmetric part `(A + A^T)/2`.
    pub fn sym(&self) -> Mat3 {
        (*self + self.transpose()) * 0.5
    }

    /// True when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.m.iter().all(|r| r.iter().all(|v| v.is_finite()))
    }
}

impl Add for Mat3 {
    type Output = Mat3;
    fn add(self, o: Mat3) -> Mat3 {
        let mut r = self;
        for i in 0..3 {
            for j in 0..3 {
                r.m[i][j] += o.m[i][j];
            }
        }
        r
    }
}

impl Sub for Mat3 {
    type Output = Mat3;
    fn sub(self, o: Mat3) -> Mat3 {
        let mut r = self;
        for i in 0..3 {
            for j in 0..3 {
                r.m[i][j] -= o.m[i][j];
            }
        }
        r
    }
}

impl AddAssign for Mat3 {
    fn add_assign(&mut self, o: Mat3) {
        *self = *self + o;
    }
}

impl Mul<f64> for Mat3 {
    type Output = Mat3;
    fn mul(self, s: f64) -> Mat3 {
        let mut r = self;
        for row in r.m.iter_mut() {
            for v in row.iter_mut() {
                *v *= s;
            }
        }
        r
    }
}

impl Mul<Vec3> for Mat3 {
    type Output = Vec3;
    #[inline(always)]
    fn mul(self, v: Vec3) -> Vec3 {
        let m = &self.m;
        Vec3::new(
            m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z,
            m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
            m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z,
        )
    }
}

impl Mul<Mat3> for Mat3 {
    type Output = Mat3;
    fn mul(self, o: Mat3) -> Mat3 {
        let mut r = Mat3::ZERO;
        for i in 0..3 {
            for j in 0..3 {
                let mut s = 0.0;
                for k in 0..3 {
                    s += self.m[i][k] * o.m[k][j];
                }
                r.m[i][j] = s;
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_follows_right_hand_rule_and_is_orthogonal() {
        let x = Vec3::new(1.0, 0.0, 0.0);
        let y = Vec3::new(0.0, 1.0, 0.0);
        assert_eq!(x.cross(y), Vec3::new(0.0, 0.0, 1.0));
        let a = Vec3::new(0.3, -1.2, 2.5);
        let b = Vec3::new(-0.7, 0.4, 1.1);
        let c = a.cross(b);
        assert!(c.dot(a).abs() < 1e-14 && c.dot(b).abs() < 1e-14);
    }

    #[test]
    fn inverse_times_matrix_is_identity() {
        let a = Mat3::from_rows([[2.0, 0.3, -0.1], [0.5, 1.5, 0.2], [-0.4, 0.1, 3.0]]);
        let inv = a.inverse().expect("regular");
        let p = a * inv;
        for i in 0..3 {
            for j in 0..3 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((p.m[i][j] - want).abs() < 1e-14, "{:?}", p);
            }
        }
        assert!(Mat3::ZERO.inverse().is_none());
    }

    #[test]
    fn det_and_ddot_match_hand_values() {
        let a = Mat3::diag(Vec3::new(2.0, 3.0, 4.0));
        assert_eq!(a.det(), 24.0);
        assert_eq!(a.ddot(&Mat3::IDENTITY), 9.0);
        let o = Mat3::outer(Vec3::new(1.0, 2.0, 3.0), Vec3::new(4.0, 5.0, 6.0));
        assert_eq!(o.m[1][2], 12.0);
        assert_eq!(o.trace(), 4.0 + 10.0 + 18.0);
    }
}
