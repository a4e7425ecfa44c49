//! Small dense helpers: log-sum-exp and a Cholesky factor for the few-observable covariances
//! of the filter (m = 3 for the triaxial test). Written out so the summation order is fixed.

/// ln(sum exp(x_i)) without overflow or underflow; `-inf` if every term is `-inf` (or empty).
pub(crate) fn log_sum_exp(xs: &[f64]) -> f64 {
    let max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return f64::NEG_INFINITY;
    }
    let sum: f64 = xs.iter().map(|&x| (x - max).exp()).sum();
    max + sum.ln()
}

/// Normalised linear weights from log weights (sum 1); `None` if all are `-inf`.
pub(crate) fn normalised_weights(log_weights: &[f64]) -> Option<Vec<f64>> {
    let lse = log_sum_exp(log_weights);
    if !lse.is_finite() {
        return None;
    }
    Some(log_weights.iter().map(|&l| (l - lse).exp()).collect())
}

/// Effective sample size 1 / sum w_i^2 of normalised log weights (0 if all are `-inf`).
pub(crate) fn ess_of_log_weights(log_weights: &[f64]) -> f64 {
    match normalised_weights(log_weights) {
        Some(w) => 1.0 / w.iter().map(|x| x * x).sum::<f64>(),
        None => 0.0,
    }
}

/// Weighted mean and covariance (d x d, row-major) of points with normalised linear weights,
/// each term w (x_a - m_a) (x_b - m_b) summed in point order.
pub(crate) fn weighted_mean_and_covariance(
    points: &[Vec<f64>],
    weights: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let d = points.first().map_or(0, Vec::len);
    let mean: Vec<f64> = (0..d)
        .map(|k| points.iter().zip(weights).map(|(p, w)| w * p[k]).sum())
        .collect();
    let mut cov = vec![0.0; d * d];
    for a in 0..d {
        for b in 0..d {
            cov[a * d + b] = points
                .iter()
                .zip(weights)
                .map(|(p, w)| w * (p[a] - mean[a]) * (p[b] - mean[b]))
                .sum();
        }
    }
    (mean, cov)
}

/// Lower-triangular Cholesky factor L (row-major, dim x dim) of a symmetric matrix, or an
/// error naming the first pivot that is not positive.
pub(crate) fn cholesky(matrix: &[f64], dim: usize) -> Result<Vec<f64>, String> {
    if matrix.len() != dim * dim {
        return Err(format!(
            "matrix has {} entries, expected {dim} x {dim}",
            matrix.len()
        ));
    }
    let mut l = vec![0.0; dim * dim];
    for i in 0..dim {
        for j in 0..=i {
            let mut s = matrix[i * dim + j];
            for k in 0..j {
                s -= l[i * dim + k] * l[j * dim + k];
            }
            if i == j {
                if s.is_nan() || s <= 0.0 || s.is_infinite() {
                    return Err(format!(
                        "not positive definite (pivot {i} is {s:e} after elimination)"
                    ));
                }
                l[i * dim + i] = s.sqrt();
            } else {
                l[i * dim + j] = s / l[j * dim + j];
            }
        }
    }
    Ok(l)
}

/// Solve L z = r by forward substitution (L from [`cholesky`]).
pub(crate) fn forward_solve(l: &[f64], dim: usize, r: &[f64]) -> Vec<f64> {
    let mut z = vec![0.0; dim];
    for i in 0..dim {
        let mut s = r[i];
        for k in 0..i {
            s -= l[i * dim + k] * z[k];
        }
        z[i] = s / l[i * dim + i];
    }
    z
}

/// ln det of the matrix whose Cholesky factor is `l`.
pub(crate) fn ln_det_from_cholesky(l: &[f64], dim: usize) -> f64 {
    2.0 * (0..dim).map(|i| l[i * dim + i].ln()).sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_sum_exp_handles_huge_and_tiny_terms() {
        assert!((log_sum_exp(&[1000.0, 1000.0]) - (1000.0 + 2f64.ln())).abs() < 1e-12);
        assert!((log_sum_exp(&[-1000.0, -1000.0]) - (-1000.0 + 2f64.ln())).abs() < 1e-12);
        assert_eq!(
            log_sum_exp(&[f64::NEG_INFINITY, f64::NEG_INFINITY]),
            f64::NEG_INFINITY
        );
        assert!((log_sum_exp(&[0.0, f64::NEG_INFINITY]) - 0.0).abs() < 1e-15);
    }

    #[test]
    fn cholesky_reconstructs_and_detects_indefinite() {
        let a = [4.0, 2.0, 0.4, 2.0, 5.0, 1.0, 0.4, 1.0, 3.0];
        let l = cholesky(&a, 3).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                let s: f64 = (0..3).map(|k| l[i * 3 + k] * l[j * 3 + k]).sum();
                assert!((s - a[i * 3 + j]).abs() < 1e-12);
            }
        }
        // det by cofactors: 4(15-1) - 2(6-0.4) + 0.4(2-2) = 44.8
        assert!((ln_det_from_cholesky(&l, 3) - 44.8f64.ln()).abs() < 1e-12);
        let z = forward_solve(&l, 3, &[1.0, 2.0, 3.0]);
        let back: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|k| l[i * 3 + k] * z[k]).sum())
            .collect();
        assert!(back
            .iter()
            .zip([1.0, 2.0, 3.0])
            .all(|(b, r)| (b - r).abs() < 1e-12));
        assert!(cholesky(&[1.0, 2.0, 2.0, 1.0], 2).is_err());
        assert!(cholesky(&[1.0, 0.0, 0.0], 2).is_err());
    }
}
