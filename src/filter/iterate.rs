//! Iterated importance sampling over calibration passes (adaptive multiple importance
//! sampling, AMIS: Cornuet, Marin, Mira & Robert 2012, Scand. J. Stat. 39:798).
//!
//! A calibration is a sequence of passes. Pass 1 draws its particles from the prior; pass k
//! draws them from a proposal q_k fitted to what the passes before it learned. Every
//! particle's likelihood is computed at the stated noise model, and the posterior pools
//! every particle of every pass with the deterministic-mixture ("balance heuristic", Veach &
//! Guibas 1995; Owen & Zhou 2000) weights
//!
//!   w_j ∝ L_j p(u_j) / sum_k (N_k / N) q_k(u_j),
//!
//! where u_j is the particle in the prior's unit cube (prior density 1 there), N_k the
//! particles of pass k and N their total. No run is wasted, and the weights are proper
//! importance weights of the posterior at the stated noise, whatever the proposals were.
//! The evidence estimate is Z = (1/N) sum_j L_j / sum_k (N_k/N) q_k(u_j).
//!
//! A proposal is fitted to the pooled particles weighted by L^beta, with the largest beta in
//! (0, 1] whose effective sample size reaches a target (likelihood tempering, as in the
//! annealing of sequential Monte Carlo samplers: Del Moral, Doucet & Jasra 2006). These
//! weights leave out the mixture correction on purpose: the pooled particles already sit
//! where earlier proposals looked, so the fit concentrates on the best of them, as the
//! cross-entropy method's elite set does (Rubinstein 1999) and as GrainLearning's
//! resampling does; their ESS also falls monotonically with beta, so the target is always
//! met. (With the correction, the few draws from the defensive prior share carry the
//! largest weights and hold the proposal wide.) Tempering only shapes where the next pass
//! looks; the final weights are always the corrected ones at beta = 1.
//!
//! Once the pooled posterior has a few effective particles, a pass also draws a share of its
//! particles from a *posterior component*, the linearised posterior widened
//! (`super::mixture`), so the passes sample the posterior and not only the optimum.
//!
//! Pruning ([`PruneRule`]) stops, at the loading steps it checks, a particle whose
//! cumulative log-likelihood is below the best reference by more than r nats per unmasked
//! step so far; its weight is then zero. Early checks save the most DEM work; particles that
//! pass them run to the end and inform the proposals with their whole curve. The bound: a
//! pruned particle could only have carried posterior weight if, over the steps it did not
//! run, it gained more than r n_t nats on the reference (measured in `docs/calibration.md`).

use serde::{Deserialize, Serialize};

use super::linalg::{
    ess_of_log_weights, log_sum_exp, normalised_weights, weighted_mean_and_covariance,
};
use super::mixture::{
    covering_covariance, moments, posterior_kde, split_particles, Centre, Component, Covariance,
    Mixture, PosteriorShare, Role,
};
use super::prior::{logit, sigmoid};
use super::resample::{KdeProposal, ProposalOptions};
use super::FilterError;

/// Where a pass drew its particles from, as a density in the prior's unit cube.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Proposal {
    /// The prior itself (density 1 in the unit cube): the first pass.
    Prior,
    /// A weighted kernel density with a defensive share of the prior.
    Kde(KdeProposal),
    /// Search and posterior components with fixed particle numbers (`super::mixture`).
    Mixture(Mixture),
}

impl Proposal {
    /// ln q(u) in unit coordinates.
    pub fn ln_density(&self, u: &[f64]) -> Result<f64, FilterError> {
        match self {
            Proposal::Prior => Ok(0.0),
            Proposal::Kde(k) => k.ln_density(u),
            Proposal::Mixture(m) => m.ln_density(u),
        }
    }

    /// `n` points of the `dim`-dimensional unit cube.
    pub fn draw(&self, n: usize, dim: usize, rng: &mut crate::rng::Rng) -> Vec<Vec<f64>> {
        match self {
            Proposal::Kde(k) => k.draw(n, rng),
            Proposal::Mixture(m) => m.draw(n, rng),
            Proposal::Prior => (0..n)
                .map(|_| (0..dim).map(|_| rng.uniform()).collect())
                .collect(),
        }
    }

    /// A short name for logs and files.
    pub fn kind(&self) -> &'static str {
        match self {
            Proposal::Prior => "prior",
            Proposal::Kde(_) => "kde",
            Proposal::Mixture(_) => "mixture",
        }
    }
}

/// One pass of a calibration: its proposal and how many particles it drew.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pass {
    pub proposal: Proposal,
    pub particles: usize,
}

/// One particle of the pooled ensemble.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PooledSample {
    /// Index of its pass in the list of passes (0-based).
    pub pass: usize,
    /// Its point in the prior's unit cube.
    pub unit: Vec<f64>,
    /// ln L at the stated noise over every unmasked step; `-inf` when it failed or was pruned.
    #[serde(with = "super::serde_log::scalar")]
    pub ln_likelihood: f64,
}

/// The posterior at the stated noise over every particle of every pass.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PooledPosterior {
    /// Normalised log weights, one per sample (`-inf`: failed or pruned).
    #[serde(with = "super::serde_log")]
    pub log_weights: Vec<f64>,
    /// ln sum_k (N_k/N) q_k(u_j): the mixture density each sample is weighted against.
    pub ln_mixture: Vec<f64>,
    /// Effective sample size 1 / sum w^2.
    pub ess: f64,
    /// ln Z, the importance-sampling estimate of the evidence.
    pub log_evidence: f64,
}

fn check_pooled(passes: &[Pass], samples: &[PooledSample]) -> Result<(), FilterError> {
    if passes.is_empty() || samples.is_empty() {
        return Err(FilterError::InvalidInput(
            "pooled posterior: no pass or no sample".into(),
        ));
    }
    if let Some(s) = samples.iter().find(|s| s.pass >= passes.len()) {
        return Err(FilterError::InvalidInput(format!(
            "pooled sample of pass {}, only {} passes",
            s.pass + 1,
            passes.len()
        )));
    }
    for (k, p) in passes.iter().enumerate() {
        let n = samples.iter().filter(|s| s.pass == k).count();
        if n != p.particles {
            return Err(FilterError::InvalidInput(format!(
                "pass {} drew {} particles, {n} are pooled",
                k + 1,
                p.particles
            )));
        }
    }
    if let Some(s) = samples
        .iter()
        .find(|s| s.ln_likelihood.is_nan() || s.ln_likelihood == f64::INFINITY)
    {
        return Err(FilterError::InvalidInput(format!(
            "pooled sample of pass {}: ln likelihood {}",
            s.pass + 1,
            s.ln_likelihood
        )));
    }
    Ok(())
}

/// Effective sample size 1 / sum w^2 of normalised log weights.
pub fn ess(log_weights: &[f64]) -> f64 {
    ess_of_log_weights(log_weights)
}

/// ln sum_k (N_k / N) q_k(u): the density of the pooled draws at `u`.
pub fn mixture_ln_density(passes: &[Pass], u: &[f64]) -> Result<f64, FilterError> {
    let total: usize = passes.iter().map(|p| p.particles).sum();
    let terms = passes
        .iter()
        .filter(|p| p.particles > 0)
        .map(|p| {
            p.proposal
                .ln_density(u)
                .map(|l| l + (p.particles as f64 / total as f64).ln())
        })
        .collect::<Result<Vec<f64>, _>>()?;
    Ok(log_sum_exp(&terms))
}

/// The deterministic-mixture posterior of `samples` drawn by `passes`.
pub fn pooled_posterior(
    passes: &[Pass],
    samples: &[PooledSample],
) -> Result<PooledPosterior, FilterError> {
    check_pooled(passes, samples)?;
    let ln_mixture = samples
        .iter()
        .map(|s| mixture_ln_density(passes, &s.unit))
        .collect::<Result<Vec<f64>, _>>()?;
    let raw: Vec<f64> = samples
        .iter()
        .zip(&ln_mixture)
        .map(|(s, m)| s.ln_likelihood - m)
        .collect();
    let lse = log_sum_exp(&raw);
    if !lse.is_finite() {
        return Err(FilterError::InvalidInput(
            "pooled posterior: every sample failed or was pruned".into(),
        ));
    }
    let log_weights: Vec<f64> = raw.iter().map(|r| r - lse).collect();
    Ok(PooledPosterior {
        ess: ess_of_log_weights(&log_weights),
        log_evidence: lse - (samples.len() as f64).ln(),
        log_weights,
        ln_mixture,
    })
}

/// Normalised log weights beta ln L_j - ln_mixture_j at the largest beta in (0, 1] whose
/// ESS reaches `target_ess` (bisection on ln beta down to 1e-8), and that beta. With
/// `ln_mixture` all zero the ESS falls monotonically with beta, so the bisection is exact.
pub fn tempered(
    ln_likelihood: &[f64],
    ln_mixture: &[f64],
    target_ess: f64,
) -> Result<(f64, Vec<f64>), FilterError> {
    if ln_likelihood.len() != ln_mixture.len() || ln_likelihood.is_empty() {
        return Err(FilterError::DimensionMismatch {
            what: "mixture densities (one per sample)".into(),
            expected: ln_likelihood.len(),
            got: ln_mixture.len(),
        });
    }
    let at = |beta: f64| -> Option<Vec<f64>> {
        let raw: Vec<f64> = ln_likelihood
            .iter()
            .zip(ln_mixture)
            .map(|(l, m)| {
                if *l == f64::NEG_INFINITY {
                    f64::NEG_INFINITY
                } else {
                    beta * l - m
                }
            })
            .collect();
        let lse = log_sum_exp(&raw);
        lse.is_finite()
            .then(|| raw.iter().map(|r| r - lse).collect())
    };
    let full = at(1.0).ok_or_else(|| {
        FilterError::InvalidInput("tempering: every sample failed or was pruned".into())
    })?;
    if ess_of_log_weights(&full) >= target_ess {
        return Ok((1.0, full));
    }
    let (mut lo, mut hi) = ((1e-8f64).ln(), 0.0f64);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        let ok = at(mid.exp()).is_some_and(|w| ess_of_log_weights(&w) >= target_ess);
        if ok {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let beta = lo.exp();
    Ok((beta, at(beta).unwrap_or(full)))
}

/// How the next pass's proposal is fitted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProposalRule {
    /// The ESS the tempered posterior the proposal is fitted to must reach, as a fraction
    /// of the next pass's particles.
    pub ess_fraction: f64,
    /// Kernel bandwidth, floor and defensive share of the prior.
    pub kde: ProposalOptions,
    /// The share of a pass drawn from the posterior component (None: search only).
    pub posterior: Option<PosteriorShare>,
}

/// What fitting a proposal found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProposalFit {
    pub proposal: Proposal,
    /// The tempering exponent of the weights the proposal was fitted to (1: untempered).
    pub beta: f64,
    /// The ESS of those weights.
    pub ess: f64,
    /// The ESS of the pooled posterior at the stated noise (beta = 1).
    pub posterior_ess: f64,
}

/// What the ensemble-smoother step moves the particles by: each pooled particle's predicted
/// curve (None when it did not finish), the recording and the noise sd of each entry.
#[derive(Clone, Copy, Debug)]
pub struct Curves<'a> {
    pub predictions: &'a [Option<Vec<f64>>],
    pub observed: &'a [f64],
    pub sd: &'a [f64],
}

/// The proposal of a pass of `particles` particles after `passes` drew `samples`, with the
/// particles the tempered weights keep first moved by one ensemble-smoother update towards
/// the recording (`super::kalman`): `predictions[j]` is sample j's prediction of
/// `observed` (None when it did not finish), `sd` the noise sd of each entry, `alpha` the
/// update's inflation (1: a full step). Falls back to the unmoved particles when fewer than
/// two can be moved or the update fails. Once the pooled ESS allows, a share of the pass comes from the
/// posterior component (`with_posterior`).
pub fn next_proposal_moved(
    passes: &[Pass],
    samples: &[PooledSample],
    particles: usize,
    rule: &ProposalRule,
    curves: Curves,
    alpha: f64,
    rng: &mut crate::rng::Rng,
) -> Result<ProposalFit, FilterError> {
    let fit = next_proposal(passes, samples, particles, rule)?;
    let post = pooled_posterior(passes, samples)?;
    let scores: Vec<f64> = samples.iter().map(|s| s.ln_likelihood).collect();
    let target = (rule.ess_fraction * particles as f64).max(1.0);
    let (_, lw) = tempered(&scores, &vec![0.0; scores.len()], target)?;
    let mut members = Vec::new();
    let mut member_lw = Vec::new();
    for (j, s) in samples.iter().enumerate() {
        if let (Some(p), true) = (&curves.predictions[j], lw[j] > f64::NEG_INFINITY) {
            members.push(super::kalman::Member {
                z: s.unit.iter().map(|&u| logit(u)).collect(),
                prediction: p.clone(),
                weight: lw[j].exp(),
            });
            member_lw.push(lw[j]);
        }
    }
    if members.len() < 2 {
        return Ok(fit);
    }
    let Ok(moved) = super::kalman::update(&members, curves.observed, curves.sd, alpha, rng) else {
        return Ok(fit);
    };
    let unit: Vec<Vec<f64>> = moved
        .iter()
        .map(|z| z.iter().map(|&v| sigmoid(v)).collect())
        .collect();
    let kde = KdeProposal::fit(&unit, &member_lw, &rule.kde)?;
    let lin = linearised_posterior(samples, &scores, curves).ok();
    Ok(ProposalFit {
        proposal: with_posterior(kde, lin.as_ref(), &post, samples, particles, rule)?,
        beta: fit.beta,
        ess: fit.ess,
        posterior_ess: post.ess,
    })
}

/// The Gauss-Newton posterior in logit units from the finished particles, weighted by
/// L^beta at an ESS of four per parameter (enough spread to regress the sensitivities on;
/// `super::kalman::linearised`), the logistic prior's precision 3 / pi^2 as its prior.
pub fn linearised_posterior(
    samples: &[PooledSample],
    scores: &[f64],
    curves: Curves,
) -> Result<super::kalman::Linearised, FilterError> {
    let dim = samples.first().map_or(0, |s| s.unit.len());
    let (_, lw) = tempered(scores, &vec![0.0; scores.len()], 4.0 * dim as f64)?;
    let members: Vec<super::kalman::Member> = samples
        .iter()
        .enumerate()
        .filter_map(|(j, s)| {
            let p = curves.predictions[j].as_ref()?;
            (lw[j] > f64::NEG_INFINITY).then(|| super::kalman::Member {
                z: s.unit.iter().map(|&u| logit(u)).collect(),
                prediction: p.clone(),
                weight: lw[j].exp(),
            })
        })
        .collect();
    let p0 = 3.0 / (std::f64::consts::PI * std::f64::consts::PI);
    super::kalman::linearised(&members, curves.observed, curves.sd, p0)
}

/// The search kernel density alone, or blended with the posterior component once the
/// pooled posterior has `rule.posterior.min_ess` effective particles: the Gauss-Newton
/// Gaussian `lin` with its covariance x spread^2 where there is one, else kernels at the
/// pooled particles.
fn with_posterior(
    search: KdeProposal,
    lin: Option<&super::kalman::Linearised>,
    post: &PooledPosterior,
    samples: &[PooledSample],
    particles: usize,
    rule: &ProposalRule,
) -> Result<Proposal, FilterError> {
    let Some(p) = rule
        .posterior
        .filter(|p| post.ess >= p.min_ess && p.share > 0.0)
    else {
        return Ok(Proposal::Kde(search));
    };
    let (n_search, n_post) = split_particles(particles, p.share);
    let unit: Vec<Vec<f64>> = samples.iter().map(|s| s.unit.clone()).collect();
    let z: Vec<Vec<f64>> = unit
        .iter()
        .map(|u| u.iter().map(|&x| logit(x)).collect())
        .collect();
    let dim = z.first().map_or(0, Vec::len);
    let pooled_cov = (p.covariance == Covariance::CoverPooled && post.ess >= 2.0 * dim as f64)
        .then(|| normalised_weights(&post.log_weights))
        .flatten()
        .map(|w| weighted_mean_and_covariance(&z, &w).1);
    let gaussian = lin.and_then(|l| {
        // The widening only fails for a linearisation that is not positive definite, which
        // `linearised` never returns; the linearised covariance is then kept.
        let base = match &pooled_cov {
            Some(b) => covering_covariance(&l.cov, b, dim).unwrap_or_else(|| l.cov.clone()),
            None => l.cov.clone(),
        };
        let cov: Vec<f64> = base.iter().map(|c| c * p.spread * p.spread).collect();
        let mean = match p.centre {
            Centre::GaussNewton => l.mean.clone(),
            Centre::PooledMean => moments(&z, &post.log_weights)?
                .into_iter()
                .map(|(m, _)| m)
                .collect(),
        };
        KdeProposal::gaussian(&mean, &cov, rule.kde.defensive_fraction).ok()
    });
    let wide = match gaussian {
        Some(g) => g,
        None => posterior_kde(&unit, &post.log_weights, p.spread, &rule.kde)?,
    };
    let wide = match p.dof {
        Some(dof) => wide.with_student_tails(dof)?,
        None => wide,
    };
    Ok(Proposal::Mixture(Mixture {
        components: vec![
            Component {
                role: Role::Search,
                particles: n_search,
                kde: search,
            },
            Component {
                role: Role::Posterior,
                particles: n_post,
                kde: wide,
            },
        ],
    }))
}

/// The proposal of a pass of `particles` particles after `passes` drew `samples`.
pub fn next_proposal(
    passes: &[Pass],
    samples: &[PooledSample],
    particles: usize,
    rule: &ProposalRule,
) -> Result<ProposalFit, FilterError> {
    if !(rule.ess_fraction > 0.0 && rule.ess_fraction <= 1.0) || particles == 0 {
        return Err(FilterError::InvalidInput(format!(
            "proposal: ESS fraction in (0, 1] and particles >= 1 expected, got {} and {particles}",
            rule.ess_fraction
        )));
    }
    let post = pooled_posterior(passes, samples)?;
    let scores: Vec<f64> = samples.iter().map(|s| s.ln_likelihood).collect();
    let target = (rule.ess_fraction * particles as f64).max(1.0);
    let (beta, lw) = tempered(&scores, &vec![0.0; scores.len()], target)?;
    let unit: Vec<Vec<f64>> = samples.iter().map(|s| s.unit.clone()).collect();
    let kde = KdeProposal::fit(&unit, &lw, &rule.kde)?;
    Ok(ProposalFit {
        proposal: with_posterior(kde, None, &post, samples, particles, rule)?,
        beta,
        ess: ess_of_log_weights(&lw),
        posterior_ess: post.ess,
    })
}

/// When a particle stops shearing because its fit has fallen hopelessly behind.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PruneRule {
    /// The loading steps after which the rule is checked.
    pub at_steps: Vec<usize>,
    /// r: prune when the cumulative ln L is below the reference by more than this many
    /// nats (at the stated noise) per unmasked step so far.
    pub gap_per_step: f64,
}

impl PruneRule {
    /// The particles to stop after step `step`, `unmasked` steps assimilated so far: alive
    /// ones (finite `cumulative`) more than r x `unmasked` below `reference` (the best
    /// cumulative ln L at this step, of this pass or of the passes before), but for the
    /// pass's best alive one (the last of a tie): a pass never prunes itself empty,
    /// its filter would have nothing left to weight.
    pub fn select(
        &self,
        step: usize,
        unmasked: usize,
        cumulative: &[f64],
        reference: f64,
    ) -> Vec<usize> {
        if !self.at_steps.contains(&step) || !reference.is_finite() || unmasked == 0 {
            return Vec::new();
        }
        let best = (0..cumulative.len())
            .filter(|&i| cumulative[i].is_finite())
            .max_by(|&a, &b| cumulative[a].total_cmp(&cumulative[b]));
        let gap = self.gap_per_step * unmasked as f64;
        (0..cumulative.len())
            .filter(|&i| Some(i) != best && cumulative[i].is_finite())
            .filter(|&i| cumulative[i] < reference - gap)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::sampler::{sample_unit, SamplerKind};
    use crate::rng::Rng;

    /// A Gaussian likelihood in the unit square, centred well inside it, so its integral
    /// over the square (the evidence under the uniform prior) is 1 to 1e-9.
    fn ln_l(u: &[f64]) -> f64 {
        let (m, s) = ([0.3, 0.6], [0.05, 0.02]);
        let mut out = 0.0;
        for k in 0..2 {
            let z = (u[k] - m[k]) / s[k];
            out += -0.5 * z * z - (s[k] * (2.0 * std::f64::consts::PI).sqrt()).ln();
        }
        out
    }

    fn sample(pass: usize, u: Vec<f64>) -> PooledSample {
        PooledSample {
            pass,
            ln_likelihood: ln_l(&u),
            unit: u,
        }
    }

    fn rule() -> ProposalRule {
        ProposalRule {
            ess_fraction: 0.5,
            kde: ProposalOptions {
                min_std: 1e-3,
                ..ProposalOptions::default()
            },
            posterior: None,
        }
    }

    /// Passes from the prior then from fitted proposals: the pooled weights recover the
    /// posterior's mean and sd, the evidence is 1, and beta rises to 1.
    #[test]
    fn iterations_converge_to_the_known_posterior_and_evidence() {
        let mut rng = Rng::seed_from(3);
        let mut passes = vec![Pass {
            proposal: Proposal::Prior,
            particles: 200,
        }];
        let mut samples: Vec<PooledSample> = sample_unit(SamplerKind::Halton, 200, 2, 1)
            .unwrap()
            .into_iter()
            .map(|u| sample(0, u))
            .collect();
        let mut betas = Vec::new();
        for k in 1..6 {
            let fit = next_proposal(&passes, &samples, 200, &rule()).unwrap();
            betas.push(fit.beta);
            let Proposal::Kde(q) = &fit.proposal else {
                panic!()
            };
            samples.extend(q.draw(200, &mut rng).into_iter().map(|u| sample(k, u)));
            passes.push(Pass {
                proposal: fit.proposal,
                particles: 200,
            });
        }
        assert!(betas[0] < 1.0 && *betas.last().unwrap() == 1.0, "{betas:?}");
        let post = pooled_posterior(&passes, &samples).unwrap();
        let w: Vec<f64> = post.log_weights.iter().map(|l| l.exp()).collect();
        let mean = |k: usize| {
            samples
                .iter()
                .zip(&w)
                .map(|(s, w)| w * s.unit[k])
                .sum::<f64>()
        };
        let sd = |k: usize| {
            let m = mean(k);
            samples
                .iter()
                .zip(&w)
                .map(|(s, w)| w * (s.unit[k] - m).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        assert!((mean(0) - 0.3).abs() < 0.005, "{}", mean(0));
        assert!((mean(1) - 0.6).abs() < 0.002, "{}", mean(1));
        assert!((sd(0) / 0.05 - 1.0).abs() < 0.1, "{}", sd(0));
        assert!((sd(1) / 0.02 - 1.0).abs() < 0.1, "{}", sd(1));
        assert!(post.log_evidence.abs() < 0.05, "ln Z {}", post.log_evidence);
        assert!(post.ess > 300.0, "ESS {}", post.ess);
    }

    /// The deterministic-mixture weights are proper: with two known proposals, sum w f(u)
    /// estimates the posterior mean of f without bias (averaged over many replicates).
    #[test]
    fn mixture_weights_are_unbiased_for_a_known_mixture() {
        let mut rng = Rng::seed_from(9);
        let centre = KdeProposal::fit(
            &[vec![0.35, 0.55], vec![0.25, 0.65]],
            &[0.0, 0.0],
            &ProposalOptions {
                bandwidth_factor: 1.0,
                min_std: 0.3,
                defensive_fraction: 0.2,
            },
        )
        .unwrap();
        let passes = vec![
            Pass {
                proposal: Proposal::Prior,
                particles: 50,
            },
            Pass {
                proposal: Proposal::Kde(centre.clone()),
                particles: 150,
            },
        ];
        let mut means = Vec::new();
        let mut evidences = Vec::new();
        for _ in 0..200 {
            let mut s: Vec<PooledSample> = (0..50)
                .map(|_| sample(0, vec![rng.uniform(), rng.uniform()]))
                .collect();
            s.extend(centre.draw(150, &mut rng).into_iter().map(|u| sample(1, u)));
            let post = pooled_posterior(&passes, &s).unwrap();
            let m: f64 = s
                .iter()
                .zip(&post.log_weights)
                .map(|(s, l)| l.exp() * s.unit[0])
                .sum();
            means.push(m);
            evidences.push(post.log_evidence.exp());
        }
        let avg = means.iter().sum::<f64>() / means.len() as f64;
        let z = evidences.iter().sum::<f64>() / evidences.len() as f64;
        assert!((avg - 0.3).abs() < 0.003, "mean {avg}");
        assert!((z - 1.0).abs() < 0.05, "Z {z}");
    }

    #[test]
    fn tempering_meets_the_target_and_stays_at_one_when_it_can() {
        let ln_l: Vec<f64> = (0..100).map(|i| -(i as f64)).collect();
        let mix = vec![0.0; 100];
        let (beta, lw) = tempered(&ln_l, &mix, 20.0).unwrap();
        assert!(beta < 1.0);
        assert!((ess_of_log_weights(&lw) - 20.0).abs() < 0.01);
        let flat = vec![-1.0; 100];
        let (beta, _) = tempered(&flat, &mix, 20.0).unwrap();
        assert_eq!(beta, 1.0);
        let dead = vec![f64::NEG_INFINITY; 3];
        assert!(tempered(&dead, &[0.0; 3], 1.0).is_err());
    }

    #[test]
    fn pruning_stops_only_particles_beyond_the_gap_at_its_steps() {
        let rule = PruneRule {
            at_steps: vec![5, 7, 9],
            gap_per_step: 20.0,
        };
        let c = [-10.0, -150.0, f64::NEG_INFINITY, -111.0, -109.0];
        assert!(rule.select(4, 5, &c, -10.0).is_empty());
        // 5 steps: a gap of 100
        assert_eq!(rule.select(5, 5, &c, -10.0), vec![1, 3]);
        // All beyond the gap of another pass's reference: the pass's best runs on.
        assert_eq!(rule.select(5, 5, &c, 95.0), vec![1, 3, 4]);
        // A tie for the best: the last runs on.
        let tie = [-200.0, -200.0];
        assert_eq!(rule.select(5, 5, &tie, 0.0), vec![0]);
        // 7 steps: 140
        assert_eq!(rule.select(7, 7, &c, 0.0), vec![1]);
        assert!(
            rule.select(6, 6, &c, -10.0).is_empty(),
            "not a checked step"
        );
        assert!(rule.select(9, 9, &c, f64::NEG_INFINITY).is_empty());
    }

    #[test]
    fn pooled_posterior_refuses_inconsistent_input() {
        let passes = vec![Pass {
            proposal: Proposal::Prior,
            particles: 2,
        }];
        let one = vec![sample(0, vec![0.3, 0.6])];
        assert!(pooled_posterior(&passes, &one).is_err());
        let mut two = vec![sample(0, vec![0.3, 0.6]), sample(1, vec![0.3, 0.6])];
        assert!(pooled_posterior(&passes, &two).is_err());
        two[1].pass = 0;
        two[1].ln_likelihood = f64::NAN;
        assert!(pooled_posterior(&passes, &two).is_err());
    }
}
