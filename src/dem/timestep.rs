//! Time step from the global stiffness of each grain (YADE `GlobalStiffnessTimeStepper`,
//! pkg/dem/GlobalStiffnessTimeStepper.cpp).
//!
//! For each grain with contacts: `dt_i = 1.41044 s sqrt(min(m / max_a K_aa, min_a I / R_aa))`
//! with K the diagonal translational stiffness `sum_c (n n^T (kn - ks) + I ks)`, R the diagonal
//! rotational stiffness `sum_c ((I - n n^T) ks r^2 + n n^T (ktw - kr) + I kr)`, s the safety
//! factor (1.41044 is YADE's literal for sqrt 2). `dt = min_i dt_i`, never more than 1.05 times
//! the previous step (`previousDt`). Without any contact the step falls back to
//! `s min_i r_i / sqrt(E / rho)` (YADE `defaultDt = s PWaveTimeStep()`).

use super::forces::StiffnessSums;
use super::grains::Grains;

/// YADE's constant for sqrt(2) in `findTimeStepFromBody`.
const YADE_SQRT2: f64 = 1.41044;

/// Time step controller state.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeStepper {
    /// Safety factor on the critical step.
    pub safety: f64,
    /// Update interval in steps.
    pub interval: u32,
    /// A fixed time step overriding the stiffness rule (tests, benchmarks of one law).
    pub fixed_dt: Option<f64>,
    /// The step in use [s] (YADE `previousDt`); infinite before the first computation.
    pub dt: f64,
    /// Whether a stiffness-based step was computed at least once.
    pub computed_once: bool,
}

impl TimeStepper {
    /// A stepper with the given safety factor and update interval.
    pub fn new(safety: f64, interval: u32) -> TimeStepper {
        TimeStepper {
            safety,
            interval: interval.max(1),
            fixed_dt: None,
            dt: f64::INFINITY,
            computed_once: false,
        }
    }

    /// Whether the stiffness sums are needed at `step` (YADE `isActivated`).
    pub fn wants_update(&self, step: u64) -> bool {
        self.fixed_dt.is_none()
            && (!self.computed_once || step % self.interval as u64 == 0 || step < 2)
    }

    /// Updates the step from the stiffness sums of this step; `p_wave_dt` is the fallback
    /// without contacts. Returns the step to use now.
    pub fn update(&mut self, grains: &Grains, stiff: &StiffnessSums, p_wave_dt: f64) -> f64 {
        if let Some(dt) = self.fixed_dt {
            self.dt = dt;
            return dt;
        }
        // min_i c sqrt(x_i) = c sqrt(min_i x_i) and min_a I / R_a = I / max_a R_a exactly
        // (rounding is monotonic), so one square root and two divisions per grain suffice.
        let mut min_sq = f64::INFINITY;
        let mut computed = false;
        for k in 0..grains.len() {
            let t = stiff.trans[k];
            if t.x == 0.0 && t.y == 0.0 && t.z == 0.0 {
                continue;
            }
            let kmax = t.max_elem();
            if kmax != 0.0 {
                min_sq = min_sq.min(grains.mass[k] / kmax);
                computed = true;
            }
            let rmax = stiff.rot[k].max_elem();
            if rmax > 0.0 {
                min_sq = min_sq.min(grains.inertia[k] / rmax);
                computed = true;
            }
        }
        let new_dt = YADE_SQRT2 * self.safety * min_sq.sqrt();
        if computed {
            self.dt = new_dt.min(1.05 * self.dt);
            self.computed_once = true;
        } else if !self.computed_once {
            self.dt = p_wave_dt;
        }
        self.dt
    }
}

/// YADE `Shop::PWaveTimeStep` times the safety factor: `s min_i r_i / sqrt(E / rho_i)`.
pub fn p_wave_dt(grains: &Grains, young_pa: f64, safety: f64) -> f64 {
    let mut dt = f64::INFINITY;
    for k in 0..grains.len() {
        let r = grains.radius[k];
        let rho = grains.mass[k] / super::grains::sphere_volume(r);
        dt = dt.min(r / (young_pa / rho).sqrt());
    }
    safety * dt
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::math::Vec3;

    #[test]
    fn single_contact_step_and_growth_limit() {
        let g = Grains::new(&[1.0, 1.0], &[Vec3::ZERO, Vec3::new(1.9, 0.0, 0.0)], 1.0).unwrap();
        let mut s = StiffnessSums::default();
        s.reset(2);
        s.trans[0] = Vec3::new(100.0, 10.0, 10.0);
        let mut ts = TimeStepper::new(0.8, 1);
        let dt = ts.update(&g, &s, 1.0);
        let want = 1.41044 * 0.8 * (g.mass[0] / 100.0).sqrt();
        assert!((dt - want).abs() < 1e-15);
        // Softer contact: the step may grow by 5 % per update only.
        s.trans[0] = Vec3::new(1.0, 1.0, 1.0);
        assert!((ts.update(&g, &s, 1.0) - 1.05 * want).abs() < 1e-15);
    }

    #[test]
    fn no_contact_falls_back_to_p_wave_step() {
        let g = Grains::new(&[0.5], &[Vec3::ZERO], 2000.0).unwrap();
        let mut s = StiffnessSums::default();
        s.reset(1);
        let mut ts = TimeStepper::new(0.8, 1);
        let pw = p_wave_dt(&g, 1e9, 0.8);
        assert!((pw - 0.8 * 0.5 / (1e9f64 / 2000.0).sqrt()).abs() < 1e-15);
        assert_eq!(ts.update(&g, &s, pw), pw);
    }
}
