//! Resampling and proposals for a new ensemble (GrainLearning-style iterations, issue 6).
//!
//! - [`systematic`]: systematic resampling (one uniform offset, n evenly spaced pointers into
//!   the cumulative weights): indices of an equally weighted ensemble.
//! - [`KdeProposal`]: a weighted Gaussian kernel density fitted to the posterior ensemble,
//!   used as the proposal q of the next iteration's ensemble. It lives in the prior's unit cube
//!   (where the prior density is 1, see [`crate::filter::prior`]) mapped to R^d by the logit
//!   z = ln(u / (1 - u)), so draws never leave the prior's support and no truncation constant
//!   is needed. Kernels: N(z; z_i, H) with weights w_i and H = (c ESS^(-1/(d+4)))^2 Sigma_w +
//!   min_std^2 I (Scott's rule on the effective sample size, Sigma_w the weighted covariance of
//!   the z_i, c a user factor, min_std a floor that keeps a collapsed ensemble usable).
//!   A logit-Gaussian kernel vanishes faster than any power at the cube's faces, so the
//!   importance weights prior / q would have infinite variance wherever the posterior keeps
//!   mass near a bound; the proposal is therefore the defensive mixture
//!   q = alpha * prior + (1 - alpha) * KDE (Hesterberg 1995), alpha = `defensive_fraction`
//!   (default 0.1), which bounds every weight by 1 / alpha.
//! - [`importance_log_weights`]: ln(prior / q) of the new points: the initial log weights that
//!   make the next filter run estimate the same posterior and evidence as if the points had
//!   come from the prior (GrainLearning's `posteriors[0] = likelihoods[0] / proposal`).
//!
//! Unit coordinates are clamped to [1e-12, 1 - 1e-12] before the logit (a Halton ensemble
//! holds the origin): a point exactly on the prior's boundary is treated as that close to it.

use serde::{Deserialize, Serialize};

use super::linalg::{
    cholesky, forward_solve, ln_det_from_cholesky, log_sum_exp, normalised_weights,
    weighted_mean_and_covariance,
};
use super::prior::{logit, sigmoid};
use super::FilterError;
use crate::rng::Rng;

const U_EPS: f64 = 1e-12;

/// Systematic resampling of `n_out` indices from log weights (normalised or not).
pub fn systematic(
    log_weights: &[f64],
    n_out: usize,
    rng: &mut Rng,
) -> Result<Vec<usize>, FilterError> {
    let w = normalised_weights(log_weights)
        .ok_or_else(|| FilterError::InvalidInput("resampling: every weight is zero".into()))?;
    let offset = rng.uniform();
    let mut out = Vec::with_capacity(n_out);
    let mut cum = 0.0;
    let mut i = 0;
    let last = w.iter().rposition(|&x| x > 0.0).unwrap_or(0);
    for k in 0..n_out {
        let pointer = (k as f64 + offset) / n_out as f64;
        while i < last && cum + w[i] <= pointer {
            cum += w[i];
            i += 1;
        }
        out.push(i);
    }
    Ok(out)
}

/// Options of the proposal fit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProposalOptions {
    /// Multiplies Scott's bandwidth (1 = Scott's rule).
    pub bandwidth_factor: f64,
    /// Floor on the kernel standard deviation in logit units.
    pub min_std: f64,
    /// Share alpha of the prior in the defensive mixture, in [0, 1].
    pub defensive_fraction: f64,
}

impl Default for ProposalOptions {
    fn default() -> Self {
        ProposalOptions {
            bandwidth_factor: 1.0,
            min_std: 0.05,
            defensive_fraction: 0.1,
        }
    }
}

/// A weighted Gaussian KDE proposal in logit-unit coordinates (see the module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KdeProposal {
    dim: usize,
    centers: Vec<Vec<f64>>,
    /// Normalised log weights of the kernels.
    log_weights: Vec<f64>,
    /// Cholesky factor of H, row-major.
    chol: Vec<f64>,
    ln_det: f64,
    defensive_fraction: f64,
    /// Degrees of freedom of Student-t kernels (same scale matrix); absent: Gaussian.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    student_dof: Option<u32>,
}

fn check_unit(points: &[Vec<f64>], dim: usize, what: &str) -> Result<(), FilterError> {
    for (i, p) in points.iter().enumerate() {
        if p.len() != dim {
            return Err(FilterError::DimensionMismatch {
                what: format!("{what} {i}"),
                expected: dim,
                got: p.len(),
            });
        }
        if p.iter().any(|u| !(0.0..=1.0).contains(u)) {
            return Err(FilterError::InvalidInput(format!(
                "{what} {i} is not in the unit cube: {p:?}"
            )));
        }
    }
    Ok(())
}

impl KdeProposal {
    /// Fit to an ensemble in unit coordinates ([`crate::filter::Prior::to_unit`]) with its
    /// log weights. Zero-weight particles are left out.
    pub fn fit(
        unit_samples: &[Vec<f64>],
        log_weights: &[f64],
        opts: &ProposalOptions,
    ) -> Result<Self, FilterError> {
        let dim = unit_samples.first().map_or(0, |s| s.len());
        if dim == 0 || unit_samples.len() != log_weights.len() {
            return Err(FilterError::InvalidInput(format!(
                "proposal fit needs one log weight per sample and samples of dimension >= 1 \
                 ({} samples, {} weights)",
                unit_samples.len(),
                log_weights.len()
            )));
        }
        check_unit(unit_samples, dim, "sample")?;
        if !(opts.bandwidth_factor > 0.0
            && opts.min_std >= 0.0
            && (0.0..=1.0).contains(&opts.defensive_fraction))
        {
            return Err(FilterError::InvalidInput(format!(
                "proposal options: bandwidth_factor must be > 0, min_std >= 0 and \
                 defensive_fraction in [0, 1], got {:?}",
                opts
            )));
        }
        let w = normalised_weights(log_weights).ok_or_else(|| {
            FilterError::InvalidInput("proposal fit: every weight is zero".into())
        })?;
        let live: Vec<usize> = (0..w.len()).filter(|&i| w[i] > 0.0).collect();
        let centers: Vec<Vec<f64>> = live
            .iter()
            .map(|&i| unit_samples[i].iter().map(|&u| logit(u)).collect())
            .collect();
        let cw: Vec<f64> = live.iter().map(|&i| w[i]).collect();
        let ess = 1.0 / cw.iter().map(|x| x * x).sum::<f64>();
        let (_, cov) = weighted_mean_and_covariance(&centers, &cw);
        let bw = opts.bandwidth_factor * ess.powf(-1.0 / (dim as f64 + 4.0));
        let mut h: Vec<f64> = cov.iter().map(|c| bw * bw * c).collect();
        for a in 0..dim {
            h[a * dim + a] += opts.min_std * opts.min_std;
        }
        let chol = cholesky(&h, dim).map_err(|e| {
            FilterError::InvalidInput(format!(
                "proposal bandwidth matrix is {e}; the ensemble is degenerate (raise min_std)"
            ))
        })?;
        let ln_det = ln_det_from_cholesky(&chol, dim);
        Ok(KdeProposal {
            dim,
            centers,
            log_weights: cw.iter().map(|w| w.ln()).collect(),
            chol,
            ln_det,
            defensive_fraction: opts.defensive_fraction,
            student_dof: None,
        })
    }

    /// One Gaussian kernel N(`mean`, `cov`) in logit units (`cov` d x d, row-major) with
    /// the defensive share `defensive_fraction` of the prior.
    pub fn gaussian(
        mean: &[f64],
        cov: &[f64],
        defensive_fraction: f64,
    ) -> Result<Self, FilterError> {
        let dim = mean.len();
        if dim == 0 || cov.len() != dim * dim || !(0.0..=1.0).contains(&defensive_fraction) {
            return Err(FilterError::InvalidInput(format!(
                "Gaussian proposal: a mean of dimension >= 1, a {dim} x {dim} covariance and a defensive fraction in [0, 1] expected"
            )));
        }
        let chol = cholesky(cov, dim).map_err(|e| {
            FilterError::InvalidInput(format!("Gaussian proposal: the covariance is {e}"))
        })?;
        Ok(KdeProposal {
            dim,
            centers: vec![mean.to_vec()],
            log_weights: vec![0.0],
            ln_det: ln_det_from_cholesky(&chol, dim),
            chol,
            defensive_fraction,
            student_dof: None,
        })
    }

    /// The same kernels with Student-t tails of `dof` degrees of freedom (>= 1) and the same
    /// scale matrix: a point k scale lengths out is then only polynomially less likely, so a
    /// draw far from where the kernels sit cannot take an importance weight thousands of
    /// times the others' (Owen & Zhou 2000; the t mixtures of Cappé et al. 2008).
    pub fn with_student_tails(mut self, dof: u32) -> Result<Self, FilterError> {
        if dof == 0 {
            return Err(FilterError::InvalidInput(
                "Student-t kernels need >= 1 degree of freedom".into(),
            ));
        }
        self.student_dof = Some(dof);
        Ok(self)
    }

    /// ln of a kernel's normalising constant, without the -ln det / 2: the Gaussian's
    /// -(d/2) ln 2 pi, or the t's ln Gamma((nu + d)/2) - ln Gamma(nu/2) - (d/2) ln(nu pi).
    fn ln_kernel_constant(&self) -> f64 {
        let d = self.dim as f64;
        match self.student_dof {
            None => -(0.5 * d * (2.0 * std::f64::consts::PI).ln()),
            Some(nu) => {
                ln_gamma_half(nu + self.dim as u32)
                    - ln_gamma_half(nu)
                    - 0.5 * d * (nu as f64 * std::f64::consts::PI).ln()
            }
        }
    }

    /// Dimension of the parameter space.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Draw `n` points in the unit cube: a mixture component by systematic resampling of the
    /// mixture weights (component 0 the prior), then a uniform point or a Gaussian step in
    /// logit space.
    pub fn draw(&self, n: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
        let d = self.dim;
        let alpha = self.defensive_fraction;
        let mut mix = Vec::with_capacity(self.log_weights.len() + 1);
        mix.push(alpha.ln());
        mix.extend(self.log_weights.iter().map(|l| (1.0 - alpha).ln() + l));
        // The mixture weights sum to 1 with a positive entry, so systematic cannot fail here.
        let comps = systematic(&mix, n, rng).unwrap_or_default();
        comps
            .into_iter()
            .map(|comp| {
                if comp == 0 {
                    return (0..d).map(|_| rng.uniform()).collect();
                }
                let c = comp - 1;
                let mut eps: Vec<f64> = (0..d).map(|_| rng.normal()).collect();
                if let Some(nu) = self.student_dof {
                    // A t step: a Gaussian one over sqrt(chi^2_nu / nu).
                    let chi2: f64 = (0..nu).map(|_| rng.normal().powi(2)).sum();
                    let scale = (nu as f64 / chi2.max(f64::MIN_POSITIVE)).sqrt();
                    eps.iter_mut().for_each(|e| *e *= scale);
                }
                (0..d)
                    .map(|a| {
                        let z = self.centers[c][a]
                            + (0..=a).map(|b| self.chol[a * d + b] * eps[b]).sum::<f64>();
                        sigmoid(z).clamp(0.0, 1.0)
                    })
                    .collect()
            })
            .collect()
    }

    /// ln q(u): the proposal density in unit coordinates (Jacobian of the logit included).
    pub fn ln_density(&self, u: &[f64]) -> Result<f64, FilterError> {
        if u.len() != self.dim {
            return Err(FilterError::DimensionMismatch {
                what: "point of the proposal density".into(),
                expected: self.dim,
                got: u.len(),
            });
        }
        let d = self.dim;
        let z: Vec<f64> = u.iter().map(|&x| logit(x)).collect();
        let terms: Vec<f64> = self
            .centers
            .iter()
            .zip(&self.log_weights)
            .map(|(c, lw)| {
                let r: Vec<f64> = z.iter().zip(c).map(|(a, b)| a - b).collect();
                let s = forward_solve(&self.chol, d, &r);
                let r2 = s.iter().map(|x| x * x).sum::<f64>();
                match self.student_dof {
                    None => lw - 0.5 * r2,
                    Some(nu) => lw - 0.5 * (nu as f64 + d as f64) * (r2 / nu as f64).ln_1p(),
                }
            })
            .collect();
        let ln_kde_z = log_sum_exp(&terms) + self.ln_kernel_constant() - 0.5 * self.ln_det;
        // dz/du = 1 / (u (1 - u))
        let ln_jac: f64 = u
            .iter()
            .map(|&x| {
                let x = x.clamp(U_EPS, 1.0 - U_EPS);
                -(x * (1.0 - x)).ln()
            })
            .sum();
        let alpha = self.defensive_fraction;
        // mixture: alpha * 1 + (1 - alpha) * kde_u
        Ok(log_sum_exp(&[
            alpha.ln(),
            (1.0 - alpha).ln() + ln_kde_z + ln_jac,
        ]))
    }
}

/// ln Gamma(k / 2) for an integer k >= 1, by the recursion from Gamma(1/2) = sqrt(pi) and
/// Gamma(1) = 1 (the t kernels' degrees of freedom and dimensions are integers).
fn ln_gamma_half(k: u32) -> f64 {
    let (mut x, mut acc) = if k % 2 == 0 {
        (1.0, 0.0)
    } else {
        (0.5, 0.5 * std::f64::consts::PI.ln())
    };
    while 2.0 * x < k as f64 {
        acc += x.ln();
        x += 1.0;
    }
    acc
}

/// ln(prior / q) at each point (the prior density is 1 in unit coordinates): the initial
/// log weights of an ensemble drawn from `proposal` (unnormalised; see
/// [`crate::filter::FilterState::from_log_weights`]).
pub fn importance_log_weights(
    proposal: &KdeProposal,
    unit_points: &[Vec<f64>],
) -> Result<Vec<f64>, FilterError> {
    check_unit(unit_points, proposal.dim(), "point")?;
    unit_points
        .iter()
        .map(|u| proposal.ln_density(u).map(|l| -l))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn student_t_kernels_have_the_t_density_and_its_tails() {
        // Gamma(1/2) = sqrt(pi), Gamma(3) = 2, Gamma(5/2) = 3 sqrt(pi) / 4.
        assert!((ln_gamma_half(1) - 0.5 * std::f64::consts::PI.ln()).abs() < 1e-14);
        assert!((ln_gamma_half(6) - 2f64.ln()).abs() < 1e-14);
        let g52 = 0.75 * std::f64::consts::PI.sqrt();
        assert!((ln_gamma_half(5) - g52.ln()).abs() < 1e-14);
        // One dimension, centre 0 (u = 1/2), scale 1, 3 degrees of freedom, no prior share:
        // q(u) = t_3(z) / (u (1 - u)) with t_3(z) = 2 / (pi sqrt 3 (1 + z^2 / 3)^2).
        let t = KdeProposal::gaussian(&[0.0], &[1.0], 0.0)
            .unwrap()
            .with_student_tails(3)
            .unwrap();
        for z in [-4.0f64, -1.0, 0.0, 0.5, 2.5] {
            let u = sigmoid(z);
            let t3 = 2.0 / (std::f64::consts::PI * 3f64.sqrt() * (1.0 + z * z / 3.0).powi(2));
            let want = t3.ln() - (u * (1.0 - u)).ln();
            assert!((t.ln_density(&[u]).unwrap() - want).abs() < 1e-12, "z {z}");
        }
        // Its draws: P(|T_3| > 3) = 0.0577, against 0.0027 for a Gaussian.
        let n = 40_000;
        let far = t
            .draw(n, &mut Rng::seed_from(9))
            .iter()
            .filter(|u| {
                let z = (u[0] / (1.0 - u[0])).ln();
                z.abs() > 3.0
            })
            .count() as f64
            / n as f64;
        assert!((far - 0.0577).abs() < 0.004, "{far}");
        assert!(KdeProposal::gaussian(&[0.0], &[1.0], 0.0)
            .unwrap()
            .with_student_tails(0)
            .is_err());
    }

    #[test]
    fn systematic_copies_in_proportion_to_weight() {
        // weights 0.5, 0.25, 0.125, 0.125 into 8 slots: exactly 4, 2, 1, 1 copies
        let lw: Vec<f64> = [0.5f64, 0.25, 0.125, 0.125]
            .iter()
            .map(|w| w.ln())
            .collect();
        for seed in 0..20 {
            let idx = systematic(&lw, 8, &mut Rng::seed_from(seed)).unwrap();
            let mut counts = [0; 4];
            idx.iter().for_each(|&i| counts[i] += 1);
            assert_eq!(counts, [4, 2, 1, 1], "seed {seed}: {idx:?}");
        }
        // zero weights are never picked; each count within 1 of n w_i
        let lw = vec![
            0.3f64.ln(),
            f64::NEG_INFINITY,
            0.7f64.ln(),
            f64::NEG_INFINITY,
        ];
        let idx = systematic(&lw, 10, &mut Rng::seed_from(1)).unwrap();
        assert!(idx.iter().all(|&i| i == 0 || i == 2));
        let c0 = idx.iter().filter(|&&i| i == 0).count();
        assert!(c0 == 3, "{idx:?}");
        assert!(systematic(&[f64::NEG_INFINITY], 3, &mut Rng::seed_from(1)).is_err());
    }

    fn proposal_1d() -> KdeProposal {
        let samples: Vec<Vec<f64>> = (0..64).map(|i| vec![(i as f64 + 0.5) / 64.0]).collect();
        let lw: Vec<f64> = samples
            .iter()
            .map(|s| -0.5 * ((s[0] - 0.3) / 0.1).powi(2))
            .collect();
        KdeProposal::fit(&samples, &lw, &ProposalOptions::default()).unwrap()
    }

    #[test]
    fn proposal_density_integrates_to_one() {
        let q = proposal_1d();
        // midpoint rule in logit space (u = sigmoid(z), du = u (1 - u) dz) covers the tails
        let (a, b, n) = (-30.0, 30.0, 60_000);
        let h = (b - a) / n as f64;
        let integral: f64 = (0..n)
            .map(|i| {
                let z: f64 = a + (i as f64 + 0.5) * h;
                let u = sigmoid(z);
                q.ln_density(&[u]).unwrap().exp() * u * (1.0 - u) * h
            })
            .sum();
        assert!((integral - 1.0).abs() < 1e-6, "{integral}");
    }

    #[test]
    fn importance_weights_recover_prior_and_posterior_expectations() {
        // Draw from q, weight by prior / q: expectations under the uniform prior (mean 1/2,
        // E u^2 = 1/3, E u0 u1 = 1/4) and, with a known likelihood on top, under the posterior.
        let samples: Vec<Vec<f64>> = (0..200)
            .map(|i| vec![(i as f64 * 0.618_034) % 1.0, (i as f64 + 0.5) / 200.0])
            .collect();
        let post =
            |u: &[f64]| -0.5 * (((u[0] - 0.3) / 0.15).powi(2) + ((u[1] - 0.6) / 0.2).powi(2));
        let lw: Vec<f64> = samples.iter().map(|s| post(s)).collect();
        let q = KdeProposal::fit(
            &samples,
            &lw,
            &ProposalOptions {
                bandwidth_factor: 1.5,
                ..Default::default()
            },
        )
        .unwrap();
        let mut rng = Rng::seed_from(9);
        let m = 40_000;
        let draws = q.draw(m, &mut rng);
        assert!(draws.iter().flatten().all(|u| (0.0..=1.0).contains(u)));
        let iw = importance_log_weights(&q, &draws).unwrap();
        // unnormalised: (1/M) sum prior / q estimates the prior's total mass, 1
        let mass = iw.iter().map(|l| l.exp()).sum::<f64>() / m as f64;
        let w = normalised_weights(&iw).unwrap();
        let ess = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
        let se = (1.0 / ess).sqrt();
        assert!((mass - 1.0).abs() < 4.0 * se, "mass {mass}, se {se}");
        let e = |f: &dyn Fn(&[f64]) -> f64, w: &[f64]| -> f64 {
            draws.iter().zip(w).map(|(u, w)| w * f(u)).sum()
        };
        assert!((e(&|u| u[0], &w) - 0.5).abs() < 4.0 * se * 0.29);
        assert!((e(&|u| u[1] * u[1], &w) - 1.0 / 3.0).abs() < 4.0 * se * 0.3);
        assert!((e(&|u| u[0] * u[1], &w) - 0.25).abs() < 4.0 * se * 0.25);
        // posterior: weights (prior / q) * likelihood; exact mean of the truncated Gaussians
        let pw: Vec<f64> = iw.iter().zip(&draws).map(|(l, u)| l + post(u)).collect();
        let pw = normalised_weights(&pw).unwrap();
        let pess = 1.0 / pw.iter().map(|x| x * x).sum::<f64>();
        let (m0, m1) = (truncated_mean(0.3, 0.15), truncated_mean(0.6, 0.2));
        let se0 = 0.15 / pess.sqrt();
        assert!(
            (e(&|u| u[0], &pw) - m0).abs() < 4.0 * se0,
            "{} vs {m0}",
            e(&|u| u[0], &pw)
        );
        assert!((e(&|u| u[1], &pw) - m1).abs() < 4.0 * 0.2 / pess.sqrt());
        assert!(
            pess > 0.5 * m as f64,
            "the proposal fits the posterior: ESS {pess}"
        );
        // every weight is bounded by 1 / alpha (defensive mixture)
        assert!(iw.iter().all(|l| *l <= (1.0f64 / 0.1).ln() + 1e-12));
    }

    /// Mean of N(mu, s^2) truncated to [0, 1], by quadrature.
    fn truncated_mean(mu: f64, s: f64) -> f64 {
        let n = 100_000;
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..n {
            let x = (i as f64 + 0.5) / n as f64;
            let p = (-0.5 * ((x - mu) / s).powi(2)).exp();
            num += x * p;
            den += p;
        }
        num / den
    }

    #[test]
    fn proposal_draws_are_deterministic_and_inputs_checked() {
        let q = proposal_1d();
        assert_eq!(
            q.draw(10, &mut Rng::seed_from(2)),
            q.draw(10, &mut Rng::seed_from(2))
        );
        assert!(KdeProposal::fit(&[vec![1.5]], &[0.0], &ProposalOptions::default()).is_err());
        assert!(KdeProposal::fit(&[vec![0.5]], &[0.0, 0.0], &ProposalOptions::default()).is_err());
        assert!(q.ln_density(&[0.5, 0.5]).is_err());
        // a collapsed ensemble still gives a usable proposal thanks to min_std
        let one = KdeProposal::fit(
            &[vec![0.2], vec![0.7]],
            &[0.0, f64::NEG_INFINITY],
            &ProposalOptions::default(),
        )
        .unwrap();
        assert!(one.ln_density(&[0.2]).unwrap().is_finite());
        let none = ProposalOptions {
            min_std: 0.0,
            ..Default::default()
        };
        assert!(KdeProposal::fit(&[vec![0.2]], &[0.0], &none).is_err());
    }
}
