//! Base sensitivities J_theta from a weighted linear regression of the ensemble's outputs on
//! its parameters (no extra model run), and the projection orthogonal to their span: what the
//! base parameters can absorb is removed before a candidate is scored.

use nalgebra::{DMatrix, DVector};

use super::ensemble::Ensemble;
use super::noise::FrozenNoise;
use super::DiagnoseError;

/// The cells (row, column) a residual vector runs over: unmasked rows, both observables.
pub fn cells(masked: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (t, m) in masked.iter().enumerate() {
        if !*m {
            out.push((t, 0));
            out.push((t, 1));
        }
    }
    out
}

/// A history as a standardised vector over `cells`.
pub fn standardised_vector(
    history: &[Vec<f64>],
    cells: &[(usize, usize)],
    noise: &FrozenNoise,
) -> Vec<f64> {
    cells
        .iter()
        .map(|&(t, c)| history[t][c] / noise.sd(c))
        .collect()
}

/// Weights of the regression and the tempering exponent used. The posterior weights when
/// their ESS is at least 3p (p + 2 at the least); otherwise (a small ensemble whose weights
/// collapsed onto a few particles, e.g. a 64-particle DEM calibration) the likelihood is
/// tempered, w_i proportional to w0_i L_i^beta, with beta found by bisection so the ESS reaches
/// min(3p, live particles): the sensitivities are then those of a wider neighbourhood of the
/// posterior, which is what a regression with fewer effective points than parameters cannot
/// give at all.
pub fn regression_weights(ensemble: &Ensemble, p: usize) -> Result<(Vec<f64>, f64), DiagnoseError> {
    let w = ensemble.weights();
    let live = (0..ensemble.len())
        .filter(|&i| ensemble.histories[i].is_some() && ensemble.log_weights[i].is_finite())
        .count();
    let need = (p + 2) as f64;
    let target = (3 * p).max(p + 2).min(live) as f64;
    if super::stats::ess(&w) >= target {
        return Ok((w, 1.0));
    }
    // L^beta without the proposal correction ln(prior/proposal): the regression needs
    // particles near the posterior, not posterior weights, and for a pooled ensemble the
    // correction alone is too uneven to leave an ESS (a single pass has no correction).
    let tempered = |beta: f64| {
        let lw: Vec<f64> = ensemble
            .log_weights
            .iter()
            .zip(&ensemble.initial_log_weights)
            .map(|(l, l0)| {
                if l.is_finite() {
                    beta * (l - l0)
                } else {
                    f64::NEG_INFINITY
                }
            })
            .collect();
        super::stats::normalise_log_weights(&lw)
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    if super::stats::ess(&tempered(lo)) < need {
        return Err(DiagnoseError::InvalidInput(format!(
            "base sensitivities: {live} particles with a history; a regression on {p} parameters \
             needs an ESS of {need} even with the likelihood tempered away"
        )));
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if super::stats::ess(&tempered(mid)) >= target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok((tempered(lo), lo))
}

/// Sensitivities of the standardised outputs to the parameters and an orthonormal basis of
/// their span.
pub struct BaseSensitivity {
    /// n_cells x p: d(y/sd)/d(theta in unit coordinates).
    pub jacobian: DMatrix<f64>,
    /// n_cells x r orthonormal basis of the column space (singular values above 1e-8 of the
    /// largest).
    pub basis: DMatrix<f64>,
}

impl BaseSensitivity {
    /// Weighted regression of every particle's standardised history on its unit-cube
    /// parameters, weights the posterior weights.
    pub fn regress(
        ensemble: &Ensemble,
        cells: &[(usize, usize)],
        noise: &FrozenNoise,
    ) -> Result<Self, DiagnoseError> {
        let p = ensemble.param_names.len();
        let (w, _) = regression_weights(ensemble, p)?;
        let live: Vec<usize> = (0..ensemble.len())
            .filter(|&i| w[i] > 0.0 && ensemble.histories[i].is_some())
            .collect();
        let wsum: f64 = live.iter().map(|&i| w[i]).sum();
        let xbar: Vec<f64> = (0..p)
            .map(|j| {
                live.iter()
                    .map(|&i| w[i] * ensemble.unit[i][j])
                    .sum::<f64>()
                    / wsum
            })
            .collect();
        let ys: Vec<Vec<f64>> = live
            .iter()
            .map(|&i| match &ensemble.histories[i] {
                Some(h) => standardised_vector(h, cells, noise),
                None => Vec::new(),
            })
            .collect();
        let n = cells.len();
        let ybar: Vec<f64> = (0..n)
            .map(|k| live.iter().zip(&ys).map(|(&i, y)| w[i] * y[k]).sum::<f64>() / wsum)
            .collect();
        let mut c = DMatrix::<f64>::zeros(p, p);
        let mut d = DMatrix::<f64>::zeros(p, n);
        for (&i, y) in live.iter().zip(&ys) {
            let dx: Vec<f64> = (0..p).map(|j| ensemble.unit[i][j] - xbar[j]).collect();
            for a in 0..p {
                for b in 0..p {
                    c[(a, b)] += w[i] * dx[a] * dx[b];
                }
                for k in 0..n {
                    d[(a, k)] += w[i] * dx[a] * (y[k] - ybar[k]);
                }
            }
        }
        let ridge = 1e-12 * c.trace().max(1e-300);
        for a in 0..p {
            c[(a, a)] += ridge;
        }
        let b = c.cholesky().map(|ch| ch.solve(&d)).ok_or_else(|| {
            DiagnoseError::InvalidInput(
                "base sensitivities: the ensemble's parameter covariance is singular".into(),
            )
        })?;
        let jacobian = b.transpose();
        let svd = jacobian.clone().svd(true, false);
        let u = svd
            .u
            .ok_or_else(|| DiagnoseError::InvalidInput("SVD failed".into()))?;
        let smax = svd.singular_values.iter().copied().fold(0.0, f64::max);
        let keep: Vec<usize> = (0..svd.singular_values.len())
            .filter(|&k| svd.singular_values[k] > 1e-8 * smax)
            .collect();
        let mut basis = DMatrix::<f64>::zeros(n, keep.len());
        for (col, &k) in keep.iter().enumerate() {
            basis.set_column(col, &u.column(k));
        }
        Ok(BaseSensitivity { jacobian, basis })
    }

    /// v minus its projection on the span of the base sensitivities.
    pub fn project_out(&self, v: &[f64]) -> Vec<f64> {
        let v = DVector::from_column_slice(v);
        let coef = self.basis.transpose() * &v;
        let p = &v - &self.basis * coef;
        p.iter().copied().collect()
    }

    /// Index of the base parameter whose sensitivity is most aligned with `v` (|cosine|),
    /// and that cosine.
    pub fn most_aligned(&self, v: &[f64]) -> (usize, f64) {
        let v = DVector::from_column_slice(v);
        let vn = v.norm();
        let mut best = (0, 0.0);
        for j in 0..self.jacobian.ncols() {
            let col = self.jacobian.column(j);
            let cn = col.norm();
            if cn > 0.0 && vn > 0.0 {
                let cos = (col.dot(&v) / (cn * vn)).abs();
                if cos > best.1 {
                    best = (j, cos);
                }
            }
        }
        best
    }
}
