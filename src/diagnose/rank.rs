//! Ranking the catalogue's candidates against a calibrated base model.
//!
//! For each candidate c: its signature J_c (the change of the standardised history per unit of
//! its amplitude, the secant from the null value to a probe value) at the base posterior's
//! best point (no run for a measurement effect, one run for a model-level term, per value of
//! a shape parameter's grid); the base sensitivities J_theta from a weighted regression of
//! the ensemble; residual r and signature projected orthogonal to J_theta; the score test
//! S_c = (r . g)^2 / (g . g) with g = P_perp J_c, the drop in chi-square the projected
//! signature explains; the estimated amplitude a = (r . g)/(g . g) must point into the
//! admissible range (sign check); the chi-square drop actually reached by the mechanism at
//! that amplitude (nonlinear, base refit linearised) is the score used; a pattern match with
//! the mismatch map; and log-odds ln prior + (S_c - dim ln n)/2. A candidate whose log-odds,
//! or whose data log-odds (without the prior), lies within a tie margin of the leader's is
//! reported as ambiguous with it: the data cannot tell them apart.

use serde::{Deserialize, Serialize};

use super::ensemble::Ensemble;
use super::locate::MismatchMap;
use super::mechanisms::{catalogue, Level, Mechanism, ParamRole};
use super::model::DiagnosableModel;
use super::noise::FrozenNoise;
use super::sensitivity::{cells, standardised_vector, BaseSensitivity};
use super::DiagnoseError;

/// Options of [`rank`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RankOptions {
    /// Two candidates whose log-odds, or whose data log-odds (without the plausibility prior),
    /// differ by less than this tie (nats).
    pub tie_log_odds: f64,
    /// A candidate with more than this share of its signature inside the span of the base
    /// sensitivities is reported as confounded with the most aligned base parameter.
    pub confounded_fraction: f64,
}

impl Default for RankOptions {
    fn default() -> Self {
        RankOptions {
            tie_log_odds: 1.0,
            confounded_fraction: 0.9,
        }
    }
}

/// One ranked candidate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    pub mechanism: String,
    /// Score used for the ranking: chi-square drop at the estimated amplitude (falls back to
    /// the linear score test where the nonlinear evaluation fails).
    pub score: f64,
    /// The linear score test statistic (r . g)^2 / (g . g).
    pub score_test: f64,
    /// Estimated parameter values (amplitude from the score test, shape from the grid).
    pub estimate: Vec<f64>,
    /// Whether the estimated amplitude points into the admissible range.
    pub sign_ok: bool,
    /// Share of the signature the base parameters can absorb (1 - |P_perp J|^2 / |J|^2).
    pub absorbed_fraction: f64,
    /// Base parameter the signature is most aligned with, when mostly absorbed.
    pub confounded_with: Option<String>,
    /// Cosine between the fitted projected signature and the map's block biases.
    pub pattern_match: f64,
    /// Prior probability of the mechanism (plausibility).
    pub plausibility: f64,
    /// Number of parameters.
    pub dim: usize,
    /// ln prior + (score - dim ln n)/2.
    pub log_odds: f64,
    /// Model runs spent on this candidate's signature.
    pub model_runs: usize,
}

/// The ranking.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ranking {
    /// Best first.
    pub candidates: Vec<Candidate>,
    /// The leader and a candidate tied with it (`tie`), when the data cannot tell them apart.
    pub ambiguous: Option<(String, String)>,
    /// Residual cells scored.
    pub n_cells: usize,
    /// chi-square of the best point's residual, and of its part the base cannot absorb.
    pub chi2_residual: f64,
    pub chi2_unabsorbed: f64,
    /// Model-level candidates left out because the model could not run them here, each with
    /// the reason (e.g. a preparation the material cannot reach): a failed run is no finding.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub not_run: Vec<(String, String)>,
}

impl Ranking {
    /// The best candidate with a positive case (score above its dimension penalty).
    pub fn leader(&self) -> Option<&Candidate> {
        self.candidates
            .first()
            .filter(|c| c.has_support(self.n_cells))
    }
}

impl Candidate {
    /// The data's part of the log-odds, (score - dim ln n)/2 (without the plausibility prior).
    pub fn data_log_odds(&self, n_cells: usize) -> f64 {
        0.5 * (self.score - self.dim as f64 * (n_cells as f64).ln())
    }

    /// The score beats the candidate's own dimension penalty dim ln n.
    pub fn has_support(&self, n_cells: usize) -> bool {
        self.sign_ok && self.score > self.dim as f64 * (n_cells as f64).ln()
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Histories of `mech` at parameter vectors `phis`, applied to the best particle.
fn probe_histories(
    model: &dyn DiagnosableModel,
    mech: &dyn Mechanism,
    theta_best: &[f64],
    best: &[Vec<f64>],
    phi: &[f64],
) -> Result<Vec<Vec<f64>>, DiagnoseError> {
    match mech.level() {
        Level::Measurement => {
            let mut h = best.to_vec();
            mech.apply_measurement(phi, model.layout(), &mut h)?;
            Ok(h)
        }
        Level::Model => model.simulate_model(theta_best, &[(mech.name(), phi)]),
    }
}

struct Scored {
    score_test: f64,
    score: f64,
    estimate: Vec<f64>,
    sign_ok: bool,
    absorbed: f64,
    signature: Vec<f64>,
    fitted: Vec<f64>,
    runs: usize,
}

#[allow(clippy::too_many_arguments)]
fn score_at(
    model: &dyn DiagnosableModel,
    mech: &dyn Mechanism,
    theta_best: &[f64],
    best: &[Vec<f64>],
    y_best: &[f64],
    r_perp: &[f64],
    sens: &BaseSensitivity,
    cells_used: &[(usize, usize)],
    noise: &FrozenNoise,
    shape: Option<(usize, f64)>,
) -> Result<Scored, DiagnoseError> {
    let params = mech.params();
    let amp = params
        .iter()
        .position(|p| matches!(p.role, ParamRole::Amplitude { .. }))
        .ok_or_else(|| DiagnoseError::InvalidInput(format!("{}: no amplitude", mech.name())))?;
    let probe = match params[amp].role {
        ParamRole::Amplitude { probe } => probe,
        ParamRole::Shape { .. } => params[amp].null_value,
    };
    let null = params[amp].null_value;
    let mut phi = mech.null_values();
    if let Some((k, v)) = shape {
        phi[k] = v;
    }
    phi[amp] = probe;
    let mut runs = usize::from(mech.level() == Level::Model);
    let h = probe_histories(model, mech, theta_best, best, &phi)?;
    let step = probe - null;
    let y = standardised_vector(&h, cells_used, noise);
    let j: Vec<f64> = y.iter().zip(y_best).map(|(a, b)| (a - b) / step).collect();
    let g = sens.project_out(&j);
    let (gg, jj) = (dot(&g, &g), dot(&j, &j));
    if gg <= 1e-12 * jj.max(1e-300) || jj == 0.0 {
        return Ok(Scored {
            score_test: 0.0,
            score: 0.0,
            estimate: phi,
            sign_ok: false,
            absorbed: 1.0,
            signature: j,
            fitted: vec![0.0; g.len()],
            runs,
        });
    }
    let rg = dot(r_perp, &g);
    let a = rg / gg;
    let score_test = rg * rg / gg;
    let (lo, hi) = (params[amp].lower, params[amp].upper);
    let sign_ok = if null <= lo {
        a > 0.0
    } else if null >= hi {
        a < 0.0
    } else {
        true
    };
    let mut estimate = phi.clone();
    estimate[amp] = (null + a).clamp(lo, hi);
    // The chi-square drop the mechanism reaches at that amplitude, base refit linearised:
    // |r_perp|^2 - |P_perp (r - dy)|^2.
    let mut score = score_test;
    let mut fitted: Vec<f64> = g.iter().map(|v| a * v).collect();
    if sign_ok && estimate[amp] != null {
        runs += usize::from(mech.level() == Level::Model);
        if let Ok(he) = probe_histories(model, mech, theta_best, best, &estimate) {
            let ye = standardised_vector(&he, cells_used, noise);
            let dy: Vec<f64> = ye.iter().zip(y_best).map(|(a, b)| a - b).collect();
            let dy_perp = sens.project_out(&dy);
            let rest: Vec<f64> = r_perp.iter().zip(&dy_perp).map(|(r, d)| r - d).collect();
            score = (dot(r_perp, r_perp) - dot(&rest, &rest)).max(0.0);
            fitted = dy_perp;
        }
    }
    Ok(Scored {
        score_test,
        score: if sign_ok { score } else { 0.0 },
        estimate,
        sign_ok,
        absorbed: 1.0 - gg / jj,
        signature: j,
        fitted,
        runs,
    })
}

/// Cosine between the fitted signature and the map's block biases, block by block.
fn pattern_match(fitted: &[f64], cells_used: &[(usize, usize)], map: &MismatchMap) -> f64 {
    let mut a = Vec::new();
    let mut b = Vec::new();
    for blk in &map.blocks {
        let vals: Vec<f64> = cells_used
            .iter()
            .zip(fitted)
            .filter(|((t, c), _)| *c == blk.observable && *t >= blk.start && *t < blk.end)
            .map(|(_, v)| *v)
            .collect();
        if vals.is_empty() {
            continue;
        }
        a.push(vals.iter().sum::<f64>() / vals.len() as f64);
        b.push(blk.bias_sd);
    }
    let (na, nb) = (dot(&a, &a).sqrt(), dot(&b, &b).sqrt());
    if na > 0.0 && nb > 0.0 {
        dot(&a, &b) / (na * nb)
    } else {
        0.0
    }
}

/// Ranks every catalogue mechanism `model` can take (measurement-level ones always,
/// model-level ones where the model implements them; none already in the model).
pub fn rank(
    model: &dyn DiagnosableModel,
    ensemble: &Ensemble,
    observed: &[Vec<f64>],
    noise: &FrozenNoise,
    map: &MismatchMap,
    opts: &RankOptions,
) -> Result<Ranking, DiagnoseError> {
    let layout = model.layout();
    ensemble.validate(layout.n_rows())?;
    super::layout::check_history(observed, layout, 2, "recording")?;
    let cells_used = cells(&ensemble.masked);
    let n = cells_used.len();
    let sens = BaseSensitivity::regress(ensemble, &cells_used, noise)?;
    let ib = ensemble.best_index();
    let best = ensemble.histories[ib]
        .as_ref()
        .ok_or_else(|| DiagnoseError::InvalidInput("the best particle has no history".into()))?;
    let theta_best = &ensemble.params[ib];
    let y_best = standardised_vector(best, &cells_used, noise);
    let y_obs = standardised_vector(observed, &cells_used, noise);
    let r: Vec<f64> = y_obs.iter().zip(&y_best).map(|(o, b)| o - b).collect();
    let r_perp = sens.project_out(&r);
    let included = model.mechanisms_included();

    let mut candidates = Vec::new();
    let mut not_run = Vec::new();
    'mechanisms: for mech in catalogue() {
        if included.iter().any(|n| n == mech.name())
            || (mech.level() == Level::Model && !model.supports(mech.name()))
        {
            continue;
        }
        let params = mech.params();
        let shape = params.iter().enumerate().find_map(|(k, p)| match &p.role {
            ParamRole::Shape { grid } => Some((k, grid.clone())),
            ParamRole::Amplitude { .. } => None,
        });
        let tries: Vec<Option<(usize, f64)>> = match &shape {
            None => vec![None],
            Some((k, grid)) => grid.iter().map(|v| Some((*k, *v))).collect(),
        };
        let mut best_scored: Option<Scored> = None;
        let mut runs = 0;
        for s in tries {
            let scored = score_at(
                model,
                mech,
                theta_best,
                best,
                &y_best,
                &r_perp,
                &sens,
                &cells_used,
                noise,
                s,
            );
            let sc = match scored {
                Ok(sc) => sc,
                // The model could not run this term (a DEM run that failed): left out with
                // its reason, and the ranking goes on.
                Err(DiagnoseError::Model(reason)) if mech.level() == Level::Model => {
                    not_run.push((mech.name().to_string(), reason));
                    continue 'mechanisms;
                }
                Err(e) => return Err(e),
            };
            runs += sc.runs;
            let better = match &best_scored {
                None => true,
                Some(b) => (sc.score, sc.score_test) > (b.score, b.score_test),
            };
            if better {
                best_scored = Some(sc);
            }
        }
        let Some(sc) = best_scored else { continue };
        let confounded_with = (sc.absorbed > opts.confounded_fraction).then(|| {
            let (j, _) = sens.most_aligned(&sc.signature);
            ensemble.param_names[j].clone()
        });
        let plausibility = mech.plausibility(layout);
        let dim = params.len();
        candidates.push(Candidate {
            mechanism: mech.name().to_string(),
            score: sc.score,
            score_test: sc.score_test,
            estimate: sc.estimate,
            sign_ok: sc.sign_ok,
            absorbed_fraction: sc.absorbed,
            confounded_with,
            pattern_match: pattern_match(&sc.fitted, &cells_used, map),
            plausibility,
            dim,
            log_odds: plausibility.ln() + 0.5 * (sc.score - dim as f64 * (n as f64).ln()),
            model_runs: runs,
        });
    }
    candidates.sort_by(|a, b| b.log_odds.total_cmp(&a.log_odds));
    let ambiguous = tie(&candidates, n, opts.tie_log_odds);
    Ok(Ranking {
        candidates,
        ambiguous,
        n_cells: n,
        chi2_residual: dot(&r, &r),
        chi2_unabsorbed: dot(&r_perp, &r_perp),
        not_run,
    })
}

/// The tied leaders, if any. Two supported candidates tie when the data cannot tell them
/// apart: the leader and another candidate whose data log-odds (the log-odds without the
/// plausibility prior, (score - dim ln n)/2) lie within `margin` nats of the leader's (their
/// projected signatures explain the residual equally well, and only the prior prefers one), or
/// the two leaders' log-odds (prior included) lie within `margin` of each other.
fn tie(candidates: &[Candidate], n: usize, margin: f64) -> Option<(String, String)> {
    let lead = candidates.first().filter(|c| c.has_support(n))?;
    let data = |c: &Candidate| c.data_log_odds(n);
    let by_data = candidates[1..]
        .iter()
        .filter(|c| c.has_support(n))
        .map(|c| (c, (data(lead) - data(c)).abs()))
        .filter(|(_, d)| *d < margin)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(c, _)| c);
    let by_posterior = candidates
        .get(1)
        .filter(|b| b.has_support(n) && lead.log_odds - b.log_odds < margin);
    by_data
        .or(by_posterior)
        .map(|b| (lead.mechanism.clone(), b.mechanism.clone()))
}

/// A candidate the base parameters absorb at this layout: its signature lies (almost) in the
/// span of the base sensitivities, so the test cannot detect it or exclude it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Confound {
    pub mechanism: String,
    /// The base parameter whose sensitivity is most aligned with the signature.
    pub absorbed_by: String,
    /// 1 - |P_perp J|^2 / |J|^2.
    pub absorbed_fraction: f64,
}

/// The candidates whose signature the base absorbs by at least `threshold` (e.g. 0.98) at the
/// best point of `ensemble`: what this set of tests can neither detect nor exclude.
pub fn confounds(
    model: &dyn DiagnosableModel,
    ensemble: &Ensemble,
    noise: &FrozenNoise,
    threshold: f64,
) -> Result<Vec<Confound>, DiagnoseError> {
    let layout = model.layout();
    ensemble.validate(layout.n_rows())?;
    let cells_used = cells(&ensemble.masked);
    let sens = BaseSensitivity::regress(ensemble, &cells_used, noise)?;
    let ib = ensemble.best_index();
    let best = ensemble.histories[ib]
        .as_ref()
        .ok_or_else(|| DiagnoseError::InvalidInput("the best particle has no history".into()))?;
    let y_best = standardised_vector(best, &cells_used, noise);
    let zero = vec![0.0; cells_used.len()];
    let included = model.mechanisms_included();
    let mut out = Vec::new();
    for mech in catalogue() {
        if included.iter().any(|n| n == mech.name())
            || (mech.level() == Level::Model && !model.supports(mech.name()))
        {
            continue;
        }
        let shape = mech
            .params()
            .iter()
            .enumerate()
            .find_map(|(k, p)| match &p.role {
                ParamRole::Shape { grid } => grid.get(grid.len() / 2).map(|v| (k, *v)),
                ParamRole::Amplitude { .. } => None,
            });
        let scored = score_at(
            model,
            mech,
            &ensemble.params[ib],
            best,
            &y_best,
            &zero,
            &sens,
            &cells_used,
            noise,
            shape,
        );
        let sc = match scored {
            Ok(sc) => sc,
            // A model-level term the model cannot run here confounds nothing it can show.
            Err(DiagnoseError::Model(_)) if mech.level() == Level::Model => continue,
            Err(e) => return Err(e),
        };
        if sc.absorbed >= threshold {
            let (j, _) = sens.most_aligned(&sc.signature);
            out.push(Confound {
                mechanism: mech.name().to_string(),
                absorbed_by: ensemble.param_names[j].clone(),
                absorbed_fraction: sc.absorbed,
            });
        }
    }
    Ok(out)
}
