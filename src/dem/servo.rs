//! Servo control of the periodic cell as YADE's `PeriTriaxController` with `dynCell=True`
//! (pkg/dem/PeriIsoCompressor.cpp, `PeriTriaxController::action`).
//!
//! Each axis is stress- or strain-controlled. With the Love-Weber stress `s` (tension positive,
//! YADE's sign) and the goal `g` of a stress axis, the cell strain rate (diagonal of L) follows a
//! damped "cell mass" law:
//! `L_aa += (1 - growDamping sign(L_aa (g - s_aa))) dt (g - s_aa) / M`, M the sum of grain
//! masses, growDamping = 0.25. A strain axis with logarithmic goal `g` gets
//! `L_aa = (exp(g - eps_a) - 1) / dt`, which meets the goal in one step if the rate allows.
//! Every rate is capped by `maxStrainRate`, and shrinking is limited so the cell stays longer than
//! 2.1 times the largest grain diameter. The goal is met when every stress axis is within
//! `relStressTol` (relative) and `absStressTol` (absolute, 1 kPa) and every strain axis within
//! 1e-6 of its goal, using the strain predicted after this step's rate (as YADE does).

use super::math::Vec3;

/// What one axis of the cell is driven to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AxisGoal {
    /// Diagonal stress goal [Pa], tension positive (a confining stress is negative).
    Stress(f64),
    /// Logarithmic strain goal since the cell reference, extension positive.
    Strain(f64),
}

/// PeriTriaxController-like servo state and parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Servo {
    /// Goal of each axis.
    pub goals: [AxisGoal; 3],
    /// Cap on |L_aa| per axis [1/s].
    pub max_strain_rate: Vec3,
    /// Damping of the cell motion (YADE `growDamping`, 0.25).
    pub grow_damping: f64,
    /// Cell mass [kg] (YADE: the sum of grain masses).
    pub mass: f64,
    /// Relative stress tolerance (YADE `relStressTol`).
    pub rel_stress_tol: f64,
    /// Absolute stress tolerance [Pa] (YADE `absStressTol`, 1e3).
    pub abs_stress_tol: f64,
    /// Smallest allowed cell edge [m] (2.1 times the largest diameter).
    pub min_cell_edge: f64,
}

/// Outcome of one servo update.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ServoStatus {
    /// Every axis is within its tolerance (the unbalanced force is checked by the caller).
    pub goals_met: bool,
    /// Diagonal stress used [Pa], tension positive.
    pub stress: Vec3,
    /// Strain predicted after this step, per axis.
    pub strain_predicted: Vec3,
}

/// YADE's `math::sign`.
#[inline(always)]
fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl Servo {
    /// A servo with YADE's defaults for everything but the goals, rates and mass.
    pub fn new(
        goals: [AxisGoal; 3],
        max_strain_rate: Vec3,
        mass: f64,
        min_cell_edge: f64,
    ) -> Servo {
        Servo {
            goals,
            max_strain_rate,
            grow_damping: 0.25,
            mass,
            rel_stress_tol: 1e-3,
            abs_stress_tol: 1e3,
            min_cell_edge,
        }
    }

    /// Updates the cell strain rates `vel_grad` (in place) for the step `dt`, given the
    /// current diagonal stress, log strain and cell size.
    pub fn update(
        &self,
        vel_grad: &mut Vec3,
        stress: Vec3,
        strain: Vec3,
        size: Vec3,
        dt: f64,
    ) -> ServoStatus {
        let mut ok = true;
        let mut pred = strain;
        for a in 0..3 {
            let mut rate = vel_grad[a];
            match self.goals[a] {
                AxisGoal::Stress(goal) => {
                    let err = goal - stress[a];
                    let damp = 1.0 - self.grow_damping * sign(rate * err);
                    rate += damp * dt * err / self.mass;
                }
                AxisGoal::Strain(goal) => {
                    rate = ((goal - strain[a]).exp() - 1.0) / dt;
                }
            }
            if rate.abs() > self.max_strain_rate[a] {
                rate = self.max_strain_rate[a].copysign(rate);
            }
            rate = rate.max(-(size[a] - self.min_cell_edge) / dt);
            vel_grad[a] = rate;
            pred[a] = strain[a] + rate * dt;
            match self.goals[a] {
                AxisGoal::Stress(goal) => {
                    let cur = stress[a];
                    if (goal != 0.0 && ((cur - goal) / goal).abs() > self.rel_stress_tol)
                        || (cur - goal).abs() > self.abs_stress_tol
                    {
                        ok = false;
                    }
                }
                AxisGoal::Strain(goal) => {
                    let cur = pred[a];
                    if (goal != 0.0 && ((cur - goal) / goal).abs() > 1e-6)
                        || (cur - goal).abs() > 1e-6
                    {
                        ok = false;
                    }
                }
            }
        }
        ServoStatus {
            goals_met: ok,
            stress,
            strain_predicted: pred,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stress_error_accelerates_the_cell_with_yade_gain_and_damping() {
        let s = Servo::new([AxisGoal::Stress(-2e5); 3], Vec3::splat(1.0), 1000.0, 0.0);
        let mut l = Vec3::ZERO;
        // Too little compression (s = -1e5 > goal): the cell must shrink (negative rate).
        let st = s.update(
            &mut l,
            Vec3::splat(-1e5),
            Vec3::ZERO,
            Vec3::splat(1.0),
            1e-4,
        );
        let want = 1e-4 * (-1e5) / 1000.0; // sign(0) = 0: no damping on the first step
        assert!((l.x - want).abs() < 1e-18, "{}", l.x);
        assert!(!st.goals_met);
        // Moving the right way: the increment is damped by 0.75.
        let l0 = l.x;
        s.update(
            &mut l,
            Vec3::splat(-1e5),
            Vec3::ZERO,
            Vec3::splat(1.0),
            1e-4,
        );
        assert!((l.x - (l0 + 0.75 * want)).abs() < 1e-18);
    }

    #[test]
    fn strain_axis_hits_goal_in_one_step_unless_rate_capped() {
        let s = Servo::new(
            [
                AxisGoal::Stress(0.0),
                AxisGoal::Stress(0.0),
                AxisGoal::Strain(-0.001),
            ],
            Vec3::new(1.0, 1.0, 0.1),
            1.0,
            0.0,
        );
        let mut l = Vec3::ZERO;
        let st = s.update(&mut l, Vec3::ZERO, Vec3::ZERO, Vec3::splat(1.0), 1e-3);
        assert_eq!(l.z, -0.1, "capped");
        assert!(!st.goals_met);
        let st = s.update(&mut l, Vec3::ZERO, Vec3::ZERO, Vec3::splat(1.0), 0.1);
        assert!((l.z - ((-0.001f64).exp() - 1.0) / 0.1).abs() < 1e-15);
        // YADE compares the linear prediction eps + rate dt, which is not yet the goal...
        assert!(!st.goals_met);
        // ...one step later the log strain is the goal, the rate is zero and the goal is met.
        let st = s.update(
            &mut l,
            Vec3::ZERO,
            Vec3::new(0.0, 0.0, -0.001),
            Vec3::splat(1.0),
            0.1,
        );
        assert_eq!(l.z, 0.0);
        assert!(st.goals_met);
    }
}
