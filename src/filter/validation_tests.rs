//! The filter against models whose answers are known: a linear-Gaussian model with a
//! closed-form posterior and evidence, a two-mode model with a known split, the linear-space
//! update, resume identity, thread-count independence and failure handling of whole runs.

use super::model::{filter_trajectories, CovScale, ForwardModel, RunOptions};
use super::noise::{Covariance, NoiseKind, NoiseModel, ObservableNoise};
use super::prior::{ParamPrior, Prior, PriorKind};
use super::resample::{importance_log_weights, KdeProposal, ProposalOptions};
use super::sampler::{sample_unit, SamplerKind};
use super::summary::{summarize, SummaryOptions};
use super::update::{EssTarget, FilterState};
use super::{run_filter, run_filter_with, FilterError};
use crate::rng::Rng;

const SIGMA: f64 = 0.5;
const T: usize = 20;

/// y_t = a + b x_t, x_t = t / T: linear in (a, b).
struct Line;

fn xs() -> Vec<f64> {
    (1..=T).map(|t| t as f64 / T as f64).collect()
}

impl ForwardModel for Line {
    fn param_names(&self) -> Vec<String> {
        vec!["a".into(), "b".into()]
    }
    fn observable_names(&self) -> Vec<String> {
        vec!["y".into()]
    }
    fn simulate(&self, theta: &[f64]) -> Result<Vec<Vec<f64>>, String> {
        Ok(xs().iter().map(|x| vec![theta[0] + theta[1] * x]).collect())
    }
}

fn line_prior() -> Prior {
    // +/- 13 posterior standard deviations around the truth: truncation is negligible.
    let p = |name: &str, lower, upper| ParamPrior {
        name: name.into(),
        kind: PriorKind::Uniform,
        lower,
        upper,
    };
    Prior::new(vec![p("a", -2.0, 4.0), p("b", -3.0, 7.0)]).unwrap()
}

fn line_observations() -> Vec<Vec<f64>> {
    let mut rng = Rng::seed_from(2024);
    xs().iter()
        .map(|x| vec![1.0 + 2.0 * x + SIGMA * rng.normal()])
        .collect()
}

/// Exact posterior mean, covariance (2 x 2) and ln evidence under the uniform box prior,
/// ignoring truncation: p(y) = (1/V) (2 pi s^2)^(-T/2) exp(-RSS / 2 s^2) 2 pi |S|^(1/2).
fn line_exact(obs: &[Vec<f64>], volume: f64) -> ([f64; 2], [[f64; 2]; 2], f64) {
    let x = xs();
    let (s0, s1, s2) = (
        T as f64,
        x.iter().sum::<f64>(),
        x.iter().map(|v| v * v).sum::<f64>(),
    );
    let (y0, y1) = (
        obs.iter().map(|r| r[0]).sum::<f64>(),
        x.iter().zip(obs).map(|(x, r)| x * r[0]).sum::<f64>(),
    );
    let det = s0 * s2 - s1 * s1;
    let inv = [[s2 / det, -s1 / det], [-s1 / det, s0 / det]];
    let mean = [
        inv[0][0] * y0 + inv[0][1] * y1,
        inv[1][0] * y0 + inv[1][1] * y1,
    ];
    let cov = [
        [SIGMA * SIGMA * inv[0][0], SIGMA * SIGMA * inv[0][1]],
        [SIGMA * SIGMA * inv[1][0], SIGMA * SIGMA * inv[1][1]],
    ];
    let rss: f64 = x
        .iter()
        .zip(obs)
        .map(|(x, r)| (r[0] - mean[0] - mean[1] * x).powi(2))
        .sum();
    let det_cov = cov[0][0] * cov[1][1] - cov[0][1] * cov[1][0];
    let pi2 = 2.0 * std::f64::consts::PI;
    let ln_z =
        -volume.ln() - 0.5 * T as f64 * (pi2 * SIGMA * SIGMA).ln() - rss / (2.0 * SIGMA * SIGMA)
            + pi2.ln()
            + 0.5 * det_cov.ln();
    (mean, cov, ln_z)
}

fn abs_noise() -> NoiseModel {
    NoiseModel::uniform(NoiseKind::Absolute(SIGMA), 1)
}

/// Posterior mean and covariance of the weighted ensemble.
fn moments(samples: &[Vec<f64>], w: &[f64]) -> ([f64; 2], [[f64; 2]; 2]) {
    let m = [0, 1].map(|k| samples.iter().zip(w).map(|(s, w)| w * s[k]).sum::<f64>());
    let c = [0, 1].map(|a| {
        [0, 1].map(|b| {
            samples
                .iter()
                .zip(w)
                .map(|(s, w)| w * (s[a] - m[a]) * (s[b] - m[b]))
                .sum::<f64>()
        })
    });
    (m, c)
}

fn check_against_exact(samples: &[Vec<f64>], w: &[f64], ln_z: f64, label: &str) {
    let prior = line_prior();
    let (mean, cov, ln_z_exact) = line_exact(&line_observations(), 6.0 * 10.0);
    let (m, c) = moments(samples, w);
    let n = samples.len() as f64;
    let ess = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
    assert!(ess > 50.0, "{label}: ESS {ess} too small for the test");
    for k in 0..2 {
        let sd = cov[k][k].sqrt();
        let se_mean = sd / ess.sqrt();
        let se_var = cov[k][k] * (2.0 / ess).sqrt();
        assert!(
            (m[k] - mean[k]).abs() < 4.0 * se_mean,
            "{label}: mean {k} {} vs exact {} (se {se_mean})",
            m[k],
            mean[k]
        );
        assert!(
            (c[k][k] - cov[k][k]).abs() < 4.0 * se_var,
            "{label}: var {k} {} vs exact {} (se {se_var})",
            c[k][k],
            cov[k][k]
        );
    }
    // ln Z_hat = ln mean(L): relative error sqrt(1/ESS - 1/N) to first order.
    let se_ln_z = (1.0 / ess - 1.0 / n).max(0.0).sqrt();
    assert!(
        (ln_z - ln_z_exact).abs() < 4.0 * se_ln_z + 1e-9,
        "{label}: ln Z {ln_z} vs exact {ln_z_exact} (se {se_ln_z})"
    );
    // and the summary agrees with the moments
    let sum = summarize(
        &prior,
        samples,
        &w.iter().map(|x| x.ln()).collect::<Vec<_>>(),
        &SummaryOptions::default(),
    )
    .unwrap();
    assert!(
        (sum.params[0].mean - m[0]).abs() < 1e-12
            && (sum.params[1].std - c[1][1].sqrt()).abs() < 1e-12
    );
}

#[test]
fn linear_gaussian_posterior_and_evidence_match_closed_form() {
    let prior = line_prior();
    let obs = line_observations();
    for (kind, n, seed) in [
        (SamplerKind::Sobol, 1 << 14, 0),
        (SamplerKind::LatinHypercube, 20_000, 7),
    ] {
        let unit = sample_unit(kind, n, 2, seed).unwrap();
        let samples = prior.map_unit_samples(&unit).unwrap();
        let run = run_filter(&Line, &samples, &obs, &[], &abs_noise()).unwrap();
        assert_eq!(run.reports.len(), T);
        let sum_inc: f64 = run.reports.iter().map(|r| r.log_evidence_increment).sum();
        assert!((sum_inc - run.log_evidence()).abs() < 1e-9);
        check_against_exact(
            &samples,
            &run.weights(),
            run.log_evidence(),
            &format!("{kind:?}"),
        );
    }
}

#[test]
fn linear_gaussian_evidence_is_sensitive_to_the_noise_level() {
    // The same run with sigma doubled must miss the exact evidence by far more than its error:
    // the evidence test above can fail.
    let prior = line_prior();
    let obs = line_observations();
    let samples = prior
        .map_unit_samples(&sample_unit(SamplerKind::Sobol, 1 << 12, 2, 0).unwrap())
        .unwrap();
    let wrong = NoiseModel::uniform(NoiseKind::Absolute(2.0 * SIGMA), 1);
    let run = run_filter(&Line, &samples, &obs, &[], &wrong).unwrap();
    let (_, _, ln_z) = line_exact(&obs, 60.0);
    assert!(
        (run.log_evidence() - ln_z).abs() > 3.0,
        "{} vs {ln_z}",
        run.log_evidence()
    );
}

#[test]
fn proposal_warm_start_keeps_the_exact_posterior_and_evidence() {
    // Iteration 2 of a GrainLearning-style loop: draw from a KDE fitted to the iteration-1
    // posterior, start from ln(prior / q), filter again: same answers as from the prior.
    let prior = line_prior();
    let obs = line_observations();
    let unit = sample_unit(SamplerKind::Sobol, 1 << 12, 2, 0).unwrap();
    let samples = prior.map_unit_samples(&unit).unwrap();
    let first = run_filter(&Line, &samples, &obs, &[], &abs_noise()).unwrap();
    let proposal =
        KdeProposal::fit(&unit, &first.state.log_weights, &ProposalOptions::default()).unwrap();
    let new_unit = proposal.draw(4000, &mut Rng::seed_from(5));
    let new_samples = prior.map_unit_samples(&new_unit).unwrap();
    let opts = RunOptions {
        initial_log_weights: Some(importance_log_weights(&proposal, &new_unit).unwrap()),
        ..Default::default()
    };
    let second = run_filter_with(&Line, &new_samples, &obs, &[], &abs_noise(), &opts).unwrap();
    let w = second.weights();
    let ess = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
    assert!(
        ess > 4.0 * first.state.ess(),
        "the proposal must concentrate the ensemble: {ess} vs {}",
        first.state.ess()
    );
    check_against_exact(&new_samples, &w, second.log_evidence(), "warm start");
    // without the correction the posterior is the proposal times the likelihood: too narrow
    let naive = run_filter(&Line, &new_samples, &obs, &[], &abs_noise()).unwrap();
    let (_, c) = moments(&new_samples, &naive.weights());
    let (_, cov, _) = line_exact(&obs, 60.0);
    assert!(
        c[0][0] < 0.8 * cov[0][0],
        "uncorrected variance {} vs exact {}",
        c[0][0],
        cov[0][0]
    );
}

/// y = theta^2 (theta < 0) or (2 theta)^2 (theta >= 0), repeated over the steps.
struct TwoRoots;

fn two_roots_g(theta: f64) -> f64 {
    if theta < 0.0 {
        theta * theta
    } else {
        4.0 * theta * theta
    }
}

impl ForwardModel for TwoRoots {
    fn param_names(&self) -> Vec<String> {
        vec!["theta".into()]
    }
    fn observable_names(&self) -> Vec<String> {
        vec!["y".into()]
    }
    fn simulate(&self, theta: &[f64]) -> Result<Vec<Vec<f64>>, String> {
        Ok(vec![vec![two_roots_g(theta[0])]; 10])
    }
}

#[test]
fn two_mode_model_splits_weight_in_the_right_proportion() {
    // Roots of g = 1 at -1 and +1/2; mass ~ 1 / |g'|: 1/2 vs 1/4, i.e. 2/3 on theta < 0.
    // The exact share under the Gaussian likelihood comes from quadrature.
    let sigma = 0.3;
    let obs = vec![vec![1.0]; 10];
    let ln_lik = |th: f64| -10.0 * (1.0 - two_roots_g(th)).powi(2) / (2.0 * sigma * sigma);
    let n_q = 400_000;
    let (mut neg, mut all) = (0.0, 0.0);
    for i in 0..n_q {
        let th = -2.0 + 4.0 * (i as f64 + 0.5) / n_q as f64;
        let l = ln_lik(th).exp();
        all += l;
        if th < 0.0 {
            neg += l;
        }
    }
    let exact = neg / all;
    assert!(
        (exact - 2.0 / 3.0).abs() < 0.02,
        "Laplace check of the set-up: {exact}"
    );
    let prior = Prior::new(vec![ParamPrior {
        name: "theta".into(),
        kind: PriorKind::Uniform,
        lower: -2.0,
        upper: 2.0,
    }])
    .unwrap();
    for kind in [SamplerKind::Halton, SamplerKind::LatinHypercube] {
        let samples = prior
            .map_unit_samples(&sample_unit(kind, 4000, 1, 3).unwrap())
            .unwrap();
        let noise = NoiseModel::uniform(NoiseKind::Absolute(sigma), 1);
        let run = run_filter(&TwoRoots, &samples, &obs, &[], &noise).unwrap();
        let w = run.weights();
        let share: f64 = samples
            .iter()
            .zip(&w)
            .filter(|(s, _)| s[0] < 0.0)
            .map(|(_, w)| w)
            .sum();
        let ess = run.state.ess();
        let se = (exact * (1.0 - exact) / ess).sqrt();
        assert!(
            (share - exact).abs() < 4.0 * se,
            "{kind:?}: share {share} vs {exact} (se {se})"
        );
        // both modes are populated at their roots
        let near = |r: f64| {
            samples
                .iter()
                .zip(&w)
                .filter(|(s, _)| (s[0] - r).abs() < 0.1)
                .map(|(_, w)| w)
                .sum::<f64>()
        };
        assert!(
            near(-1.0) > 0.6 && near(0.5) > 0.3,
            "{} {}",
            near(-1.0),
            near(0.5)
        );
    }
}

#[test]
fn log_space_and_linear_space_updates_agree_where_both_are_finite() {
    // 2 correlated observables, 40 particles, 30 steps: the linear formulas of the method
    // (w_t = w_{t-1} p / sum w_{t-1} p, Z = prod sum w_{t-1} p) with an explicit 2 x 2 inverse.
    let mut rng = Rng::seed_from(77);
    let n = 40;
    let (s00, s01, s11) = (0.09, 0.03, 0.04);
    let cov = Covariance::Full {
        dim: 2,
        matrix: vec![s00, s01, s01, s11],
    };
    let det = s00 * s11 - s01 * s01;
    let inv = [[s11 / det, -s01 / det], [-s01 / det, s00 / det]];
    let mut state = FilterState::new(n);
    let mut w = vec![1.0 / n as f64; n];
    let mut z = 1.0;
    for _ in 0..30 {
        let y = [rng.normal() * 0.3, rng.normal() * 0.2];
        let preds: Vec<Option<Vec<f64>>> = (0..n)
            .map(|_| Some(vec![rng.normal() * 0.3, rng.normal() * 0.2]))
            .collect();
        let p: Vec<f64> = preds
            .iter()
            .map(|x| {
                let x = x.as_ref().unwrap();
                let r = [y[0] - x[0], y[1] - x[1]];
                let d2 = r[0] * (inv[0][0] * r[0] + inv[0][1] * r[1])
                    + r[1] * (inv[1][0] * r[0] + inv[1][1] * r[1]);
                (-0.5 * d2).exp() / (2.0 * std::f64::consts::PI * det.sqrt())
            })
            .collect();
        let norm: f64 = w.iter().zip(&p).map(|(w, p)| w * p).sum();
        w = w.iter().zip(&p).map(|(w, p)| w * p / norm).collect();
        z *= norm;
        let r = state.assimilate(&preds, &y, &cov).unwrap();
        assert!((r.log_evidence_increment - norm.ln()).abs() < 1e-10);
    }
    assert!(z > 0.0 && z.is_finite() && w.iter().all(|x| x.is_finite()));
    for (a, b) in state.weights().iter().zip(&w) {
        assert!(
            (a - b).abs() <= 1e-10 * b.max(1e-300) + 1e-300,
            "{a} vs {b}"
        );
    }
    assert!((state.log_evidence - z.ln()).abs() < 1e-10);
}

#[test]
fn interrupted_and_resumed_filtering_is_bit_identical() {
    let prior = line_prior();
    let obs = line_observations();
    let samples = prior
        .map_unit_samples(&sample_unit(SamplerKind::Halton, 500, 2, 0).unwrap())
        .unwrap();
    let traj: Vec<Option<Vec<Vec<f64>>>> = samples.iter().map(|s| Line.simulate(s).ok()).collect();
    let cov = |t: usize| abs_noise().covariance(&obs, t).unwrap();
    let preds = |t: usize| -> Vec<Option<Vec<f64>>> {
        traj.iter()
            .map(|tr| tr.as_ref().map(|tr| tr[t].clone()))
            .collect()
    };
    let mut straight = FilterState::new(samples.len());
    for (t, y) in obs.iter().enumerate() {
        straight.assimilate(&preds(t), y, &cov(t)).unwrap();
    }
    let mut first = FilterState::new(samples.len());
    for (t, y) in obs.iter().enumerate().take(7) {
        first.assimilate(&preds(t), y, &cov(t)).unwrap();
    }
    // Store the public fields as plain arrays (as an HDF5 file holds them, bit for bit) and
    // rebuild: these fields are the whole state. (serde_json without its `float_roundtrip`
    // feature may move a parsed f64 by one ulp, so JSON is not used for this check.)
    let weights_bits: Vec<u64> = first.log_weights.iter().map(|x| x.to_bits()).collect();
    let evidence_bits = first.log_evidence.to_bits();
    let mut resumed = FilterState {
        step: first.step,
        log_weights: weights_bits.iter().map(|b| f64::from_bits(*b)).collect(),
        log_evidence: f64::from_bits(evidence_bits),
        failed_at: first.failed_at.clone(),
        cov_scaled: first.cov_scaled,
        ln_likelihood: first
            .ln_likelihood
            .iter()
            .map(|x| f64::from_bits(x.to_bits()))
            .collect(),
    };
    for (t, y) in obs.iter().enumerate().skip(7) {
        resumed.assimilate(&preds(t), y, &cov(t)).unwrap();
    }
    assert_eq!(resumed, straight);
    assert!(resumed
        .log_weights
        .iter()
        .zip(&straight.log_weights)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
}

#[test]
fn whole_runs_do_not_depend_on_the_thread_count() {
    let prior = line_prior();
    let obs = line_observations();
    let samples = prior
        .map_unit_samples(&sample_unit(SamplerKind::ScrambledHalton, 3000, 2, 9).unwrap())
        .unwrap();
    let run_in = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run_filter(&Line, &samples, &obs, &[], &abs_noise()).unwrap())
    };
    let one = run_in(1);
    let two = run_in(2);
    assert_eq!(
        serde_json::to_string(&one).unwrap(),
        serde_json::to_string(&two).unwrap()
    );
}

/// Fails for a < 0 (reason given) and returns NaN for b > 6.
struct Fragile;

impl ForwardModel for Fragile {
    fn param_names(&self) -> Vec<String> {
        Line.param_names()
    }
    fn observable_names(&self) -> Vec<String> {
        Line.observable_names()
    }
    fn simulate(&self, theta: &[f64]) -> Result<Vec<Vec<f64>>, String> {
        if theta[0] < 0.0 {
            return Err(format!("unstable for a = {:.3}", theta[0]));
        }
        let mut traj = Line.simulate(theta)?;
        if theta[1] > 6.0 {
            traj[4][0] = f64::NAN;
        }
        Ok(traj)
    }
}

#[test]
fn failed_particles_are_listed_and_all_failed_is_an_error() {
    let prior = line_prior();
    let obs = line_observations();
    let samples = prior
        .map_unit_samples(&sample_unit(SamplerKind::Sobol, 1024, 2, 0).unwrap())
        .unwrap();
    let run = run_filter(&Fragile, &samples, &obs, &[], &abs_noise()).unwrap();
    let n_neg = samples.iter().filter(|s| s[0] < 0.0).count();
    let n_nan = samples.iter().filter(|s| s[0] >= 0.0 && s[1] > 6.0).count();
    assert_eq!(run.failures.len(), n_neg + n_nan);
    assert_eq!(run.reports[0].newly_failed.len(), n_neg);
    assert_eq!(run.reports[4].newly_failed.len(), n_nan);
    for f in &run.failures {
        let s = &samples[f.particle];
        if s[0] < 0.0 {
            assert!(
                f.reason.starts_with("unstable for a =") && f.step == 1,
                "{f:?}"
            );
        } else {
            assert!(
                f.reason.contains("non-finite prediction at step 5"),
                "{f:?}"
            );
        }
        assert_eq!(run.weights()[f.particle], 0.0);
    }
    // the truth (1, 2) survives: the posterior is still right
    let w = run.weights();
    let (m, _) = moments(&samples, &w);
    assert!((m[0] - 1.0).abs() < 0.5 && (m[1] - 2.0).abs() < 1.0);
    // every sample with a < 0: an error naming the first reason, no NaN anywhere
    let bad: Vec<Vec<f64>> = samples
        .iter()
        .map(|s| vec![-1.0 - s[0].abs(), s[1]])
        .collect();
    let e = run_filter(&Fragile, &bad, &obs, &[], &abs_noise()).unwrap_err();
    match e {
        FilterError::AllParticlesFailed {
            step: 1,
            n_particles: 1024,
            first_reason,
        } => {
            assert!(
                first_reason.contains("particle 0: unstable"),
                "{first_reason}"
            )
        }
        e => panic!("unexpected {e:?}"),
    }
}

#[test]
fn masked_steps_are_skipped() {
    let prior = line_prior();
    let obs = line_observations();
    let samples = prior
        .map_unit_samples(&sample_unit(SamplerKind::Halton, 800, 2, 0).unwrap())
        .unwrap();
    let mask: Vec<bool> = (0..T).map(|t| t % 3 == 1).collect();
    let run = run_filter(&Line, &samples, &obs, &mask, &abs_noise()).unwrap();
    assert!(run.reports.iter().zip(&mask).all(|(r, &m)| r.masked == m));
    // the same as filtering only the unmasked steps
    let keep: Vec<usize> = (0..T).filter(|t| !mask[*t]).collect();
    let traj: Vec<Option<Vec<Vec<f64>>>> = samples
        .iter()
        .map(|s| {
            Line.simulate(s)
                .ok()
                .map(|tr| keep.iter().map(|&t| tr[t].clone()).collect())
        })
        .collect();
    let sub_obs: Vec<Vec<f64>> = keep.iter().map(|&t| obs[t].clone()).collect();
    let (_, _, state, _) =
        filter_trajectories(&traj, &sub_obs, &[], &abs_noise(), &RunOptions::default()).unwrap();
    assert_eq!(state.log_weights, run.state.log_weights);
    assert_eq!(state.log_evidence, run.state.log_evidence);
    assert!(run_filter(&Line, &samples, &obs, &mask[1..], &abs_noise()).is_err());
}

#[test]
fn ess_targeted_scales_are_flagged_and_hit_their_targets() {
    let prior = line_prior();
    let obs = line_observations();
    let samples = prior
        .map_unit_samples(&sample_unit(SamplerKind::Halton, 1000, 2, 0).unwrap())
        .unwrap();
    let noise = NoiseModel::PerObservable {
        observables: vec![ObservableNoise::new(NoiseKind::RelativeToMeasurement(0.01))],
        correlation: None,
    };
    let global = RunOptions {
        cov_scale: CovScale::GlobalEss(EssTarget::new(0.3)),
        ..Default::default()
    };
    let run = run_filter_with(&Line, &samples, &obs, &[], &noise, &global).unwrap();
    assert!(
        (run.state.ess() / 1000.0 - 0.3).abs() < 1e-6,
        "{}",
        run.state.ess()
    );
    assert!(
        run.state.cov_scaled
            && run
                .reports
                .iter()
                .all(|r| r.ess_targeted && r.cov_scale == run.global_cov_scale)
    );
    let per_step = RunOptions {
        cov_scale: CovScale::PerStepEss(EssTarget::new(0.5)),
        ..Default::default()
    };
    let run = run_filter_with(&Line, &samples, &obs, &[], &noise, &per_step).unwrap();
    assert!(run.state.cov_scaled);
    for r in &run.reports {
        assert!(r.ess_targeted);
        if r.ess_target_met {
            assert!((r.ess_fraction - 0.5).abs() < 1e-6);
        }
    }
    let plain = run_filter(&Line, &samples, &obs, &[], &noise).unwrap();
    assert!(!plain.state.cov_scaled && plain.reports.iter().all(|r| !r.ess_targeted));
}

#[test]
fn a_masked_step_needs_no_usable_covariance() {
    // Relative noise is zero where the measurement is zero (e.g. strains at loading step 0):
    // an error if that step is assimilated, fine if it is masked.
    let prior = line_prior();
    let mut obs = line_observations();
    obs[0][0] = 0.0;
    let samples = prior
        .map_unit_samples(&sample_unit(SamplerKind::Halton, 200, 2, 0).unwrap())
        .unwrap();
    let rel = NoiseModel::uniform(NoiseKind::RelativeToMeasurement(0.05), 1);
    let e = run_filter(&Line, &samples, &obs, &[], &rel).unwrap_err();
    assert!(matches!(e, FilterError::Covariance { step: 0, .. }), "{e}");
    let mut mask = vec![false; T];
    mask[0] = true;
    let run = run_filter(&Line, &samples, &obs, &mask, &rel).unwrap();
    assert!(run.reports[0].masked && run.log_evidence().is_finite());
}
