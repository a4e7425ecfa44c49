//! A weighted ensemble of a calibration: every particle's parameters, stored history, initial
//! importance weight (prior / proposal) and posterior weight, and the evidence. Everything
//! the gate, the map and the ranking need comes from here ("from stored trajectories only"),
//! so a DEM calibration stored on disk can be diagnosed without rerunning it.

use serde::{Deserialize, Serialize};

use super::noise::FrozenNoise;
use super::stats::{log_sum_exp, normalise_log_weights, weighted_quantile};
use super::DiagnoseError;

/// One iteration of an iterated calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationReport {
    pub iteration: usize,
    /// ESS / N of the posterior weights of this iteration's ensemble.
    pub ess_fraction: f64,
    /// ln Z estimated from this iteration's ensemble.
    pub log_evidence: f64,
}

/// A calibrated ensemble.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ensemble {
    pub param_names: Vec<String>,
    /// Particles' parameters (N x p), in the parameters' own units.
    pub params: Vec<Vec<f64>>,
    /// The same points in the prior's unit cube.
    pub unit: Vec<Vec<f64>>,
    /// Each particle's history (rows x [ratio, eps_v]); `None` if its run failed.
    pub histories: Vec<Option<Vec<Vec<f64>>>>,
    /// ln(prior / proposal) of each particle (unnormalised; all 0 for prior samples).
    pub initial_log_weights: Vec<f64>,
    /// Normalised posterior log weights (-inf for failed particles).
    pub log_weights: Vec<f64>,
    /// ln p(y) of the model under the frozen noise (importance-sampling estimate).
    pub log_evidence: f64,
    /// ln p(y_t | y_1:t-1) per row (0 for masked rows), from the filter's step reports.
    pub step_log_evidence: Vec<f64>,
    /// Rows that were masked (skipped) in the likelihood.
    pub masked: Vec<bool>,
    pub iterations: Vec<IterationReport>,
    /// Model runs spent.
    pub n_model_runs: usize,
    /// Whether the evidence of the last two ensembles agrees within 1 and the ESS is >= 5 %.
    pub converged: bool,
}

impl Ensemble {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.params.len()
    }

    /// True for an ensemble without particles.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// Checks the parts agree in size and a history exists with weight.
    pub fn validate(&self, n_rows: usize) -> Result<(), DiagnoseError> {
        let n = self.params.len();
        let bad = |s: String| Err(DiagnoseError::InvalidInput(format!("ensemble: {s}")));
        if n == 0 {
            return bad("no particles".into());
        }
        if self.histories.len() != n || self.log_weights.len() != n || self.unit.len() != n {
            return bad("params, unit points, histories and weights differ in length".into());
        }
        if self.initial_log_weights.len() != n {
            return bad("one initial log weight per particle expected".into());
        }
        if self.masked.len() != n_rows {
            return bad(format!(
                "mask of {} rows, expected {n_rows}",
                self.masked.len()
            ));
        }
        let p = self.param_names.len();
        if self.params.iter().any(|x| x.len() != p) {
            return bad(format!("every particle needs {p} parameters"));
        }
        for (h, lw) in self.histories.iter().zip(&self.log_weights) {
            match h {
                Some(h) if h.len() != n_rows || h.iter().any(|r| r.len() != 2) => {
                    return bad(format!("a history is not {n_rows} rows x 2"))
                }
                None if lw.is_finite() => return bad("a failed particle carries weight".into()),
                _ => {}
            }
        }
        if !log_sum_exp(&self.log_weights).is_finite() {
            return bad("every weight is zero".into());
        }
        Ok(())
    }

    /// Normalised posterior weights.
    pub fn weights(&self) -> Vec<f64> {
        normalise_log_weights(&self.log_weights)
    }

    /// Effective sample size of the posterior weights.
    pub fn ess(&self) -> f64 {
        super::stats::ess(&self.weights())
    }

    /// Index of the particle of largest weight (the best point).
    pub fn best_index(&self) -> usize {
        let mut best = 0;
        for (i, lw) in self.log_weights.iter().enumerate() {
            if *lw > self.log_weights[best] {
                best = i;
            }
        }
        best
    }

    /// Column `j` of the parameters.
    pub fn param_column(&self, j: usize) -> Vec<f64> {
        self.params.iter().map(|p| p[j]).collect()
    }

    /// Posterior mean of each parameter.
    pub fn mean(&self) -> Vec<f64> {
        let w = self.weights();
        (0..self.param_names.len())
            .map(|j| self.params.iter().zip(&w).map(|(p, w)| p[j] * w).sum())
            .collect()
    }

    /// Posterior standard deviation of each parameter.
    pub fn sd(&self) -> Vec<f64> {
        let w = self.weights();
        let m = self.mean();
        (0..self.param_names.len())
            .map(|j| {
                self.params
                    .iter()
                    .zip(&w)
                    .map(|(p, w)| w * (p[j] - m[j]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect()
    }

    /// Posterior quantile `q` of parameter `j`.
    pub fn quantile(&self, j: usize, q: f64) -> f64 {
        weighted_quantile(&self.param_column(j), &self.weights(), q)
    }

    /// Posterior-weighted mean history (rows x 2).
    pub fn mean_history(&self) -> Vec<Vec<f64>> {
        let w = self.weights();
        let n_rows = self.masked.len();
        let mut out = vec![vec![0.0; 2]; n_rows];
        for (h, w) in self.histories.iter().zip(&w) {
            if let (Some(h), true) = (h, *w > 0.0) {
                for (o, r) in out.iter_mut().zip(h) {
                    o[0] += w * r[0];
                    o[1] += w * r[1];
                }
            }
        }
        out
    }

    /// Per-particle, per-row Gaussian log-likelihoods under `noise` (-inf for failed runs;
    /// masked rows give 0).
    pub fn row_log_likelihoods(&self, observed: &[Vec<f64>], noise: &FrozenNoise) -> Vec<Vec<f64>> {
        self.histories
            .iter()
            .map(|h| match h {
                Some(h) => h
                    .iter()
                    .zip(observed)
                    .zip(&self.masked)
                    .map(|((s, o), m)| {
                        if *m {
                            0.0
                        } else {
                            noise.ln_likelihood_row(o, s)
                        }
                    })
                    .collect(),
                None => vec![f64::NEG_INFINITY; observed.len()],
            })
            .collect()
    }

    /// Log weights of the ensemble reweighted on the rows in `rows` only (windowed posterior):
    /// initial importance weights times the likelihood of those rows.
    pub fn window_log_weights(&self, row_ll: &[Vec<f64>], rows: &[usize]) -> Vec<f64> {
        self.initial_log_weights
            .iter()
            .zip(row_ll)
            .map(|(w0, ll)| {
                if ll.first().is_some_and(|v| v.is_infinite()) {
                    f64::NEG_INFINITY
                } else {
                    w0 + rows.iter().map(|&t| ll[t]).sum::<f64>()
                }
            })
            .collect()
    }
}
