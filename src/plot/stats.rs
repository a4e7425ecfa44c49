//! Weighted-ensemble statistics the figures need (and the caller may use to fill the plot
//! data from raw particles): normalised weights, ESS, mean/std, quantiles, top-k, the
//! 5-95 % band of an ensemble of curves, a weighted kernel density and a weighted correlation.
//!
//! Values that are NaN or infinite are left out together with their weights (a failed particle
//! has no prediction); weights must be finite and non-negative with a positive sum.

use super::PlotError;

const WHAT: &str = "weighted statistics";

/// Weights scaled to sum to one. Errors on negative, NaN or infinite weights or a zero sum.
pub fn normalised_weights(weights: &[f64]) -> Result<Vec<f64>, PlotError> {
    if let Some((i, w)) = weights
        .iter()
        .enumerate()
        .find(|(_, w)| !w.is_finite() || **w < 0.0)
    {
        return Err(PlotError::invalid(
            WHAT,
            format!("weight {i} is {w}; expected finite weights >= 0"),
        ));
    }
    let total: f64 = weights.iter().sum();
    if total <= 0.0 {
        return Err(PlotError::invalid(
            WHAT,
            format!(
                "the {} weights sum to {total}; expected a positive sum",
                weights.len()
            ),
        ));
    }
    Ok(weights.iter().map(|w| w / total).collect())
}

/// Effective sample size 1 / sum(w_i^2) of normalised weights (0 when the weights are invalid).
pub fn effective_sample_size(weights: &[f64]) -> f64 {
    match normalised_weights(weights) {
        Ok(w) => 1.0 / w.iter().map(|x| x * x).sum::<f64>(),
        Err(_) => 0.0,
    }
}

/// (value, weight) pairs with a finite value and a positive weight, weights renormalised.
fn valid_pairs(values: &[f64], weights: &[f64]) -> Result<Vec<(f64, f64)>, PlotError> {
    if values.len() != weights.len() {
        return Err(PlotError::invalid(
            WHAT,
            format!(
                "{} values but {} weights; expected one weight per value",
                values.len(),
                weights.len()
            ),
        ));
    }
    normalised_weights(weights)?;
    let pairs: Vec<(f64, f64)> = values
        .iter()
        .zip(weights)
        .filter(|(v, w)| v.is_finite() && **w > 0.0)
        .map(|(&v, &w)| (v, w))
        .collect();
    let total: f64 = pairs.iter().map(|p| p.1).sum();
    if pairs.is_empty() || total <= 0.0 {
        return Err(PlotError::invalid(
            WHAT,
            "no value with a positive weight is finite; expected at least one",
        ));
    }
    Ok(pairs.into_iter().map(|(v, w)| (v, w / total)).collect())
}

/// Weighted mean and standard deviation (population form, sum w = 1).
pub fn weighted_mean_std(values: &[f64], weights: &[f64]) -> Result<(f64, f64), PlotError> {
    let (v, w): (Vec<f64>, Vec<f64>) = valid_pairs(values, weights)?.into_iter().unzip();
    Ok(crate::filter::summary::weighted_mean_std(&v, &w))
}

/// Weighted quantile: the smallest value whose cumulative weight reaches `q` (0 <= q <= 1).
pub fn weighted_quantile(values: &[f64], weights: &[f64], q: f64) -> Result<f64, PlotError> {
    if !(0.0..=1.0).contains(&q) {
        return Err(PlotError::invalid(
            WHAT,
            format!("quantile level {q}; expected 0..=1"),
        ));
    }
    let mut pairs = valid_pairs(values, weights)?;
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut cumulative = 0.0;
    for &(v, w) in &pairs {
        cumulative += w;
        // Tolerance: the cumulative sum of normalised weights can fall short of 1 by rounding.
        if cumulative >= q - 1e-12 {
            return Ok(v);
        }
    }
    Ok(pairs[pairs.len() - 1].0)
}

/// Indices of the `k` largest weights, largest first; ties go to the lower index.
pub fn top_k(weights: &[f64], k: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..weights.len())
        .filter(|&i| weights[i].is_finite() && weights[i] > 0.0)
        .collect();
    idx.sort_by(|&a, &b| weights[b].total_cmp(&weights[a]).then(a.cmp(&b)));
    idx.truncate(k);
    idx
}

/// Per-step weighted quantile band of an ensemble of curves: `curves[particle][step]`, one
/// weight per particle. Returns (low, high) per step; a step where no weighted particle has a
/// value gives NaN there (the figure leaves a gap).
pub fn ensemble_band(
    curves: &[Vec<f64>],
    weights: &[f64],
    q_low: f64,
    q_high: f64,
) -> Result<(Vec<f64>, Vec<f64>), PlotError> {
    if curves.len() != weights.len() {
        return Err(PlotError::invalid(
            WHAT,
            format!(
                "{} curves but {} weights; expected one weight per particle",
                curves.len(),
                weights.len()
            ),
        ));
    }
    if !(0.0..=1.0).contains(&q_low) || !(0.0..=1.0).contains(&q_high) || q_low > q_high {
        return Err(PlotError::invalid(
            WHAT,
            format!("band levels {q_low}..{q_high}; expected 0 <= low <= high <= 1"),
        ));
    }
    normalised_weights(weights)?;
    let steps = curves.iter().map(Vec::len).max().unwrap_or(0);
    let mut low = Vec::with_capacity(steps);
    let mut high = Vec::with_capacity(steps);
    let mut column = vec![f64::NAN; curves.len()];
    for t in 0..steps {
        for (c, curve) in column.iter_mut().zip(curves) {
            *c = curve.get(t).copied().unwrap_or(f64::NAN);
        }
        match (
            weighted_quantile(&column, weights, q_low),
            weighted_quantile(&column, weights, q_high),
        ) {
            (Ok(l), Ok(h)) => {
                low.push(l);
                high.push(h);
            }
            _ => {
                low.push(f64::NAN);
                high.push(f64::NAN);
            }
        }
    }
    Ok((low, high))
}

/// Weighted Gaussian kernel density of `values` on `grid`, integrating to one over the real
/// line. The bandwidth is Silverman's rule with the effective sample size, but never below
/// `min_bandwidth`: late in a filter run a handful of particles carry all the weight and the
/// rule alone would give needles.
pub(crate) fn weighted_kde(
    values: &[f64],
    weights: &[f64],
    grid: &[f64],
    min_bandwidth: f64,
) -> Result<Vec<f64>, PlotError> {
    let pairs = valid_pairs(values, weights)?;
    let w: Vec<f64> = pairs.iter().map(|p| p.1).collect();
    let ess = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
    let mean: f64 = pairs.iter().map(|(v, w)| v * w).sum();
    let sd = pairs
        .iter()
        .map(|(v, w)| w * (v - mean) * (v - mean))
        .sum::<f64>()
        .sqrt();
    let h = (1.06 * sd * ess.powf(-0.2)).max(min_bandwidth);
    if !(h.is_finite() && h > 0.0) {
        return Err(PlotError::invalid(
            WHAT,
            format!("kernel bandwidth {h}; expected a positive minimum bandwidth"),
        ));
    }
    let norm = 1.0 / (h * (2.0 * std::f64::consts::PI).sqrt());
    // Particles with negligible weight change nothing visible; skipping them keeps 2000 x 200 cheap.
    let w_max = w.iter().cloned().fold(0.0, f64::max);
    let active: Vec<(f64, f64)> = pairs.into_iter().filter(|p| p.1 > 1e-9 * w_max).collect();
    Ok(grid
        .iter()
        .map(|&g| {
            active
                .iter()
                .map(|&(v, w)| {
                    let z = (g - v) / h;
                    w * (-0.5 * z * z).exp()
                })
                .sum::<f64>()
                * norm
        })
        .collect())
}

/// Weighted Pearson correlation of two parameters over the ensemble (None if either is constant).
pub fn weighted_correlation(xs: &[f64], ys: &[f64], weights: &[f64]) -> Option<f64> {
    if xs.len() != ys.len() || xs.len() != weights.len() {
        return None;
    }
    let w = normalised_weights(weights).ok()?;
    let keep: Vec<(f64, f64, f64)> = xs
        .iter()
        .zip(ys)
        .zip(&w)
        .filter(|((x, y), w)| x.is_finite() && y.is_finite() && **w > 0.0)
        .map(|((&x, &y), &w)| (x, y, w))
        .collect();
    let total: f64 = keep.iter().map(|k| k.2).sum();
    if total <= 0.0 {
        return None;
    }
    let mx = keep.iter().map(|k| k.0 * k.2).sum::<f64>() / total;
    let my = keep.iter().map(|k| k.1 * k.2).sum::<f64>() / total;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for &(x, y, w) in &keep {
        sxx += w * (x - mx) * (x - mx);
        syy += w * (y - my) * (y - my);
        sxy += w * (x - mx) * (y - my);
    }
    let denom = (sxx * syy).sqrt();
    (denom > 1e-300 * total).then(|| (sxy / denom).clamp(-1.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_and_quantiles_of_a_known_ensemble() {
        let v = [1.0, 2.0, 3.0, 4.0];
        let w = [1.0, 1.0, 1.0, 1.0];
        let (m, s) = weighted_mean_std(&v, &w).unwrap();
        assert!((m - 2.5).abs() < 1e-12);
        assert!((s - 1.25f64.sqrt()).abs() < 1e-12);
        assert_eq!(weighted_quantile(&v, &w, 0.5).unwrap(), 2.0);
        assert_eq!(weighted_quantile(&v, &w, 0.95).unwrap(), 4.0);
        // All weight on one particle: every quantile is its value.
        assert_eq!(
            weighted_quantile(&v, &[0.0, 0.0, 5.0, 0.0], 0.05).unwrap(),
            3.0
        );
    }

    #[test]
    fn invalid_weights_are_errors_not_panics() {
        assert!(weighted_mean_std(&[1.0], &[f64::NAN]).is_err());
        assert!(weighted_mean_std(&[1.0, 2.0], &[0.0, 0.0]).is_err());
        assert!(weighted_mean_std(&[1.0], &[1.0, 2.0]).is_err());
        assert!(weighted_mean_std(&[], &[]).is_err());
        assert!(weighted_quantile(&[f64::NAN], &[1.0], 0.5).is_err());
        assert_eq!(effective_sample_size(&[-1.0, 2.0]), 0.0);
    }

    #[test]
    fn ess_top_k_and_band() {
        assert!((effective_sample_size(&[1.0; 8]) - 8.0).abs() < 1e-12);
        assert_eq!(top_k(&[0.1, 0.5, 0.5, f64::NAN, 0.2], 3), vec![1, 2, 4]);
        let curves = vec![vec![0.0, 1.0], vec![1.0, 2.0], vec![2.0, f64::NAN]];
        let (lo, hi) = ensemble_band(&curves, &[1.0, 1.0, 1.0], 0.05, 0.95).unwrap();
        assert_eq!(lo, vec![0.0, 1.0]);
        assert_eq!(hi, vec![2.0, 2.0]);
    }

    #[test]
    fn kde_integrates_to_one_and_respects_the_bandwidth_floor() {
        let grid: Vec<f64> = (0..=400).map(|i| -10.0 + 0.05 * i as f64).collect();
        let d = weighted_kde(&[0.0, 1.0], &[0.0, 1.0], &grid, 0.5).unwrap();
        let integral: f64 = d.iter().sum::<f64>() * 0.05;
        assert!((integral - 1.0).abs() < 1e-3, "integral {integral}");
        let peak = d.iter().cloned().fold(0.0, f64::max);
        let expected = 1.0 / (0.5 * (2.0 * std::f64::consts::PI).sqrt());
        assert!((peak - expected).abs() < 1e-6, "peak {peak} vs {expected}");
    }

    #[test]
    fn correlation_sign() {
        let x = [1.0, 2.0, 3.0, 4.0];
        let w = [1.0; 4];
        assert!((weighted_correlation(&x, &[2.0, 4.0, 6.0, 8.0], &w).unwrap() - 1.0).abs() < 1e-12);
        assert!(weighted_correlation(&x, &[4.0, 3.0, 2.0, 1.0], &w).unwrap() < -0.99);
        assert!(weighted_correlation(&x, &[1.0; 4], &w).is_none());
    }
}
