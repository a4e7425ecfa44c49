//! The deformable periodic cell (YADE `Cell`, core/Cell.hpp and core/Cell.cpp).
//!
//! The cell is a box `H = diag(size)`; it deforms homothetically with a diagonal velocity
//! gradient `L`, as YADE's `Cell::integrateAndUpdate` does (`H += dt L H`, `trsf += dt L trsf`).
//! Only diagonal `H` and `L` are supported: the triaxial programme never shears the cell, and a
//! box keeps the cell-list broad phase and the image shifts simple and exact.
//!
//! The deformation gradient `trsf` (F) accumulates the same factors as `H` since the last
//! [`PeriodicCell::reset_reference`] (YADE: `O.cell.trsf = Identity`), so the logarithmic strain
//! of axis i is `ln F_ii`, exactly what `PeriTriaxController::strainStressStiffUpdate` uses.

use super::math::{Mat3, Vec3};

/// A box-shaped periodic cell with a diagonal deformation gradient and velocity gradient.
#[derive(Clone, Debug, PartialEq)]
pub struct PeriodicCell {
    size: Vec3,
    trsf: Vec3,
    vel_grad: Vec3,
}

impl PeriodicCell {
    /// A cell of edge lengths `size` [m], undeformed (F = I) and at rest (L = 0).
    pub fn new(size: Vec3) -> Result<PeriodicCell, String> {
        if !(size.x > 0.0 && size.y > 0.0 && size.z > 0.0 && size.is_finite()) {
            return Err(format!(
                "periodic cell edge lengths must be positive and finite, got {size:?}"
            ));
        }
        Ok(PeriodicCell {
            size,
            trsf: Vec3::splat(1.0),
            vel_grad: Vec3::ZERO,
        })
    }

    /// Rebuilds a cell from stored state (size, diagonal of F, diagonal of L).
    pub fn from_parts(size: Vec3, trsf: Vec3, vel_grad: Vec3) -> Result<PeriodicCell, String> {
        let mut c = PeriodicCell::new(size)?;
        if !(trsf.x > 0.0 && trsf.y > 0.0 && trsf.z > 0.0 && trsf.is_finite()) {
            return Err(format!(
                "cell deformation gradient diagonal must be positive, got {trsf:?}"
            ));
        }
        if !vel_grad.is_finite() {
            return Err(format!(
                "cell velocity gradient is not finite: {vel_grad:?}"
            ));
        }
        c.trsf = trsf;
        c.vel_grad = vel_grad;
        Ok(c)
    }

    /// Current edge lengths [m].
    #[inline(always)]
    pub fn size(&self) -> Vec3 {
        self.size
    }

    /// Current volume [m3].
    pub fn volume(&self) -> f64 {
        self.size.x * self.size.y * self.size.z
    }

    /// Diagonal of the deformation gradient F since the reference state.
    pub fn trsf(&self) -> Vec3 {
        self.trsf
    }

    /// The deformation gradient F since the reference state.
    pub fn deformation_gradient(&self) -> Mat3 {
        Mat3::diag(self.trsf)
    }

    /// Diagonal of the velocity gradient L [1/s].
    #[inline(always)]
    pub fn vel_grad(&self) -> Vec3 {
        self.vel_grad
    }

    /// The velocity gradient L [1/s].
    pub fn velocity_gradient(&self) -> Mat3 {
        Mat3::diag(self.vel_grad)
    }

    /// Sets the diagonal of the velocity gradient [1/s].
    pub fn set_vel_grad(&mut self, l: Vec3) {
        self.vel_grad = l;
    }

    /// Sets the velocity gradient; only diagonal gradients are supported (see module doc).
    pub fn set_velocity_gradient(&mut self, l: &Mat3) -> Result<(), String> {
        for i in 0..3 {
            for j in 0..3 {
                if i != j && l.m[i][j] != 0.0 {
                    return Err(format!(
                        "only a diagonal velocity gradient is supported (box cell), got L[{i}][{j}] = {}",
                        l.m[i][j]
                    ));
                }
            }
        }
        if !l.is_finite() {
            return Err("velocity gradient is not finite".into());
        }
        self.vel_grad = l.diagonal();
        Ok(())
    }

    /// Logarithmic (natural) strain of each axis since the reference, `ln F_ii`
    /// (extension positive, as YADE's `PeriTriaxController.strain`).
    pub fn log_strain(&self) -> Vec3 {
        Vec3::new(self.trsf.x.ln(), self.trsf.y.ln(), self.trsf.z.ln())
    }

    /// Makes the current shape the reference: F = I (YADE `O.cell.trsf = Matrix3.Identity`).
    pub fn reset_reference(&mut self) {
        self.trsf = Vec3::splat(1.0);
    }

    /// Advances the cell by one step: `H <- (I + dt L) H`, `F <- (I + dt L) F`.
    #[inline]
    pub fn advance(&mut self, dt: f64) {
        let f = Vec3::splat(1.0) + self.vel_grad * dt;
        self.size = self.size.mul_elem(f);
        self.trsf = self.trsf.mul_elem(f);
    }

    /// The translation of image `k` of the cell (`H k`).
    #[inline(always)]
    pub fn image_shift(&self, k: [i8; 3]) -> Vec3 {
        Vec3::new(
            k[0] as f64 * self.size.x,
            k[1] as f64 * self.size.y,
            k[2] as f64 * self.size.z,
        )
    }

    /// Wraps a point into `[0, size)` on each axis; returns the point and the number of cell
    /// lengths subtracted per axis. A point already inside is returned bit-for-bit unchanged, so
    /// wrapping an already wrapped state is the identity (needed for exact resume).
    pub fn wrap(&self, p: Vec3) -> (Vec3, [i64; 3]) {
        let mut out = p;
        let mut k = [0i64; 3];
        for a in 0..3 {
            let l = self.size[a];
            let x = p[a];
            if !(0.0..l).contains(&x) {
                let n = (x / l).floor();
                let mut w = x - n * l;
                let mut n = n as i64;
                // Guard the rounding edge cases of x - n l landing on l or just below 0.
                if w >= l {
                    w -= l;
                    n += 1;
                }
                if w < 0.0 {
                    w += l;
                    n -= 1;
                }
                out[a] = w;
                k[a] = n;
            }
        }
        (out, k)
    }

    /// Minimum-image form of a separation vector `d` between two wrapped points: returns the
    /// shifted vector and the image index k (each in -1..=1) with `d + H k` the shortest.
    #[inline]
    pub fn min_image(&self, d: Vec3) -> (Vec3, [i8; 3]) {
        let mut out = d;
        let mut k = [0i8; 3];
        for a in 0..3 {
            let l = self.size[a];
            if d[a] > 0.5 * l {
                out[a] -= l;
                k[a] = -1;
            } else if d[a] < -0.5 * l {
                out[a] += l;
                k[a] = 1;
            }
        }
        (out, k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advance_accumulates_log_strain_exactly_for_the_exp_rate() {
        // PeriTriaxController's strain-controlled rate (exp(goal - eps) - 1)/dt hits the goal in
        // one step: F_new = F exp(goal - eps).
        let mut c = PeriodicCell::new(Vec3::new(1.0, 2.0, 3.0)).unwrap();
        let dt = 1e-4;
        let goal = -0.001;
        let rate = ((goal - c.log_strain().z).exp() - 1.0) / dt;
        c.set_vel_grad(Vec3::new(0.0, 0.0, rate));
        c.advance(dt);
        assert!((c.log_strain().z - goal).abs() < 1e-15);
        assert!((c.size().z - 3.0 * goal.exp()).abs() < 1e-15);
        assert_eq!(c.size().x, 1.0);
    }

    #[test]
    fn wrap_is_identity_inside_and_periodic_outside() {
        let c = PeriodicCell::new(Vec3::new(1.0, 1.0, 2.0)).unwrap();
        let p = Vec3::new(0.3, 0.999, 1.5);
        assert_eq!(c.wrap(p), (p, [0, 0, 0]));
        let (w, k) = c.wrap(Vec3::new(-0.25, 2.5, 4.5));
        assert!(
            (w.x - 0.75).abs() < 1e-15 && (w.y - 0.5).abs() < 1e-15 && (w.z - 0.5).abs() < 1e-15
        );
        assert_eq!(k, [-1, 2, 2]);
    }

    #[test]
    fn min_image_picks_the_nearest_copy() {
        let c = PeriodicCell::new(Vec3::new(1.0, 1.0, 1.0)).unwrap();
        let (d, k) = c.min_image(Vec3::new(0.9, -0.8, 0.1));
        assert!((d.x + 0.1).abs() < 1e-15 && (d.y - 0.2).abs() < 1e-15 && d.z == 0.1);
        assert_eq!(k, [-1, 1, 0]);
        assert_eq!(c.image_shift(k), Vec3::new(-1.0, 1.0, 0.0));
    }

    #[test]
    fn non_diagonal_velocity_gradient_is_refused() {
        let mut c = PeriodicCell::new(Vec3::splat(1.0)).unwrap();
        let mut l = Mat3::ZERO;
        l.m[0][1] = 0.1;
        assert!(c.set_velocity_gradient(&l).is_err());
        assert!(PeriodicCell::new(Vec3::new(1.0, 0.0, 1.0)).is_err());
    }
}
