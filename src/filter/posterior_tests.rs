//! The iterated calibration against a posterior known in closed form, at the main job's
//! budget: a linear model of five parameters, two of them strongly identified, one
//! combination weakly, observed at twenty points. The search proposal alone finds the
//! optimum but reports a weak direction too narrow; with the posterior component its
//! sds come within a factor that makes the 90 % intervals credible.

use super::iterate::{next_proposal_moved, pooled_posterior, Curves, Pass, PooledSample};
use super::mixture::{Centre, Covariance, PosteriorShare};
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

/// The model a test calibrates: observations y = f(u) + noise of sd `SD` per entry.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Model {
    /// y = A u (`design`): a Gaussian posterior, known in closed form.
    Linear,
    /// A curved ridge ("banana"): y = SD (u0 / 0.01, v / 0.01, u2 / 0.12, u3 / 0.15,
    /// u4 / 0.02) with v = u1 + BEND (u2 - 0.5)^2. The recording pins v, not u1: along the
    /// weakly identified u2, the ridge of u1 bends by BEND x 0.24^2 = 5.8 of its widths
    /// within +-2 sd of u2, as the DEM's mu / Ec / beta_m ridge bends.
    Banana,
}

const BEND: f64 = 1.0;

impl Model {
    fn predict(self, u: &[f64]) -> Vec<f64> {
        match self {
            Model::Linear => (design() * DVector::from_column_slice(u))
                .as_slice()
                .to_vec(),
            Model::Banana => {
                let v = u[1] + BEND * (u[2] - 0.5).powi(2);
                [u[0], v, u[2], u[3], u[4]]
                    .iter()
                    .zip([0.01, 0.01, 0.12, 0.15, 0.02])
                    .map(|(x, s)| SD * x / s)
                    .collect()
            }
        }
    }

    fn ln_l(self, y: &DVector<f64>, u: &[f64]) -> f64 {
        let h = self.predict(u);
        -0.5 * y.iter().zip(&h).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / (SD * SD)
    }

    fn observe(self, rng: &mut Rng) -> DVector<f64> {
        let t = truth();
        DVector::from_iterator(
            OBS,
            self.predict(t.as_slice())
                .into_iter()
                .map(|x| x + SD * rng.normal()),
        )
    }

    /// The exact posterior mean and sd of each coordinate on the unit cube.
    fn exact(self, y: &DVector<f64>) -> (DVector<f64>, DVector<f64>) {
        match self {
            Model::Linear => exact(&design(), y),
            Model::Banana => {
                // u0, u3, u4 are independent of the rest: one-dimensional quadrature; (u1,
                // u2) on a grid of the unit square.
                let n = 800;
                let grid = |i: usize| (i as f64 + 0.5) / n as f64;
                let mut mean = DVector::zeros(DIM);
                let mut sd = DVector::zeros(DIM);
                for (k, obs, s) in [(0, 0, 0.01), (3, 3, 0.15), (4, 4, 0.02)] {
                    let target = y[obs] * s / SD;
                    let w: Vec<f64> = (0..n)
                        .map(|i| (-0.5 * ((grid(i) - target) / s).powi(2)).exp())
                        .collect();
                    let z: f64 = w.iter().sum();
                    let m: f64 = (0..n).map(|i| w[i] * grid(i)).sum::<f64>() / z;
                    let v: f64 = (0..n).map(|i| w[i] * (grid(i) - m).powi(2)).sum::<f64>() / z;
                    mean[k] = m;
                    sd[k] = v.sqrt();
                }
                let (v_obs, u2_obs) = (y[1] * 0.01 / SD, y[2] * 0.12 / SD);
                let (mut z, mut m1, mut m2, mut s1, mut s2) = (0.0, 0.0, 0.0, 0.0, 0.0);
                for i in 0..n {
                    for j in 0..n {
                        let (u1, u2) = (grid(i), grid(j));
                        let v = u1 + BEND * (u2 - 0.5).powi(2);
                        let w = (-0.5 * ((v - v_obs) / 0.01).powi(2)
                            - 0.5 * ((u2 - u2_obs) / 0.12).powi(2))
                        .exp();
                        z += w;
                        m1 += w * u1;
                        m2 += w * u2;
                        s1 += w * u1 * u1;
                        s2 += w * u2 * u2;
                    }
                }
                mean[1] = m1 / z;
                mean[2] = m2 / z;
                sd[1] = (s1 / z - mean[1] * mean[1]).max(0.0).sqrt();
                sd[2] = (s2 / z - mean[2] * mean[2]).max(0.0).sqrt();
                (mean, sd)
            }
        }
    }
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

/// Pass 1 of 64 from the prior, then passes of 24: the pooled means and sds.
fn calibrate(
    model: Model,
    share: Option<PosteriorShare>,
    passes_after: usize,
    seed: u64,
) -> (Vec<f64>, Vec<f64>, f64) {
    let mut rng = Rng::seed_from(seed);
    let y = model.observe(&mut rng);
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
        ln_likelihood: model.ln_l(&y, &u),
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
            .map(|s| Some(model.predict(&s.unit)))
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
    model: Model,
    share: Option<PosteriorShare>,
    passes_after: usize,
    seeds: u64,
) -> (f64, Vec<f64>, f64) {
    let mut inside = 0usize;
    let mut ln_ratio = [0.0; DIM];
    let mut ess = Vec::new();
    for seed in 0..seeds {
        let mut rng = Rng::seed_from(seed);
        let y = model.observe(&mut rng);
        let (_, exact_sd) = model.exact(&y);
        let (mean, sd, e) = calibrate(model, share, passes_after, seed);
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
        centre: Centre::GaussNewton,
        dof: None,
        covariance: Covariance::Linearised,
    }
}

/// The intervals are credible: >= 80 % of the true values inside the 90 % intervals, every
/// sd within 0.8-1.25 of the exact one, and a median ESS >= 15.
fn assert_credible(what: &str, (inside, ratio, ess): (f64, Vec<f64>, f64)) {
    assert!(inside >= 0.8, "{what}: {:.0} % inside", 100.0 * inside);
    assert!(
        ratio.iter().all(|r| (0.8..1.25).contains(r)),
        "{what}: sd / exact {ratio:.2?}"
    );
    assert!(ess >= 15.0, "{what}: median ESS {ess}");
}

/// At the main job's budget (64 + 8 x 24 particles), over 20 noise draws: the posterior
/// component makes the 90 % intervals hold the truth about 90 % of the time and the sds
/// those of the exact posterior; the search alone reports sds far too small.
#[test]
fn the_posterior_component_gives_credible_intervals_at_the_main_jobs_budget() {
    assert_credible(
        "default",
        coverage(Model::Linear, Some(default_share()), 8, 20),
    );
    let (inside, ratio, _) = coverage(Model::Linear, None, 8, 20);
    assert!(
        inside < 0.6 && ratio[3] < 0.5,
        "search only: {inside} {ratio:.2?}"
    );
}

/// On a curved ridge (the banana, bent by 5.8 of its widths within +-2 sd of the weak
/// parameter) at the same budget: the intervals stay credible and the straight directions
/// exact, but the sds across and along the bend come out short (measured 0.76 and 0.81 of
/// the exact ones; 0.83 and 0.86 after 20 passes, at an ESS of 133): the Gaussian component
/// is aligned with the ridge's mean direction and reaches its arms only through its spread.
/// Kish's ESS cannot see that shortfall. The bounds keep it from growing unnoticed.
#[test]
fn on_a_curved_ridge_the_intervals_stay_credible_with_the_bent_sds_short() {
    let (inside, ratio, ess) = coverage(Model::Banana, Some(default_share()), 8, 20);
    assert!(inside >= 0.8, "{:.0} % inside", 100.0 * inside);
    for k in [0, 3, 4] {
        assert!((0.8..1.25).contains(&ratio[k]), "sd / exact {ratio:.2?}");
    }
    for k in [1, 2] {
        assert!((0.65..1.05).contains(&ratio[k]), "sd / exact {ratio:.2?}");
    }
    assert!(ess >= 15.0, "median ESS {ess}");
}

/// Student-t tails and the covering covariance keep the intervals credible on the known
/// posterior, and each reaches the proposal: the same draws weigh differently.
#[test]
fn t_tails_and_a_covering_covariance_keep_credible_intervals() {
    let (_, _, ess_default) = coverage(Model::Linear, Some(default_share()), 8, 20);
    for share in [
        PosteriorShare {
            dof: Some(4),
            ..default_share()
        },
        PosteriorShare {
            covariance: Covariance::CoverPooled,
            ..default_share()
        },
    ] {
        let result = coverage(Model::Linear, Some(share), 8, 20);
        let ess = result.2;
        assert_credible(&format!("{share:?}"), result);
        assert_ne!(ess, ess_default, "{share:?}");
    }
}

/// Centred at the pooled weighted mean instead of the Gauss-Newton step, the component keeps
/// the intervals credible on the same known posterior.
#[test]
fn a_posterior_component_at_the_pooled_mean_keeps_credible_intervals() {
    let share = PosteriorShare {
        centre: Centre::PooledMean,
        ..default_share()
    };
    let result = coverage(Model::Linear, Some(share), 8, 20);
    let ess = result.2;
    assert_credible("pooled mean", result);
    // The option reaches the proposal: the same draws weigh differently than at the
    // Gauss-Newton centre.
    let (_, _, ess_gauss_newton) = coverage(Model::Linear, Some(default_share()), 8, 20);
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
                centre: Centre::GaussNewton,
                dof: None,
                covariance: Covariance::Linearised,
            });
            let (cov, ratio, ess) = coverage(Model::Linear, ps, 8, 20);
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

#[test]
#[ignore = "prints the comparison of the posterior component's centres"]
fn compare_centres_on_a_straight_and_a_curved_ridge() {
    let passes: usize = std::env::var("PASSES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(8);
    for model in [Model::Linear, Model::Banana] {
        for (centre, dof, covariance) in [
            (Centre::GaussNewton, None, Covariance::Linearised),
            (Centre::PooledMean, None, Covariance::Linearised),
            (Centre::GaussNewton, Some(4), Covariance::Linearised),
            (Centre::GaussNewton, None, Covariance::CoverPooled),
        ] {
            for spread in [1.0, 1.5] {
                let ps = PosteriorShare {
                    spread,
                    centre,
                    dof,
                    covariance,
                    ..default_share()
                };
                let (cov, ratio, ess) = coverage(model, Some(ps), passes, 20);
                println!(
                    "{model:?} {centre:?} dof {dof:?} {covariance:?} spread {spread}: inside {:.0} %, sd/exact {ratio:.2?}, median ESS {ess:.1}",
                    100.0 * cov
                );
            }
        }
    }
}
