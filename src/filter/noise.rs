//! The observation noise model: the covariance R_t of the Gaussian likelihood at step t.
//!
//! Two forms:
//! - [`NoiseModel::PerObservable`]: a standard deviation per observable, absolute (in the
//!   observable's units), relative to the measurement at step t, or relative to the largest
//!   |value| of that observable over the recording; optionally a floor on the standard
//!   deviation (a relative noise vanishes where the measurement crosses zero, e.g. eps_v at
//!   the onset of dilatancy), and optionally a full correlation matrix:
//!   R_t[i][j] = rho[i][j] sigma_i(t) sigma_j(t).
//! - [`NoiseModel::GrainLearning`]: GrainLearning 2.0.5's `SMC.get_covariance_matrices`:
//!   R_t = sigma * diag(w~_j y_j(t)^2), where w_j are the inverse observation weights normalised
//!   to determinant 1 (w~_j = w_j / (prod_k w_k)^(1/m)) and y_j(t) the measurement, or, with
//!   `scale_with_max`, the largest value of observable j over the recording (numpy `max`, not
//!   `max |.|`, as GrainLearning does). Note `sigma` scales the variance, not the std.
//!
//! A per-observable `model_error` adds the model's own error in quadrature (Kennedy &
//! O'Hagan 2001: the discrepancy and, for a DEM, its scatter between equally valid packings
//! and round-off; see `docs/calibration.md`).
//!
//! Steps are 0-based indices into the recording here (`observations[t]`).

use serde::{Deserialize, Serialize};

use super::linalg;
use super::FilterError;

/// How one observable's standard deviation is set.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseKind {
    /// sigma = the given value, in the observable's units.
    Absolute(f64),
    /// sigma(t) = fraction * |y(t)|.
    RelativeToMeasurement(f64),
    /// sigma = fraction * max_t |y(t)| over the recording.
    RelativeToMax(f64),
}

/// Noise of one observable.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObservableNoise {
    pub kind: NoiseKind,
    /// Lower bound on the standard deviation (observable units); 0 = none.
    #[serde(default)]
    pub min_sigma: f64,
    /// Standard deviation of the model's own error (observable units), added in quadrature:
    /// sigma^2 = sigma_measurement^2 + model_error^2; 0 = none.
    #[serde(default)]
    pub model_error: f64,
}

impl ObservableNoise {
    /// Noise of the given kind without a floor.
    pub fn new(kind: NoiseKind) -> Self {
        ObservableNoise {
            kind,
            min_sigma: 0.0,
            model_error: 0.0,
        }
    }
}

/// The observation covariance at one step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Covariance {
    /// Independent observables: the variances.
    Diagonal(Vec<f64>),
    /// A full symmetric matrix, row-major, `dim` x `dim`.
    Full { dim: usize, matrix: Vec<f64> },
}

impl Covariance {
    /// Number of observables.
    pub fn dim(&self) -> usize {
        match self {
            Covariance::Diagonal(v) => v.len(),
            Covariance::Full { dim, .. } => *dim,
        }
    }

    /// The covariance multiplied by `scale` (the ESS-targeted scale of GrainLearning).
    pub fn scaled(&self, scale: f64) -> Covariance {
        match self {
            Covariance::Diagonal(v) => Covariance::Diagonal(v.iter().map(|x| x * scale).collect()),
            Covariance::Full { dim, matrix } => Covariance::Full {
                dim: *dim,
                matrix: matrix.iter().map(|x| x * scale).collect(),
            },
        }
    }

    /// Factorise for repeated likelihood evaluations; an error says why it is unusable.
    pub fn factor(&self) -> Result<CovFactor, String> {
        match self {
            Covariance::Diagonal(v) => {
                if let Some((i, x)) = v
                    .iter()
                    .enumerate()
                    .find(|(_, x)| !(**x > 0.0 && x.is_finite()))
                {
                    return Err(format!(
                        "variance of observable {i} must be positive and finite, got {x:e}"
                    ));
                }
                let ln_det = v.iter().map(|x| x.ln()).sum();
                Ok(CovFactor {
                    dim: v.len(),
                    lower: None,
                    inv_var: v.iter().map(|x| 1.0 / x).collect(),
                    ln_det,
                })
            }
            Covariance::Full { dim, matrix } => {
                let d = *dim;
                if matrix.len() != d * d {
                    return Err(format!(
                        "full covariance has {} entries, expected {d} x {d}",
                        matrix.len()
                    ));
                }
                for i in 0..d {
                    for j in 0..i {
                        let (a, b) = (matrix[i * d + j], matrix[j * d + i]);
                        if (a - b).abs() > 1e-12 * (a.abs() + b.abs()).max(f64::MIN_POSITIVE) {
                            return Err(format!(
                                "not symmetric: [{i}][{j}] = {a}, [{j}][{i}] = {b}"
                            ));
                        }
                    }
                }
                let l = linalg::cholesky(matrix, d)?;
                let ln_det = linalg::ln_det_from_cholesky(&l, d);
                Ok(CovFactor {
                    dim: d,
                    lower: Some(l),
                    inv_var: Vec::new(),
                    ln_det,
                })
            }
        }
    }
}

/// A factorised covariance: evaluates Mahalanobis distances and Gaussian log densities.
#[derive(Clone, Debug)]
pub struct CovFactor {
    dim: usize,
    lower: Option<Vec<f64>>,
    inv_var: Vec<f64>,
    ln_det: f64,
}

impl CovFactor {
    /// Number of observables.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// ln det R.
    pub fn ln_det(&self) -> f64 {
        self.ln_det
    }

    /// r^T R^-1 r for a residual r of length `dim` (caller checks the length).
    pub fn mahalanobis_sq(&self, residual: &[f64]) -> f64 {
        match &self.lower {
            None => residual
                .iter()
                .zip(&self.inv_var)
                .map(|(r, iv)| r * r * iv)
                .sum(),
            Some(l) => linalg::forward_solve(l, self.dim, residual)
                .iter()
                .map(|z| z * z)
                .sum(),
        }
    }

    /// ln N(r; 0, s R) = -m/2 ln(2 pi s) - 1/2 ln|R| - d2 / (2 s), d2 = r^T R^-1 r.
    pub fn ln_gaussian_scaled(&self, mahalanobis_sq: f64, scale: f64) -> f64 {
        let m = self.dim as f64;
        -0.5 * m * (2.0 * std::f64::consts::PI * scale).ln()
            - 0.5 * self.ln_det
            - 0.5 * mahalanobis_sq / scale
    }
}

/// The noise model of a recording with `m` observables.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseModel {
    /// One standard-deviation rule per observable, optional correlation matrix (m x m).
    PerObservable {
        observables: Vec<ObservableNoise>,
        #[serde(default)]
        correlation: Option<Vec<Vec<f64>>>,
    },
    /// GrainLearning's covariance sigma * diag(w~_j y_j(t)^2) (see the module doc).
    GrainLearning {
        sigma: f64,
        inv_obs_weights: Vec<f64>,
        #[serde(default)]
        scale_with_max: bool,
    },
}

impl NoiseModel {
    /// The same noise rule for all `m` observables, independent.
    pub fn uniform(kind: NoiseKind, m: usize) -> Self {
        NoiseModel::PerObservable {
            observables: vec![ObservableNoise::new(kind); m],
            correlation: None,
        }
    }

    /// Number of observables the model describes.
    pub fn dim(&self) -> usize {
        match self {
            NoiseModel::PerObservable { observables, .. } => observables.len(),
            NoiseModel::GrainLearning {
                inv_obs_weights, ..
            } => inv_obs_weights.len(),
        }
    }

    /// Check the model's own numbers (fractions, weights, correlation matrix).
    pub fn validate(&self) -> Result<(), FilterError> {
        let bad = |s: String| Err(FilterError::InvalidInput(format!("noise model: {s}")));
        match self {
            NoiseModel::PerObservable {
                observables,
                correlation,
            } => {
                if observables.is_empty() {
                    return bad("no observables".into());
                }
                for (j, o) in observables.iter().enumerate() {
                    let v = match o.kind {
                        NoiseKind::Absolute(v)
                        | NoiseKind::RelativeToMeasurement(v)
                        | NoiseKind::RelativeToMax(v) => v,
                    };
                    if !(v > 0.0 && v.is_finite()) {
                        return bad(format!(
                            "observable {j}: sigma or fraction must be positive and finite, got {v}"
                        ));
                    }
                    if !(o.model_error >= 0.0 && o.model_error.is_finite()) {
                        return bad(format!(
                            "observable {j}: model_error must be >= 0 and finite, got {}",
                            o.model_error
                        ));
                    }
                    if !(o.min_sigma >= 0.0 && o.min_sigma.is_finite()) {
                        return bad(format!(
                            "observable {j}: min_sigma must be >= 0 and finite, got {}",
                            o.min_sigma
                        ));
                    }
                }
                if let Some(rho) = correlation {
                    let m = observables.len();
                    if rho.len() != m || rho.iter().any(|r| r.len() != m) {
                        return bad(format!("the correlation matrix must be {m} x {m}"));
                    }
                    for (i, row) in rho.iter().enumerate() {
                        if row[i] != 1.0 {
                            return bad(format!("correlation[{i}][{i}] must be 1, got {}", row[i]));
                        }
                        for (j, &r) in row.iter().enumerate() {
                            if !(-1.0..=1.0).contains(&r) || r != rho[j][i] {
                                return bad(format!(
                                    "correlation[{i}][{j}] = {r} must be in [-1, 1] and equal \
                                     correlation[{j}][{i}] = {}",
                                    rho[j][i]
                                ));
                            }
                        }
                    }
                    let flat: Vec<f64> = rho.iter().flatten().copied().collect();
                    if let Err(e) = linalg::cholesky(&flat, m) {
                        return bad(format!("the correlation matrix is {e}"));
                    }
                }
                Ok(())
            }
            NoiseModel::GrainLearning {
                sigma,
                inv_obs_weights,
                ..
            } => {
                if !(*sigma > 0.0 && sigma.is_finite()) {
                    return bad(format!("sigma must be positive and finite, got {sigma}"));
                }
                if inv_obs_weights.is_empty() {
                    return bad("no observables".into());
                }
                if let Some(w) = inv_obs_weights
                    .iter()
                    .find(|w| !(**w > 0.0 && w.is_finite()))
                {
                    return bad(format!(
                        "inverse observation weights must be positive, got {w}"
                    ));
                }
                Ok(())
            }
        }
    }

    /// The covariance at step `t` (0-based) of the recording `observations` (steps x m).
    pub fn covariance(
        &self,
        observations: &[Vec<f64>],
        t: usize,
    ) -> Result<Covariance, FilterError> {
        self.validate()?;
        let m = self.dim();
        let y = observations.get(t).ok_or_else(|| {
            FilterError::InvalidInput(format!(
                "noise model: step {t} asked, the recording has {} steps",
                observations.len()
            ))
        })?;
        check_recording(observations, m)?;
        let cov_err = |reason: String| FilterError::Covariance { step: t, reason };
        match self {
            NoiseModel::PerObservable {
                observables,
                correlation,
            } => {
                let mut sigma = Vec::with_capacity(m);
                for (j, o) in observables.iter().enumerate() {
                    let s = match o.kind {
                        NoiseKind::Absolute(s) => s,
                        NoiseKind::RelativeToMeasurement(f) => f * y[j].abs(),
                        NoiseKind::RelativeToMax(f) => f * max_abs(observations, j),
                    }
                    .max(o.min_sigma)
                    .hypot(o.model_error);
                    if s.is_nan() || s <= 0.0 {
                        return Err(cov_err(format!(
                            "observable {j} has standard deviation 0 (its measurement is {}); \
                             set min_sigma or use an absolute noise",
                            y[j]
                        )));
                    }
                    sigma.push(s);
                }
                match correlation {
                    None => Ok(Covariance::Diagonal(sigma.iter().map(|s| s * s).collect())),
                    Some(rho) => {
                        let mut matrix = vec![0.0; m * m];
                        for i in 0..m {
                            for j in 0..m {
                                matrix[i * m + j] = rho[i][j] * sigma[i] * sigma[j];
                            }
                        }
                        Ok(Covariance::Full { dim: m, matrix })
                    }
                }
            }
            NoiseModel::GrainLearning {
                sigma,
                inv_obs_weights,
                scale_with_max,
            } => {
                // det(diag w)^(-1/m), as compute_inv_normalized_sigma does.
                let norm = inv_obs_weights.iter().map(|w| w.ln()).sum::<f64>() / m as f64;
                let norm = (-norm).exp();
                let mut var = Vec::with_capacity(m);
                for (j, w) in inv_obs_weights.iter().enumerate() {
                    let scale = if *scale_with_max {
                        observations
                            .iter()
                            .map(|r| r[j])
                            .fold(f64::NEG_INFINITY, f64::max)
                    } else {
                        y[j]
                    };
                    let v = sigma * w * norm * scale * scale;
                    if v.is_nan() || v <= 0.0 {
                        return Err(cov_err(format!(
                            "observable {j} has variance 0 (GrainLearning scales it with the \
                             measurement {scale}, which is zero)"
                        )));
                    }
                    var.push(v);
                }
                Ok(Covariance::Diagonal(var))
            }
        }
    }
}

fn max_abs(observations: &[Vec<f64>], j: usize) -> f64 {
    observations.iter().map(|r| r[j].abs()).fold(0.0, f64::max)
}

/// Every step must have `m` finite values.
pub(crate) fn check_recording(observations: &[Vec<f64>], m: usize) -> Result<(), FilterError> {
    for (t, row) in observations.iter().enumerate() {
        if row.len() != m {
            return Err(FilterError::DimensionMismatch {
                what: format!("observations at step {t}"),
                expected: m,
                got: row.len(),
            });
        }
        if let Some((j, v)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(FilterError::InvalidInput(format!(
                "observation {j} at step {t} is not a finite number: {v}"
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recording() -> Vec<Vec<f64>> {
        vec![
            vec![1.0, -0.002, 0.0],
            vec![2.0, -0.004, 0.001],
            vec![3.0, -0.001, -0.003],
        ]
    }

    #[test]
    fn per_observable_kinds_give_the_stated_variances() {
        let noise = NoiseModel::PerObservable {
            observables: vec![
                ObservableNoise::new(NoiseKind::RelativeToMeasurement(0.1)),
                ObservableNoise::new(NoiseKind::Absolute(1e-4)),
                ObservableNoise::new(NoiseKind::RelativeToMax(0.5)),
            ],
            correlation: None,
        };
        let c = noise.covariance(&recording(), 1).unwrap();
        let Covariance::Diagonal(v) = c else {
            panic!("diagonal expected")
        };
        let expect = [0.2f64.powi(2), 1e-8, (0.5f64 * 0.003).powi(2)];
        for (a, b) in v.iter().zip(expect) {
            assert!((a - b).abs() <= 1e-15 * b, "{a} vs {b}");
        }
    }

    #[test]
    fn zero_relative_noise_is_an_error_unless_floored() {
        let mut obs = ObservableNoise::new(NoiseKind::RelativeToMeasurement(0.1));
        let noise = NoiseModel::uniform(obs.kind, 3);
        let e = noise.covariance(&recording(), 0).unwrap_err();
        assert!(matches!(e, FilterError::Covariance { step: 0, .. }), "{e}");
        assert!(e.to_string().contains("min_sigma"));
        obs.min_sigma = 1e-5;
        let floored = NoiseModel::PerObservable {
            observables: vec![obs; 3],
            correlation: None,
        };
        let Covariance::Diagonal(v) = floored.covariance(&recording(), 0).unwrap() else {
            panic!()
        };
        assert!((v[2] - 1e-10).abs() < 1e-25);
    }

    #[test]
    fn correlation_builds_a_full_matrix_and_is_validated() {
        let rho = vec![
            vec![1.0, 0.5, 0.0],
            vec![0.5, 1.0, -0.3],
            vec![0.0, -0.3, 1.0],
        ];
        let noise = NoiseModel::PerObservable {
            observables: vec![
                ObservableNoise::new(NoiseKind::Absolute(2.0)),
                ObservableNoise::new(NoiseKind::Absolute(3.0)),
                ObservableNoise::new(NoiseKind::Absolute(4.0)),
            ],
            correlation: Some(rho),
        };
        let Covariance::Full { dim, matrix } = noise.covariance(&recording(), 2).unwrap() else {
            panic!()
        };
        assert_eq!(dim, 3);
        let expect = [4.0, 3.0, 0.0, 3.0, 9.0, -3.6, 0.0, -3.6, 16.0];
        assert!(
            matrix
                .iter()
                .zip(expect)
                .all(|(a, b)| (a - b).abs() < 1e-14),
            "{matrix:?}"
        );
        let singular = NoiseModel::PerObservable {
            observables: vec![ObservableNoise::new(NoiseKind::Absolute(1.0)); 2],
            correlation: Some(vec![vec![1.0, 1.0], vec![1.0, 1.0]]),
        };
        assert!(singular
            .validate()
            .unwrap_err()
            .to_string()
            .contains("positive definite"));
        let asym = NoiseModel::PerObservable {
            observables: vec![ObservableNoise::new(NoiseKind::Absolute(1.0)); 2],
            correlation: Some(vec![vec![1.0, 0.2], vec![0.1, 1.0]]),
        };
        assert!(asym.validate().is_err());
    }

    #[test]
    fn grainlearning_form_normalises_weights_to_unit_determinant() {
        // w = (1, 4): det = 4, w~ = (1/2, 2); var_j = sigma w~_j y_j^2.
        let obs = vec![vec![2.0, 3.0], vec![4.0, -5.0]];
        let gl = NoiseModel::GrainLearning {
            sigma: 0.1,
            inv_obs_weights: vec![1.0, 4.0],
            scale_with_max: false,
        };
        let Covariance::Diagonal(v) = gl.covariance(&obs, 1).unwrap() else {
            panic!()
        };
        assert!((v[0] - 0.1 * 0.5 * 16.0).abs() < 1e-14);
        assert!((v[1] - 0.1 * 2.0 * 25.0).abs() < 1e-14);
        let glmax = NoiseModel::GrainLearning {
            sigma: 0.1,
            inv_obs_weights: vec![1.0, 4.0],
            scale_with_max: true,
        };
        let Covariance::Diagonal(v) = glmax.covariance(&obs, 0).unwrap() else {
            panic!()
        };
        assert!((v[0] - 0.1 * 0.5 * 16.0).abs() < 1e-14);
        assert!(
            (v[1] - 0.1 * 2.0 * 9.0).abs() < 1e-14,
            "numpy max, not max |.|"
        );
    }

    #[test]
    fn factor_gives_the_gaussian_log_density() {
        let c = Covariance::Full {
            dim: 2,
            matrix: vec![2.0, 0.6, 0.6, 1.0],
        };
        let f = c.factor().unwrap();
        let r = [0.3, -0.7];
        // R^-1 = 1/1.64 [[1, -0.6], [-0.6, 2]]
        let d2 = (0.09 - 2.0 * 0.6 * 0.3 * -0.7 + 2.0 * 0.49) / 1.64;
        assert!((f.mahalanobis_sq(&r) - d2).abs() < 1e-14);
        let ln = -(2.0 * std::f64::consts::PI).ln() - 0.5 * 1.64f64.ln() - 0.5 * d2;
        assert!((f.ln_gaussian_scaled(d2, 1.0) - ln).abs() < 1e-14);
        assert!(Covariance::Diagonal(vec![1.0, 0.0]).factor().is_err());
        assert!(Covariance::Full {
            dim: 2,
            matrix: vec![1.0, 0.5, 0.4, 1.0]
        }
        .factor()
        .is_err());
    }

    #[test]
    fn bad_recordings_are_errors() {
        let noise = NoiseModel::uniform(NoiseKind::Absolute(1.0), 2);
        assert!(noise.covariance(&[vec![1.0, f64::NAN]], 0).is_err());
        assert!(noise.covariance(&[vec![1.0]], 0).is_err());
        assert!(noise.covariance(&[vec![1.0, 2.0]], 1).is_err());
        assert!(NoiseModel::uniform(NoiseKind::Absolute(-1.0), 2)
            .validate()
            .is_err());
    }
}
