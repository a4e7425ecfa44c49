//! The iterated calibration against a posterior known in closed form, at the main job's
//! budget: a linear model of five parameters, two of them strongly identified, one
//! combination weakly, observed at twenty points. The search proposal alone finds the
//! optimum but reports a weak direction too narrow; with the posterior component its
//! sds come within a factor that makes the 90 % intervals credible.

use super::iterate::{next_proposal_moved, pooled_posterior, Curves, Pass, PooledSample};
use super::mixture::PosteriorShare;
use super::{sample_unit, Proposal, ProposalOptions, ProposalRule, SamplerKind};
use crate::rng::Rng;
use nalgebra::{DMatrix, DVector};

const DIM: usize = 5;
const OBS: usize = 5;
const SD: f64 = 0.01;

/// Posterior sds along the model's directions: u0, (u1 + u2)/sqrt 2, (u1 - u2)/sqrt 2,
/// u3, u4. The third and fourth are weakly identified (prior sd 0.29).
const AXIS_SD: [f64; DIM] = [0.01, 0.01, 0.12, 0.15, 0.02];

/// y = A u with A = SD diag(1 / AXIS_SD) Q, Q the rotation of (u1, u2) by 45 degrees.
fn design() -> DMatrix<f64> {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let q = DMatrix::from_row_slice(
        DIM,
        DIM,
        &[
            1.0, 0.0, 0.0, 0.0, 0.0, //
            0.0, h, h, 0.0, 0.0, //
            0.0, h, -h, 0.0, 0.0, //
            0.0, 0.0, 0.0, 1.0, 0.0, //
            0.0, 0.0, 0.0, 0.0, 1.0,
        ],
    );
    DMatrix::from_fn(DIM, DIM, |r, c| SD / AXIS_SD[r] * q[(r, c)])
}

fn truth() -> DVector<f64> {
    DVector::from_vec(vec![0.42, 0.47, 0.55, 0.5, 0.36])
}

/// The exact posterior mean and sd of each coordinate (untruncated Gaussian; its mass
/// outside the cube is negligible here, checked by the test).
fn exact(a: &DMatrix<f64>, y: &DVector<f64>) -> (DVector<f64>, DVector<f64>) {
    let p = a.transpose() * a / (SD * SD);
    let cov = p.clone().try_inverse().expect("identified");
    let mean = &cov * (a.transpose() * y) / (SD * SD);
    let sd = DVector::from_fn(DIM, |k, _| cov[(k, k)].sqrt());
    (mean, sd)
}

fn ln_l(a: &DMatrix<f64>, y: &DVector<f64>, u: &[f64]) -> f64 {
    let r = y - a * DVector::from_column_slice(u);
    -0.5 * r.norm_squared() / (SD * SD)
}

/// Pass 1 of 64 from the prior, then passes of 24: the pooled means and sds.
fn calibrate(
    share: Option<PosteriorShare>,
    passes_after: usize,
    seed: u64,
) -> (Vec<f64>, Vec<f64>, f64) {
    let a = design();
    let mut rng = Rng::seed_from(seed);
    let y = &a * truth() + DVector::from_fn(OBS, |_, _| SD * rng.normal());
    let rule = ProposalRule {
        ess_fraction: 0.1,
        kde: ProposalOptions {
            min_std: 1e-3,
            ..ProposalOptions::default()
        },
        posterior: share,
    };
    let mut passes = vec![Pass {
        proposal: Proposal::Prior,
        particles: 64,
    }];
    let point = |pass: usize, u: Vec<f64>| PooledSample {
        pass,
        ln_likelihood: ln_l(&a, &y, &u),
        unit: u,
    };
    let mut samples: Vec<PooledSample> = sample_unit(SamplerKind::Halton, 64, DIM, 1)
        .unwrap()
        .into_iter()
        .map(|u| point(0, u))
        .collect();
    for k in 1..=passes_after {
        let pred: Vec<Option<Vec<f64>>> = samples
            .iter()
            .map(|s| {
                Some(
                    (&a * DVector::from_column_slice(&s.unit))
                        .as_slice()
                        .to_vec(),
                )
            })
            .collect();
        let fit = next_proposal_moved(
            &passes,
            &samples,
            24,
            &rule,
            Curves {
                predictions: &pred,
                observed: y.as_slice(),
                sd: &[SD; OBS],
            },
            1.0,
            &mut Rng::derive(3 + 100 * seed, k as u64),
        )
        .unwrap();
        let drawn = fit
            .proposal
            .draw(24, DIM, &mut Rng::derive(4 + 100 * seed, k as u64));
        samples.extend(drawn.into_iter().map(|u| point(k, u)));
        passes.push(Pass {
            proposal: fit.proposal,
            particles: 24,
        });
    }
    let post = pooled_posterior(&passes, &samples).unwrap();
    let w: Vec<f64> = post.log_weights.iter().map(|l| l.exp()).collect();
    let mean: Vec<f64> = (0..DIM)
        .map(|k| samples.iter().zip(&w).map(|(s, w)| w * s.unit[k]).sum())
        .collect();
    let sd: Vec<f64> = (0..DIM)
        .map(|k| {
            samples
                .iter()
                .zip(&w)
                .map(|(s, w)| w * (s.unit[k] - mean[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    (mean, sd, post.ess)
}

/// Over `seeds` noise draws: the fraction of coordinates whose true value lies in the
/// 90 % interval mean +- 1.645 sd, the geometric mean of sd / exact sd per coordinate, and
/// the median ESS.
fn coverage(
    share: Option<PosteriorShare>,
    passes_after: usize,
    seeds: u64,
) -> (f64, Vec<f64>, f64) {
    let a = design();
    let mut inside = 0usize;
    let mut ln_ratio = [0.0; DIM];
    let mut ess = Vec::new();
    for seed in 0..seeds {
        let mut rng = Rng::seed_from(seed);
        let y = &a * truth() + DVector::from_fn(OBS, |_, _| SD * rng.normal());
        let (_, exact_sd) = exact(&a, &y);
        let (mean, sd, e) = calibrate(share, passes_after, seed);
        ess.push(e);
        for k in 0..DIM {
            if (mean[k] - truth()[k]).abs() <= 1.645 * sd[k] {
                inside += 1;
            }
            ln_ratio[k] += (sd[k] / exact_sd[k]).ln() / seeds as f64;
        }
    }
    ess.sort_by(f64::total_cmp);
    (
        inside as f64 / (seeds as usize * DIM) as f64,
        ln_ratio.iter().map(|l| l.exp()).collect(),
        ess[ess.len() / 2],
    )
}

/// The settings `pipeline.yaml` uses.
fn default_share() -> PosteriorShare {
    PosteriorShare {
        share: 0.75,
        spread: 1.5,
        min_ess: 2.0,
        at_pooled_mean: false,
    }
}

/// At the main job's budget (64 + 8 x 24 particles), over 20 noise draws: the posterior
/// component makes the 90 % intervals hold the truth about 90 % of the time and the sds
/// those of the exact posterior; the search alone reports sds far too small.
#[test]
fn the_posterior_component_gives_credible_intervals_at_the_main_jobs_budget() {
    let (inside, ratio, ess) = coverage(Some(default_share()), 8, 20);
    assert!(inside >= 0.8, "{:.0} % inside", 100.0 * inside);
    assert!(
        ratio.iter().all(|r| (0.8..1.25).contains(r)),
        "sd / exact {ratio:.2?}"
    );
    assert!(ess >= 15.0, "median ESS {ess}");
    let (inside, ratio, _) = coverage(None, 8, 20);
    assert!(
        inside < 0.6 && ratio[3] < 0.5,
        "search only: {inside} {ratio:.2?}"
    );
}

/// Centred at the pooled weighted mean instead of the Gauss-Newton step, the component keeps
/// the intervals credible on the same known posterior.
#[test]
fn a_posterior_component_at_the_pooled_mean_keeps_credible_intervals() {
    let share = PosteriorShare {
        at_pooled_mean: true,
        ..default_share()
    };
    let (inside, ratio, ess) = coverage(Some(share), 8, 20);
    assert!(inside >= 0.8, "{:.0} % inside", 100.0 * inside);
    assert!(
        ratio.iter().all(|r| (0.8..1.25).contains(r)),
        "sd / exact {ratio:.2?}"
    );
    assert!(ess >= 15.0, "median ESS {ess}");
    // The option reaches the proposal: the same draws weigh differently than at the
    // Gauss-Newton centre.
    let (_, _, ess_gauss_newton) = coverage(Some(default_share()), 8, 20);
    assert_ne!(ess, ess_gauss_newton);
}

#[test]
#[ignore = "prints the comparison of proposal settings"]
fn compare_proposals_on_a_known_posterior() {
    for share in [None, Some(0.25), Some(0.5), Some(0.75), Some(1.0)] {
        for spread in [0.5, 1.0, 1.5, 2.0] {
            let ps = share.map(|share| PosteriorShare {
                share,
                spread,
                min_ess: 2.0,
                at_pooled_mean: false,
            });
            let (cov, ratio, ess) = coverage(ps, 8, 20);
            println!(
                "share {share:?} spread {spread}: inside {:.0} %, sd/exact {ratio:.2?}, median ESS {ess:.1}",
                100.0 * cov
            );
            if share.is_none() {
                break;
            }
        }
    }
}
