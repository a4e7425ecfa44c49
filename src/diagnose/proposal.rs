//! A Laplace proposal: a mixture of Gaussians in logit-unit coordinates (one per located mode,
//! covariance the inflated inverse Hessian) with a defensive share of the prior, so every
//! importance weight prior / q is bounded by 1 / alpha. Densities are in unit coordinates
//! (logit Jacobian included), where the prior density is 1.

use nalgebra::{DMatrix, DVector};

use super::optimise::{logit, sigmoid, Optimum};
use super::stats::log_sum_exp;
use super::DiagnoseError;
use crate::rng::Rng;

/// Largest proposal standard deviation per logit coordinate: a flat direction of the
/// posterior (a parameter the data do not constrain) is covered by the defensive prior share.
pub const MAX_LOGIT_SD: f64 = 3.0;

struct Component {
    mean: DVector<f64>,
    chol: DMatrix<f64>,
    ln_det: f64,
}

/// The mixture proposal.
pub struct LaplaceProposal {
    dim: usize,
    components: Vec<Component>,
    defensive: f64,
}

impl LaplaceProposal {
    /// One component per optimum, covariance `inflation^2` H^-1 (standard deviations capped
    /// at [`MAX_LOGIT_SD`]); `defensive` of the draws from the prior.
    pub fn new(optima: &[Optimum], inflation: f64, defensive: f64) -> Result<Self, DiagnoseError> {
        let dim = optima.first().map_or(0, |o| o.z.len());
        if dim == 0 || !(0.0..1.0).contains(&defensive) || inflation <= 0.0 {
            return Err(DiagnoseError::InvalidInput(
                "Laplace proposal: expected at least one optimum, defensive share in [0, 1) \
                 and a positive inflation"
                    .into(),
            ));
        }
        let mut components = Vec::new();
        for o in optima {
            let mut h = o.hessian.clone();
            for k in 0..dim {
                // A floor keeps the inverse finite along directions with no information.
                h[(k, k)] += 1e-6;
            }
            let Some(inv) = h.clone().try_inverse() else {
                continue;
            };
            let mut cov = inv * (inflation * inflation);
            let scale: Vec<f64> = (0..dim)
                .map(|k| {
                    let sd = cov[(k, k)].max(0.0).sqrt();
                    if sd > MAX_LOGIT_SD {
                        MAX_LOGIT_SD / sd
                    } else {
                        1.0
                    }
                })
                .collect();
            for a in 0..dim {
                for b in 0..dim {
                    cov[(a, b)] *= scale[a] * scale[b];
                }
            }
            let cov = 0.5 * (&cov + cov.transpose());
            let Some(chol) = cov.cholesky() else {
                continue;
            };
            let l = chol.l();
            let ln_det = 2.0 * (0..dim).map(|k| l[(k, k)].ln()).sum::<f64>();
            components.push(Component {
                mean: DVector::from_column_slice(&o.z),
                chol: l,
                ln_det,
            });
        }
        if components.is_empty() {
            return Err(DiagnoseError::InvalidInput(
                "Laplace proposal: no optimum has a usable Hessian".into(),
            ));
        }
        Ok(LaplaceProposal {
            dim,
            components,
            defensive,
        })
    }

    /// `n` points in the unit cube.
    pub fn draw(&self, n: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
        let k = self.components.len();
        (0..n)
            .map(|i| {
                if rng.uniform() < self.defensive {
                    return (0..self.dim).map(|_| rng.uniform()).collect();
                }
                let c = &self.components[i % k];
                let eps = DVector::from_fn(self.dim, |_, _| rng.normal());
                let z = &c.mean + &c.chol * eps;
                z.iter().map(|&v| sigmoid(v)).collect()
            })
            .collect()
    }

    /// ln q(u) in unit coordinates.
    pub fn ln_density(&self, u: &[f64]) -> f64 {
        let d = self.dim;
        let z = DVector::from_iterator(d, u.iter().map(|&x| logit(x)));
        let ln_jac: f64 = u
            .iter()
            .map(|&x| {
                let x = x.clamp(1e-12, 1.0 - 1e-12);
                -(x * (1.0 - x)).ln()
            })
            .sum();
        let k = self.components.len() as f64;
        let terms: Vec<f64> = self
            .components
            .iter()
            .map(|c| {
                let r = &z - &c.mean;
                let s = c
                    .chol
                    .solve_lower_triangular(&r)
                    .map_or(f64::INFINITY, |s| s.norm_squared());
                -k.ln()
                    - 0.5 * s
                    - 0.5 * c.ln_det
                    - 0.5 * d as f64 * (2.0 * std::f64::consts::PI).ln()
            })
            .collect();
        let ln_gauss = log_sum_exp(&terms) + ln_jac;
        if self.defensive > 0.0 {
            log_sum_exp(&[self.defensive.ln(), (1.0 - self.defensive).ln() + ln_gauss])
        } else {
            ln_gauss
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proposal_density_integrates_to_one_over_the_cube() {
        let opt = Optimum {
            z: vec![0.5, -1.0],
            objective: 0.0,
            chi2: 0.0,
            hessian: DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 2.0]),
            evaluations: 0,
        };
        let q = LaplaceProposal::new(&[opt], 1.5, 0.1).unwrap();
        // E_uniform[q(u)] = integral of q over the cube = 1 (midpoint rule).
        let m = 400;
        let mut s = 0.0;
        for i in 0..m {
            for j in 0..m {
                let u = [(i as f64 + 0.5) / m as f64, (j as f64 + 0.5) / m as f64];
                s += q.ln_density(&u).exp();
            }
        }
        let integral = s / (m * m) as f64;
        assert!((integral - 1.0).abs() < 0.01, "integral {integral}");
        // Draws stay in the cube and follow the mean.
        let pts = q.draw(4000, &mut Rng::seed_from(2));
        assert!(pts
            .iter()
            .all(|p| p.iter().all(|u| (0.0..=1.0).contains(u))));
        let mean_z0: f64 = pts.iter().map(|p| logit(p[0])).sum::<f64>() / 4000.0;
        assert!((mean_z0 - 0.45).abs() < 0.2, "{mean_z0}");
    }
}
