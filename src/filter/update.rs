//! The sequential importance sampling update, in log space.
//!
//! With normalised weights w_{t-1} and Gaussian likelihoods L_i = N(y_t; h(x_t^i), R_t):
//! - evidence increment  ln p(y_t | y_1:t-1) = ln sum_j w_{t-1}^j L_j  (log-sum-exp),
//! - update              ln w_t^i = ln w_{t-1}^i + ln L_i - ln p(y_t | y_1:t-1),
//! - running evidence    ln p(y_1:t) = sum of the increments,
//! - effective sample size ESS = 1 / sum_i (w_t^i)^2.
//!
//! Nothing is exponentiated before normalising, so 100 steps of tiny likelihoods do not
//! underflow. A failed particle (prediction `None`, or any non-finite value) has likelihood 0:
//! its weight becomes zero (`-inf` in log space) and stays zero; its prior weight still counts
//! in the evidence normaliser, so failures lower the evidence of the model that fails.
//!
//! Step numbering: [`FilterState::step`] counts the steps processed (assimilated or masked);
//! a report for the t-th step (1-based) leaves `step == t`. A masked step is processed with
//! [`FilterState::skip_masked`], which changes no weight.
//!
//! An update never leaves the state half-changed: on error the state is as before.

use serde::{Deserialize, Serialize};

use super::linalg::{ess_of_log_weights, log_sum_exp};
use super::noise::Covariance;
use super::FilterError;

/// Below this ESS the weight is on essentially one particle (>= ~99.5 % of it) and the
/// report says `ess_collapsed`.
pub const ESS_COLLAPSE_THRESHOLD: f64 = 1.01;

/// Options of the ESS-targeted covariance scale (GrainLearning's `ess_target`): the covariance
/// of this step is multiplied by the scale s in [min_scale, max_scale] for which the ESS after
/// the update is `fraction` x N, found by bisection on ln s. Evidences computed with it
/// depend on the data through s and cannot be compared across models.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EssTarget {
    /// Target ESS / N, in (0, 1].
    pub fraction: f64,
    pub min_scale: f64,
    pub max_scale: f64,
}

impl EssTarget {
    /// Target `fraction` with GrainLearning's default bounds on the scale (1e-6 .. 1e6).
    pub fn new(fraction: f64) -> Self {
        EssTarget {
            fraction,
            min_scale: 1e-6,
            max_scale: 1e6,
        }
    }

    fn validate(&self) -> Result<(), FilterError> {
        if !(self.fraction > 0.0 && self.fraction <= 1.0) {
            return Err(FilterError::InvalidInput(format!(
                "ESS target fraction must be in (0, 1], got {}",
                self.fraction
            )));
        }
        if !(self.min_scale > 0.0 && self.min_scale < self.max_scale && self.max_scale.is_finite())
        {
            return Err(FilterError::InvalidInput(format!(
                "ESS target scale bounds must satisfy 0 < min < max < inf, got {} .. {}",
                self.min_scale, self.max_scale
            )));
        }
        Ok(())
    }
}

/// Weights and evidence after some steps: everything needed to resume exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterState {
    /// Steps processed so far (assimilated or masked).
    pub step: usize,
    /// Normalised log weights (log-sum-exp 0); `-inf` for a particle with zero weight.
    #[serde(with = "super::serde_log")]
    pub log_weights: Vec<f64>,
    /// ln p(y_1:step): sum of the evidence increments (ln 1 = 0 before any step).
    pub log_evidence: f64,
    /// Step (1-based) at which each particle failed, `None` while it runs.
    pub failed_at: Vec<Option<usize>>,
    /// True once any step used an ESS-targeted covariance scale (evidence not comparable).
    pub cov_scaled: bool,
}

/// What one step did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// The step this report is for (1-based; equals the state's `step` after it).
    pub step: usize,
    /// The step was masked: no observation assimilated, weights unchanged.
    pub masked: bool,
    /// Effective sample size 1 / sum w^2 after the step.
    pub ess: f64,
    /// ESS / N.
    pub ess_fraction: f64,
    /// Largest normalised weight after the step.
    pub max_weight: f64,
    /// ln p(y_t | y_1:t-1) (0 for a masked step).
    pub log_evidence_increment: f64,
    /// ln p(y_1:t).
    pub log_evidence: f64,
    /// Particles failed so far (zero weight for good).
    pub n_failed: usize,
    /// Particles that failed at this step.
    pub newly_failed: Vec<usize>,
    /// The covariance scale used (1 unless ESS-targeted).
    pub cov_scale: f64,
    /// This step's covariance was scaled to hit an ESS target.
    pub ess_targeted: bool,
    /// With an ESS target: the target lay inside the scale bounds and was met.
    pub ess_target_met: bool,
    /// ESS below [`ESS_COLLAPSE_THRESHOLD`]: the weight sits on one particle.
    pub ess_collapsed: bool,
}

impl FilterState {
    /// `n` particles of equal weight 1/n, no step processed.
    pub fn new(n: usize) -> Self {
        let lw = -(n as f64).ln();
        FilterState {
            step: 0,
            log_weights: vec![lw; n],
            log_evidence: 0.0,
            failed_at: vec![None; n],
            cov_scaled: false,
        }
    }

    /// Start from given (unnormalised) log weights, e.g. prior / proposal importance weights of
    /// a resampled ensemble. `-inf` entries are zero weights; at least one must be finite.
    pub fn from_log_weights(log_weights: Vec<f64>) -> Result<Self, FilterError> {
        if let Some(v) = log_weights
            .iter()
            .find(|v| v.is_nan() || **v == f64::INFINITY)
        {
            return Err(FilterError::InvalidInput(format!(
                "initial log weights must be finite or -inf, got {v}"
            )));
        }
        let lse = log_sum_exp(&log_weights);
        if !lse.is_finite() {
            return Err(FilterError::InvalidInput(
                "initial log weights: every weight is zero".into(),
            ));
        }
        let n = log_weights.len();
        Ok(FilterState {
            step: 0,
            log_weights: log_weights.into_iter().map(|l| l - lse).collect(),
            log_evidence: 0.0,
            failed_at: vec![None; n],
            cov_scaled: false,
        })
    }

    /// Number of particles.
    pub fn n_particles(&self) -> usize {
        self.log_weights.len()
    }

    /// Normalised linear weights.
    pub fn weights(&self) -> Vec<f64> {
        self.log_weights.iter().map(|l| l.exp()).collect()
    }

    /// Effective sample size of the current weights.
    pub fn ess(&self) -> f64 {
        ess_of_log_weights(&self.log_weights)
    }

    /// Particles failed so far.
    pub fn n_failed(&self) -> usize {
        self.failed_at.iter().filter(|f| f.is_some()).count()
    }

    /// Assimilate one observation with the covariance as given.
    pub fn assimilate(
        &mut self,
        predictions: &[Option<Vec<f64>>],
        observed: &[f64],
        cov: &Covariance,
    ) -> Result<StepReport, FilterError> {
        self.assimilate_with(predictions, observed, cov, None)
    }

    /// Assimilate one observation, optionally scaling the covariance to an ESS target.
    pub fn assimilate_with(
        &mut self,
        predictions: &[Option<Vec<f64>>],
        observed: &[f64],
        cov: &Covariance,
        ess_target: Option<&EssTarget>,
    ) -> Result<StepReport, FilterError> {
        let step = self.step + 1;
        let n = self.n_particles();
        let m = observed.len();
        self.check_inputs(predictions, observed, cov, step)?;
        if let Some(t) = ess_target {
            t.validate()?;
        }
        let factor = cov
            .factor()
            .map_err(|reason| FilterError::Covariance { step, reason })?;

        // Mahalanobis distance of every live particle; None = zero likelihood.
        let mut newly_failed = Vec::new();
        let mut d2: Vec<Option<f64>> = Vec::with_capacity(n);
        let mut residual = vec![0.0; m];
        for (i, p) in predictions.iter().enumerate() {
            let alive = self.failed_at[i].is_none();
            match p {
                Some(x) if alive && x.iter().all(|v| v.is_finite()) => {
                    for ((r, xo), xp) in residual.iter_mut().zip(observed).zip(x) {
                        *r = xo - xp;
                    }
                    d2.push(Some(factor.mahalanobis_sq(&residual)));
                }
                _ => {
                    if alive {
                        newly_failed.push(i);
                    }
                    d2.push(None);
                }
            }
        }
        let n_failed = self.n_failed() + newly_failed.len();
        if n_failed == n {
            return Err(FilterError::AllParticlesFailed {
                step,
                n_particles: n,
                first_reason: "no particle returned a finite prediction".into(),
            });
        }

        let (scale, target_met) = match ess_target {
            None => (1.0, false),
            Some(t) => self.find_scale(&d2, t),
        };
        let log_lik: Vec<f64> = d2
            .iter()
            .map(|d| match d {
                Some(d) => factor.ln_gaussian_scaled(*d, scale),
                None => f64::NEG_INFINITY,
            })
            .collect();
        let joint: Vec<f64> = self
            .log_weights
            .iter()
            .zip(&log_lik)
            .map(|(lw, ll)| lw + ll)
            .collect();
        let increment = log_sum_exp(&joint);
        if !increment.is_finite() {
            return Err(FilterError::AllLikelihoodsZero { step });
        }
        let new_log_weights: Vec<f64> = joint.iter().map(|j| j - increment).collect();

        // Commit.
        self.log_weights = new_log_weights;
        self.log_evidence += increment;
        for &i in &newly_failed {
            self.failed_at[i] = Some(step);
        }
        self.step = step;
        self.cov_scaled |= ess_target.is_some();
        Ok(self.report(
            false,
            increment,
            newly_failed,
            scale,
            ess_target.is_some(),
            target_met,
        ))
    }

    /// Process a masked step: no observation, weights and evidence unchanged.
    pub fn skip_masked(&mut self) -> StepReport {
        self.step += 1;
        self.report(true, 0.0, Vec::new(), 1.0, false, false)
    }

    /// Record particles that failed outside a likelihood evaluation (e.g. a model that failed
    /// during a masked step `step`) so they get zero weight now. Errors if that leaves none.
    /// Evidence stays consistent: ln of the weight kept is added now, exactly what the next
    /// assimilation would have charged through their zero likelihoods.
    pub fn mark_failed(&mut self, particles: &[usize], step: usize) -> Result<(), FilterError> {
        let n = self.n_particles();
        if let Some(&i) = particles.iter().find(|&&i| i >= n) {
            return Err(FilterError::InvalidInput(format!(
                "particle {i} marked failed, the ensemble has {n}"
            )));
        }
        let mut lw = self.log_weights.clone();
        for &i in particles {
            lw[i] = f64::NEG_INFINITY;
        }
        let lse = log_sum_exp(&lw);
        if !lse.is_finite() {
            return Err(FilterError::AllParticlesFailed {
                step,
                n_particles: n,
                first_reason: "every particle with weight has failed".into(),
            });
        }
        for l in lw.iter_mut() {
            *l -= lse;
        }
        self.log_evidence += lse;
        self.log_weights = lw;
        for &i in particles {
            self.failed_at[i].get_or_insert(step);
        }
        Ok(())
    }

    fn check_inputs(
        &self,
        predictions: &[Option<Vec<f64>>],
        observed: &[f64],
        cov: &Covariance,
        step: usize,
    ) -> Result<(), FilterError> {
        let n = self.n_particles();
        if n == 0 {
            return Err(FilterError::InvalidInput(
                "the ensemble has no particle".into(),
            ));
        }
        if predictions.len() != n {
            return Err(FilterError::DimensionMismatch {
                what: format!("predictions at step {step} (one per particle)"),
                expected: n,
                got: predictions.len(),
            });
        }
        let m = observed.len();
        if cov.dim() != m {
            return Err(FilterError::DimensionMismatch {
                what: format!("covariance at step {step} (one row per observable)"),
                expected: m,
                got: cov.dim(),
            });
        }
        if let Some((j, v)) = observed.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(FilterError::InvalidInput(format!(
                "observation {j} at step {step} is not a finite number: {v}"
            )));
        }
        if let Some((i, p)) = predictions
            .iter()
            .enumerate()
            .find_map(|(i, p)| p.as_ref().filter(|p| p.len() != m).map(|p| (i, p)))
        {
            return Err(FilterError::DimensionMismatch {
                what: format!("prediction of particle {i} at step {step}"),
                expected: m,
                got: p.len(),
            });
        }
        Ok(())
    }

    /// ESS after the update with covariance scale s: only ln w - d2 / (2 s) matters (the
    /// normalising constants cancel).
    fn ess_at_scale(&self, d2: &[Option<f64>], scale: f64) -> f64 {
        let lw: Vec<f64> = self
            .log_weights
            .iter()
            .zip(d2)
            .map(|(lw, d)| match d {
                Some(d) => lw - 0.5 * d / scale,
                None => f64::NEG_INFINITY,
            })
            .collect();
        ess_of_log_weights(&lw)
    }

    /// Bisection on ln s for ESS(s) = target; the ESS grows with s (flatter likelihood).
    fn find_scale(&self, d2: &[Option<f64>], t: &EssTarget) -> (f64, bool) {
        let target = t.fraction * self.n_particles() as f64;
        let (mut lo, mut hi) = (t.min_scale.ln(), t.max_scale.ln());
        if self.ess_at_scale(d2, t.max_scale) < target {
            return (t.max_scale, false);
        }
        if self.ess_at_scale(d2, t.min_scale) > target {
            return (t.min_scale, false);
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.ess_at_scale(d2, mid.exp()) < target {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo < 1e-12 {
                break;
            }
        }
        (hi.exp(), true)
    }

    fn report(
        &self,
        masked: bool,
        increment: f64,
        newly_failed: Vec<usize>,
        cov_scale: f64,
        ess_targeted: bool,
        ess_target_met: bool,
    ) -> StepReport {
        let ess = self.ess();
        let max_weight = self
            .log_weights
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
            .exp();
        StepReport {
            step: self.step,
            masked,
            ess,
            ess_fraction: ess / self.n_particles() as f64,
            max_weight,
            log_evidence_increment: increment,
            log_evidence: self.log_evidence,
            n_failed: self.n_failed(),
            newly_failed,
            cov_scale,
            ess_targeted,
            ess_target_met,
            ess_collapsed: ess < ESS_COLLAPSE_THRESHOLD,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn var1() -> Covariance {
        Covariance::Diagonal(vec![1.0])
    }

    #[test]
    fn hand_computed_three_particle_step() {
        // y = 0, predictions 0, 1, 2, variance 1, equal prior weights 1/3:
        // L_i = (2 pi)^-1/2 exp(-d_i^2 / 2), d = 0, 1, 2.
        // z = 1 + e^-0.5 + e^-2 = 1.741865943
        // increment = ln(z / 3) - 0.5 ln(2 pi) = -0.543654880 - 0.918938533 = -1.462593902
        // w = (1, e^-0.5, e^-2) / z = (0.574096993, 0.348207428, 0.077695579)
        // ESS = 1 / sum w^2 = 2.188795074
        let mut s = FilterState::new(3);
        let preds = vec![Some(vec![0.0]), Some(vec![1.0]), Some(vec![2.0])];
        let r = s.assimilate(&preds, &[0.0], &var1()).unwrap();
        let z: f64 = 1.0 + (-0.5f64).exp() + (-2.0f64).exp();
        assert!((z - 1.741_865_943).abs() < 1e-9);
        let inc = (z / 3.0).ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((r.log_evidence_increment - inc).abs() < 1e-14);
        assert!((r.log_evidence_increment - (-1.462_593_902)).abs() < 1e-9);
        let w = s.weights();
        for (a, b) in w.iter().zip([0.574_096_993, 0.348_207_428, 0.077_695_579]) {
            assert!((a - b).abs() < 1e-9, "{w:?}");
        }
        assert!((r.ess - 1.0 / w.iter().map(|x| x * x).sum::<f64>()).abs() < 1e-12);
        assert!((r.ess - 2.188_795_074).abs() < 1e-9, "{}", r.ess);
        assert_eq!(r.step, 1);
        assert_eq!(s.step, 1);
        // second step: evidence adds, weights multiply
        let preds2 = vec![Some(vec![1.0]), Some(vec![1.0]), Some(vec![1.0])];
        let r2 = s.assimilate(&preds2, &[1.0], &var1()).unwrap();
        assert!(
            (r2.log_evidence_increment + 0.5 * (2.0 * std::f64::consts::PI).ln()).abs() < 1e-14
        );
        assert!((r2.log_evidence - (inc + r2.log_evidence_increment)).abs() < 1e-14);
        assert!(s
            .weights()
            .iter()
            .zip(&w)
            .all(|(a, b)| (a - b).abs() < 1e-15));
    }

    #[test]
    fn ess_of_uniform_and_degenerate_weights() {
        let s = FilterState::new(8);
        assert!((s.ess() - 8.0).abs() < 1e-12);
        let s =
            FilterState::from_log_weights(vec![0.0, f64::NEG_INFINITY, f64::NEG_INFINITY]).unwrap();
        assert!((s.ess() - 1.0).abs() < 1e-15);
        // two equal weights of four: ESS 2
        let s = FilterState::from_log_weights(vec![3.0, 3.0, f64::NEG_INFINITY, f64::NEG_INFINITY])
            .unwrap();
        assert!((s.ess() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn failed_particles_get_zero_weight_and_stay_dead() {
        let mut s = FilterState::new(4);
        let preds = vec![Some(vec![0.0]), None, Some(vec![f64::NAN]), Some(vec![0.5])];
        let r = s.assimilate(&preds, &[0.0], &var1()).unwrap();
        assert_eq!(r.newly_failed, vec![1, 2]);
        assert_eq!(r.n_failed, 2);
        let w = s.weights();
        assert_eq!((w[1], w[2]), (0.0, 0.0));
        assert!((w[0] + w[3] - 1.0).abs() < 1e-15);
        // evidence counts the failed particles' prior mass as zero likelihood
        let ln_n = (2.0 * std::f64::consts::PI).ln() * 0.5;
        let expect = ((1.0 + (-0.125f64).exp()) / 4.0).ln() - ln_n;
        assert!((r.log_evidence_increment - expect).abs() < 1e-14);
        // a dead particle that returns a prediction later stays dead
        let preds = vec![
            Some(vec![0.0]),
            Some(vec![0.0]),
            Some(vec![0.0]),
            Some(vec![0.0]),
        ];
        let r = s.assimilate(&preds, &[0.0], &var1()).unwrap();
        assert!(r.newly_failed.is_empty());
        assert_eq!(s.weights()[1], 0.0);
        assert_eq!(s.failed_at, vec![None, Some(1), Some(1), None]);
        // serde keeps -inf
        let json = serde_json::to_string(&s).unwrap();
        let back: FilterState = serde_json::from_str(&json).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn all_failed_is_an_error_and_leaves_the_state() {
        let mut s = FilterState::new(3);
        let before = s.clone();
        let e = s.assimilate(&[None, None, Some(vec![f64::INFINITY])], &[0.0], &var1());
        assert!(matches!(
            e,
            Err(FilterError::AllParticlesFailed {
                step: 1,
                n_particles: 3,
                ..
            })
        ));
        assert_eq!(s, before);
        // one dead earlier, the other two now
        s.assimilate(&[None, Some(vec![0.0]), Some(vec![0.0])], &[0.0], &var1())
            .unwrap();
        let e = s.assimilate(&[Some(vec![0.0]), None, None], &[0.0], &var1());
        assert!(
            matches!(e, Err(FilterError::AllParticlesFailed { step: 2, .. })),
            "{e:?}"
        );
    }

    #[test]
    fn collapse_is_flagged_and_never_nan() {
        let mut s = FilterState::new(3);
        let preds = vec![Some(vec![0.0]), Some(vec![40.0]), Some(vec![-40.0])];
        let r = s.assimilate(&preds, &[0.0], &var1()).unwrap();
        assert!(r.ess_collapsed);
        assert!(r.ess >= 1.0 && r.ess < 1.0 + 1e-12);
        assert!(s.log_weights.iter().all(|l| !l.is_nan()));
        assert!(r.log_evidence.is_finite());
    }

    #[test]
    fn no_underflow_over_a_hundred_far_off_steps() {
        // Every likelihood is ~exp(-5000): linear weights would be 0/0 after the first step.
        let mut s = FilterState::new(3);
        let cov = Covariance::Diagonal(vec![1e-2]);
        for _ in 0..100 {
            let preds = vec![Some(vec![10.0]), Some(vec![10.001]), Some(vec![9.9995])];
            let r = s.assimilate(&preds, &[0.0], &cov).unwrap();
            assert!(r.log_evidence.is_finite() && r.ess.is_finite());
        }
        assert!(s.log_evidence < -400_000.0);
        let w = s.weights();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // particle 2 (|r| = 9.9995) is the best: d2 differences accumulate over 100 steps
        assert!(w[2] > 0.99, "{w:?}");
    }

    #[test]
    fn masked_steps_change_nothing_but_the_step() {
        let mut s = FilterState::new(2);
        s.assimilate(&[Some(vec![0.0]), Some(vec![1.0])], &[0.0], &var1())
            .unwrap();
        let before = s.clone();
        let r = s.skip_masked();
        assert!(r.masked && r.step == 2 && r.log_evidence_increment == 0.0);
        assert_eq!(s.log_weights, before.log_weights);
        assert_eq!(s.log_evidence, before.log_evidence);
    }

    #[test]
    fn ess_target_scale_hits_the_target_and_is_flagged() {
        let n = 50;
        let preds: Vec<Option<Vec<f64>>> = (0..n).map(|i| Some(vec![i as f64 * 0.1])).collect();
        let mut s = FilterState::new(n);
        let target = EssTarget::new(0.3);
        let r = s
            .assimilate_with(
                &preds,
                &[2.0],
                &Covariance::Diagonal(vec![1e-4]),
                Some(&target),
            )
            .unwrap();
        assert!(r.ess_targeted && r.ess_target_met && s.cov_scaled);
        assert!((r.ess_fraction - 0.3).abs() < 1e-9, "{}", r.ess_fraction);
        assert!(r.cov_scale > 1.0);
        // the same step with the found scale applied by hand gives the same weights
        let mut t = FilterState::new(n);
        t.assimilate(
            &preds,
            &[2.0],
            &Covariance::Diagonal(vec![1e-4 * r.cov_scale]),
        )
        .unwrap();
        for (a, b) in s.log_weights.iter().zip(&t.log_weights) {
            assert!((a - b).abs() < 1e-12);
        }
        // an unreachable target is reported as not met
        let mut u = FilterState::new(n);
        let tight = EssTarget {
            fraction: 0.3,
            min_scale: 1e-6,
            max_scale: 1e-3,
        };
        let r = u
            .assimilate_with(
                &preds,
                &[2.0],
                &Covariance::Diagonal(vec![1e-4]),
                Some(&tight),
            )
            .unwrap();
        assert!(r.ess_targeted && !r.ess_target_met && r.cov_scale == 1e-3);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut s = FilterState::new(2);
        assert!(s.assimilate(&[Some(vec![0.0])], &[0.0], &var1()).is_err());
        assert!(s
            .assimilate(&[Some(vec![0.0]), Some(vec![0.0, 1.0])], &[0.0], &var1())
            .is_err());
        assert!(s
            .assimilate(&[Some(vec![0.0]), None], &[f64::NAN], &var1())
            .is_err());
        assert!(s
            .assimilate(
                &[Some(vec![0.0]), None],
                &[0.0],
                &Covariance::Diagonal(vec![0.0])
            )
            .is_err());
        assert!(s
            .assimilate(
                &[Some(vec![0.0]), None],
                &[0.0],
                &Covariance::Diagonal(vec![1.0, 1.0])
            )
            .is_err());
        assert_eq!(s, FilterState::new(2));
        assert!(FilterState::from_log_weights(vec![f64::NEG_INFINITY]).is_err());
        assert!(FilterState::from_log_weights(vec![f64::NAN]).is_err());
    }

    #[test]
    fn mark_failed_renormalises_and_rejects_total_loss() {
        let mut s = FilterState::new(4);
        s.mark_failed(&[0, 3], 1).unwrap();
        assert_eq!(s.failed_at, vec![Some(1), None, None, Some(1)]);
        assert_eq!(s.n_failed(), 2);
        assert!((s.weights()[1] - 0.5).abs() < 1e-15);
        assert!((s.log_evidence - 0.5f64.ln()).abs() < 1e-15);
        assert!(s.clone().mark_failed(&[1, 2], 1).is_err());
        assert!(s.mark_failed(&[9], 1).is_err());
        // charged now or through zero likelihoods later: the same evidence
        let preds = vec![
            Some(vec![0.0]),
            Some(vec![0.3]),
            Some(vec![-0.2]),
            Some(vec![0.1]),
        ];
        let mut direct = FilterState::new(4);
        let dead = vec![None, preds[1].clone(), preds[2].clone(), None];
        direct.assimilate(&dead, &[0.0], &var1()).unwrap();
        s.assimilate(&preds, &[0.0], &var1()).unwrap();
        assert!((s.log_evidence - direct.log_evidence).abs() < 1e-14);
        assert!(s
            .log_weights
            .iter()
            .zip(&direct.log_weights)
            .all(|(a, b)| a == b || (a - b).abs() < 1e-14));
    }
}
