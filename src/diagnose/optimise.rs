//! Locating the posterior mode of a cheap model, to place the importance-sampling proposal:
//! Levenberg-Marquardt in logit-unit coordinates z = ln(u / (1 - u)) (u the prior's unit
//! cube, where the prior density is 1), minimising
//! f(z) = chi^2(z)/2 - sum_j ln(u_j (1 - u_j)), the negative log posterior density in z
//! (the second term is the logit's Jacobian, which keeps a mode on a prior bound finite).
//! The Gauss-Newton Hessian at the mode gives the Laplace covariance of the proposal.

use nalgebra::{DMatrix, DVector};

pub use crate::filter::prior::{logit, sigmoid};

/// A local optimum.
#[derive(Debug, Clone, PartialEq)]
pub struct Optimum {
    /// Mode in logit-unit coordinates.
    pub z: Vec<f64>,
    /// f(z) at the mode.
    pub objective: f64,
    /// chi^2 of the standardised residuals at the mode.
    pub chi2: f64,
    /// Gauss-Newton Hessian of f at the mode (d x d).
    pub hessian: DMatrix<f64>,
    /// Objective evaluations spent (model runs).
    pub evaluations: usize,
}

fn penalty(z: &[f64]) -> f64 {
    z.iter()
        .map(|&zj| {
            let u = sigmoid(zj);
            -(u * (1.0 - u)).max(1e-300).ln()
        })
        .sum()
}

/// Standardised residual vector at z, or None where the model fails.
pub type ResidualFn<'a> = dyn Fn(&[f64]) -> Option<Vec<f64>> + Sync + 'a;

fn objective(r: &[f64], z: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>() + penalty(z)
}

fn jacobian(residual: &ResidualFn, z: &[f64], r0: &[f64]) -> Option<DMatrix<f64>> {
    const H: f64 = 1e-4;
    let d = z.len();
    let mut j = DMatrix::zeros(r0.len(), d);
    for k in 0..d {
        let mut zk = z.to_vec();
        zk[k] += H;
        let rk = residual(&zk)?;
        for (i, (a, b)) in rk.iter().zip(r0).enumerate() {
            j[(i, k)] = (a - b) / H;
        }
    }
    Some(j)
}

fn gauss_newton(j: &DMatrix<f64>, z: &[f64]) -> DMatrix<f64> {
    let mut h = j.transpose() * j;
    for (k, &zk) in z.iter().enumerate() {
        let u = sigmoid(zk);
        h[(k, k)] += 2.0 * u * (1.0 - u);
    }
    h
}

/// Levenberg-Marquardt from `z0`; None if the model fails at the start.
pub fn levenberg_marquardt(
    residual: &ResidualFn,
    z0: &[f64],
    max_iterations: usize,
) -> Option<Optimum> {
    let d = z0.len();
    let mut z = z0.to_vec();
    let mut r = residual(&z)?;
    let mut f = objective(&r, &z);
    let mut evaluations = 1;
    let mut lambda = 1e-3;
    for _ in 0..max_iterations {
        let j = jacobian(residual, &z, &r)?;
        evaluations += d;
        let h = gauss_newton(&j, &z);
        let mut g = j.transpose() * DVector::from_column_slice(&r);
        for (k, &zk) in z.iter().enumerate() {
            g[k] += 2.0 * sigmoid(zk) - 1.0;
        }
        let mut improved = false;
        for _ in 0..12 {
            let mut a = h.clone();
            for k in 0..d {
                a[(k, k)] += lambda * h[(k, k)].max(1e-9);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 4.0;
                continue;
            };
            let step = chol.solve(&(-&g));
            let z_new: Vec<f64> = z
                .iter()
                .zip(step.iter())
                .map(|(a, s)| (a + s).clamp(-30.0, 30.0))
                .collect();
            evaluations += 1;
            if let Some(r_new) = residual(&z_new) {
                let f_new = objective(&r_new, &z_new);
                if f_new < f {
                    let done = f - f_new < 1e-9 * (1.0 + f.abs()) || step.norm() < 1e-9;
                    z = z_new;
                    r = r_new;
                    f = f_new;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = !done;
                    break;
                }
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    let j = jacobian(residual, &z, &r)?;
    evaluations += d;
    Some(Optimum {
        hessian: gauss_newton(&j, &z),
        chi2: r.iter().map(|v| v * v).sum(),
        objective: f,
        z,
        evaluations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_least_squares_point_of_a_linear_model() {
        // y = a + b x observed exactly at a = 0.3, b = -0.2 in unit coordinates.
        let xs: Vec<f64> = (0..40).map(|i| i as f64 / 39.0).collect();
        let truth = (0.3, 0.7);
        let sd = 0.001;
        let residual = |z: &[f64]| -> Option<Vec<f64>> {
            let (a, b) = (sigmoid(z[0]), sigmoid(z[1]));
            Some(
                xs.iter()
                    .map(|x| ((truth.0 + truth.1 * x) - (a + b * x)) / sd)
                    .collect(),
            )
        };
        let opt = levenberg_marquardt(&residual, &[0.0, 0.0], 100).unwrap();
        let (a, b) = (sigmoid(opt.z[0]), sigmoid(opt.z[1]));
        assert!((a - 0.3).abs() < 1e-5 && (b - 0.7).abs() < 1e-5, "{a} {b}");
        assert!(opt.chi2 < 1e-3);
        // The Hessian is J^T J of the residuals: positive definite.
        assert!(opt.hessian.clone().cholesky().is_some());
    }
}
