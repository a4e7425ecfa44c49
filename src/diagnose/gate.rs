//! The adequacy gate, from the stored ensemble only: posterior-predictive checks on the
//! features a geotechnical engineer reads off a drained triaxial curve (peak stress ratio,
//! strain at peak, maximum contraction, maximum dilatancy rate, post-peak softening), the
//! chi-square of the standardised residuals at the posterior-mean prediction, and their lag-1
//! autocorrelation per observable (a misfit that is systematic, not noise, is correlated
//! from step to step). Two more features check the ends of the recording, where
//! interpolated or digitised curves carry artefacts (the masked-artefact check): the slopes
//! of eps_v and of the ratio over the last steps, and the standardised residuals of the
//! first and last steps (their mean and energy). The family of checks is held at `family_alpha` by Bonferroni, so a
//! well-specified model passes with probability >= 1 - family_alpha.

use serde::{Deserialize, Serialize};

use super::ensemble::Ensemble;
use super::layout::TestLayout;
use super::mechanisms::{EPS_V, RATIO};
use super::noise::FrozenNoise;
use super::stats::{chi2_sf, lag1_autocorrelation, normal_sf};
use super::DiagnoseError;
use crate::filter::systematic;
use crate::rng::Rng;

/// Options of the gate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GateOptions {
    /// Probability that a well-specified model is flagged by any check.
    pub family_alpha: f64,
    /// Posterior-predictive replicates.
    pub replicates: usize,
    /// Half-width (steps) of the central difference of the dilatancy rate.
    pub rate_half_width: usize,
    pub seed: u64,
}

impl Default for GateOptions {
    fn default() -> Self {
        GateOptions {
            family_alpha: 0.05,
            replicates: 2000,
            rate_half_width: 5,
            seed: 7,
        }
    }
}

/// One check of the gate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GateCheck {
    /// e.g. `peak_ratio`, `chi_square`, `autocorrelation_eps_v`.
    pub name: String,
    /// Segment label, where the check is per test.
    pub segment: Option<String>,
    /// Value on the recording.
    pub observed: f64,
    /// What the calibrated model leads one to expect (replicate mean, dof, ...).
    pub expected: f64,
    pub p_value: f64,
    pub flagged: bool,
}

/// The gate's verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GateResult {
    pub checks: Vec<GateCheck>,
    /// Nothing flagged.
    pub passed: bool,
    /// Bonferroni level of each check.
    pub alpha_per_check: f64,
    /// Root mean square of the standardised residuals, [ratio, eps_v] (noise units).
    pub rmse_noise_units: [f64; 2],
}

/// Steps over which the end-of-recording slopes are fitted.
pub const END_STEPS: usize = 8;

/// Least-squares slope per step of `ys` against their indices `ks`.
fn slope(ks: &[usize], ys: &[f64]) -> f64 {
    let n = ks.len() as f64;
    let mk = ks.iter().sum::<usize>() as f64 / n;
    let my = ys.iter().sum::<f64>() / n;
    let sxy: f64 = ks
        .iter()
        .zip(ys)
        .map(|(&k, y)| (k as f64 - mk) * (y - my))
        .sum();
    let sxx: f64 = ks.iter().map(|&k| (k as f64 - mk).powi(2)).sum();
    if sxx > 0.0 {
        sxy / sxx
    } else {
        0.0
    }
}

/// The curve features of one segment's rows (unmasked only).
fn features(
    rows: &[Vec<f64>],
    masked: &[bool],
    strain_step: f64,
    half_width: usize,
) -> Option<[f64; N_FEATURES]> {
    let used: Vec<usize> = (0..rows.len()).filter(|&k| !masked[k]).collect();
    if used.len() < 4 {
        return None;
    }
    let k_peak = *used
        .iter()
        .max_by(|&&a, &&b| rows[a][RATIO].total_cmp(&rows[b][RATIO]))?;
    let peak = rows[k_peak][RATIO];
    let max_contraction = used
        .iter()
        .map(|&k| rows[k][EPS_V])
        .fold(f64::MIN, f64::max);
    let w = half_width.max(1);
    let mut max_rate = f64::MIN;
    for k in w..rows.len().saturating_sub(w) {
        if !masked[k - w] && !masked[k + w] {
            let rate = -(rows[k + w][EPS_V] - rows[k - w][EPS_V]) / (2 * w) as f64 / strain_step;
            max_rate = max_rate.max(rate);
        }
    }
    let tail: Vec<f64> = used.iter().rev().take(5).map(|&k| rows[k][RATIO]).collect();
    let softening = peak - tail.iter().sum::<f64>() / tail.len() as f64;
    let end: Vec<usize> = used.iter().rev().take(END_STEPS).rev().copied().collect();
    let end_v: Vec<f64> = end.iter().map(|&k| rows[k][EPS_V]).collect();
    let end_r: Vec<f64> = end.iter().map(|&k| rows[k][RATIO]).collect();
    Some([
        peak,
        (k_peak + 1) as f64 * strain_step,
        max_contraction,
        if max_rate == f64::MIN { 0.0 } else { max_rate },
        softening,
        slope(&end, &end_v) / strain_step,
        slope(&end, &end_r) / strain_step,
    ])
}

const N_FEATURES: usize = 7;

const FEATURE_NAMES: [&str; N_FEATURES] = [
    "peak_ratio",
    "strain_at_peak",
    "max_contraction",
    "max_dilatancy_rate",
    "post_peak_softening",
    "end_slope_eps_v",
    "end_slope_ratio",
];

/// Runs the gate on a calibrated ensemble against the recording `observed`.
pub fn gate(
    ensemble: &Ensemble,
    observed: &[Vec<f64>],
    noise: &FrozenNoise,
    layout: &TestLayout,
    opts: &GateOptions,
) -> Result<GateResult, DiagnoseError> {
    let n_rows = layout.n_rows();
    super::layout::check_history(observed, layout, 2, "recording")?;
    ensemble.validate(n_rows)?;
    if !(opts.family_alpha > 0.0 && opts.family_alpha < 1.0) || opts.replicates < 100 {
        return Err(DiagnoseError::InvalidInput(
            "gate: family_alpha in (0, 1) and >= 100 replicates expected".into(),
        ));
    }
    let masked = &ensemble.masked;
    let n_seg = layout.segments.len();
    let n_checks = N_FEATURES * n_seg + 1 + 6 * n_seg;
    let alpha = opts.family_alpha / n_checks as f64;
    let mut checks = Vec::with_capacity(n_checks);

    // Posterior-predictive replicates: a particle drawn by weight plus frozen noise.
    let mut rng = Rng::seed_from(opts.seed);
    let picks = systematic(&ensemble.log_weights, opts.replicates, &mut rng)
        .map_err(|e| DiagnoseError::Filter(e.to_string()))?;
    for (s, seg) in layout.segments.iter().enumerate() {
        let range = layout.rows_of(s);
        let seg_mask = &masked[range.clone()];
        let obs = features(
            &observed[range.clone()],
            seg_mask,
            seg.axial_strain_step,
            opts.rate_half_width,
        )
        .ok_or_else(|| {
            DiagnoseError::InvalidInput(format!("segment '{}': too few unmasked rows", seg.label))
        })?;
        let mut reps: Vec<[f64; N_FEATURES]> = Vec::with_capacity(picks.len());
        for &i in &picks {
            let Some(h) = &ensemble.histories[i] else {
                continue;
            };
            let noisy: Vec<Vec<f64>> = h[range.clone()]
                .iter()
                .map(|r| {
                    vec![
                        r[RATIO] + noise.ratio_sd * rng.normal(),
                        r[EPS_V] + noise.eps_v_sd * rng.normal(),
                    ]
                })
                .collect();
            if let Some(f) = features(
                &noisy,
                seg_mask,
                seg.axial_strain_step,
                opts.rate_half_width,
            ) {
                reps.push(f);
            }
        }
        let r = reps.len() as f64;
        for (j, name) in FEATURE_NAMES.iter().enumerate() {
            let above = reps.iter().filter(|f| f[j] >= obs[j]).count() as f64;
            let below = reps.iter().filter(|f| f[j] <= obs[j]).count() as f64;
            let p = (2.0 * (above.min(below) + 1.0) / (r + 1.0)).min(1.0);
            checks.push(GateCheck {
                name: name.to_string(),
                segment: Some(seg.label.clone()),
                observed: obs[j],
                expected: reps.iter().map(|f| f[j]).sum::<f64>() / r.max(1.0),
                p_value: p,
                flagged: p < alpha,
            });
        }
    }

    // Chi-square and autocorrelation at the posterior-mean prediction.
    let mean = ensemble.mean_history();
    let z = noise.standardise(observed, &mean);
    let used: Vec<usize> = (0..n_rows).filter(|&t| !masked[t]).collect();
    let chi2: f64 = used
        .iter()
        .map(|&t| z[t][0].powi(2) + z[t][1].powi(2))
        .sum();
    let dof = (2 * used.len()) as f64 - ensemble.param_names.len() as f64;
    let p = chi2_sf(chi2, dof);
    checks.push(GateCheck {
        name: "chi_square".into(),
        segment: None,
        observed: chi2,
        expected: dof,
        p_value: p,
        flagged: p < alpha,
    });
    let mut rmse = [0.0; 2];
    for (c, col) in [(0usize, "stress_ratio"), (1usize, "eps_v")] {
        rmse[c] = (used.iter().map(|&t| z[t][c].powi(2)).sum::<f64>() / used.len() as f64).sqrt();
        for (s, seg) in layout.segments.iter().enumerate() {
            let series: Vec<f64> = layout
                .rows_of(s)
                .filter(|&t| !masked[t])
                .map(|t| z[t][c])
                .collect();
            // The ends of the recording: mean and energy of the first and last steps.
            for (end, rows) in [
                (
                    "start",
                    series.iter().take(END_STEPS).copied().collect::<Vec<f64>>(),
                ),
                (
                    "end",
                    series
                        .iter()
                        .rev()
                        .take(END_STEPS)
                        .copied()
                        .collect::<Vec<f64>>(),
                ),
            ] {
                let k = rows.len() as f64;
                let energy: f64 = rows.iter().map(|v| v * v).sum();
                let mean_z = rows.iter().sum::<f64>() / k.sqrt();
                let p = (2.0 * chi2_sf(energy, k).min(2.0 * normal_sf(mean_z.abs()))).min(1.0);
                checks.push(GateCheck {
                    name: format!("{end}_residual_{col}"),
                    segment: Some(seg.label.clone()),
                    observed: energy,
                    expected: k,
                    p_value: p,
                    flagged: p < alpha,
                });
            }
            let n = series.len() as f64;
            let r1 = lag1_autocorrelation(&series);
            let p = normal_sf((r1 + 1.0 / n) * n.sqrt());
            checks.push(GateCheck {
                name: format!("autocorrelation_{col}"),
                segment: Some(seg.label.clone()),
                observed: r1,
                expected: -1.0 / n,
                p_value: p,
                flagged: p < alpha,
            });
        }
    }
    let passed = !checks.iter().any(|c| c.flagged);
    Ok(GateResult {
        checks,
        passed,
        alpha_per_check: alpha,
        rmse_noise_units: rmse,
    })
}
