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
    /// Each particle's ln likelihood over the steps assimilated, at the covariance as given
    /// (never scaled to an ESS target): `-inf` once it failed. Pruning and the pooling of
    /// iterative passes read it.
    #[serde(with = "super::serde_log", default)]
    pub ln_likelihood: Vec<f64>,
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
            ln_likelihood: vec![0.0; n],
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
            ln_likelihood: vec![0.0; n],
        })
    }

    /// Check a state rebuilt from storage: one failure slot per weight, no NaN or +inf, the
    /// weights normalised (log-sum-exp 0 within 1e-9), failed particles at zero weight.
    pub fn validate(&self) -> Result<(), FilterError> {
        let bad = |s: String| Err(FilterError::InvalidInput(format!("filter state: {s}")));
        if self.failed_at.len() != self.log_weights.len()
            || self.ln_likelihood.len() != self.log_weights.len()
        {
            return bad(format!(
                "{} failure slots and {} likelihoods for {} weights",
                self.failed_at.len(),
                self.ln_likelihood.len(),
                self.log_weights.len()
            ));
        }
        if self
            .log_weights
            .iter()
            .any(|l| l.is_nan() || *l == f64::INFINITY)
            || !self.log_evidence.is_finite()
        {
            return bad("a log weight or the log evidence is NaN or infinite".into());
        }
        let lse = log_sum_exp(&self.log_weights);
        if lse.is_nan() || lse.abs() >= 1e-9 {
            return bad(format!("weights are not normalised (ln sum = {lse})"));
        }
        if let Some(i) = (0..self.failed_at.len())
            .find(|&i| self.failed_at[i].is_some() && self.log_weights[i] != f64::NEG_INFINITY)
        {
            return bad(format!("particle {i} failed but keeps a weight"));
        }
        Ok(())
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
        let stated: Vec<f64> = d2
            .iter()
            .zip(&self.ln_likelihood)
            .map(|(d, l)| match d {
                Some(d) => l + factor.ln_gaussian_scaled(*d, 1.0),
                None => f64::NEG_INFINITY,
            })
            .collect();

        // Commit.
        self.log_weights = new_log_weights;
        self.ln_likelihood = stated;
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
            self.ln_likelihood[i] = f64::NEG_INFINITY;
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
#[path = "update_tests.rs"]
mod tests;
