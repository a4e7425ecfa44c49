//! What a recording's rows are: one or more drained triaxial tests (segments) laid end to end,
//! each loaded in equal axial-strain steps at one confining stress, and which observable
//! columns hold the stress ratio and the volumetric strain.

use serde::{Deserialize, Serialize};

use super::DiagnoseError;

/// One drained triaxial test: `n_steps` loading steps of `axial_strain_step` (a fraction, e.g.
/// 0.00085 for 0.085 %) at confining stress `confining_pa`. Row k (1-based) of the segment lies
/// at axial strain `k * axial_strain_step`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// A short name for reports, e.g. "0.2 MPa".
    pub label: String,
    /// Radial (cell) effective stress, held constant during shear, in Pa.
    pub confining_pa: f64,
    /// Axial strain increment per loading step (fraction, compression positive).
    pub axial_strain_step: f64,
    /// Number of loading steps recorded.
    pub n_steps: usize,
}

impl Segment {
    /// Axial strain (fraction) at 1-based step `k` of this segment.
    pub fn axial_strain(&self, k: usize) -> f64 {
        k as f64 * self.axial_strain_step
    }
}

/// The rows of a history: the segments in order, row 0 being step 1 of the first segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestLayout {
    pub segments: Vec<Segment>,
}

impl TestLayout {
    /// One test of `n_steps` steps of `axial_strain_step` at `confining_pa`.
    pub fn single(confining_pa: f64, axial_strain_step: f64, n_steps: usize) -> Self {
        TestLayout {
            segments: vec![Segment {
                label: format!("{:.2} MPa", confining_pa / 1e6),
                confining_pa,
                axial_strain_step,
                n_steps,
            }],
        }
    }

    /// The paper's 0.2 MPa Toyoura set-up: 100 steps of 0.085 %.
    pub fn toyoura_02() -> Self {
        TestLayout::single(0.2e6, 0.00085, 100)
    }

    /// Checks every segment is usable.
    pub fn validate(&self) -> Result<(), DiagnoseError> {
        if self.segments.is_empty() {
            return Err(DiagnoseError::InvalidInput(
                "test layout: expected at least one segment".into(),
            ));
        }
        for s in &self.segments {
            if !(s.confining_pa.is_finite() && s.confining_pa > 0.0) {
                return Err(DiagnoseError::InvalidInput(format!(
                    "segment '{}': confining stress must be positive and finite, got {} Pa",
                    s.label, s.confining_pa
                )));
            }
            if !(s.axial_strain_step.is_finite() && s.axial_strain_step > 0.0) {
                return Err(DiagnoseError::InvalidInput(format!(
                    "segment '{}': axial strain step must be positive, got {}",
                    s.label, s.axial_strain_step
                )));
            }
            if s.n_steps < 4 {
                return Err(DiagnoseError::InvalidInput(format!(
                    "segment '{}': expected at least 4 loading steps, got {}",
                    s.label, s.n_steps
                )));
            }
        }
        Ok(())
    }

    /// Total number of rows over all segments.
    pub fn n_rows(&self) -> usize {
        self.segments.iter().map(|s| s.n_steps).sum()
    }

    /// Row range (start..end) of segment `i`.
    pub fn rows_of(&self, i: usize) -> std::ops::Range<usize> {
        let start: usize = self.segments[..i].iter().map(|s| s.n_steps).sum();
        start..start + self.segments[i].n_steps
    }

    /// (segment index, 1-based step within the segment) of a row.
    pub fn locate_row(&self, row: usize) -> Option<(usize, usize)> {
        let mut start = 0;
        for (i, s) in self.segments.iter().enumerate() {
            if row < start + s.n_steps {
                return Some((i, row - start + 1));
            }
            start += s.n_steps;
        }
        None
    }
}

/// Observable names diagnose recognises for the stress ratio sigma_a/sigma_r.
pub const STRESS_RATIO_NAMES: [&str; 3] = ["stress_ratio", "sigma_a/sigma_r", "s33_over_s11"];
/// Observable names diagnose recognises for the volumetric strain (fraction, compression +).
pub const EPS_V_NAMES: [&str; 3] = ["eps_v", "e_v", "volumetric_strain"];

/// Column indices of the two observables the diagnosis works on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Columns {
    pub stress_ratio: usize,
    pub eps_v: usize,
    /// Number of observable columns in a row.
    pub n_obs: usize,
}

impl Columns {
    /// Finds the stress-ratio and volumetric-strain columns among a model's observable names.
    pub fn find(names: &[String]) -> Result<Columns, DiagnoseError> {
        let pick = |accepted: &[&str]| names.iter().position(|n| accepted.contains(&n.as_str()));
        let stress_ratio = pick(&STRESS_RATIO_NAMES).ok_or_else(|| {
            DiagnoseError::InvalidInput(format!(
                "observables {names:?}: expected one named one of {STRESS_RATIO_NAMES:?}"
            ))
        })?;
        let eps_v = pick(&EPS_V_NAMES).ok_or_else(|| {
            DiagnoseError::InvalidInput(format!(
                "observables {names:?}: expected one named one of {EPS_V_NAMES:?}"
            ))
        })?;
        Ok(Columns {
            stress_ratio,
            eps_v,
            n_obs: names.len(),
        })
    }
}

/// Checks a history has `layout.n_rows()` finite rows of `n_obs` values.
pub fn check_history(
    history: &[Vec<f64>],
    layout: &TestLayout,
    n_obs: usize,
    what: &str,
) -> Result<(), DiagnoseError> {
    if history.len() != layout.n_rows() {
        return Err(DiagnoseError::InvalidInput(format!(
            "{what}: expected {} rows (loading steps), got {}",
            layout.n_rows(),
            history.len()
        )));
    }
    for (i, row) in history.iter().enumerate() {
        if row.len() != n_obs {
            return Err(DiagnoseError::InvalidInput(format!(
                "{what}: row {i} has {} values, expected {n_obs}",
                row.len()
            )));
        }
        if row.iter().any(|v| !v.is_finite()) {
            return Err(DiagnoseError::InvalidInput(format!(
                "{what}: row {i} holds a non-finite value"
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_and_segments_round_trip() {
        let mut l = TestLayout::toyoura_02();
        l.segments.push(Segment {
            label: "0.5 MPa".into(),
            confining_pa: 0.5e6,
            axial_strain_step: 0.001,
            n_steps: 50,
        });
        assert_eq!(l.n_rows(), 150);
        assert_eq!(l.rows_of(1), 100..150);
        assert_eq!(l.locate_row(0), Some((0, 1)));
        assert_eq!(l.locate_row(100), Some((1, 1)));
        assert_eq!(l.locate_row(149), Some((1, 50)));
        assert_eq!(l.locate_row(150), None);
        assert!((l.segments[0].axial_strain(100) - 0.085).abs() < 1e-12);
    }

    #[test]
    fn columns_found_by_name_or_refused() {
        let names: Vec<String> = ["eps_r", "sigma_a/sigma_r", "eps_v"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let c = Columns::find(&names).unwrap();
        assert_eq!((c.stress_ratio, c.eps_v, c.n_obs), (1, 2, 3));
        let bad = vec!["q".to_string()];
        assert!(Columns::find(&bad).is_err());
    }

    #[test]
    fn bad_layouts_are_refused() {
        assert!(TestLayout { segments: vec![] }.validate().is_err());
        assert!(TestLayout::single(-1.0, 0.001, 10).validate().is_err());
        assert!(TestLayout::single(1e5, 0.0, 10).validate().is_err());
        assert!(TestLayout::single(1e5, 0.001, 2).validate().is_err());
        assert!(TestLayout::toyoura_02().validate().is_ok());
    }
}
