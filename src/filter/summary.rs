//! Posterior summaries of a weighted ensemble: per parameter the weighted mean, standard
//! deviation, quantiles and a marginal density; and the particles of largest weight.
//!
//! Definitions (fixed, so numbers can be compared across runs and tools):
//! - mean = sum w_i x_i; std = sqrt(sum w_i (x_i - mean)^2) (no small-sample correction:
//!   the weights are a distribution, not a sample).
//! - quantile p = the smallest x_i whose cumulative weight (particles sorted by value, ties by
//!   index) reaches p: the inverse of the weighted empirical CDF, invariant under monotone
//!   maps, so quantiles of a log-uniform parameter are the same in x and in log10 x.
//! - marginal density: a Gaussian kernel density estimate in the coordinate the prior is
//!   uniform in (x, or log10 x for a log-uniform parameter), weighted by w_i, with Silverman's
//!   rule on the effective sample size: h = 0.9 min(std, IQR / 1.349) ESS^(-1/5) (std when
//!   the IQR is 0; 1 % of the prior width if both are 0), kernels reflected at the prior
//!   bounds so no mass leaks out of the support; evaluated on an even grid over the bounds.

use serde::{Deserialize, Serialize};

use super::linalg::{ess_of_log_weights, normalised_weights};
use super::prior::{ParamPrior, Prior, PriorKind};
use super::FilterError;

/// What to compute.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SummaryOptions {
    /// Probabilities of the quantiles, in (0, 1).
    pub quantiles: Vec<f64>,
    /// Grid points of each marginal density (>= 2).
    pub grid_points: usize,
    /// Number of top particles listed.
    pub top_k: usize,
}

impl Default for SummaryOptions {
    fn default() -> Self {
        SummaryOptions {
            quantiles: vec![0.025, 0.5, 0.975],
            grid_points: 101,
            top_k: 10,
        }
    }
}

/// One quantile.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quantile {
    pub probability: f64,
    pub value: f64,
}

/// A marginal density on a grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MarginalDensity {
    /// True when grid, density and bandwidth are in log10 of the parameter.
    pub log10_scale: bool,
    /// Grid in the density's coordinate (x, or log10 x).
    pub grid: Vec<f64>,
    /// Density per unit of that coordinate.
    pub density: Vec<f64>,
    /// Kernel bandwidth in that coordinate.
    pub bandwidth: f64,
}

/// Summary of one parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamSummary {
    pub name: String,
    pub mean: f64,
    pub std: f64,
    /// For a log-uniform parameter: weighted mean and std of log10 x.
    pub log10_mean: Option<f64>,
    pub log10_std: Option<f64>,
    pub quantiles: Vec<Quantile>,
    pub density: MarginalDensity,
}

/// A particle and its weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TopParticle {
    pub index: usize,
    pub weight: f64,
    pub params: Vec<f64>,
}

/// The posterior summary of an ensemble.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PosteriorSummary {
    pub ess: f64,
    pub params: Vec<ParamSummary>,
    pub top: Vec<TopParticle>,
}

/// Weighted mean and standard deviation.
pub fn weighted_mean_std(values: &[f64], weights: &[f64]) -> (f64, f64) {
    let mean: f64 = values.iter().zip(weights).map(|(x, w)| w * x).sum();
    let var: f64 = values
        .iter()
        .zip(weights)
        .map(|(x, w)| w * (x - mean) * (x - mean))
        .sum();
    (mean, var.max(0.0).sqrt())
}

/// Quantiles of the weighted empirical distribution (see the module doc); `weights` sum to 1.
/// NaN only if no weight is positive ([`summarize`] refuses such weights before).
pub fn weighted_quantiles(values: &[f64], weights: &[f64], probabilities: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]).then(a.cmp(&b)));
    let last_positive = order.iter().rev().find(|&&i| weights[i] > 0.0).copied();
    probabilities
        .iter()
        .map(|&p| {
            let mut cum = 0.0;
            for &i in &order {
                cum += weights[i];
                // a relative tolerance absorbs rounding in the running sum
                if weights[i] > 0.0 && cum >= p * (1.0 - 1e-12) {
                    return values[i];
                }
            }
            last_positive.map_or(f64::NAN, |i| values[i])
        })
        .collect()
}

/// The `k` particles of largest weight, heaviest first (ties by index).
pub fn top_k(log_weights: &[f64], k: usize) -> Vec<(usize, f64)> {
    let mut order: Vec<usize> = (0..log_weights.len()).collect();
    order.sort_by(|&a, &b| log_weights[b].total_cmp(&log_weights[a]).then(a.cmp(&b)));
    order
        .into_iter()
        .take(k)
        .map(|i| (i, log_weights[i].exp()))
        .collect()
}

/// Summarise the ensemble `samples` (N x d, parameter units) with normalised or unnormalised
/// log weights.
pub fn summarize(
    prior: &Prior,
    samples: &[Vec<f64>],
    log_weights: &[f64],
    opts: &SummaryOptions,
) -> Result<PosteriorSummary, FilterError> {
    if samples.len() != log_weights.len() {
        return Err(FilterError::DimensionMismatch {
            what: "log weights (one per sample)".into(),
            expected: samples.len(),
            got: log_weights.len(),
        });
    }
    if let Some((i, s)) = samples
        .iter()
        .enumerate()
        .find(|(_, s)| s.len() != prior.dim())
    {
        return Err(FilterError::DimensionMismatch {
            what: format!("sample {i}"),
            expected: prior.dim(),
            got: s.len(),
        });
    }
    if samples.iter().flatten().any(|x| !x.is_finite()) {
        return Err(FilterError::InvalidInput(
            "a sample holds a non-finite value".into(),
        ));
    }
    if opts.grid_points < 2 || opts.quantiles.iter().any(|p| !(*p > 0.0 && *p < 1.0)) {
        return Err(FilterError::InvalidInput(format!(
            "summary options: grid_points must be >= 2 and quantiles in (0, 1), got {} and {:?}",
            opts.grid_points, opts.quantiles
        )));
    }
    let weights = normalised_weights(log_weights)
        .ok_or_else(|| FilterError::InvalidInput("every weight is zero".into()))?;
    let lse_shift = super::linalg::log_sum_exp(log_weights);
    let ess = ess_of_log_weights(log_weights);
    let params = prior
        .params()
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let x: Vec<f64> = samples.iter().map(|s| s[k]).collect();
            summarize_param(p, &x, &weights, ess, opts)
        })
        .collect();
    let top = top_k(log_weights, opts.top_k)
        .into_iter()
        .map(|(index, _)| TopParticle {
            index,
            weight: (log_weights[index] - lse_shift).exp(),
            params: samples[index].clone(),
        })
        .collect();
    Ok(PosteriorSummary { ess, params, top })
}

fn summarize_param(
    p: &ParamPrior,
    x: &[f64],
    weights: &[f64],
    ess: f64,
    opts: &SummaryOptions,
) -> ParamSummary {
    let (mean, std) = weighted_mean_std(x, weights);
    let log10 = p.kind == PriorKind::LogUniform;
    // Density coordinate: the one the prior is uniform in.
    let (z, lower, upper): (Vec<f64>, f64, f64) = if log10 {
        (
            x.iter().map(|v| v.max(f64::MIN_POSITIVE).log10()).collect(),
            p.lower.log10(),
            p.upper.log10(),
        )
    } else {
        (x.to_vec(), p.lower, p.upper)
    };
    let (z_mean, z_std) = weighted_mean_std(&z, weights);
    let quantiles = weighted_quantiles(x, weights, &opts.quantiles)
        .into_iter()
        .zip(&opts.quantiles)
        .map(|(value, &probability)| Quantile { probability, value })
        .collect();
    let density = kde(
        &z,
        weights,
        ess,
        z_std,
        lower,
        upper,
        opts.grid_points,
        log10,
    );
    ParamSummary {
        name: p.name.clone(),
        mean,
        std,
        log10_mean: log10.then_some(z_mean),
        log10_std: log10.then_some(z_std),
        quantiles,
        density,
    }
}

/// Silverman's rule on the effective sample size (see the module doc).
pub fn silverman_bandwidth(z: &[f64], weights: &[f64], ess: f64, std: f64, width: f64) -> f64 {
    let q = weighted_quantiles(z, weights, &[0.25, 0.75]);
    let iqr = (q[1] - q[0]) / 1.349;
    let spread = if iqr > 0.0 { std.min(iqr) } else { std };
    if spread > 0.0 {
        0.9 * spread * ess.max(1.0).powf(-0.2)
    } else {
        0.01 * width
    }
}

#[allow(clippy::too_many_arguments)]
fn kde(
    z: &[f64],
    weights: &[f64],
    ess: f64,
    std: f64,
    lower: f64,
    upper: f64,
    points: usize,
    log10_scale: bool,
) -> MarginalDensity {
    let h = silverman_bandwidth(z, weights, ess, std, upper - lower);
    let norm = 1.0 / (h * (2.0 * std::f64::consts::PI).sqrt());
    let step = (upper - lower) / (points - 1) as f64;
    let grid: Vec<f64> = (0..points).map(|g| lower + g as f64 * step).collect();
    let live: Vec<(f64, f64)> = z
        .iter()
        .zip(weights)
        .filter(|(_, w)| **w > 0.0)
        .map(|(z, w)| (*z, *w))
        .collect();
    let density = grid
        .iter()
        .map(|&g| {
            live.iter()
                .map(|&(zi, w)| {
                    let k = |c: f64| (-0.5 * ((g - c) / h).powi(2)).exp();
                    w * (k(zi) + k(2.0 * lower - zi) + k(2.0 * upper - zi))
                })
                .sum::<f64>()
                * norm
        })
        .collect();
    MarginalDensity {
        log10_scale,
        grid,
        density,
        bandwidth: h,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn uniform_prior(lower: f64, upper: f64) -> Prior {
        Prior::new(vec![ParamPrior {
            name: "a".into(),
            kind: PriorKind::Uniform,
            lower,
            upper,
        }])
        .unwrap()
    }

    #[test]
    fn hand_computed_mean_std_quantiles_and_top() {
        // values 1, 2, 3, 4 with weights 0.1, 0.2, 0.3, 0.4:
        // mean = 3, var = 0.1*4 + 0.2*1 + 0 + 0.4*1 = 1.0
        // cumulative 0.1, 0.3, 0.6, 1.0 -> q(0.025) = 1, q(0.3) = 2, q(0.5) = 3, q(0.975) = 4
        let x = [4.0, 1.0, 3.0, 2.0];
        let w = [0.4, 0.1, 0.3, 0.2];
        let (m, s) = weighted_mean_std(&x, &w);
        assert!((m - 3.0).abs() < 1e-15 && (s - 1.0).abs() < 1e-15);
        assert_eq!(
            weighted_quantiles(&x, &w, &[0.025, 0.3, 0.5, 0.975]),
            vec![1.0, 2.0, 3.0, 4.0]
        );
        let lw: Vec<f64> = w.iter().map(|v: &f64| v.ln()).collect();
        assert_eq!(
            top_k(&lw, 2).iter().map(|t| t.0).collect::<Vec<_>>(),
            vec![0, 2]
        );
        let samples: Vec<Vec<f64>> = x.iter().map(|v| vec![*v]).collect();
        let sum = summarize(
            &uniform_prior(0.0, 5.0),
            &samples,
            &lw,
            &SummaryOptions::default(),
        )
        .unwrap();
        assert!((sum.params[0].mean - 3.0).abs() < 1e-12);
        assert_eq!(sum.top[0].params, vec![4.0]);
        assert!((sum.top[0].weight - 0.4).abs() < 1e-12);
        assert!((sum.ess - 1.0 / 0.3).abs() < 1e-12);
    }

    #[test]
    fn kde_integrates_to_one_and_matches_a_gaussian() {
        // 20000 equally weighted draws of N(0.5, 0.1) on [0, 1]: the KDE at the mode is close
        // to 1/(0.1 sqrt(2 pi)) = 3.989 (Silverman slightly oversmooths: ~1 % low).
        let mut rng = Rng::seed_from(4);
        let n = 20_000;
        let samples: Vec<Vec<f64>> = (0..n).map(|_| vec![0.5 + 0.1 * rng.normal()]).collect();
        let samples: Vec<Vec<f64>> = samples
            .into_iter()
            .filter(|s| (0.0..=1.0).contains(&s[0]))
            .collect();
        let lw = vec![0.0; samples.len()];
        let opts = SummaryOptions {
            grid_points: 201,
            ..Default::default()
        };
        let s = summarize(&uniform_prior(0.0, 1.0), &samples, &lw, &opts).unwrap();
        let d = &s.params[0].density;
        let dz = d.grid[1] - d.grid[0];
        let integral: f64 = d.density.windows(2).map(|p| 0.5 * (p[0] + p[1]) * dz).sum();
        assert!((integral - 1.0).abs() < 2e-3, "{integral}");
        let peak = d.density[100];
        assert!((peak / 3.989 - 1.0).abs() < 0.03, "{peak}");
        let h_expect = 0.9 * 0.1 * (samples.len() as f64).powf(-0.2);
        assert!((d.bandwidth / h_expect - 1.0).abs() < 0.05);
        // quantiles of the Gaussian: 0.5 -/+ 1.96 * 0.1
        let q = &s.params[0].quantiles;
        assert!((q[0].value - 0.304).abs() < 0.01 && (q[2].value - 0.696).abs() < 0.01);
    }

    #[test]
    fn reflection_keeps_mass_at_a_bound_and_log_parameters_use_log10() {
        // all weight near the lower bound of a log-uniform prior
        let prior = Prior::new(vec![ParamPrior {
            name: "young_pa".into(),
            kind: PriorKind::LogUniform,
            lower: 1e7,
            upper: 1e11,
        }])
        .unwrap();
        let samples: Vec<Vec<f64>> = (0..200)
            .map(|i| vec![1e7 * 10f64.powf(i as f64 * 0.001)])
            .collect();
        let lw = vec![0.0; 200];
        let opts = SummaryOptions {
            grid_points: 2001,
            ..Default::default()
        };
        let s = summarize(&prior, &samples, &lw, &opts).unwrap();
        let p = &s.params[0];
        assert!(p.density.log10_scale);
        assert!((p.log10_mean.unwrap() - (7.0 + 0.0995)).abs() < 1e-9);
        let dz = p.density.grid[1] - p.density.grid[0];
        let integral: f64 = p
            .density
            .density
            .windows(2)
            .map(|d| 0.5 * (d[0] + d[1]) * dz)
            .sum();
        assert!((integral - 1.0).abs() < 2e-3, "{integral}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let p = uniform_prior(0.0, 1.0);
        let o = SummaryOptions::default();
        assert!(summarize(&p, &[vec![0.5]], &[0.0, 0.0], &o).is_err());
        assert!(summarize(&p, &[vec![0.5, 0.1]], &[0.0], &o).is_err());
        assert!(summarize(&p, &[vec![0.5]], &[f64::NEG_INFINITY], &o).is_err());
        assert!(summarize(&p, &[vec![f64::NAN]], &[0.0], &o).is_err());
    }
}
