//! Test data that look like a real calibration: an analytic stand-in for the DEM (hyperbolic
//! stress ratio, contraction then dilation), a prior sample, noisy observations of a "true"
//! parameter vector and the sequential Gaussian-likelihood weights a particle filter gives.

use crate::plot::data::*;
use crate::plot::stats::{effective_sample_size, ensemble_band, top_k, weighted_mean_std};
use crate::rng::Rng;

pub(crate) const STEPS: usize = 100;
pub(crate) const STRAIN_INCREMENT_PCT: f64 = 0.085;
pub(crate) const NOISE_RATIO: f64 = 0.08;
pub(crate) const NOISE_EPSV_PCT: f64 = 0.15;

pub(crate) fn params() -> Vec<ParamInfo> {
    let p = |name: &str, unit: &str, log_axis, lo, hi| ParamInfo {
        name: name.into(),
        unit: unit.into(),
        log_axis,
        bounds: Some((lo, hi)),
    };
    vec![
        p("Ec", "Pa", true, 1e7, 1e11),
        p("nu_c", "-", false, 0.0, 0.5),
        p("beta_m", "-", false, 0.0, 1.0),
        p("eta_m", "-", false, 0.0, 1.0),
        p("mu", "deg", false, 0.0, 60.0),
    ]
}

pub(crate) fn strains_pct() -> Vec<f64> {
    (1..=STEPS)
        .map(|k| k as f64 * STRAIN_INCREMENT_PCT)
        .collect()
}

/// (stress ratio, eps_v [%]) at each strain for parameters theta; `stiff` varies the law.
pub(crate) fn model(theta: &[f64], stiff: f64) -> (Vec<f64>, Vec<f64>) {
    let (ec, nu, beta, eta, mu) = (theta[0], theta[1], theta[2], theta[3], theta[4]);
    let tan_ratio = mu.to_radians().tan() / 30f64.to_radians().tan();
    let initial_slope = stiff * 3.0 * (ec / 1e9).powf(0.35) * (0.8 + 0.4 * nu);
    let ultimate = 2.6 * tan_ratio * (0.7 + 0.3 * eta) * (0.8 + 0.2 * beta);
    let (a, b) = (1.0 / initial_slope.max(1e-6), 1.0 / ultimate.max(1e-6));
    // Dense sand: contraction to about 0.3 % near 1.2 % axial strain, then dilation.
    let contraction = 0.83 * (1.0 - nu);
    let dilation = 1.65 * tan_ratio * (0.5 + 0.5 * beta);
    let eps = strains_pct();
    let ratio = eps.iter().map(|e| 1.0 + e / (a + b * e)).collect();
    let eps_v = eps
        .iter()
        .map(|e| contraction * e - dilation * e * e / (e + 3.0))
        .collect();
    (ratio, eps_v)
}

pub(crate) const TRUTH: [f64; 5] = [5e8, 0.28, 0.45, 0.4, 31.0];

fn prior_sample(n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng::seed_from(seed);
    (0..n)
        .map(|_| {
            vec![
                10f64.powf(7.0 + 4.0 * rng.uniform()),
                0.5 * rng.uniform(),
                rng.uniform(),
                rng.uniform(),
                60.0 * rng.uniform(),
            ]
        })
        .collect()
}

/// A whole run: per-step summaries, snapshots at 20/40/60/80/100 and Figure 3's curves.
/// `noise_scale` widens the likelihood (a less degenerate posterior).
pub(crate) fn run(name: &str, n: usize, seed: u64, stiff: f64, noise_scale: f64) -> RunData {
    let particles = prior_sample(n, seed);
    let sims: Vec<(Vec<f64>, Vec<f64>)> = particles.iter().map(|t| model(t, stiff)).collect();
    let (true_ratio, true_epsv) = model(&TRUTH, 1.0);
    let mut noise = Rng::seed_from(seed ^ 0x5eed);
    let obs_ratio: Vec<f64> = true_ratio
        .iter()
        .map(|v| v + NOISE_RATIO * noise.normal())
        .collect();
    let obs_epsv: Vec<f64> = true_epsv
        .iter()
        .map(|v| v + NOISE_EPSV_PCT * noise.normal())
        .collect();
    let (sd_ratio, sd_epsv) = (NOISE_RATIO * noise_scale, NOISE_EPSV_PCT * noise_scale);
    let ln_norm = -(2.0 * std::f64::consts::PI * sd_ratio * sd_epsv).ln();
    let mut log_w = vec![-(n as f64).ln(); n];
    let mut steps = Vec::new();
    let mut snapshots = Vec::new();
    let eps = strains_pct();
    let mut cost_rng = Rng::seed_from(seed ^ 0xc057);
    for t in 0..STEPS {
        let ln_like: Vec<f64> = sims
            .iter()
            .map(|(r, v)| {
                let zr = (r[t] - obs_ratio[t]) / sd_ratio;
                let zv = (v[t] - obs_epsv[t]) / sd_epsv;
                ln_norm - 0.5 * (zr * zr + zv * zv)
            })
            .collect();
        let joint: Vec<f64> = log_w.iter().zip(&ln_like).map(|(w, l)| w + l).collect();
        let m = joint.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let ln_sum = m + joint.iter().map(|j| (j - m).exp()).sum::<f64>().ln();
        log_w = joint.iter().map(|j| j - ln_sum).collect();
        let w: Vec<f64> = log_w.iter().map(|l| l.exp()).collect();
        let (mut mean, mut std) = (Vec::new(), Vec::new());
        for j in 0..5 {
            let col: Vec<f64> = particles.iter().map(|p| p[j]).collect();
            let (mu, sd) = weighted_mean_std(&col, &w).expect("fixture weights are valid");
            mean.push(mu);
            std.push(sd);
        }
        let step = t as u32 + 1;
        let dem = n as f64 * (1800.0 + 25.0 * t as f64) * (1.0 + 0.1 * cost_rng.uniform());
        steps.push(StepRecord {
            step,
            axial_strain_pct: eps[t],
            mean,
            std,
            ess: effective_sample_size(&w),
            log_evidence_increment: ln_sum,
            dem_steps: Some(dem.round() as u64),
            wall_time_s: Some(dem * 2.0e-5),
        });
        if step % 20 == 0 {
            snapshots.push(PosteriorSnapshot {
                step,
                values: particles.clone(),
                weights: w.clone(),
            });
        }
    }
    let w_final: Vec<f64> = log_w.iter().map(|l| l.exp()).collect();
    let top = top_k(&w_final, 5);
    let ratio_curves: Vec<Vec<f64>> = sims.iter().map(|s| s.0.clone()).collect();
    let epsv_curves: Vec<Vec<f64>> = sims.iter().map(|s| s.1.clone()).collect();
    let (r_lo, r_hi) = ensemble_band(&ratio_curves, &w_final, 0.05, 0.95).expect("band");
    let (v_lo, v_hi) = ensemble_band(&epsv_curves, &w_final, 0.05, 0.95).expect("band");
    let fit = FitCurves {
        weights_step: STEPS as u32,
        axial_strain_pct: eps,
        band_levels: (0.05, 0.95),
        top_particles: top
            .iter()
            .map(|&i| RankedParticle {
                index: i,
                weight: w_final[i],
            })
            .collect(),
        observables: vec![
            ObservableFit {
                name: "stress ratio σa/σr".into(),
                unit: "-".into(),
                recorded: obs_ratio,
                band_low: r_lo,
                band_high: r_hi,
                top: top.iter().map(|&i| ratio_curves[i].clone()).collect(),
            },
            ObservableFit {
                name: "volumetric strain εv".into(),
                unit: "%".into(),
                recorded: obs_epsv,
                band_low: v_lo,
                band_high: v_hi,
                top: top.iter().map(|&i| epsv_curves[i].clone()).collect(),
            },
        ],
        tests: Vec::new(),
    };
    RunData {
        name: name.into(),
        params: params(),
        n_particles: n,
        steps,
        snapshots,
        fit: Some(fit),
        iterations: None,
        test_starts: Vec::new(),
    }
}

/// The two runs most tests draw: CL-like with a posterior collapsed onto a few particles (as
/// late in a real run), HM-like with a wide likelihood that keeps many particles weighted.
pub(crate) fn two_runs() -> Vec<RunData> {
    vec![
        run("CL, 1000 grains", 500, 11, 1.0, 1.0),
        run("HM, 1000 grains", 500, 23, 0.8, 20.0),
    ]
}

/// A run truncated after `k` steps, as `assimilate` leaves it while still running.
pub(crate) fn partial(mut r: RunData, k: usize) -> RunData {
    r.steps.truncate(k);
    r.snapshots.retain(|s| s.step as usize <= k);
    if let Some(fit) = &mut r.fit {
        for o in &mut fit.observables {
            for c in &mut o.top {
                c.truncate(k);
            }
        }
    }
    r
}

/// A diagnosis: the recording softens after the peak (a hidden mechanism); the base model
/// cannot follow, the extended one does.
pub(crate) fn overlay() -> OverlayData {
    let eps = strains_pct();
    let (truth_r, truth_v) = model(&TRUTH, 1.0);
    let soften = |e: f64| if e > 4.0 { 1.0 - 0.06 * (e - 4.0) } else { 1.0 };
    let recorded_r: Vec<f64> = eps
        .iter()
        .zip(&truth_r)
        .map(|(e, r)| 1.0 + (r - 1.0) * soften(*e))
        .collect();
    // After the peak the global eps_v flattens: half the base model's further dilation.
    let k_peak = eps.iter().position(|e| *e > 4.0).unwrap_or(eps.len());
    let v_peak = if k_peak > 0 { truth_v[k_peak - 1] } else { 0.0 };
    let recorded_v: Vec<f64> = truth_v
        .iter()
        .enumerate()
        .map(|(k, v)| {
            if k < k_peak {
                *v
            } else {
                v_peak + 0.5 * (v - v_peak)
            }
        })
        .collect();
    let after_r: Vec<f64> = recorded_r.iter().map(|r| r + 0.03).collect();
    let after_v: Vec<f64> = recorded_v.iter().map(|v| v - 0.05).collect();
    OverlayData {
        title: "Twin: base law vs base law + localisation".into(),
        axial_strain_pct: eps,
        before_label: "CL, best particle".into(),
        after_label: "CL + localisation, best particle".into(),
        band_label: String::new(),
        observables: vec![
            OverlayObservable {
                name: "stress ratio σa/σr".into(),
                unit: "-".into(),
                recorded: recorded_r,
                before: truth_r,
                after: Some(after_r),
                before_band: None,
            },
            OverlayObservable {
                name: "volumetric strain εv".into(),
                unit: "%".into(),
                recorded: recorded_v,
                before: truth_v,
                after: Some(after_v),
                before_band: None,
            },
        ],
        flagged_ranges_pct: vec![(4.3, 8.5)],
    }
}

/// Residual maps before and after the extension (signed bias in noise units).
pub(crate) fn residual_maps() -> Vec<ResidualMap> {
    let regimes: Vec<String> = [
        "I small strain (1-8)",
        "II contraction (9-30)",
        "III dilation to peak (31-50)",
        "IV post-peak (51-100)",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let observables = vec!["stress ratio".to_string(), "εv".to_string()];
    vec![
        ResidualMap {
            title: "before: CL".into(),
            observables: observables.clone(),
            regimes: regimes.clone(),
            bias_sigma: vec![vec![0.2, -0.4, 1.1, 5.3], vec![-0.1, 0.3, -1.6, -4.2]],
            flagged: vec![
                vec![false, false, false, true],
                vec![false, false, false, true],
            ],
        },
        ResidualMap {
            title: "after: CL + localisation".into(),
            observables,
            regimes,
            bias_sigma: vec![vec![0.1, -0.3, 0.4, 0.6], vec![0.0, 0.2, -0.5, f64::NAN]],
            flagged: vec![],
        },
    ]
}
