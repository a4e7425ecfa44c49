//! Calibration of a (base or extended) model through the filter, for models cheap enough to
//! run whole (the stand-in, measurement-level extensions of stored DEM runs).
//!
//! 1. A low-discrepancy prior ensemble is run and weighted by the filter.
//! 2. From its best particles (and any warm-start points) Levenberg-Marquardt finds the
//!    posterior mode(s) in logit-unit coordinates ([`super::optimise`]).
//! 3. A Laplace mixture proposal around the modes (defensive prior share) gives a new
//!    ensemble; its importance weights prior / proposal go to the filter as initial weights,
//!    so posterior and evidence are those of the prior model ("warm-started but with the
//!    importance weights corrected for the proposal").
//! 4. Optionally the filter's KDE proposal refits to that posterior and the filter runs again.
//!
//! The noise model is frozen (no ESS-targeted covariance scale), so evidences of different
//! models are comparable. The evidence is the unbiased importance-sampling estimate
//! Z = (1/N) sum_i L_i prior_i / q_i: the filter's ln p(y_1:T), which normalises the initial
//! weights, plus ln((1/N) sum_i prior_i / q_i).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::ensemble::{Ensemble, IterationReport};
use super::model::ExtendedModel;
use super::noise::{check_mask, FrozenNoise};
use super::optimise::{levenberg_marquardt, logit, sigmoid, Optimum};
use super::proposal::LaplaceProposal;
use super::stats::{ess, log_sum_exp, normalise_log_weights};
use super::DiagnoseError;
use crate::filter::{
    importance_log_weights, run_filter_with, sample_unit, FilterRun, ForwardModel, KdeProposal,
    NoiseKind, NoiseModel, ObservableNoise, Prior, ProposalOptions, RunOptions, SamplerKind,
};
use crate::rng::Rng;

impl ForwardModel for ExtendedModel<'_> {
    fn param_names(&self) -> Vec<String> {
        ExtendedModel::param_names(self)
    }

    fn observable_names(&self) -> Vec<String> {
        ExtendedModel::observable_names(self)
    }

    fn simulate(&self, theta: &[f64]) -> Result<Vec<Vec<f64>>, String> {
        ExtendedModel::simulate(self, theta).map_err(|e| e.to_string())
    }
}

impl FrozenNoise {
    /// The filter's noise model for these standard deviations (absolute, independent).
    pub fn to_filter(&self) -> NoiseModel {
        NoiseModel::PerObservable {
            observables: vec![
                ObservableNoise::new(NoiseKind::Absolute(self.ratio_sd)),
                ObservableNoise::new(NoiseKind::Absolute(self.eps_v_sd)),
            ],
            correlation: None,
        }
    }
}

/// Options of [`calibrate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationOptions {
    /// Particles per ensemble.
    pub particles: usize,
    /// Best prior particles the optimiser starts from.
    pub starts: usize,
    /// Levenberg-Marquardt iterations per start.
    pub max_optimiser_iterations: usize,
    /// Factor on the Laplace standard deviations of the proposal.
    pub inflation: f64,
    /// Share of the Laplace proposal's draws taken from the prior.
    pub defensive: f64,
    /// KDE refits after the Laplace ensemble.
    pub refits: usize,
    /// Sequence of the prior ensemble.
    pub sampler: SamplerKind,
    /// The filter's KDE proposal options (refits).
    pub proposal: ProposalOptions,
    pub seed: u64,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions {
            particles: 1000,
            starts: 4,
            max_optimiser_iterations: 60,
            inflation: 1.5,
            defensive: 0.1,
            refits: 1,
            sampler: SamplerKind::Halton,
            // The filter's default floor (0.05 logit units) is wider than a posterior pinned
            // by 100 steps of data; a small floor keeps the kernels at Scott's width.
            proposal: ProposalOptions {
                min_std: 1e-3,
                ..ProposalOptions::default()
            },
            seed: 1,
        }
    }
}

fn filter_err(e: crate::filter::FilterError) -> DiagnoseError {
    DiagnoseError::Filter(e.to_string())
}

/// The prior box of `model`: `base` for the base parameters, then each mechanism's admissible
/// range (uniform).
pub fn extended_prior(base: &Prior, model: &ExtendedModel) -> Result<Prior, DiagnoseError> {
    let mut params = base.params().to_vec();
    let n_base = model.n_base();
    if params.len() != n_base {
        return Err(DiagnoseError::InvalidInput(format!(
            "prior has {} parameters, the model's base has {n_base}",
            params.len()
        )));
    }
    for m in model.mechanisms() {
        for (p, name) in m.params().iter().zip(m.full_param_names()) {
            params.push(crate::filter::ParamPrior {
                name,
                kind: crate::filter::PriorKind::Uniform,
                lower: p.lower,
                upper: p.upper,
            });
        }
    }
    Prior::new(params).map_err(filter_err)
}

/// One filter pass over an ensemble drawn with importance log weights `lw0`.
struct Pass {
    params: Vec<Vec<f64>>,
    unit: Vec<Vec<f64>>,
    lw0: Vec<f64>,
    run: FilterRun,
    ln_l: Vec<f64>,
    log_evidence: f64,
}

struct Problem<'a> {
    model: &'a ExtendedModel<'a>,
    prior: &'a Prior,
    observed: &'a [Vec<f64>],
    masked: &'a [bool],
    noise: &'a FrozenNoise,
    noise_model: NoiseModel,
}

impl Problem<'_> {
    fn pass(&self, unit: Vec<Vec<f64>>, lw0: Vec<f64>) -> Result<Pass, DiagnoseError> {
        let params = self.prior.map_unit_samples(&unit).map_err(filter_err)?;
        let run = run_filter_with(
            self.model,
            &params,
            self.observed,
            self.masked,
            &self.noise_model,
            &RunOptions {
                initial_log_weights: Some(lw0.clone()),
                ..RunOptions::default()
            },
        )
        .map_err(filter_err)?;
        let n = unit.len() as f64;
        let lse0 = log_sum_exp(&lw0);
        let log_evidence = run.state.log_evidence + lse0 - n.ln();
        // Each particle's total log-likelihood, recovered from its posterior weight.
        let ln_l = run
            .state
            .log_weights
            .iter()
            .zip(&lw0)
            .map(|(lw, w0)| {
                if lw.is_finite() {
                    lw - w0 + lse0 + run.state.log_evidence
                } else {
                    f64::NEG_INFINITY
                }
            })
            .collect();
        Ok(Pass {
            params,
            unit,
            lw0,
            run,
            ln_l,
            log_evidence,
        })
    }

    /// Standardised residuals over unmasked cells at logit-unit point z.
    fn residual(&self, z: &[f64]) -> Option<Vec<f64>> {
        let u: Vec<f64> = z.iter().map(|&v| sigmoid(v)).collect();
        let theta = self.prior.from_unit(&u).ok()?;
        let h = self.model.simulate(&theta).ok()?;
        let mut r = Vec::with_capacity(2 * h.len());
        for ((s, o), m) in h.iter().zip(self.observed).zip(self.masked) {
            if !*m {
                r.push((o[0] - s[0]) / self.noise.ratio_sd);
                r.push((o[1] - s[1]) / self.noise.eps_v_sd);
            }
        }
        r.iter().all(|v| v.is_finite()).then_some(r)
    }
}

fn report(it: usize, p: &Pass) -> IterationReport {
    let w = normalise_log_weights(&p.run.state.log_weights);
    IterationReport {
        iteration: it,
        ess_fraction: ess(&w) / w.len() as f64,
        log_evidence: p.log_evidence,
    }
}

/// Calibrates `model` on `observed` (rows x [ratio, eps_v]; `masked` rows skipped) under the
/// frozen `noise`. `warm_start`: points in this model's unit cube the optimiser also starts
/// from (e.g. the base posterior's best point with the mechanism's estimated size).
pub fn calibrate(
    model: &ExtendedModel,
    prior: &Prior,
    observed: &[Vec<f64>],
    masked: &[bool],
    noise: &FrozenNoise,
    opts: &CalibrationOptions,
    warm_start: &[Vec<f64>],
) -> Result<Ensemble, DiagnoseError> {
    let n_rows = model.layout().n_rows();
    super::layout::check_history(observed, model.layout(), 2, "recording")?;
    check_mask(masked, n_rows)?;
    noise.validate()?;
    let dim = model.param_names().len();
    if prior.dim() != dim {
        return Err(DiagnoseError::InvalidInput(format!(
            "prior has {} parameters, the model {dim}",
            prior.dim()
        )));
    }
    if opts.particles < 10 * dim || opts.starts == 0 {
        return Err(DiagnoseError::InvalidInput(format!(
            "calibration needs >= {} particles (10 per parameter) and >= 1 optimiser start",
            10 * dim
        )));
    }
    if let Some(w) = warm_start.iter().find(|w| w.len() != dim) {
        return Err(DiagnoseError::InvalidInput(format!(
            "warm-start point of {} values, the model has {dim} parameters",
            w.len()
        )));
    }
    let n = opts.particles;
    let problem = Problem {
        model,
        prior,
        observed,
        masked,
        noise,
        noise_model: noise.to_filter(),
    };
    let mut rng = Rng::derive(opts.seed, 0x5eed);
    let mut runs = 0;
    let mut iterations = Vec::new();

    // 1. Prior ensemble.
    let unit = sample_unit(opts.sampler, n, dim, opts.seed).map_err(filter_err)?;
    let first = problem.pass(unit, vec![0.0; n])?;
    runs += n;
    iterations.push(report(0, &first));

    // 2. Modes from the best prior particles and the warm starts.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| first.ln_l[b].total_cmp(&first.ln_l[a]));
    let mut starts: Vec<Vec<f64>> = warm_start.to_vec();
    starts.extend(
        order
            .iter()
            .take(opts.starts)
            .map(|&i| first.unit[i].clone()),
    );
    let residual = |z: &[f64]| problem.residual(z);
    let found: Vec<Option<Optimum>> = starts
        .par_iter()
        .map(|u| {
            let z0: Vec<f64> = u.iter().map(|&x| logit(x)).collect();
            levenberg_marquardt(&residual, &z0, opts.max_optimiser_iterations)
        })
        .collect();
    let mut optima: Vec<Optimum> = found.into_iter().flatten().collect();
    runs += optima.iter().map(|o| o.evaluations).sum::<usize>();
    optima.sort_by(|a, b| a.objective.total_cmp(&b.objective));
    let best = optima.first().map(|o| o.objective).ok_or_else(|| {
        DiagnoseError::Model("the optimiser found no point where the model runs".into())
    })?;
    let mut modes: Vec<Optimum> = Vec::new();
    for o in optima {
        let distinct = modes.iter().all(|m| {
            m.z.iter()
                .zip(&o.z)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
                > 0.5
        });
        if o.objective < best + 10.0 && distinct {
            modes.push(o);
        }
    }

    // 3. Laplace ensemble.
    let q = LaplaceProposal::new(&modes, opts.inflation, opts.defensive)?;
    let unit = q.draw(n, &mut rng);
    let lw0 = unit.iter().map(|u| -q.ln_density(u)).collect();
    let mut current = problem.pass(unit, lw0)?;
    runs += n;
    iterations.push(report(1, &current));

    // 4. KDE refits.
    for r in 0..opts.refits {
        let kde = KdeProposal::fit(
            &current.unit,
            &current.run.state.log_weights,
            &opts.proposal,
        )
        .map_err(filter_err)?;
        let unit = kde.draw(n, &mut rng);
        let lw0 = importance_log_weights(&kde, &unit).map_err(filter_err)?;
        current = problem.pass(unit, lw0)?;
        runs += n;
        iterations.push(report(2 + r, &current));
    }

    let k = iterations.len();
    let stable = (iterations[k - 1].log_evidence - iterations[k - 2].log_evidence).abs() < 1.0;
    let converged = stable && iterations[k - 1].ess_fraction >= 0.05;
    let step_log_evidence = current
        .run
        .reports
        .iter()
        .map(|r| r.log_evidence_increment)
        .collect();
    let _ = &current.ln_l;
    Ok(Ensemble {
        param_names: model.param_names(),
        params: current.params,
        unit: current.unit,
        histories: current.run.trajectories,
        initial_log_weights: current.lw0,
        log_weights: current.run.state.log_weights,
        log_evidence: current.log_evidence,
        step_log_evidence,
        masked: masked.to_vec(),
        iterations,
        n_model_runs: runs,
        converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnose::layout::TestLayout;
    use crate::diagnose::standin::{StandinModel, StandinParams};
    use crate::diagnose::synth::{make_twin, TwinNoise};

    /// y = [a + b x, c x] on the Toyoura layout: a linear-Gaussian model whose evidence under
    /// a flat prior box is known in closed form.
    struct Linear(TestLayout);

    impl crate::diagnose::model::DiagnosableModel for Linear {
        fn base_param_names(&self) -> Vec<String> {
            vec!["a".into(), "b".into(), "c".into()]
        }
        fn layout(&self) -> &TestLayout {
            &self.0
        }
        fn supports(&self, _: &str) -> bool {
            false
        }
        fn simulate_model(
            &self,
            t: &[f64],
            _: &[(&str, &[f64])],
        ) -> Result<Vec<Vec<f64>>, DiagnoseError> {
            Ok((1..=100)
                .map(|k| {
                    let x = k as f64 / 100.0;
                    vec![t[0] + t[1] * x, t[2] * x]
                })
                .collect())
        }
    }

    #[test]
    fn evidence_matches_the_closed_form_of_a_linear_gaussian_model() {
        use crate::filter::{ParamPrior, PriorKind};
        let model = Linear(TestLayout::toyoura_02());
        let noise = FrozenNoise::recording_resolution();
        let mut rng = Rng::seed_from(4);
        let truth = [1.2, 0.8, -0.01];
        let observed: Vec<Vec<f64>> = (1..=100)
            .map(|k| {
                let x = k as f64 / 100.0;
                vec![
                    truth[0] + truth[1] * x + noise.ratio_sd * rng.normal(),
                    truth[2] * x + noise.eps_v_sd * rng.normal(),
                ]
            })
            .collect();
        let bounds = [(0.0, 3.0), (-1.0, 2.0), (-0.05, 0.05)];
        let prior = Prior::new(
            ["a", "b", "c"]
                .iter()
                .zip(bounds)
                .map(|(n, (lo, hi))| ParamPrior {
                    name: n.to_string(),
                    kind: PriorKind::Uniform,
                    lower: lo,
                    upper: hi,
                })
                .collect(),
        )
        .unwrap();
        let ext = ExtendedModel::new(&model, &[]).unwrap();
        let e = calibrate(
            &ext,
            &prior,
            &observed,
            &[false; 100],
            &noise,
            &CalibrationOptions::default(),
            &[],
        )
        .unwrap();
        // Closed form: least squares per observable, Z = L(theta_hat) (2 pi)^(p/2)
        // det(F)^(-1/2) / V.
        let xs: Vec<f64> = (1..=100).map(|k| k as f64 / 100.0).collect();
        let (sx, sxx) = (
            xs.iter().sum::<f64>(),
            xs.iter().map(|x| x * x).sum::<f64>(),
        );
        let sy: f64 = observed.iter().map(|o| o[0]).sum();
        let sxy: f64 = observed.iter().zip(&xs).map(|(o, x)| o[0] * x).sum();
        let det = 100.0 * sxx - sx * sx;
        let b = (100.0 * sxy - sx * sy) / det;
        let a = (sy - b * sx) / 100.0;
        let c = observed.iter().zip(&xs).map(|(o, x)| o[1] * x).sum::<f64>() / sxx;
        let ln_l_max: f64 = observed
            .iter()
            .zip(&xs)
            .map(|(o, x)| noise.ln_likelihood_row(o, &[a + b * x, c * x]))
            .sum();
        let (vr, vv) = (noise.ratio_sd.powi(2), noise.eps_v_sd.powi(2));
        let ln_det_f = (det / (vr * vr)).ln() + (sxx / vv).ln();
        let ln_v: f64 = bounds.iter().map(|(lo, hi)| (hi - lo).ln()).sum();
        let exact = ln_l_max + 1.5 * (2.0 * std::f64::consts::PI).ln() - 0.5 * ln_det_f - ln_v;
        assert!(
            (e.log_evidence - exact).abs() < 0.1,
            "ln Z {} vs closed form {exact}",
            e.log_evidence
        );
        let m = e.mean();
        assert!((m[0] - a).abs() < 3.0 * e.sd()[0] && (m[2] - c).abs() < 3.0 * e.sd()[2]);
    }

    #[test]
    fn calibration_recovers_the_truth_of_a_base_twin() {
        let m = StandinModel::new(TestLayout::toyoura_02()).unwrap();
        let truth = StandinParams::toyoura_like().to_vec();
        let twin = make_twin(&m, &truth, &[], &TwinNoise::recording_gaussian(), 11).unwrap();
        let ext = ExtendedModel::new(&m, &[]).unwrap();
        let masked = vec![false; 100];
        let e = calibrate(
            &ext,
            &StandinModel::base_prior(),
            &twin.observed,
            &masked,
            &twin.noise.frozen(),
            &CalibrationOptions::default(),
            &[],
        )
        .unwrap();
        assert!(e.converged, "{:?}", e.iterations);
        let (mean, sd) = (e.mean(), e.sd());
        for j in 0..5 {
            let z = (mean[j] - truth[j]) / sd[j];
            assert!(
                z.abs() < 4.0,
                "{}: {} +- {} vs {}",
                e.param_names[j],
                mean[j],
                sd[j],
                truth[j]
            );
        }
        assert!(e.ess() > 50.0, "ess {}", e.ess());
        // Evidence estimates of the last two iterations agree (a stable estimator).
        let k = e.iterations.len();
        let d = e.iterations[k - 1].log_evidence - e.iterations[k - 2].log_evidence;
        assert!(d.abs() < 1.0, "{:?}", e.iterations);
    }
}
