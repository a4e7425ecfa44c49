//! The frozen observation noise: one absolute standard deviation per observable, fixed from
//! the recording's resolution and used unchanged for every model compared (an adaptive
//! likelihood width would make the evidences incomparable).

use serde::{Deserialize, Serialize};

use super::mechanisms::{EPS_V, RATIO};
use super::DiagnoseError;

/// Absolute noise standard deviations of the two observables.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrozenNoise {
    /// Standard deviation of the stress ratio sigma_a/sigma_r (dimensionless).
    pub ratio_sd: f64,
    /// Standard deviation of eps_v (fraction of volume).
    pub eps_v_sd: f64,
}

impl FrozenNoise {
    /// The digitised Toyoura curves' resolution: 0.04 in ratio, 0.09 % in strain.
    pub fn recording_resolution() -> Self {
        FrozenNoise {
            ratio_sd: 0.04,
            eps_v_sd: 0.0009,
        }
    }

    /// Checks both are positive and finite.
    pub fn validate(&self) -> Result<(), DiagnoseError> {
        for (name, v) in [("ratio_sd", self.ratio_sd), ("eps_v_sd", self.eps_v_sd)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(DiagnoseError::InvalidInput(format!(
                    "noise {name} must be positive and finite, got {v}"
                )));
            }
        }
        Ok(())
    }

    /// Standard deviation of observable column `col`.
    pub fn sd(&self, col: usize) -> f64 {
        if col == RATIO {
            self.ratio_sd
        } else {
            self.eps_v_sd
        }
    }

    /// Standardised residuals (observed - simulated)/sd, rows x 2.
    pub fn standardise(&self, observed: &[Vec<f64>], simulated: &[Vec<f64>]) -> Vec<[f64; 2]> {
        observed
            .iter()
            .zip(simulated)
            .map(|(o, s)| {
                [
                    (o[RATIO] - s[RATIO]) / self.ratio_sd,
                    (o[EPS_V] - s[EPS_V]) / self.eps_v_sd,
                ]
            })
            .collect()
    }

    /// Gaussian log-likelihood of one row.
    pub fn ln_likelihood_row(&self, observed: &[f64], simulated: &[f64]) -> f64 {
        let zr = (observed[RATIO] - simulated[RATIO]) / self.ratio_sd;
        let zv = (observed[EPS_V] - simulated[EPS_V]) / self.eps_v_sd;
        -0.5 * (zr * zr + zv * zv) - self.ln_norm()
    }

    /// ln of the normalising constant of one row: ln(2 pi sd_r sd_v).
    pub fn ln_norm(&self) -> f64 {
        (2.0 * std::f64::consts::PI * self.ratio_sd * self.eps_v_sd).ln()
    }
}

/// Checks a mask of rows, the filter's convention: `true` = masked (a known artefact, left
/// out of the likelihood), `false` = used.
pub fn check_mask(mask: &[bool], n_rows: usize) -> Result<(), DiagnoseError> {
    if mask.len() != n_rows {
        return Err(DiagnoseError::InvalidInput(format!(
            "mask: expected {n_rows} entries (one per loading step), got {}",
            mask.len()
        )));
    }
    if mask.iter().filter(|m| !**m).count() < 4 {
        return Err(DiagnoseError::InvalidInput(
            "mask: fewer than 4 loading steps left unmasked".into(),
        ));
    }
    Ok(())
}
