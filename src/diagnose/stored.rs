//! Recalibration with measurement-level mechanisms on stored base trajectories: no model
//! (DEM) rerun. Every stored particle i (drawn from the base calibration's proposal, initial
//! weight w0_i = prior/q) is paired with K draws of the mechanism parameters phi; the pair's
//! history is the mechanism applied to the stored history. With phi drawn from q_phi,
//! Z = (1/N) sum_i w0_i (1/K) sum_k (prior(phi)/q_phi(phi)) L(theta_i, phi_ik),
//! an unbiased estimate of the extended model's evidence under the same frozen noise. A first
//! pass draws phi from its prior (a rotated Halton set per particle); a second draws from a
//! logit-Gaussian fitted to the first pass's phi posterior (x1.5, 10 % defensive prior share).
//! The returned ensemble is the posterior resampled to N pairs (systematic), with initial log
//! weights -ln L so that windowed reweighting stays correct.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::ensemble::{Ensemble, IterationReport};
use super::layout::TestLayout;
use super::mechanisms::{self, catalogue_index, Level, Mechanism};
use super::noise::FrozenNoise;
use super::optimise::{logit, sigmoid};
use super::stats::{ess, log_sum_exp, normalise_log_weights};
use super::DiagnoseError;
use crate::filter::{sample_unit, systematic, SamplerKind};
use crate::rng::Rng;

/// Options of [`calibrate_stored`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredOptions {
    /// Mechanism draws per stored particle and pass.
    pub draws_per_particle: usize,
    pub seed: u64,
}

impl Default for StoredOptions {
    fn default() -> Self {
        StoredOptions {
            draws_per_particle: 48,
            seed: 3,
        }
    }
}

struct Pair {
    particle: usize,
    phi: Vec<f64>,
    /// ln w0 + ln prior(phi)/q(phi) + ln L.
    log_weight: f64,
    ln_l: f64,
}

fn apply_all(
    mechs: &[&'static dyn Mechanism],
    phi: &[f64],
    layout: &TestLayout,
    history: &[Vec<f64>],
) -> Result<Vec<Vec<f64>>, DiagnoseError> {
    let mut h = history.to_vec();
    let mut at = 0;
    for m in mechs {
        let k = m.params().len();
        m.apply_measurement(&phi[at..at + k], layout, &mut h)?;
        at += k;
    }
    Ok(h)
}

fn ln_likelihood(
    h: &[Vec<f64>],
    observed: &[Vec<f64>],
    masked: &[bool],
    noise: &FrozenNoise,
) -> f64 {
    h.iter()
        .zip(observed)
        .zip(masked)
        .filter(|(_, m)| !**m)
        .map(|((s, o), _)| noise.ln_likelihood_row(o, s))
        .sum()
}

/// A Gaussian in logit coordinates of the mechanism box, with a defensive prior share.
struct PhiProposal {
    mean: DVector<f64>,
    chol: DMatrix<f64>,
    ln_det: f64,
    defensive: f64,
}

impl PhiProposal {
    fn ln_density(&self, u: &[f64]) -> f64 {
        let d = u.len();
        let z = DVector::from_iterator(d, u.iter().map(|&x| logit(x)));
        let r = &z - &self.mean;
        let s = self
            .chol
            .solve_lower_triangular(&r)
            .map_or(f64::INFINITY, |s| s.norm_squared());
        let ln_jac: f64 = u
            .iter()
            .map(|&x| -(x.clamp(1e-12, 1.0 - 1e-12) * (1.0 - x.clamp(1e-12, 1.0 - 1e-12))).ln())
            .sum();
        let g = -0.5 * s - 0.5 * self.ln_det - 0.5 * d as f64 * (2.0 * std::f64::consts::PI).ln()
            + ln_jac;
        log_sum_exp(&[self.defensive.ln(), (1.0 - self.defensive).ln() + g])
    }

    fn draw(&self, rng: &mut Rng) -> Vec<f64> {
        let d = self.mean.len();
        if rng.uniform() < self.defensive {
            return (0..d).map(|_| rng.uniform()).collect();
        }
        let eps = DVector::from_fn(d, |_, _| rng.normal());
        (&self.mean + &self.chol * eps)
            .iter()
            .map(|&z| sigmoid(z))
            .collect()
    }
}

/// Recalibrates `base` (a calibration of the base model whose stored histories cover
/// `layout`) with the measurement-level mechanisms `names` added.
pub fn calibrate_stored(
    base: &Ensemble,
    layout: &TestLayout,
    names: &[&str],
    observed: &[Vec<f64>],
    noise: &FrozenNoise,
    opts: &StoredOptions,
) -> Result<Ensemble, DiagnoseError> {
    let n_rows = layout.n_rows();
    base.validate(n_rows)?;
    super::layout::check_history(observed, layout, 2, "recording")?;
    let mut mechs: Vec<&'static dyn Mechanism> = Vec::new();
    for n in names {
        let m = mechanisms::find(n)?;
        if m.level() != Level::Measurement {
            return Err(DiagnoseError::InvalidInput(format!(
                "mechanism '{n}' needs a model rerun; stored trajectories cannot carry it"
            )));
        }
        mechs.push(m);
    }
    mechs.sort_by_key(|m| catalogue_index(m.name()));
    let params: Vec<_> = mechs.iter().flat_map(|m| m.params()).collect();
    let d = params.len();
    if d == 0 || opts.draws_per_particle == 0 {
        return Err(DiagnoseError::InvalidInput(
            "stored recalibration needs at least one mechanism and one draw per particle".into(),
        ));
    }
    let to_phi = |u: &[f64]| -> Vec<f64> {
        u.iter()
            .zip(&params)
            .map(|(u, p)| p.lower + u * (p.upper - p.lower))
            .collect()
    };
    let live: Vec<usize> = (0..base.len())
        .filter(|&i| base.histories[i].is_some() && base.initial_log_weights[i].is_finite())
        .collect();
    let k = opts.draws_per_particle;
    let halton = sample_unit(SamplerKind::Halton, k, d, 0)
        .map_err(|e| DiagnoseError::Filter(e.to_string()))?;
    let mut rng = Rng::seed_from(opts.seed);

    let evaluate = |i: usize, u: Vec<f64>, ln_ratio: f64| -> Result<Pair, DiagnoseError> {
        let phi = to_phi(&u);
        let hist = base.histories[i].as_ref().ok_or_else(|| {
            DiagnoseError::InvalidInput("stored particle without a history".into())
        })?;
        let h = apply_all(&mechs, &phi, layout, hist)?;
        let ln_l = ln_likelihood(&h, observed, &base.masked, noise);
        Ok(Pair {
            particle: i,
            phi,
            log_weight: base.initial_log_weights[i] + ln_ratio + ln_l,
            ln_l,
        })
    };
    // Failed base particles count in N with likelihood zero.
    let total = (base.len() * k) as f64;

    // Pass 1: phi from its prior, a randomly rotated Halton set per particle.
    let mut pairs = Vec::with_capacity(live.len() * k);
    for &i in &live {
        let shift: Vec<f64> = (0..d).map(|_| rng.uniform()).collect();
        for h in &halton {
            let u: Vec<f64> = h.iter().zip(&shift).map(|(a, b)| (a + b).fract()).collect();
            pairs.push(evaluate(i, u, 0.0)?);
        }
    }
    let lw: Vec<f64> = pairs.iter().map(|p| p.log_weight).collect();
    let ev1 = log_sum_exp(&lw) - total.ln();
    let w = normalise_log_weights(&lw);
    let mut iterations = vec![IterationReport {
        iteration: 0,
        ess_fraction: ess(&w) / total,
        log_evidence: ev1,
    }];

    // Pass 2: a logit-Gaussian fitted to the phi posterior of pass 1.
    let zs: Vec<Vec<f64>> = pairs
        .iter()
        .map(|p| {
            p.phi
                .iter()
                .zip(&params)
                .map(|(v, q)| logit((v - q.lower) / (q.upper - q.lower)))
                .collect()
        })
        .collect();
    let mean = DVector::from_fn(d, |a, _| zs.iter().zip(&w).map(|(z, w)| w * z[a]).sum());
    let mut cov = DMatrix::from_fn(d, d, |a, b| {
        zs.iter()
            .zip(&w)
            .map(|(z, w)| w * (z[a] - mean[a]) * (z[b] - mean[b]))
            .sum::<f64>()
            * 2.25
    });
    for a in 0..d {
        cov[(a, a)] += 1e-6;
    }
    let chol = cov
        .cholesky()
        .ok_or_else(|| {
            DiagnoseError::InvalidInput("stored recalibration: degenerate phi posterior".into())
        })?
        .l();
    let ln_det = 2.0 * (0..d).map(|a| chol[(a, a)].ln()).sum::<f64>();
    let q = PhiProposal {
        mean,
        chol,
        ln_det,
        defensive: 0.1,
    };
    let mut pairs2 = Vec::with_capacity(live.len() * k);
    for &i in &live {
        for _ in 0..k {
            let u = q.draw(&mut rng);
            let ln_ratio = -q.ln_density(&u);
            pairs2.push(evaluate(i, u, ln_ratio)?);
        }
    }
    let lw2: Vec<f64> = pairs2.iter().map(|p| p.log_weight).collect();
    let log_evidence = log_sum_exp(&lw2) - total.ln();
    let w2 = normalise_log_weights(&lw2);
    iterations.push(IterationReport {
        iteration: 1,
        ess_fraction: ess(&w2) / total,
        log_evidence,
    });

    // The posterior resampled to N pairs.
    let n = base.len();
    let picks = systematic(&lw2, n, &mut rng).map_err(|e| DiagnoseError::Filter(e.to_string()))?;
    let mut param_names = base.param_names.clone();
    for m in &mechs {
        param_names.extend(m.full_param_names());
    }
    let mut out_params = Vec::with_capacity(n);
    let mut out_unit = Vec::with_capacity(n);
    let mut out_hist = Vec::with_capacity(n);
    let mut out_init = Vec::with_capacity(n);
    for &j in &picks {
        let p = &pairs2[j];
        let mut theta = base.params[p.particle].clone();
        theta.extend_from_slice(&p.phi);
        let mut unit = base.unit[p.particle].clone();
        unit.extend(
            p.phi
                .iter()
                .zip(&params)
                .map(|(v, q)| (v - q.lower) / (q.upper - q.lower)),
        );
        let hist = base.histories[p.particle].as_ref().ok_or_else(|| {
            DiagnoseError::InvalidInput("stored particle without a history".into())
        })?;
        out_hist.push(Some(apply_all(&mechs, &p.phi, layout, hist)?));
        out_params.push(theta);
        out_unit.push(unit);
        // A posterior sample's importance weight for the prior target is 1 / L.
        out_init.push(-p.ln_l);
    }
    let uniform = -(n as f64).ln();
    Ok(Ensemble {
        param_names,
        params: out_params,
        unit: out_unit,
        histories: out_hist,
        initial_log_weights: out_init,
        log_weights: vec![uniform; n],
        log_evidence,
        // Not tracked over the N x K pairs (memory); zero means "not available".
        step_log_evidence: vec![0.0; n_rows],
        masked: base.masked.clone(),
        iterations,
        n_model_runs: 0,
        converged: (iterations_agree(ev1, log_evidence)) && ess(&w2) >= 0.01 * total,
    })
}

fn iterations_agree(a: f64, b: f64) -> bool {
    (a - b).abs() < 2.0
}
