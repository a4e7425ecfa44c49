//! The models diagnose works on: a base model that maps parameters to histories
//! ([`DiagnosableModel`]) and the same model with catalogue mechanisms added
//! ([`ExtendedModel`]), whose parameters are the base ones followed by the mechanisms' own.
//!
//! Measurement-level mechanisms are applied to the base model's history, so they need no
//! model rerun; model-level ones are passed to the model, which must implement them.

use super::layout::TestLayout;
use super::mechanisms::{self, catalogue_index, check_values, Level, Mechanism};
use super::standin::{StandinModel, StandinTerms, BASE_PARAM_NAMES};
use super::DiagnoseError;

/// A base model diagnose can extend: histories are rows (loading steps of `layout()`) x
/// [stress ratio, eps_v].
pub trait DiagnosableModel: Sync {
    /// Base parameter names, in order.
    fn base_param_names(&self) -> Vec<String>;
    /// The tests the history covers.
    fn layout(&self) -> &TestLayout;
    /// Whether the model implements the model-level catalogue mechanism `name`.
    fn supports(&self, name: &str) -> bool;
    /// Catalogue mechanisms already part of this model (an extended model's).
    fn mechanisms_included(&self) -> Vec<String> {
        Vec::new()
    }
    /// The recalibration of base + model-level mechanisms when the model is not rerun by
    /// diagnose itself (the DEM); None: diagnose reruns it, or only measurement-level
    /// mechanisms are tried.
    fn recalibration_port(&self) -> Option<&dyn super::extend::RecalibrationPort> {
        None
    }
    /// Runs the model with base parameters `theta` and model-level terms (mechanism name,
    /// values); an empty `terms` is the base model.
    fn simulate_model(
        &self,
        theta: &[f64],
        terms: &[(&str, &[f64])],
    ) -> Result<Vec<Vec<f64>>, DiagnoseError>;
}

impl DiagnosableModel for StandinModel {
    fn base_param_names(&self) -> Vec<String> {
        BASE_PARAM_NAMES.iter().map(|s| s.to_string()).collect()
    }

    fn layout(&self) -> &TestLayout {
        StandinModel::layout(self)
    }

    fn supports(&self, name: &str) -> bool {
        matches!(
            name,
            "cohesion" | "crushing" | "start_stiffness" | "rolling_resistance"
        )
    }

    fn simulate_model(
        &self,
        theta: &[f64],
        terms: &[(&str, &[f64])],
    ) -> Result<Vec<Vec<f64>>, DiagnoseError> {
        let mut t = StandinTerms::default();
        for (name, phi) in terms {
            let m = mechanisms::find(name)?;
            check_values(m, phi)?;
            match *name {
                "cohesion" => t.cohesion_kpa = phi[0],
                "crushing" => t.crushing_rate = phi[0],
                "start_stiffness" => t.start_log10 = phi[0],
                "rolling_resistance" => t.rolling_dphi_deg = phi[0],
                other => {
                    return Err(DiagnoseError::InvalidInput(format!(
                        "the stand-in does not implement mechanism '{other}'"
                    )))
                }
            }
        }
        self.run(theta, &t)
    }
}

/// A base model with some of its parameters held at known values (e.g. a quantity measured
/// by another test, or a contact law without the freedom the full model has); the remaining
/// parameters, in order, are this model's.
pub struct FixedParams<'a> {
    inner: &'a dyn DiagnosableModel,
    /// (index in the inner model's parameters, value), sorted by index.
    fixed: Vec<(usize, f64)>,
}

impl<'a> FixedParams<'a> {
    /// `inner` with the parameters called `fixed` (name, value) held.
    pub fn new(
        inner: &'a dyn DiagnosableModel,
        fixed: &[(&str, f64)],
    ) -> Result<Self, DiagnoseError> {
        let names = inner.base_param_names();
        let mut idx = Vec::new();
        for (name, v) in fixed {
            let i = names.iter().position(|n| n == name).ok_or_else(|| {
                DiagnoseError::InvalidInput(format!(
                    "cannot fix '{name}': the model's parameters are {names:?}"
                ))
            })?;
            if !v.is_finite() || idx.iter().any(|(j, _)| *j == i) {
                return Err(DiagnoseError::InvalidInput(format!(
                    "parameter '{name}' fixed twice or to a non-finite value"
                )));
            }
            idx.push((i, *v));
        }
        idx.sort_by_key(|(i, _)| *i);
        Ok(FixedParams { inner, fixed: idx })
    }

    fn full(&self, theta: &[f64]) -> Result<Vec<f64>, DiagnoseError> {
        let n = self.inner.base_param_names().len();
        if theta.len() + self.fixed.len() != n {
            return Err(DiagnoseError::InvalidInput(format!(
                "expected {} free parameters, got {}",
                n - self.fixed.len(),
                theta.len()
            )));
        }
        let mut free = theta.iter();
        Ok((0..n)
            .map(|i| match self.fixed.iter().find(|(j, _)| *j == i) {
                Some((_, v)) => *v,
                None => free.next().copied().unwrap_or(f64::NAN),
            })
            .collect())
    }
}

impl DiagnosableModel for FixedParams<'_> {
    fn base_param_names(&self) -> Vec<String> {
        self.inner
            .base_param_names()
            .into_iter()
            .enumerate()
            .filter(|(i, _)| !self.fixed.iter().any(|(j, _)| j == i))
            .map(|(_, n)| n)
            .collect()
    }

    fn layout(&self) -> &TestLayout {
        self.inner.layout()
    }

    fn supports(&self, name: &str) -> bool {
        self.inner.supports(name)
    }

    fn mechanisms_included(&self) -> Vec<String> {
        self.inner.mechanisms_included()
    }

    fn simulate_model(
        &self,
        theta: &[f64],
        terms: &[(&str, &[f64])],
    ) -> Result<Vec<Vec<f64>>, DiagnoseError> {
        self.inner.simulate_model(&self.full(theta)?, terms)
    }
}

/// A base model plus catalogue mechanisms. Parameters: base, then each mechanism's in
/// catalogue order.
pub struct ExtendedModel<'a> {
    base: &'a dyn DiagnosableModel,
    mechanisms: Vec<&'static dyn Mechanism>,
}

impl<'a> ExtendedModel<'a> {
    /// `base` with the mechanisms called `names` (any order; applied in catalogue order).
    pub fn new(base: &'a dyn DiagnosableModel, names: &[&str]) -> Result<Self, DiagnoseError> {
        let mut list: Vec<&'static dyn Mechanism> = Vec::new();
        for n in names {
            let m = mechanisms::find(n)?;
            if list.iter().any(|x| x.name() == m.name())
                || base.mechanisms_included().iter().any(|x| x == n)
            {
                return Err(DiagnoseError::InvalidInput(format!(
                    "mechanism '{n}' given twice or already in the model"
                )));
            }
            if m.level() == Level::Model && !base.supports(n) {
                return Err(DiagnoseError::InvalidInput(format!(
                    "mechanism '{n}' needs a model rerun and this model does not implement it"
                )));
            }
            list.push(m);
        }
        list.sort_by_key(|m| catalogue_index(m.name()));
        Ok(ExtendedModel {
            base,
            mechanisms: list,
        })
    }

    /// The base model.
    pub fn base(&self) -> &'a dyn DiagnosableModel {
        self.base
    }

    /// The mechanisms added, in catalogue order.
    pub fn mechanisms(&self) -> &[&'static dyn Mechanism] {
        &self.mechanisms
    }

    /// Names of the mechanisms added.
    pub fn mechanism_names(&self) -> Vec<String> {
        self.mechanisms
            .iter()
            .map(|m| m.name().to_string())
            .collect()
    }

    /// Number of base parameters.
    pub fn n_base(&self) -> usize {
        self.base.base_param_names().len()
    }

    /// All parameter names: base, then `mechanism.param`.
    pub fn param_names(&self) -> Vec<String> {
        let mut names = self.base.base_param_names();
        for m in &self.mechanisms {
            names.extend(m.full_param_names());
        }
        names
    }

    /// Observable names of the history.
    pub fn observable_names(&self) -> Vec<String> {
        vec!["stress_ratio".into(), "eps_v".into()]
    }

    /// The layout of the history.
    pub fn layout(&self) -> &TestLayout {
        self.base.layout()
    }

    fn split<'t>(&self, theta: &'t [f64]) -> Result<(&'t [f64], Vec<&'t [f64]>), DiagnoseError> {
        let n_base = self.n_base();
        let expected = self.param_names().len();
        if theta.len() != expected {
            return Err(DiagnoseError::InvalidInput(format!(
                "extended model: expected {expected} parameters {:?}, got {}",
                self.param_names(),
                theta.len()
            )));
        }
        let mut parts = Vec::with_capacity(self.mechanisms.len());
        let mut at = n_base;
        for m in &self.mechanisms {
            let k = m.params().len();
            parts.push(&theta[at..at + k]);
            at += k;
        }
        Ok((&theta[..n_base], parts))
    }

    /// The measured history at full parameter vector `theta`.
    pub fn simulate(&self, theta: &[f64]) -> Result<Vec<Vec<f64>>, DiagnoseError> {
        let (base_theta, parts) = self.split(theta)?;
        let terms: Vec<(&str, &[f64])> = self
            .mechanisms
            .iter()
            .zip(&parts)
            .filter(|(m, _)| m.level() == Level::Model)
            .map(|(m, p)| (m.name(), *p))
            .collect();
        let mut history = self.base.simulate_model(base_theta, &terms)?;
        self.apply_measurement(&parts, &mut history)?;
        Ok(history)
    }

    fn apply_measurement(
        &self,
        parts: &[&[f64]],
        history: &mut [Vec<f64>],
    ) -> Result<(), DiagnoseError> {
        super::layout::check_history(history, self.layout(), 2, "model history")?;
        for (m, p) in self.mechanisms.iter().zip(parts) {
            if m.level() == Level::Measurement {
                m.apply_measurement(p, self.layout(), history)?;
            }
        }
        Ok(())
    }
}

/// An extended model is itself a base model, so forward selection can add one more
/// mechanism to it.
impl DiagnosableModel for ExtendedModel<'_> {
    fn base_param_names(&self) -> Vec<String> {
        self.param_names()
    }

    fn layout(&self) -> &TestLayout {
        self.base.layout()
    }

    fn supports(&self, name: &str) -> bool {
        self.base.supports(name) && !self.mechanisms.iter().any(|m| m.name() == name)
    }

    fn mechanisms_included(&self) -> Vec<String> {
        let mut all = self.base.mechanisms_included();
        all.extend(self.mechanism_names());
        all
    }

    fn simulate_model(
        &self,
        theta: &[f64],
        terms: &[(&str, &[f64])],
    ) -> Result<Vec<Vec<f64>>, DiagnoseError> {
        let (base_theta, parts) = self.split(theta)?;
        let mut all: Vec<(&str, &[f64])> = terms.to_vec();
        for (m, p) in self.mechanisms.iter().zip(&parts) {
            if m.level() == Level::Model {
                all.push((m.name(), p));
            }
        }
        let mut history = self.base.simulate_model(base_theta, &all)?;
        self.apply_measurement(&parts, &mut history)?;
        Ok(history)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnose::standin::StandinParams;

    #[test]
    fn null_extension_reproduces_the_base_model_bit_for_bit() {
        let base = StandinModel::new(TestLayout::toyoura_02()).unwrap();
        let theta = StandinParams::toyoura_like().to_vec();
        let reference = base.run(&theta, &StandinTerms::default()).unwrap();
        let names: Vec<&str> = mechanisms::catalogue()
            .iter()
            .filter(|m| m.level() == Level::Measurement || base.supports(m.name()))
            .map(|m| m.name())
            .collect();
        let ext = ExtendedModel::new(&base, &names).unwrap();
        let mut full = theta.clone();
        for m in ext.mechanisms() {
            full.extend(m.null_values());
        }
        assert_eq!(ext.param_names().len(), full.len());
        assert_eq!(ext.simulate(&full).unwrap(), reference);
    }

    #[test]
    fn extension_refuses_what_it_cannot_run() {
        let base = StandinModel::new(TestLayout::toyoura_02()).unwrap();
        assert!(ExtendedModel::new(&base, &["no_such"]).is_err());
        assert!(ExtendedModel::new(&base, &["membrane", "membrane"]).is_err());
        let ext = ExtendedModel::new(&base, &["membrane"]).unwrap();
        assert!(ext.simulate(&[33.0]).is_err());
        let theta = StandinParams::toyoura_like().to_vec();
        let mut bad = theta.clone();
        bad.push(7.0); // outside [0, 0.5]
        assert!(ext.simulate(&bad).is_err());
        // Forward selection: the extended model can be extended again, not twice the same.
        let fixed = FixedParams::new(&base, &[("dphi_peak_deg", 12.0)]).unwrap();
        assert_eq!(fixed.base_param_names().len(), 4);
        let mut four = theta.clone();
        four.remove(1);
        assert_eq!(
            fixed.simulate_model(&four, &[]).unwrap(),
            base.simulate_model(&theta, &[]).unwrap()
        );
        assert!(fixed.simulate_model(&theta, &[]).is_err());
        assert!(FixedParams::new(&base, &[("nope", 1.0)]).is_err());
        let twice = ExtendedModel::new(&ext, &["compliance"]).unwrap();
        assert_eq!(twice.param_names().len(), 7);
        assert!(ExtendedModel::new(&ext, &["membrane"]).is_err());
        assert!(ExtendedModel::new(&twice, &["membrane"]).is_err());
    }
}
