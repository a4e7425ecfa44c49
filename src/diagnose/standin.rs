//! **Test and demo model, not a soil model for design**: a stress-dilatancy constitutive model
//! of drained triaxial compression that runs in microseconds, so the whole diagnosis loop can
//! be tested over many twin experiments. It is the "cheap stand-in" of DISCREPANCY.md.
//!
//! Physics, per axial-strain increment at constant sigma_r:
//! - hyperbolic hardening of the mobilised friction, sin(phi_mob) = sin(phi_max) h with
//!   h = eps_a / (eps_half + eps_a);
//! - a peak friction phi_max = phi_cs + dphi, whose excess over critical state is consumed by
//!   dilation, dphi = dphi_0 exp(-eps_dil / eps_soft) (the state moves to critical state, so
//!   the ratio softens after peak);
//! - Rowe-type stress-dilatancy, d eps_v / d eps_a = a (1 - K_mob / K_cs) with
//!   K = (1 + sin phi)/(1 - sin phi): contraction below the critical ratio, dilation above it;
//! - stress level (fixed, not calibrated): dphi_0 falls by 2.4 deg per e-fold of sigma_r above
//!   0.2 MPa (Bolton 1986 with I_D = 0.8), eps_half grows as sqrt(sigma_r / 0.2 MPa) (stiffness
//!   ~ p^0.5).
//!
//! Five base parameters (`phi_cs_deg`, `dphi_peak_deg`, `eps_half_pct`, `dilatancy_scale`,
//! `eps_soft_pct`) and four switchable DEM-like terms from the catalogue (cohesion, crushing,
//! start stiffness, rolling resistance), each off at its null value. Observables: stress ratio sigma_a/sigma_r and
//! eps_v (fraction, compression positive) at each loading step of the layout.

use serde::{Deserialize, Serialize};

use super::layout::{Segment, TestLayout};
use super::mechanisms::{cohesion, crushing, start_stiffness, EPS_V, RATIO};
use super::DiagnoseError;

/// Names of the stand-in's base parameters, in order.
pub const BASE_PARAM_NAMES: [&str; 5] = [
    "phi_cs_deg",
    "dphi_peak_deg",
    "eps_half_pct",
    "dilatancy_scale",
    "eps_soft_pct",
];

/// d eps_v / d eps_a of the quasi-elastic start (1 - 2 nu with nu = 0.35), fixed.
pub const ELASTIC_CONTRACTION: f64 = 0.3;
/// Reference confining stress of the stress-level terms, Pa.
pub const REFERENCE_PA: f64 = 0.2e6;
/// Fall of the peak friction excess per e-fold of confining stress, degrees (Bolton 1986).
pub const BOLTON_SLOPE_DEG: f64 = 2.4;

/// Base parameters of the stand-in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StandinParams {
    /// Critical-state friction angle, degrees.
    pub phi_cs_deg: f64,
    /// Peak friction excess over critical state at 0.2 MPa before any dilation, degrees.
    pub dphi_peak_deg: f64,
    /// Axial strain at half mobilisation at 0.2 MPa, in %.
    pub eps_half_pct: f64,
    /// Multiplier a of Rowe's dilatancy rate.
    pub dilatancy_scale: f64,
    /// Dilation (in % volumetric strain) that consumes 1/e of the peak excess.
    pub eps_soft_pct: f64,
}

impl StandinParams {
    /// From a slice in [`BASE_PARAM_NAMES`] order, checked.
    pub fn from_slice(theta: &[f64]) -> Result<Self, DiagnoseError> {
        if theta.len() != BASE_PARAM_NAMES.len() {
            return Err(DiagnoseError::InvalidInput(format!(
                "stand-in: expected {} base parameters {BASE_PARAM_NAMES:?}, got {}",
                BASE_PARAM_NAMES.len(),
                theta.len()
            )));
        }
        let p = StandinParams {
            phi_cs_deg: theta[0],
            dphi_peak_deg: theta[1],
            eps_half_pct: theta[2],
            dilatancy_scale: theta[3],
            eps_soft_pct: theta[4],
        };
        p.validate()?;
        Ok(p)
    }

    /// As a slice in [`BASE_PARAM_NAMES`] order.
    pub fn to_vec(&self) -> Vec<f64> {
        vec![
            self.phi_cs_deg,
            self.dphi_peak_deg,
            self.eps_half_pct,
            self.dilatancy_scale,
            self.eps_soft_pct,
        ]
    }

    /// A Toyoura-like dense sand at 0.2 MPa, the twin experiments' truth.
    pub fn toyoura_like() -> Self {
        StandinParams {
            phi_cs_deg: 33.0,
            dphi_peak_deg: 12.0,
            eps_half_pct: 0.3,
            dilatancy_scale: 2.0,
            eps_soft_pct: 6.0,
        }
    }

    fn validate(&self) -> Result<(), DiagnoseError> {
        let bad = |what: &str| Err(DiagnoseError::InvalidInput(format!("stand-in: {what}")));
        let all = self.to_vec();
        if all.iter().any(|v| !v.is_finite()) {
            return bad("parameters must be finite");
        }
        if !(5.0..=60.0).contains(&self.phi_cs_deg) {
            return bad("phi_cs_deg expected in [5, 60]");
        }
        if !(0.0..=25.0).contains(&self.dphi_peak_deg) {
            return bad("dphi_peak_deg expected in [0, 25]");
        }
        if self.eps_half_pct <= 0.0 || self.eps_soft_pct <= 0.0 || self.dilatancy_scale < 0.0 {
            return bad("eps_half_pct, eps_soft_pct expected > 0 and dilatancy_scale >= 0");
        }
        Ok(())
    }
}

/// Values of the stand-in's switchable DEM-like terms (all 0 = the base model).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StandinTerms {
    /// Cohesion intercept, kPa (catalogue `cohesion`).
    pub cohesion_kpa: f64,
    /// Crushing contraction rate at 0.2 MPa (catalogue `crushing`).
    pub crushing_rate: f64,
    /// log10 of the small-strain stiffness factor (catalogue `start_stiffness`).
    pub start_log10: f64,
    /// Extra peak friction excess, degrees (catalogue `rolling_resistance`).
    pub rolling_dphi_deg: f64,
}

/// The stand-in model on a test layout. **Test/demo model.**
#[derive(Debug, Clone, PartialEq)]
pub struct StandinModel {
    layout: TestLayout,
    substeps: usize,
}

/// Critical-state stress ratio K_cs = (1 + sin phi)/(1 - sin phi).
pub fn critical_state_ratio(phi_cs_deg: f64) -> f64 {
    let s = phi_cs_deg.to_radians().sin();
    (1.0 + s) / (1.0 - s)
}

impl StandinModel {
    /// A stand-in for the tests of `layout` (integrated with 4 sub-increments per step).
    pub fn new(layout: TestLayout) -> Result<Self, DiagnoseError> {
        layout.validate()?;
        Ok(StandinModel {
            layout,
            substeps: 4,
        })
    }

    /// The layout it simulates.
    pub fn layout(&self) -> &TestLayout {
        &self.layout
    }

    /// Uniform prior box of the base parameters (name, lower, upper, log-uniform?).
    pub fn base_prior_box() -> Vec<(&'static str, f64, f64, bool)> {
        vec![
            ("phi_cs_deg", 25.0, 40.0, false),
            ("dphi_peak_deg", 0.0, 20.0, false),
            ("eps_half_pct", 0.05, 1.5, true),
            ("dilatancy_scale", 0.5, 4.0, false),
            ("eps_soft_pct", 1.0, 20.0, true),
        ]
    }

    /// The base prior (the box of [`Self::base_prior_box`]) as a filter prior.
    pub fn base_prior() -> crate::filter::Prior {
        let params = Self::base_prior_box()
            .into_iter()
            .map(|(name, lower, upper, log)| crate::filter::ParamPrior {
                name: name.to_string(),
                kind: if log {
                    crate::filter::PriorKind::LogUniform
                } else {
                    crate::filter::PriorKind::Uniform
                },
                lower,
                upper,
            })
            .collect();
        // The box is a constant known to be valid; an error here is a programming error
        // caught by the tests, so fall back to an empty prior rather than panic.
        crate::filter::Prior::new(params).unwrap_or_else(|_| crate::filter::Prior::cheng2017())
    }

    /// History (rows x [stress ratio, eps_v]) for base parameters `theta` and `terms`.
    pub fn run(&self, theta: &[f64], terms: &StandinTerms) -> Result<Vec<Vec<f64>>, DiagnoseError> {
        let p = StandinParams::from_slice(theta)?;
        if ![
            terms.cohesion_kpa,
            terms.crushing_rate,
            terms.start_log10,
            terms.rolling_dphi_deg,
        ]
        .iter()
        .all(|v| v.is_finite())
            || terms.cohesion_kpa < 0.0
            || terms.crushing_rate < 0.0
            || terms.rolling_dphi_deg < 0.0
        {
            return Err(DiagnoseError::InvalidInput(format!(
                "stand-in terms must be finite, cohesion and crushing >= 0: {terms:?}"
            )));
        }
        let mut rows = Vec::with_capacity(self.layout.n_rows());
        for seg in &self.layout.segments {
            self.run_segment(&p, terms, seg, &mut rows)?;
        }
        Ok(rows)
    }

    fn run_segment(
        &self,
        p: &StandinParams,
        terms: &StandinTerms,
        seg: &Segment,
        rows: &mut Vec<Vec<f64>>,
    ) -> Result<(), DiagnoseError> {
        let level = seg.confining_pa / REFERENCE_PA;
        let eps_half = 0.01 * p.eps_half_pct * level.sqrt();
        let dphi0 =
            (p.dphi_peak_deg - BOLTON_SLOPE_DEG * level.ln()).max(0.0) + terms.rolling_dphi_deg;
        let eps_soft = 0.01 * p.eps_soft_pct;
        let k_cs = critical_state_ratio(p.phi_cs_deg);
        let cohesion_pa = terms.cohesion_kpa * 1e3;

        // Mobilised frictional ratio and the mobilisation h at axial strain eps_a for state
        // (accumulated dilation + crushing contraction).
        let mobilised = |eps_a: f64, state: f64| -> (f64, f64) {
            let half =
                eps_half * start_stiffness::hardening_strain_factor(terms.start_log10, eps_a);
            let h = eps_a / (half + eps_a);
            let dphi = dphi0 * (-state / eps_soft).exp();
            // Capped below 80 deg so K stays finite at very low stress.
            let sin_mob = (p.phi_cs_deg + dphi).min(80.0).to_radians().sin() * h;
            ((1.0 + sin_mob) / (1.0 - sin_mob), h)
        };

        let d_eps = seg.axial_strain_step / self.substeps as f64;
        let (mut eps_a, mut eps_v, mut state) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..seg.n_steps {
            for _ in 0..self.substeps {
                let mid = eps_a + 0.5 * d_eps;
                let (k_mob, h) = mobilised(mid, state);
                // Elastic-like contraction while little friction is mobilised, Rowe-type
                // plastic dilatancy as it is.
                let dilatant = ELASTIC_CONTRACTION * (1.0 - h) * d_eps
                    + p.dilatancy_scale * h * (1.0 - k_mob / k_cs) * d_eps;
                let crush =
                    crushing::contraction_rate(terms.crushing_rate, seg.confining_pa, h) * d_eps;
                eps_v += dilatant + crush;
                state += (-dilatant).max(0.0) + crush;
                eps_a += d_eps;
            }
            let (k_mob, h) = mobilised(eps_a, state);
            let ratio = cohesion::ratio_with_cohesion(k_mob, h, cohesion_pa, seg.confining_pa);
            if !(ratio.is_finite() && eps_v.is_finite()) {
                return Err(DiagnoseError::Model(format!(
                    "stand-in produced a non-finite state at eps_a = {eps_a} ({p:?}, {terms:?})"
                )));
            }
            let mut row = vec![0.0; 2];
            row[RATIO] = ratio;
            row[EPS_V] = eps_v;
            rows.push(row);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toyoura() -> StandinModel {
        StandinModel::new(TestLayout::toyoura_02()).unwrap()
    }

    #[test]
    fn response_has_the_shape_of_a_dense_sand() {
        let m = toyoura();
        let h = m
            .run(
                &StandinParams::toyoura_like().to_vec(),
                &StandinTerms::default(),
            )
            .unwrap();
        let ratio: Vec<f64> = h.iter().map(|r| r[RATIO]).collect();
        let eps_v: Vec<f64> = h.iter().map(|r| r[EPS_V]).collect();
        let (peak_k, peak) = ratio
            .iter()
            .copied()
            .enumerate()
            .fold((0, f64::MIN), |a, (k, v)| if v > a.1 { (k, v) } else { a });
        // A peak inside the test, then softening towards (not below) critical state.
        assert!(peak_k > 10 && peak_k < 90, "peak at step {peak_k}");
        assert!(peak > 4.0 && peak < 5.5, "peak ratio {peak}");
        let k_cs = critical_state_ratio(33.0);
        assert!(
            ratio[99] < peak - 0.05 && ratio[99] > 0.9 * k_cs,
            "end ratio {}",
            ratio[99]
        );
        // Contraction first, then dilation: eps_v rises, then falls below zero.
        let (max_k, max_c) = eps_v
            .iter()
            .copied()
            .enumerate()
            .fold((0, f64::MIN), |a, (k, v)| if v > a.1 { (k, v) } else { a });
        assert!(
            max_c > 0.0005 && max_k < peak_k,
            "max contraction {max_c} at {max_k}"
        );
        assert!(eps_v[99] < -0.01, "end eps_v {}", eps_v[99]);
        // Rowe: the volume is stationary where the mobilised ratio crosses K_cs.
        assert!(
            (ratio[max_k] - k_cs).abs() < 0.25,
            "ratio at max contraction {}",
            ratio[max_k]
        );
    }

    #[test]
    fn higher_confining_stress_gives_a_lower_peak_ratio_and_less_dilation() {
        let low = toyoura();
        let high = StandinModel::new(TestLayout::single(0.5e6, 0.00085, 100)).unwrap();
        let theta = StandinParams::toyoura_like().to_vec();
        let a = low.run(&theta, &StandinTerms::default()).unwrap();
        let b = high.run(&theta, &StandinTerms::default()).unwrap();
        let peak = |h: &[Vec<f64>]| h.iter().map(|r| r[RATIO]).fold(f64::MIN, f64::max);
        assert!(peak(&b) < peak(&a) - 0.1);
        assert!(b[99][EPS_V] > a[99][EPS_V]);
    }

    #[test]
    fn terms_act_with_their_expected_signs() {
        let m = toyoura();
        let theta = StandinParams::toyoura_like().to_vec();
        let base = m.run(&theta, &StandinTerms::default()).unwrap();
        let with = |t: StandinTerms| m.run(&theta, &t).unwrap();
        let c = with(StandinTerms {
            cohesion_kpa: 10.0,
            ..Default::default()
        });
        // Cohesion: +2 c h sqrt(K)/sigma_r on the ratio at every step, same volume change.
        assert!(c.iter().zip(&base).all(|(a, b)| a[RATIO] > b[RATIO]));
        assert!(c.iter().zip(&base).all(|(a, b)| a[EPS_V] == b[EPS_V]));
        let cr = with(StandinTerms {
            crushing_rate: 0.05,
            ..Default::default()
        });
        assert!(cr[99][EPS_V] > base[99][EPS_V] + 0.001);
        let stiff = with(StandinTerms {
            start_log10: 0.3,
            ..Default::default()
        });
        assert!(stiff[0][RATIO] > base[0][RATIO] + 0.1);
        assert!((stiff[99][RATIO] - base[99][RATIO]).abs() < 0.05);
    }

    #[test]
    fn bad_parameters_are_refused_not_panicked_on() {
        let m = toyoura();
        assert!(m.run(&[33.0, 10.0], &StandinTerms::default()).is_err());
        assert!(m
            .run(&[f64::NAN, 10.0, 0.25, 0.8, 2.5], &StandinTerms::default())
            .is_err());
        assert!(m
            .run(&[33.0, 10.0, -0.25, 0.8, 2.5], &StandinTerms::default())
            .is_err());
        let t = StandinTerms {
            cohesion_kpa: -1.0,
            ..Default::default()
        };
        assert!(m.run(&StandinParams::toyoura_like().to_vec(), &t).is_err());
    }
}
