//! Spherical grains as a structure of arrays.
//!
//! Velocities are *fluctuation* velocities: the mean-field velocity `L x` of the deforming
//! periodic cell is not included (YADE's `Cell::bodyFluctuationVel`). Storing the fluctuation
//! makes wrapping a position across the cell a pure translation, and Cundall damping acts on
//! exactly the velocity YADE's `NewtonIntegrator` damps.

use super::math::Vec3;

/// Grain state, one entry per grain in every array (index = grain id).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Grains {
    /// Centre positions [m] (wrapped into the cell at every neighbour-list rebuild).
    pub pos: Vec<Vec3>,
    /// Fluctuation velocities [m/s] at the half step (leapfrog).
    pub vel: Vec<Vec3>,
    /// Angular velocities [rad/s] at the half step.
    pub angvel: Vec<Vec3>,
    /// Radii [m].
    pub radius: Vec<f64>,
    /// Masses [kg] (density scaling included).
    pub mass: Vec<f64>,
    /// Moments of inertia of the spheres, 2/5 m r^2 [kg m^2] (density scaling included).
    pub inertia: Vec<f64>,
    /// Resultant contact force of the current step [N].
    pub force: Vec<Vec3>,
    /// Resultant contact torque of the current step [N m].
    pub torque: Vec<Vec3>,
    /// 1 / mass, kept in step with `mass` by [`Grains::set_density`] (masses and inertias are
    /// derived from radius and density; change them through `set_density` only).
    pub(crate) inv_mass: Vec<f64>,
    /// 1 / inertia, kept in step with `inertia`.
    pub(crate) inv_inertia: Vec<f64>,
}

impl Grains {
    /// Grains at rest with the given radii and positions; mass from `density_kg_m3` (already
    /// multiplied by any density scaling factor). Lengths of `radii` and `pos` must agree.
    pub fn new(radii: &[f64], pos: &[Vec3], density_kg_m3: f64) -> Result<Grains, String> {
        if radii.len() != pos.len() {
            return Err(format!(
                "{} radii but {} positions: one radius per grain position expected",
                radii.len(),
                pos.len()
            ));
        }
        if !(density_kg_m3 > 0.0 && density_kg_m3.is_finite()) {
            return Err(format!(
                "grain density must be positive and finite, got {density_kg_m3}"
            ));
        }
        for (i, (&r, p)) in radii.iter().zip(pos).enumerate() {
            if !(r > 0.0 && r.is_finite()) {
                return Err(format!(
                    "grain {i}: radius must be positive and finite, got {r}"
                ));
            }
            if !p.is_finite() {
                return Err(format!("grain {i}: position is not finite ({p:?})"));
            }
        }
        let n = radii.len();
        let mut g = Grains {
            pos: pos.to_vec(),
            vel: vec![Vec3::ZERO; n],
            angvel: vec![Vec3::ZERO; n],
            radius: radii.to_vec(),
            mass: vec![0.0; n],
            inertia: vec![0.0; n],
            force: vec![Vec3::ZERO; n],
            torque: vec![Vec3::ZERO; n],
            inv_mass: vec![0.0; n],
            inv_inertia: vec![0.0; n],
        };
        g.set_density(density_kg_m3);
        Ok(g)
    }

    /// Number of grains.
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    /// True when there are no grains.
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }

    /// Recomputes masses and inertias for a new (scaled) density [kg/m3].
    pub fn set_density(&mut self, density_kg_m3: f64) {
        for i in 0..self.len() {
            let r = self.radius[i];
            let m = density_kg_m3 * sphere_volume(r);
            self.mass[i] = m;
            self.inertia[i] = 0.4 * m * r * r;
            self.inv_mass[i] = 1.0 / self.mass[i];
            self.inv_inertia[i] = 1.0 / self.inertia[i];
        }
    }

    /// Total solid volume (sum of sphere volumes, overlaps not removed, as YADE's `porosity`).
    pub fn solid_volume(&self) -> f64 {
        self.radius.iter().map(|&r| sphere_volume(r)).sum()
    }

    /// Total mass [kg].
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// Largest radius (0 when empty).
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().fold(0.0, |a, &r| a.max(r))
    }

    /// Smallest radius (infinite when empty).
    pub fn min_radius(&self) -> f64 {
        self.radius.iter().fold(f64::INFINITY, |a, &r| a.min(r))
    }

    /// Mean radius (0 when empty).
    pub fn mean_radius(&self) -> f64 {
        if self.is_empty() {
            0.0
        } else {
            self.radius.iter().sum::<f64>() / self.len() as f64
        }
    }

    /// Heap bytes held by the grain arrays.
    pub fn heap_bytes(&self) -> usize {
        let v3 = std::mem::size_of::<Vec3>();
        let f = std::mem::size_of::<f64>();
        (self.pos.capacity() + self.vel.capacity() + self.angvel.capacity()) * v3
            + (self.force.capacity() + self.torque.capacity()) * v3
            + (self.radius.capacity() + self.mass.capacity() + self.inertia.capacity()) * f
            + (self.inv_mass.capacity() + self.inv_inertia.capacity()) * f
    }
}

/// Volume of a sphere of radius `r`.
#[inline]
pub fn sphere_volume(r: f64) -> f64 {
    4.0 / 3.0 * std::f64::consts::PI * r * r * r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mass_and_inertia_follow_density() {
        let g = Grains::new(&[0.5, 1.0], &[Vec3::ZERO, Vec3::new(3.0, 0.0, 0.0)], 2.0).unwrap();
        let m1 = 2.0 * 4.0 / 3.0 * std::f64::consts::PI;
        assert!((g.mass[1] - m1).abs() < 1e-12);
        assert!((g.inertia[1] - 0.4 * m1).abs() < 1e-12);
        assert!((g.mass[0] - m1 / 8.0).abs() < 1e-12);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        assert!(Grains::new(&[1.0], &[], 1.0).is_err());
        assert!(Grains::new(&[-1.0], &[Vec3::ZERO], 1.0).is_err());
        assert!(Grains::new(&[1.0], &[Vec3::new(f64::NAN, 0.0, 0.0)], 1.0).is_err());
        assert!(Grains::new(&[1.0], &[Vec3::ZERO], 0.0).is_err());
    }
}
