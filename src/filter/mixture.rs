//! Proposals that sample the posterior, not only the optimum, and the check that the pooled
//! posterior has stopped changing.
//!
//! The search proposal of [`super::iterate`] is fitted to the best few particles (tempered
//! to an ESS of a fraction of a pass), so it finds a fit fast but never looks along a
//! direction the recording barely constrains: the deterministic-mixture weights are proper,
//! yet they can only weigh where some pass looked, and the intervals come out too narrow
//! (`docs/calibration.md`, the twins). Once the pooled posterior at the stated noise has a
//! few effective particles, a pass therefore draws a share of its particles from a
//! *posterior component*: a kernel density over every pooled particle with its
//! proposal-corrected weight, each kernel's covariance `spread^2` times the posterior's
//! weighted covariance (in logit units). The mixture of kernels then has about
//! `1 + spread^2` times the posterior's variance: every such pass looks beyond the
//! posterior's current extent, and where the recording does not object the new particles
//! carry weight and widen it (population Monte Carlo: Cappé, Guillin, Marin & Robert 2004,
//! J. Comput. Graph. Stat. 13:907; the AMIS of Cornuet et al. 2012 fits the same kind of
//! proposal). The pass's particles are split between the components in fixed numbers, so
//! its density, the mixture with those numbers as weights, is exactly the design the
//! deterministic-mixture weights need.
//!
//! [`posterior_shift`] compares the pooled posterior after a pass with the one before it:
//! the largest change of a mean, in posterior sds, and of an sd, as |ln ratio|. A
//! calibration whose newest, wider-looking pass moved neither has stopped learning at the
//! resolution its ESS allows.

use serde::{Deserialize, Serialize};

use super::linalg::{log_sum_exp, normalised_weights};
use super::resample::{KdeProposal, ProposalOptions};
use super::FilterError;
use crate::rng::Rng;

/// What a component of a pass's proposal is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Fitted to the best few particles, moved towards the recording: finds the fit.
    Search,
    /// The linearised posterior, widened: samples the posterior.
    Posterior,
}

/// One component of a [`Mixture`]: the number of the pass's particles it draws.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Component {
    pub role: Role,
    pub particles: usize,
    pub kde: KdeProposal,
}

/// A proposal of components with fixed particle numbers (a stratified mixture).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mixture {
    pub components: Vec<Component>,
}

impl Mixture {
    fn total(&self) -> usize {
        self.components.iter().map(|c| c.particles).sum()
    }

    /// ln q(u) = ln sum_c (n_c / n) q_c(u).
    pub fn ln_density(&self, u: &[f64]) -> Result<f64, FilterError> {
        let n = self.total() as f64;
        let terms = self
            .components
            .iter()
            .filter(|c| c.particles > 0)
            .map(|c| {
                c.kde
                    .ln_density(u)
                    .map(|l| l + (c.particles as f64 / n).ln())
            })
            .collect::<Result<Vec<f64>, _>>()?;
        Ok(log_sum_exp(&terms))
    }

    /// `n` points: each component's own number of them, in component order (`n` other
    /// than the particles the mixture was fitted for rescales the numbers, the largest
    /// remainders rounded up).
    pub fn draw(&self, n: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
        let total = self.total().max(1);
        let exact: Vec<f64> = self
            .components
            .iter()
            .map(|c| c.particles as f64 * n as f64 / total as f64)
            .collect();
        let mut counts: Vec<usize> = exact.iter().map(|x| x.floor() as usize).collect();
        let mut order: Vec<usize> = (0..counts.len()).collect();
        order.sort_by(|&a, &b| {
            let (ra, rb) = (exact[a] - exact[a].floor(), exact[b] - exact[b].floor());
            rb.total_cmp(&ra).then(a.cmp(&b))
        });
        let short = n - counts.iter().sum::<usize>();
        for &c in order.iter().take(short) {
            counts[c] += 1;
        }
        self.components
            .iter()
            .zip(counts)
            .flat_map(|(c, k)| c.kde.draw(k, rng))
            .collect()
    }
}

/// How a pass shares its particles with the posterior component.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PosteriorShare {
    /// Fraction of the pass drawn from the posterior component, in [0, 1].
    pub share: f64,
    /// Kernel sd as a multiple of the posterior's sd (logit units), > 0.
    pub spread: f64,
    /// The pooled ESS at the stated noise from which on the component is used.
    pub min_ess: f64,
    /// Where the Gaussian component is centred.
    pub centre: Centre,
    /// Student-t tails of this many degrees of freedom for the component (absent: Gaussian).
    pub dof: Option<u32>,
    /// The component's covariance before the spread.
    pub covariance: Covariance,
}

/// The centre of the posterior component (`filter.proposal.posterior_centre`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Centre {
    /// The linearisation's Gauss-Newton step.
    #[default]
    GaussNewton,
    /// The pooled particles' weighted mean (logit units).
    PooledMean,
}

impl Centre {
    /// The default, which the resolved configuration leaves out so that run directories
    /// made before the key existed keep their input keys.
    pub fn is_gauss_newton(&self) -> bool {
        *self == Centre::GaussNewton
    }
}

/// The posterior component's covariance before the spread
/// (`filter.proposal.posterior_covariance`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Covariance {
    /// The Gauss-Newton (linearised) posterior's.
    #[default]
    Linearised,
    /// The linearised one widened to cover the pooled particles' own weighted covariance
    /// too ([`covering_covariance`]), once their ESS reaches twice the dimension.
    CoverPooled,
}

impl Covariance {
    /// The default, left out of the resolved configuration (see [`Centre::is_gauss_newton`]).
    pub fn is_linearised(&self) -> bool {
        *self == Covariance::Linearised
    }
}

/// A widening of `a` that also covers `b` (c - a and c - b positive semi-definite): with
/// a = L L^T and L^-1 b L^-T = V diag(lambda) V^T, the result is
/// L V diag(max(lambda, 1)) V^T L^T, the larger of the two along each axis of their joint
/// eigenframe, so a Gaussian of it is nowhere narrower than either (`dim` x `dim`,
/// row-major). Where one already covers the other, it is that one.
pub fn covering_covariance(a: &[f64], b: &[f64], dim: usize) -> Option<Vec<f64>> {
    use nalgebra::{DMatrix, SymmetricEigen};
    let am = DMatrix::from_row_slice(dim, dim, a);
    let bm = DMatrix::from_row_slice(dim, dim, b);
    let l = am.cholesky()?.l();
    let l_inv = l.clone().try_inverse()?;
    let m = &l_inv * bm * l_inv.transpose();
    let m = (&m + m.transpose()) * 0.5;
    let eig = SymmetricEigen::new(m);
    let lambda = DMatrix::from_diagonal(&eig.eigenvalues.map(|x| x.max(1.0)));
    let c = &l * &eig.eigenvectors * lambda * eig.eigenvectors.transpose() * l.transpose();
    let c = (&c + c.transpose()) * 0.5;
    let out: Vec<f64> = (0..dim * dim).map(|i| c[(i / dim, i % dim)]).collect();
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// The posterior component: kernels at every pooled particle (`unit`) with its corrected
/// normalised log weight, covariance `spread^2` x the weighted covariance.
pub fn posterior_kde(
    unit: &[Vec<f64>],
    log_weights: &[f64],
    spread: f64,
    base: &ProposalOptions,
) -> Result<KdeProposal, FilterError> {
    let w = normalised_weights(log_weights)
        .ok_or_else(|| FilterError::InvalidInput("posterior component: no weight".into()))?;
    let ess = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
    let d = unit.first().map_or(1, |u| u.len()) as f64;
    // KdeProposal scales the covariance by (factor ESS^(-1/(d+4)))^2: undo Scott's rule.
    let opts = ProposalOptions {
        bandwidth_factor: spread * ess.powf(1.0 / (d + 4.0)),
        ..*base
    };
    KdeProposal::fit(unit, log_weights, &opts)
}

/// Split `particles` between search and posterior: (search, posterior), the posterior's
/// number rounded to the nearest.
pub fn split_particles(particles: usize, share: f64) -> (usize, usize) {
    let post = ((share * particles as f64).round() as usize).min(particles);
    (particles - post, post)
}

/// Weighted mean and sd of every coordinate.
pub(super) fn moments(points: &[Vec<f64>], log_weights: &[f64]) -> Option<Vec<(f64, f64)>> {
    let w = normalised_weights(log_weights)?;
    let d = points.first()?.len();
    Some(
        (0..d)
            .map(|k| {
                let m: f64 = points.iter().zip(&w).map(|(p, w)| w * p[k]).sum();
                let v: f64 = points
                    .iter()
                    .zip(&w)
                    .map(|(p, w)| w * (p[k] - m).powi(2))
                    .sum();
                (m, v.sqrt())
            })
            .collect(),
    )
}

/// How much the posterior moved between two poolings of the same kind of points.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shift {
    /// Largest |mean_new - mean_old| / sd_new over the coordinates.
    pub mean_sd: f64,
    /// Largest |ln(sd_new / sd_old)|.
    pub ln_sd_ratio: f64,
}

impl Shift {
    /// The larger of the two: the number a stop rule compares.
    pub fn max(&self) -> f64 {
        self.mean_sd.max(self.ln_sd_ratio)
    }
}

/// The shift from the posterior of `old` (the first `old.len()` points with their weights
/// then) to that of `new` (every point, its weights now). Coordinates: the prior's unit
/// cube. None when either has no weight or no spread: an sd below 1e-9 of the prior's range
/// is a posterior of one particle, whose "shift" would be a ratio of rounding errors.
pub fn posterior_shift(old: (&[Vec<f64>], &[f64]), new: (&[Vec<f64>], &[f64])) -> Option<Shift> {
    const NO_SPREAD: f64 = 1e-9;
    let a = moments(old.0, old.1)?;
    let b = moments(new.0, new.1)?;
    let mut s = Shift {
        mean_sd: 0.0,
        ln_sd_ratio: 0.0,
    };
    for ((ma, sa), (mb, sb)) in a.into_iter().zip(b) {
        if !(sa > NO_SPREAD && sb > NO_SPREAD) {
            return None;
        }
        s.mean_sd = s.mean_sd.max((mb - ma).abs() / sb);
        s.ln_sd_ratio = s.ln_sd_ratio.max((sb / sa).ln().abs());
    }
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The smallest eigenvalue of a symmetric d x d matrix (row-major).
    fn min_eigenvalue(m: &[f64], d: usize) -> f64 {
        let m = nalgebra::DMatrix::from_row_slice(d, d, m);
        nalgebra::SymmetricEigen::new(m).eigenvalues.min()
    }

    #[test]
    fn the_covering_covariance_covers_both_and_no_more_than_needed() {
        let d = 3;
        let a = [4.0, 1.0, 0.5, 1.0, 2.0, 0.2, 0.5, 0.2, 1.0];
        // b wider along one tilted direction only.
        let b = [1.0, 0.0, 0.0, 0.0, 9.0, 2.0, 0.0, 2.0, 1.0];
        let c = covering_covariance(&a, &b, d).unwrap();
        let diff =
            |x: &[f64], y: &[f64]| -> Vec<f64> { x.iter().zip(y).map(|(p, q)| p - q).collect() };
        assert!(
            min_eigenvalue(&diff(&c, &a), d) > -1e-9,
            "{c:?} does not cover a"
        );
        assert!(
            min_eigenvalue(&diff(&c, &b), d) > -1e-9,
            "{c:?} does not cover b"
        );
        // Where one already covers the other, it is the result.
        let half: Vec<f64> = a.iter().map(|x| 0.5 * x).collect();
        let twice: Vec<f64> = a.iter().map(|x| 2.0 * x).collect();
        for (got, want) in [
            (covering_covariance(&a, &half, d).unwrap(), a.to_vec()),
            (covering_covariance(&a, &twice, d).unwrap(), twice.clone()),
        ] {
            assert!(
                got.iter().zip(&want).all(|(g, w)| (g - w).abs() < 1e-11),
                "{got:?}"
            );
        }
        // A non-positive-definite a is refused, not papered over.
        assert!(covering_covariance(&[1.0, 2.0, 2.0, 1.0], &[1.0, 0.0, 0.0, 1.0], 2).is_none());
    }

    fn kde_at(c: f64, sd: f64) -> KdeProposal {
        KdeProposal::fit(
            &[vec![c, c]],
            &[0.0],
            &ProposalOptions {
                bandwidth_factor: 1.0,
                min_std: sd,
                defensive_fraction: 0.1,
            },
        )
        .unwrap()
    }

    #[test]
    fn a_mixture_draws_its_numbers_and_integrates_to_one() {
        let m = Mixture {
            components: vec![
                Component {
                    role: Role::Search,
                    particles: 3,
                    kde: kde_at(0.3, 0.2),
                },
                Component {
                    role: Role::Posterior,
                    particles: 1,
                    kde: kde_at(0.7, 0.5),
                },
            ],
        };
        let pts = m.draw(4, &mut Rng::seed_from(1));
        assert_eq!(pts.len(), 4);
        assert_eq!(m.draw(10, &mut Rng::seed_from(1)).len(), 10);
        // midpoint rule on a 400 x 400 grid of the unit square
        let n = 400;
        let mut z = 0.0;
        for i in 0..n {
            for j in 0..n {
                let u = [(i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64];
                z += m.ln_density(&u).unwrap().exp();
            }
        }
        z /= (n * n) as f64;
        assert!((z - 1.0).abs() < 0.01, "integral {z}");
    }

    #[test]
    fn the_posterior_component_has_the_asked_spread() {
        // four equal points, logit sd s0 in each coordinate: kernels of sd 2 s0 around them
        // make draws of sd s0 sqrt(1 + 2^2)
        let pts = vec![
            vec![0.3, 0.5],
            vec![0.7, 0.5],
            vec![0.5, 0.3],
            vec![0.5, 0.7],
        ];
        let lw = vec![-(4f64.ln()); 4];
        let base = ProposalOptions {
            bandwidth_factor: 1.0,
            min_std: 0.0,
            defensive_fraction: 0.0,
        };
        let k = posterior_kde(&pts, &lw, 2.0, &base).unwrap();
        let logit = |u: f64| (u / (1.0 - u)).ln();
        let s0 = (0.5 * logit(0.7).powi(2)).sqrt();
        let draws = k.draw(40_000, &mut Rng::seed_from(5));
        for c in 0..2 {
            let z: Vec<f64> = draws.iter().map(|p| logit(p[c])).collect();
            let m = z.iter().sum::<f64>() / z.len() as f64;
            let sd = (z.iter().map(|x| (x - m).powi(2)).sum::<f64>() / z.len() as f64).sqrt();
            let want = s0 * 5f64.sqrt();
            assert!(
                (sd / want - 1.0).abs() < 0.02,
                "coordinate {c}: sd {sd}, want {want}"
            );
        }
    }

    #[test]
    fn the_shift_is_zero_for_the_same_posterior_and_sees_a_wider_one() {
        let pts: Vec<Vec<f64>> = (0..10).map(|i| vec![0.1 * i as f64 + 0.05]).collect();
        let flat = vec![-(10f64.ln()); 10];
        let s = posterior_shift((&pts, &flat), (&pts, &flat)).unwrap();
        assert_eq!(s.max(), 0.0);
        let mut narrow = vec![f64::NEG_INFINITY; 10];
        narrow[4] = -(2f64.ln());
        narrow[5] = -(2f64.ln());
        let s = posterior_shift((&pts, &narrow), (&pts, &flat)).unwrap();
        assert!(s.ln_sd_ratio > 1.5, "{s:?}");
        assert!(s.mean_sd < 1e-9, "{s:?}");
        // One particle carrying all but 1e-40 of the weight has no spread to measure a shift
        // in (the Dobrany calibration printed shifts of 1.7e21 sd).
        let mut one = vec![-92.0; 10];
        one[3] = 0.0;
        assert!(posterior_shift((&pts, &one), (&pts, &flat)).is_none());
        assert!(posterior_shift((&pts, &flat), (&pts, &one)).is_none());
    }

    #[test]
    fn split_keeps_both_sides() {
        assert_eq!(split_particles(24, 0.5), (12, 12));
        assert_eq!(split_particles(24, 0.0), (24, 0));
        assert_eq!(split_particles(5, 0.3), (3, 2));
    }
}
