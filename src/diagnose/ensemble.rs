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
    /// The weighted ensemble of a single pass of the particle filter over prior samples (the
    /// paper's calibration, e.g. of a DEM read from its stage files): every particle weighted
    /// by its likelihood under `noise` over the unmasked rows, the per-row evidence increments
    /// of the sequential update, and ln Z = ln((1/N) sum L_i). Failed runs (`None`) get zero
    /// weight and count in N.
    pub fn from_prior_samples(
        param_names: Vec<String>,
        params: Vec<Vec<f64>>,
        unit: Vec<Vec<f64>>,
        histories: Vec<Option<Vec<Vec<f64>>>>,
        observed: &[Vec<f64>],
        masked: Vec<bool>,
        noise: &FrozenNoise,
    ) -> Result<Ensemble, DiagnoseError> {
        let n = params.len();
        Self::from_samples(
            param_names,
            params,
            unit,
            histories,
            (observed, masked),
            noise,
            &vec![0.0; n],
        )
    }

    /// [`Ensemble::from_prior_samples`] for samples drawn from proposals: `ln_ratio` is
    /// ln(prior / proposal) of each sample (e.g. minus the deterministic-mixture density of
    /// an iterative calibration's pooled passes), so the weights are importance weights of
    /// the posterior and the evidence is (1/N) sum_i L_i prior_i / q_i.
    pub fn from_samples(
        param_names: Vec<String>,
        params: Vec<Vec<f64>>,
        unit: Vec<Vec<f64>>,
        histories: Vec<Option<Vec<Vec<f64>>>>,
        (observed, masked): (&[Vec<f64>], Vec<bool>),
        noise: &FrozenNoise,
        ln_ratio: &[f64],
    ) -> Result<Ensemble, DiagnoseError> {
        noise.validate()?;
        let n = params.len();
        if ln_ratio.len() != n || ln_ratio.iter().any(|l| !l.is_finite()) {
            return Err(DiagnoseError::InvalidInput(format!(
                "ensemble: {} finite prior/proposal ratios expected, one per parameter set",
                n
            )));
        }
        if n == 0 || histories.len() != n || unit.len() != n {
            return Err(DiagnoseError::InvalidInput(format!(
                "ensemble: {n} parameter sets, {} unit points, {} histories; expected equal and non-zero",
                unit.len(),
                histories.len()
            )));
        }
        if masked.len() != observed.len() {
            return Err(DiagnoseError::InvalidInput(format!(
                "ensemble: mask of {} rows for {} observed rows",
                masked.len(),
                observed.len()
            )));
        }
        let mut e = Ensemble {
            param_names,
            params,
            unit,
            histories,
            initial_log_weights: ln_ratio.to_vec(),
            log_weights: vec![f64::NEG_INFINITY; n],
            log_evidence: f64::NEG_INFINITY,
            step_log_evidence: vec![0.0; observed.len()],
            masked,
            iterations: Vec::new(),
            n_model_runs: n,
            converged: false,
        };
        if let Some(h) = e
            .histories
            .iter()
            .flatten()
            .find(|h| h.len() != observed.len())
        {
            return Err(DiagnoseError::InvalidInput(format!(
                "ensemble: a history of {} rows for {} observed rows",
                h.len(),
                observed.len()
            )));
        }
        let row_ll = e.row_log_likelihoods(observed, noise);
        // The sequential update, row after row: w_t = w_(t-1) l_t / p(y_t | y_1:t-1).
        let mut lw: Vec<f64> = e
            .histories
            .iter()
            .zip(ln_ratio)
            .map(|(h, r)| match h {
                Some(_) => r - (n as f64).ln(),
                None => f64::NEG_INFINITY,
            })
            .collect();
        for t in 0..observed.len() {
            if e.masked[t] {
                continue;
            }
            let joint: Vec<f64> = lw.iter().zip(&row_ll).map(|(w, ll)| w + ll[t]).collect();
            let inc = log_sum_exp(&joint);
            if !inc.is_finite() {
                return Err(DiagnoseError::InvalidInput(format!(
                    "ensemble: no particle explains row {} (every run failed?)",
                    t + 1
                )));
            }
            e.step_log_evidence[t] = inc;
            lw = joint.iter().map(|j| j - inc).collect();
        }
        e.log_evidence = e.step_log_evidence.iter().sum();
        e.log_weights = lw;
        e.iterations.push(IterationReport {
            iteration: 0,
            ess_fraction: e.ess() / n as f64,
            log_evidence: e.log_evidence,
        });
        Ok(e)
    }

    /// The same ensemble with its parameters (and unit-cube coordinates) in the order of
    /// `names`, which must be a permutation of [`Ensemble::param_names`].
    pub fn in_param_order(mut self, names: &[String]) -> Result<Ensemble, DiagnoseError> {
        let idx = names
            .iter()
            .map(|n| self.param_names.iter().position(|m| m == n))
            .collect::<Option<Vec<usize>>>()
            .filter(|idx| idx.len() == self.param_names.len())
            .ok_or_else(|| {
                DiagnoseError::InvalidInput(format!(
                    "ensemble: parameters {:?} cannot be reordered as {names:?}",
                    self.param_names
                ))
            })?;
        if self
            .params
            .iter()
            .chain(&self.unit)
            .any(|r| r.len() != idx.len())
        {
            return Err(DiagnoseError::InvalidInput(
                "ensemble: a particle's parameters or unit point have the wrong length".into(),
            ));
        }
        let permute = |rows: &mut Vec<Vec<f64>>| {
            for r in rows.iter_mut() {
                *r = idx.iter().map(|&j| r[j]).collect();
            }
        };
        permute(&mut self.params);
        permute(&mut self.unit);
        self.param_names = names.to_vec();
        Ok(self)
    }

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

#[cfg(test)]
mod tests {
    use super::*;

    /// Weights proportional to the likelihood of the unmasked rows, ln Z = ln mean L with the
    /// failed run counted in N, and the per-row increments summing to ln Z.
    #[test]
    fn prior_sample_weights_and_evidence_match_the_direct_formulas() {
        let noise = FrozenNoise {
            ratio_sd: 0.1,
            eps_v_sd: 0.01,
        };
        let observed = vec![vec![1.0, 0.0], vec![2.0, 0.01], vec![3.0, 0.5]];
        let masked = vec![false, false, true];
        let h = |a: f64, b: f64| {
            Some(vec![
                vec![1.0 + a, b],
                vec![2.0 - a, 0.01 + b],
                vec![9.0, 9.0],
            ])
        };
        let histories = vec![h(0.0, 0.0), h(0.1, 0.005), None, h(-0.05, 0.02)];
        let params = vec![vec![0.0], vec![1.0], vec![2.0], vec![3.0]];
        let e = Ensemble::from_prior_samples(
            vec!["x".into()],
            params.clone(),
            params.clone(),
            histories.clone(),
            &observed,
            masked,
            &noise,
        )
        .unwrap();
        let ln_l: Vec<f64> = histories
            .iter()
            .map(|h| match h {
                Some(h) => (0..2)
                    .map(|t| noise.ln_likelihood_row(&observed[t], &h[t]))
                    .sum(),
                None => f64::NEG_INFINITY,
            })
            .collect();
        let ln_z = log_sum_exp(&ln_l) - (4.0f64).ln();
        assert!(
            (e.log_evidence - ln_z).abs() < 1e-12,
            "{} vs {ln_z}",
            e.log_evidence
        );
        let sum: f64 = e.step_log_evidence.iter().sum();
        assert!((sum - ln_z).abs() < 1e-12);
        assert_eq!(e.step_log_evidence[2], 0.0, "a masked row adds no evidence");
        let w = e.weights();
        let direct = normalise_log_weights(&ln_l);
        for (a, b) in w.iter().zip(&direct) {
            assert!((a - b).abs() < 1e-12, "{w:?} vs {direct:?}");
        }
        assert_eq!(e.log_weights[2], f64::NEG_INFINITY);
        e.validate(3).unwrap();
    }

    #[test]
    fn prior_samples_with_a_short_history_are_refused() {
        let noise = FrozenNoise::recording_resolution();
        let r = Ensemble::from_prior_samples(
            vec!["x".into()],
            vec![vec![0.0]],
            vec![vec![0.0]],
            vec![Some(vec![vec![1.0, 0.0]])],
            &[vec![1.0, 0.0], vec![1.0, 0.0]],
            vec![false, false],
            &noise,
        );
        assert!(r.is_err());
    }
}
