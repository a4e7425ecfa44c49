//! Small numerical helpers of the diagnosis: log-sum-exp, the normal and chi-square tails,
//! weighted moments and quantiles, lag-1 autocorrelation. Fixed summation order throughout.

/// ln sum exp(x) without overflow; -inf for an empty slice or all -inf.
pub fn log_sum_exp(xs: &[f64]) -> f64 {
    let m = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + xs.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

/// Normalised linear weights from log weights (zero where -inf).
pub fn normalise_log_weights(log_w: &[f64]) -> Vec<f64> {
    let lse = log_sum_exp(log_w);
    log_w.iter().map(|l| (l - lse).exp()).collect()
}

/// Effective sample size 1 / sum w^2 of normalised weights.
pub fn ess(weights: &[f64]) -> f64 {
    let s2: f64 = weights.iter().map(|w| w * w).sum();
    if s2 > 0.0 {
        1.0 / s2
    } else {
        0.0
    }
}

/// ln Gamma(x) for x > 0 (Lanczos, g = 7, 9 terms; ~1e-15 relative).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised upper incomplete gamma Q(a, x) (series below a + 1, continued fraction above).
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut del, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        (1.0 - sum * (-x + a * x.ln() - gln).exp()).max(0.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        ((-x + a * x.ln() - gln).exp() * h).clamp(0.0, 1.0)
    }
}

/// P(X >= x) for X ~ chi-square with `dof` degrees of freedom.
pub fn chi2_sf(x: f64, dof: f64) -> f64 {
    if dof <= 0.0 {
        return 1.0;
    }
    gamma_q(0.5 * dof, 0.5 * x)
}

/// Standard normal upper tail P(Z >= z), via the complementary error function.
pub fn normal_sf(z: f64) -> f64 {
    0.5 * erfc(z / std::f64::consts::SQRT_2)
}

/// Complementary error function (Numerical Recipes' Chebyshev fit, |error| < 1.2e-7).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let ans = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 {
        ans
    } else {
        2.0 - ans
    }
}

/// Weighted mean of `xs` with normalised weights.
pub fn weighted_mean(xs: &[f64], w: &[f64]) -> f64 {
    crate::filter::summary::weighted_mean_std(xs, w).0
}

/// Weighted standard deviation (normalised weights).
pub fn weighted_sd(xs: &[f64], w: &[f64]) -> f64 {
    crate::filter::summary::weighted_mean_std(xs, w).1
}

/// Weighted quantile (normalised weights), by the cumulative weight of the sorted values.
pub fn weighted_quantile(xs: &[f64], w: &[f64], q: f64) -> f64 {
    let mut idx: Vec<usize> = (0..xs.len()).collect();
    idx.sort_by(|&a, &b| xs[a].total_cmp(&xs[b]));
    let mut cum = 0.0;
    for &i in &idx {
        cum += w[i];
        if cum >= q {
            return xs[i];
        }
    }
    idx.last().map(|&i| xs[i]).unwrap_or(f64::NAN)
}

/// Lag-1 autocorrelation sum z_t z_t+1 / sum z_t^2 of a series (0 when too short).
pub fn lag1_autocorrelation(z: &[f64]) -> f64 {
    if z.len() < 3 {
        return 0.0;
    }
    let den: f64 = z.iter().map(|v| v * v).sum();
    if den <= 0.0 {
        return 0.0;
    }
    let num: f64 = z.windows(2).map(|p| p[0] * p[1]).sum();
    num / den
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_matches_factorials() {
        for n in 1..15u32 {
            let fact: f64 = (1..n).map(|k| k as f64).product();
            assert!((ln_gamma(n as f64) - fact.ln()).abs() < 1e-10, "n = {n}");
        }
        // Gamma(1/2) = sqrt(pi).
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-12);
    }

    #[test]
    fn chi2_tail_matches_closed_forms() {
        // dof 2: P(X >= x) = exp(-x/2).
        for x in [0.1, 1.0, 5.0, 30.0] {
            assert!((chi2_sf(x, 2.0) - (-x / 2.0).exp()).abs() < 1e-12);
        }
        // dof 1: P(X >= z^2) = 2 P(Z >= z).
        for z in [0.5f64, 1.0, 2.0, 3.0] {
            assert!((chi2_sf(z * z, 1.0) - 2.0 * normal_sf(z)).abs() < 1e-6);
        }
        // The median of chi2(100) is about 99.33.
        assert!((chi2_sf(99.334, 100.0) - 0.5).abs() < 1e-3);
    }

    #[test]
    fn normal_tail_values() {
        assert!((normal_sf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_sf(1.96) - 0.025).abs() < 1e-4);
        assert!((normal_sf(-1.0) - 0.841_344_7).abs() < 1e-6);
    }

    #[test]
    fn weighted_summaries() {
        let xs = [1.0, 2.0, 3.0, 4.0];
        let w = [0.1, 0.2, 0.3, 0.4];
        assert!((weighted_mean(&xs, &w) - 3.0).abs() < 1e-12);
        assert!((weighted_sd(&xs, &w) - 1.0).abs() < 1e-12);
        assert_eq!(weighted_quantile(&xs, &w, 0.5), 3.0);
        assert_eq!(weighted_quantile(&xs, &w, 0.05), 1.0);
        let lw = [0.0, f64::NEG_INFINITY, 0.0];
        let n = normalise_log_weights(&lw);
        assert_eq!(n, vec![0.5, 0.0, 0.5]);
        assert!((ess(&n) - 2.0).abs() < 1e-12);
        assert!((log_sum_exp(&[1000.0, 1000.0]) - (1000.0 + 2f64.ln())).abs() < 1e-12);
    }

    #[test]
    fn autocorrelation_of_white_and_smooth_series() {
        let mut r = crate::rng::Rng::seed_from(5);
        let white: Vec<f64> = (0..2000).map(|_| r.normal()).collect();
        assert!(lag1_autocorrelation(&white).abs() < 0.08);
        let smooth: Vec<f64> = (0..200).map(|t| (t as f64 / 20.0).sin()).collect();
        assert!(lag1_autocorrelation(&smooth) > 0.95);
    }
}
