//! Priors on the model parameters: independent uniform or log-uniform per parameter.
//!
//! A sampler draws points in the unit cube; [`Prior::from_unit`] maps them to parameters by the
//! inverse CDF of each marginal, so the prior density is 1 in unit coordinates. That is what
//! lets [`crate::filter::resample`] correct proposal weights in the unit cube.

use serde::{Deserialize, Serialize};

use super::FilterError;

/// Logit of a unit coordinate, `ln(u / (1 - u))`, with `u` clamped to [1e-12, 1 - 1e-12] (a
/// Halton point or a particle on a face of the cube stays finite).
pub fn logit(u: f64) -> f64 {
    let u = u.clamp(1e-12, 1.0 - 1e-12);
    (u / (1.0 - u)).ln()
}

/// Inverse of [`logit`]: `1 / (1 + e^-z)`.
pub fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

/// The shape of one parameter's prior.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PriorKind {
    /// Uniform on [lower, upper].
    Uniform,
    /// Uniform in ln(x) on [lower, upper] (lower > 0): equivalent to uniform log10(x).
    LogUniform,
}

/// One parameter's prior, in the parameter's own units (e.g. `young_pa` in Pa).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamPrior {
    pub name: String,
    pub kind: PriorKind,
    pub lower: f64,
    pub upper: f64,
}

impl ParamPrior {
    /// Check bounds: finite, lower < upper, and lower > 0 for a log-uniform prior.
    pub fn validate(&self) -> Result<(), FilterError> {
        let fail = |reason: String| {
            Err(FilterError::InvalidPrior {
                name: self.name.clone(),
                reason,
            })
        };
        if self.name.trim().is_empty() {
            return fail("the parameter name is empty".into());
        }
        if !self.lower.is_finite() || !self.upper.is_finite() {
            return fail(format!(
                "bounds must be finite numbers, got lower = {}, upper = {}",
                self.lower, self.upper
            ));
        }
        if self.lower >= self.upper {
            return fail(format!(
                "lower bound must be below the upper bound, got lower = {}, upper = {}",
                self.lower, self.upper
            ));
        }
        if self.kind == PriorKind::LogUniform && self.lower <= 0.0 {
            return fail(format!(
                "a log-uniform prior needs lower > 0, got lower = {} (use a uniform prior, or a \
                 positive lower bound)",
                self.lower
            ));
        }
        Ok(())
    }

    /// Inverse CDF: u in [0, 1] to the parameter value.
    fn value_at(&self, u: f64) -> f64 {
        let x = match self.kind {
            PriorKind::Uniform => self.lower + u * (self.upper - self.lower),
            PriorKind::LogUniform => (self.lower.ln() + u * (self.upper / self.lower).ln()).exp(),
        };
        // Rounding must not step outside the support the density is defined on.
        x.clamp(self.lower, self.upper)
    }

    /// CDF: parameter value to u in [0, 1] (values outside the bounds are clamped).
    fn unit_of(&self, x: f64) -> f64 {
        let u = match self.kind {
            PriorKind::Uniform => (x - self.lower) / (self.upper - self.lower),
            PriorKind::LogUniform => (x / self.lower).ln() / (self.upper / self.lower).ln(),
        };
        u.clamp(0.0, 1.0)
    }

    /// ln of the marginal density at x; `-inf` outside [lower, upper].
    pub fn ln_density(&self, x: f64) -> f64 {
        if !(self.lower..=self.upper).contains(&x) {
            return f64::NEG_INFINITY;
        }
        match self.kind {
            PriorKind::Uniform => -(self.upper - self.lower).ln(),
            PriorKind::LogUniform => -x.ln() - (self.upper / self.lower).ln().ln(),
        }
    }
}

/// A product prior over named parameters, validated on construction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Vec<ParamPrior>", into = "Vec<ParamPrior>")]
pub struct Prior {
    params: Vec<ParamPrior>,
}

impl TryFrom<Vec<ParamPrior>> for Prior {
    type Error = FilterError;
    fn try_from(params: Vec<ParamPrior>) -> Result<Self, FilterError> {
        Prior::new(params)
    }
}

impl From<Prior> for Vec<ParamPrior> {
    fn from(p: Prior) -> Self {
        p.params
    }
}

impl Prior {
    /// A prior over `params`; every bound is checked and names must be distinct.
    pub fn new(params: Vec<ParamPrior>) -> Result<Self, FilterError> {
        if params.is_empty() {
            return Err(FilterError::InvalidInput(
                "a prior needs at least one parameter".into(),
            ));
        }
        for (i, p) in params.iter().enumerate() {
            p.validate()?;
            if params[..i].iter().any(|q| q.name == p.name) {
                return Err(FilterError::InvalidPrior {
                    name: p.name.clone(),
                    reason: "the name appears twice".into(),
                });
            }
        }
        Ok(Prior { params })
    }

    /// Table 1 of Cheng et al. (2017), read as uniform on mean +/- stdev: log10(Ec [Pa]) in
    /// [7, 11] (here log-uniform `young_pa` in [1e7, 1e11] Pa), `nu_c` in [0, 0.5],
    /// `beta_m` in [0, 1], `eta_m` in [0, 1], `friction_deg` in [0, 60].
    pub fn cheng2017() -> Self {
        let p = |name: &str, kind, lower, upper| ParamPrior {
            name: name.into(),
            kind,
            lower,
            upper,
        };
        Prior {
            params: vec![
                p("young_pa", PriorKind::LogUniform, 1e7, 1e11),
                p("nu_c", PriorKind::Uniform, 0.0, 0.5),
                p("beta_m", PriorKind::Uniform, 0.0, 1.0),
                p("eta_m", PriorKind::Uniform, 0.0, 1.0),
                p("friction_deg", PriorKind::Uniform, 0.0, 60.0),
            ],
        }
    }

    /// The parameters, in order.
    pub fn params(&self) -> &[ParamPrior] {
        &self.params
    }

    /// Number of parameters.
    pub fn dim(&self) -> usize {
        self.params.len()
    }

    /// Parameter names, in order.
    pub fn names(&self) -> Vec<String> {
        self.params.iter().map(|p| p.name.clone()).collect()
    }

    fn check_len(&self, what: &str, got: usize) -> Result<(), FilterError> {
        if got != self.dim() {
            return Err(FilterError::DimensionMismatch {
                what: what.into(),
                expected: self.dim(),
                got,
            });
        }
        Ok(())
    }

    /// Map a point of the unit cube to parameter values (inverse CDF per parameter).
    pub fn from_unit(&self, unit: &[f64]) -> Result<Vec<f64>, FilterError> {
        self.check_len("unit-cube point", unit.len())?;
        if let Some((i, u)) = unit
            .iter()
            .enumerate()
            .find(|(_, u)| !(0.0..=1.0).contains(*u))
        {
            return Err(FilterError::InvalidInput(format!(
                "unit-cube coordinate {i} ('{}') must be in [0, 1], got {u}",
                self.params[i].name
            )));
        }
        Ok(self
            .params
            .iter()
            .zip(unit)
            .map(|(p, &u)| p.value_at(u))
            .collect())
    }

    /// Map parameter values back to the unit cube (CDF per parameter; clamped to [0, 1]).
    pub fn to_unit(&self, theta: &[f64]) -> Result<Vec<f64>, FilterError> {
        self.check_len("parameter vector", theta.len())?;
        if let Some((i, x)) = theta.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(FilterError::InvalidInput(format!(
                "parameter '{}' is not a finite number: {x}",
                self.params[i].name
            )));
        }
        Ok(self
            .params
            .iter()
            .zip(theta)
            .map(|(p, &x)| p.unit_of(x))
            .collect())
    }

    /// Map a whole ensemble of unit-cube points.
    pub fn map_unit_samples(&self, unit: &[Vec<f64>]) -> Result<Vec<Vec<f64>>, FilterError> {
        unit.iter().map(|u| self.from_unit(u)).collect()
    }

    /// ln of the joint prior density at `theta` (in parameter units); `-inf` outside the box.
    pub fn ln_density(&self, theta: &[f64]) -> Result<f64, FilterError> {
        self.check_len("parameter vector", theta.len())?;
        Ok(self
            .params
            .iter()
            .zip(theta)
            .map(|(p, &x)| p.ln_density(x))
            .sum())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two() -> Prior {
        Prior::new(vec![
            ParamPrior {
                name: "a".into(),
                kind: PriorKind::Uniform,
                lower: -1.0,
                upper: 3.0,
            },
            ParamPrior {
                name: "young_pa".into(),
                kind: PriorKind::LogUniform,
                lower: 1e7,
                upper: 1e11,
            },
        ])
        .unwrap()
    }

    #[test]
    fn from_unit_maps_corners_midpoints_and_inverts() {
        let p = two();
        let close = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .all(|(x, y)| (x - y).abs() <= 1e-14 * y.abs())
        };
        assert!(close(&p.from_unit(&[0.0, 0.0]).unwrap(), &[-1.0, 1e7]));
        // the corners stay inside the support despite rounding in exp(ln)
        let hi = p.from_unit(&[1.0, 1.0]).unwrap();
        assert!(close(&hi, &[3.0, 1e11]) && hi[1] <= 1e11);
        assert!(p.ln_density(&hi).unwrap().is_finite());
        let mid = p.from_unit(&[0.5, 0.5]).unwrap();
        assert!((mid[0] - 1.0).abs() < 1e-15);
        // log-uniform midpoint is the geometric mean: 1e9
        assert!((mid[1] / 1e9 - 1.0).abs() < 1e-12);
        let q = p.from_unit(&[0.25, 0.75]).unwrap();
        assert!((q[1] / 1e10 - 1.0).abs() < 1e-12);
        let back = p.to_unit(&q).unwrap();
        assert!((back[0] - 0.25).abs() < 1e-15 && (back[1] - 0.75).abs() < 1e-12);
    }

    #[test]
    fn densities_integrate_to_one_and_vanish_outside() {
        let p = two();
        // uniform: 1/4 inside; log-uniform: 1/(x ln(1e4))
        let ld = p.ln_density(&[0.0, 1e9]).unwrap();
        let expect = -(4f64.ln()) - (1e9f64.ln() + (1e4f64.ln()).ln());
        assert!((ld - expect).abs() < 1e-12);
        assert_eq!(p.ln_density(&[3.5, 1e9]).unwrap(), f64::NEG_INFINITY);
        assert_eq!(p.ln_density(&[0.0, 1e6]).unwrap(), f64::NEG_INFINITY);
        // numerical integral of the log-uniform marginal on a log grid equals 1
        let m = &p.params()[1];
        let n = 20_000;
        let (a, b) = (m.lower.ln(), m.upper.ln());
        let h = (b - a) / n as f64;
        let integral: f64 = (0..n)
            .map(|i| {
                let x = (a + (i as f64 + 0.5) * h).exp();
                m.ln_density(x).exp() * x * h // dx = x d(ln x)
            })
            .sum();
        assert!((integral - 1.0).abs() < 1e-9, "{integral}");
    }

    #[test]
    fn validation_rejects_bad_bounds_with_clear_messages() {
        let bad = |kind, lower, upper| {
            Prior::new(vec![ParamPrior {
                name: "mu".into(),
                kind,
                lower,
                upper,
            }])
            .unwrap_err()
            .to_string()
        };
        assert!(bad(PriorKind::Uniform, 2.0, 1.0).contains("lower bound must be below"));
        assert!(bad(PriorKind::Uniform, 1.0, 1.0).contains("lower bound must be below"));
        assert!(bad(PriorKind::LogUniform, 0.0, 1.0).contains("log-uniform prior needs lower > 0"));
        assert!(bad(PriorKind::Uniform, f64::NAN, 1.0).contains("finite"));
        let dup = Prior::new(vec![
            ParamPrior {
                name: "a".into(),
                kind: PriorKind::Uniform,
                lower: 0.0,
                upper: 1.0,
            };
            2
        ]);
        assert!(dup.unwrap_err().to_string().contains("appears twice"));
    }

    #[test]
    fn bad_points_are_errors_not_panics() {
        let p = two();
        assert!(p.from_unit(&[0.5]).is_err());
        assert!(p
            .from_unit(&[0.5, 1.5])
            .unwrap_err()
            .to_string()
            .contains("young_pa"));
        assert!(p.from_unit(&[f64::NAN, 0.5]).is_err());
        assert!(p.ln_density(&[0.0]).is_err());
    }

    #[test]
    fn serde_round_trip_validates() {
        let p = Prior::cheng2017();
        let s = serde_json::to_string(&p).unwrap();
        let q: Prior = serde_json::from_str(&s).unwrap();
        assert_eq!(p, q);
        let bad = s.replace("1e7", "-1.0").replace("10000000.0", "-1.0");
        assert!(serde_json::from_str::<Prior>(&bad).is_err());
    }
}
