//! The ensemble-smoother update (ES-MDA: Emerick & Reynolds 2013, Computers & Geosciences
//! 55:3; the ensemble Kalman update of Evensen 1994): weighted particles are moved towards
//! the recording along the cross-covariance of their parameters and their predictions,
//!
//!   z_i' = z_i + C_zh (C_hh + alpha R)^-1 (y + sqrt(alpha) e_i - h_i),   e_i ~ N(0, R),
//!
//! one Gauss-Newton-like step for a model that is linear over the ensemble's spread. demcal
//! uses it to place a pass's proposal where the particles so far point, not only where they
//! are; the final weights stay the proposal-corrected importance weights, so a poor step
//! costs efficiency, never correctness.
//!
//! Predictions and observation are standardised by the noise sd first (R = I), and the
//! inverse is taken in ensemble space, n x n for n particles:
//! C_zh (C_hh + alpha I)^-1 = A_z (A_h^T A_h + alpha I)^-1 A_h^T, with A the weighted
//! anomalies sqrt(w_i) (x_i - mean).

use nalgebra::{DMatrix, DVector};

use super::FilterError;
use crate::rng::Rng;

/// One particle of the update: its parameters (any unbounded coordinates, e.g. logit of
/// the unit cube), its prediction of the observation vector and its weight.
#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    pub z: Vec<f64>,
    pub prediction: Vec<f64>,
    pub weight: f64,
}

/// The members' predictions standardised by the noise sd, and the weighted means and
/// anomalies sqrt(w_i) (x_i - mean) of parameters (d x n) and predictions (m x n).
struct Anomalies {
    hs: Vec<Vec<f64>>,
    mean_z: Vec<f64>,
    mean_h: Vec<f64>,
    az: DMatrix<f64>,
    ah: DMatrix<f64>,
}

fn anomalies(members: &[Member], sd: &[f64], total_weight: f64) -> Anomalies {
    let n = members.len();
    let d = members.first().map_or(0, |x| x.z.len());
    let m = sd.len();
    let w: Vec<f64> = members.iter().map(|x| x.weight / total_weight).collect();
    let hs: Vec<Vec<f64>> = members
        .iter()
        .map(|x| x.prediction.iter().zip(sd).map(|(h, s)| h / s).collect())
        .collect();
    let mean_z: Vec<f64> = (0..d)
        .map(|k| members.iter().zip(&w).map(|(x, w)| w * x.z[k]).sum())
        .collect();
    let mean_h: Vec<f64> = (0..m)
        .map(|k| hs.iter().zip(&w).map(|(h, w)| w * h[k]).sum())
        .collect();
    let az = DMatrix::from_fn(d, n, |k, i| w[i].sqrt() * (members[i].z[k] - mean_z[k]));
    let ah = DMatrix::from_fn(m, n, |k, i| w[i].sqrt() * (hs[i][k] - mean_h[k]));
    Anomalies {
        hs,
        mean_z,
        mean_h,
        az,
        ah,
    }
}

/// The members moved by one update towards `observed` (noise sd `sd` per entry), with the
/// observation perturbed by sqrt(`alpha`) x noise for each member (`rng`).
pub fn update(
    members: &[Member],
    observed: &[f64],
    sd: &[f64],
    alpha: f64,
    rng: &mut Rng,
) -> Result<Vec<Vec<f64>>, FilterError> {
    let n = members.len();
    let m = observed.len();
    let d = members.first().map_or(0, |x| x.z.len());
    if n < 2 || d == 0 || m == 0 || sd.len() != m || alpha.is_nan() || alpha <= 0.0 {
        return Err(FilterError::InvalidInput(format!(
            "ensemble update: expected >= 2 members, parameters, one sd per observation and alpha > 0 ({n} members, {m} observations, {} sd, alpha {alpha})",
            sd.len()
        )));
    }
    if let Some(x) = members
        .iter()
        .find(|x| x.z.len() != d || x.prediction.len() != m || x.weight.is_nan() || x.weight < 0.0)
    {
        return Err(FilterError::InvalidInput(format!(
            "ensemble update: a member of {} parameters, {} predictions, weight {}",
            x.z.len(),
            x.prediction.len(),
            x.weight
        )));
    }
    if sd.iter().any(|s| !(*s > 0.0 && s.is_finite())) {
        return Err(FilterError::InvalidInput(
            "ensemble update: every noise sd must be positive".into(),
        ));
    }
    let total: f64 = members.iter().map(|x| x.weight).sum();
    if !(total > 0.0 && total.is_finite()) {
        return Err(FilterError::InvalidInput(
            "ensemble update: the weights sum to zero".into(),
        ));
    }
    let Anomalies { hs, az, ah, .. } = anomalies(members, sd, total);
    let small = ah.transpose() * &ah + DMatrix::identity(n, n) * alpha;
    let inv = small.try_inverse().ok_or_else(|| {
        FilterError::InvalidInput("ensemble update: a singular ensemble matrix".into())
    })?;
    let gain = &az * inv * ah.transpose();
    let y: Vec<f64> = observed.iter().zip(sd).map(|(o, s)| o / s).collect();
    let sa = alpha.sqrt();
    let mut out = Vec::with_capacity(n);
    for (x, h) in members.iter().zip(&hs) {
        let innovation = DVector::from_fn(m, |k, _| y[k] + sa * rng.normal() - h[k]);
        let step = &gain * innovation;
        let z: Vec<f64> = (0..d).map(|k| x.z[k] + step[k]).collect();
        if z.iter().any(|v| !v.is_finite()) {
            return Err(FilterError::InvalidInput(
                "ensemble update: a non-finite step".into(),
            ));
        }
        out.push(z);
    }
    Ok(out)
}

/// A Gaussian in the members' coordinates: its mean and covariance (d x d, row-major).
#[derive(Clone, Debug, PartialEq)]
pub struct Linearised {
    pub mean: Vec<f64>,
    pub cov: Vec<f64>,
}

/// The Gauss-Newton (Laplace) posterior of a model taken as linear over the weighted
/// members: the sensitivities J = A_h A_z^T (A_z A_z^T)^-1 by weighted least squares (the
/// predictions standardised by `sd`), the Fisher information F = J^T J, the precision
/// F + P0 with P0 = `prior_precision` x I, and the mean one Gauss-Newton step from the
/// weighted mean z0: z0 + (F + P0)^-1 (J^T (y - h0) - P0 z0) (the prior's mode at z = 0).
/// Unlike the importance weights, J uses every member's whole curve, so a direction the
/// recording barely constrains shows as a small curvature even where few members lie.
pub fn linearised(
    members: &[Member],
    observed: &[f64],
    sd: &[f64],
    prior_precision: f64,
) -> Result<Linearised, FilterError> {
    let n = members.len();
    let m = observed.len();
    let d = members.first().map_or(0, |x| x.z.len());
    if n <= d || m == 0 || sd.len() != m || prior_precision.is_nan() || prior_precision <= 0.0 {
        return Err(FilterError::InvalidInput(format!(
            "linearised posterior: expected more members than parameters, one sd per observation and a positive prior precision ({n} members, {d} parameters, {m} observations, {} sd)",
            sd.len()
        )));
    }
    let total: f64 = members.iter().map(|x| x.weight).sum();
    if !(total > 0.0 && total.is_finite()) || sd.iter().any(|s| s.is_nan() || *s <= 0.0) {
        return Err(FilterError::InvalidInput(
            "linearised posterior: weights summing to zero or a noise sd <= 0".into(),
        ));
    }
    let Anomalies {
        mean_z,
        mean_h,
        az,
        ah,
        ..
    } = anomalies(members, sd, total);
    let czz = &az * az.transpose();
    let singular = || {
        FilterError::InvalidInput(
            "linearised posterior: the members span too few directions".into(),
        )
    };
    let j = &ah * az.transpose() * czz.try_inverse().ok_or_else(singular)?;
    let fisher = j.transpose() * &j;
    let precision = &fisher + DMatrix::identity(d, d) * prior_precision;
    let cov = precision.try_inverse().ok_or_else(singular)?;
    let r = DVector::from_fn(m, |k, _| observed[k] / sd[k] - mean_h[k]);
    let z0 = DVector::from_column_slice(&mean_z);
    let step = &cov * (j.transpose() * r - &z0 * prior_precision);
    let mean: Vec<f64> = (&z0 + step).iter().copied().collect();
    if mean.iter().chain(cov.iter()).any(|v| !v.is_finite()) {
        return Err(FilterError::InvalidInput(
            "linearised posterior: a non-finite mean or covariance".into(),
        ));
    }
    let row_major = |a: &DMatrix<f64>| (0..d * d).map(|i| a[(i / d, i % d)]).collect();
    Ok(Linearised {
        mean,
        cov: row_major(&cov),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear model h = G z: one update with alpha = 1 moves the ensemble mean to the
    /// least-squares answer when the prior spread is wide against the noise.
    #[test]
    fn a_linear_model_moves_to_the_least_squares_answer() {
        let mut rng = Rng::seed_from(5);
        let truth = [0.7, -1.2];
        let g = |z: &[f64]| -> Vec<f64> {
            (0..30)
                .map(|k| {
                    let x = k as f64 / 30.0;
                    z[0] + z[1] * x
                })
                .collect()
        };
        let observed = g(&truth);
        let sd = vec![0.01; 30];
        let members: Vec<Member> = (0..200)
            .map(|_| {
                let z = vec![3.0 * rng.normal(), 3.0 * rng.normal()];
                Member {
                    prediction: g(&z),
                    z,
                    weight: 1.0,
                }
            })
            .collect();
        let moved = update(&members, &observed, &sd, 1.0, &mut rng).unwrap();
        for k in 0..2 {
            let mean = moved.iter().map(|z| z[k]).sum::<f64>() / moved.len() as f64;
            assert!((mean - truth[k]).abs() < 0.02, "{k}: {mean}");
        }
        // and the spread shrinks to the posterior's (sd of the intercept ~ 0.0036 here)
        let sd0 = {
            let m = moved.iter().map(|z| z[0]).sum::<f64>() / 200.0;
            (moved.iter().map(|z| (z[0] - m).powi(2)).sum::<f64>() / 200.0).sqrt()
        };
        assert!(sd0 < 0.02, "{sd0}");
    }

    /// On a linear model the linearisation is exact: the covariance is (G^T G / s^2 + P0)^-1
    /// and the mean the regularised least-squares answer.
    #[test]
    fn the_linearised_posterior_of_a_linear_model_is_exact() {
        let mut rng = Rng::seed_from(8);
        let g = [[1.0, 0.5], [0.2, -1.0], [0.7, 0.7]];
        let h = |z: &[f64]| -> Vec<f64> { g.iter().map(|r| r[0] * z[0] + r[1] * z[1]).collect() };
        let s = 0.1;
        let observed = h(&[0.4, -0.3]);
        let members: Vec<Member> = (0..40)
            .map(|i| {
                let z = vec![rng.normal(), rng.normal()];
                Member {
                    prediction: h(&z),
                    z,
                    weight: 1.0 + (i % 3) as f64,
                }
            })
            .collect();
        let p0 = 0.3;
        let lin = linearised(&members, &observed, &[s; 3], p0).unwrap();
        let gm = DMatrix::from_fn(3, 2, |r, c| g[r][c] / s);
        let prec = gm.transpose() * &gm + DMatrix::identity(2, 2) * p0;
        let cov = prec.clone().try_inverse().unwrap();
        let y = DVector::from_vec(observed.iter().map(|o| o / s).collect());
        let mean = &cov * (gm.transpose() * y);
        for k in 0..2 {
            assert!(
                (lin.mean[k] - mean[k]).abs() < 1e-9,
                "{:?} {mean}",
                lin.mean
            );
            for l in 0..2 {
                assert!((lin.cov[k * 2 + l] - cov[(k, l)]).abs() < 1e-12);
            }
        }
        assert!(linearised(&members[..2], &observed, &[s; 3], p0).is_err());
    }

    #[test]
    fn bad_input_is_refused() {
        let mut rng = Rng::seed_from(1);
        let one = [Member {
            z: vec![0.0],
            prediction: vec![1.0],
            weight: 1.0,
        }];
        assert!(update(&one, &[1.0], &[0.1], 1.0, &mut rng).is_err());
        let two = [one[0].clone(), one[0].clone()];
        assert!(update(&two, &[1.0], &[0.0], 1.0, &mut rng).is_err());
        assert!(update(&two, &[1.0, 2.0], &[0.1], 1.0, &mut rng).is_err());
    }
}
