//! Plain inputs of the figures and the report: numbers and strings only, filled by the caller
//! from the stage files. Units are in the field names or stated in the doc comments.
//!
//! Conventions: strains in percent (as the figures show them), compression positive; the
//! parameter values in the units of [`ParamInfo::unit`] (Ec in Pa, mu in degrees, ...), not
//! log-transformed: a log axis is asked for with [`ParamInfo::log_axis`]. NaN in a per-step
//! series means "no value at this step" and leaves a gap.

use super::PlotError;

mod report;
pub use report::*;

/// One calibrated parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamInfo {
    /// Short name as the user knows it, e.g. "Ec", "mu".
    pub name: String,
    /// Unit for axis labels, e.g. "Pa", "deg", "-".
    pub unit: String,
    /// Draw on a base-10 log axis (for a log-uniform prior such as Ec's).
    pub log_axis: bool,
    /// Prior bounds (lower, upper) in the parameter's unit; fix the axis ranges when given.
    pub bounds: Option<(f64, f64)>,
}

impl ParamInfo {
    /// "name [unit]" for axis labels.
    pub fn label(&self) -> String {
        if self.unit.is_empty() {
            self.name.clone()
        } else {
            format!("{} [{}]", self.name, self.unit)
        }
    }
}

/// The filter's summary of one loading step of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct StepRecord {
    /// Loading step number (1 = first axial increment).
    pub step: u32,
    /// Axial strain reached at this step [%].
    pub axial_strain_pct: f64,
    /// Weighted mean of each parameter (order of [`RunData::params`]).
    pub mean: Vec<f64>,
    /// Weighted standard deviation of each parameter.
    pub std: Vec<f64>,
    /// Effective sample size after this step's update, in particles.
    pub ess: f64,
    /// ln p(y_t | y_1:t-1), this step's increment of the log evidence.
    pub log_evidence_increment: f64,
    /// DEM time steps spent on this loading step, summed over all particles (None if unknown).
    pub dem_steps: Option<u64>,
    /// Wall-clock time of this loading step's shear stage, in seconds (None if unknown).
    pub wall_time_s: Option<f64>,
}

/// The ensemble at one loading step: every particle's parameters and weight.
#[derive(Clone, Debug, PartialEq)]
pub struct PosteriorSnapshot {
    /// Loading step whose weights these are.
    pub step: u32,
    /// `values[particle][parameter]`, in the parameters' units.
    pub values: Vec<Vec<f64>>,
    /// One weight per particle (normalised or not; NaN or negative is an error).
    pub weights: Vec<f64>,
}

/// One observable of Figure 3: the recording, the best particles and the ensemble band.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservableFit {
    /// Name for the axis label, e.g. "stress ratio σa/σr", "volumetric strain εv".
    pub name: String,
    /// Unit, e.g. "-", "%".
    pub unit: String,
    /// The recording at each step of [`FitCurves::axial_strain_pct`] (NaN = masked).
    pub recorded: Vec<f64>,
    /// Lower edge of the weighted band at each step (see [`FitCurves::band_levels`]).
    pub band_low: Vec<f64>,
    /// Upper edge of the weighted band at each step.
    pub band_high: Vec<f64>,
    /// The curve of each particle of [`FitCurves::top_particles`], same order; a curve may be
    /// shorter than the recording (a partial run) or hold NaN (a failed step).
    pub top: Vec<Vec<f64>>,
}

/// A particle shown in Figure 3.
#[derive(Clone, Debug, PartialEq)]
pub struct RankedParticle {
    /// Index of the particle in the ensemble.
    pub index: usize,
    /// Its normalised weight at [`FitCurves::weights_step`].
    pub weight: f64,
}

/// Figure 3's data for one run.
#[derive(Clone, Debug, PartialEq)]
pub struct FitCurves {
    /// Loading step whose weights ranked the particles and weighted the band.
    pub weights_step: u32,
    /// Axial strain of each recorded step [%] (x of every curve).
    pub axial_strain_pct: Vec<f64>,
    /// Quantile levels of the band, e.g. (0.05, 0.95).
    pub band_levels: (f64, f64),
    /// The top-k particles by weight, best first.
    pub top_particles: Vec<RankedParticle>,
    /// One entry per observable (stress ratio, volumetric strain, ...).
    pub observables: Vec<ObservableFit>,
    /// The tests of a joint calibration, each a range of the steps above drawn in panels
    /// of its own (empty: one test, every step).
    pub tests: Vec<FitTest>,
}

/// One test of a joint calibration in Figure 3: its label and its steps (0-based rows of
/// [`FitCurves::axial_strain_pct`]).
#[derive(Clone, Debug, PartialEq)]
pub struct FitTest {
    pub label: String,
    pub rows: std::ops::Range<usize>,
}

/// Everything drawn for one calibration run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunData {
    /// Legend label, e.g. "CL, 1000 grains".
    pub name: String,
    /// The calibrated parameters.
    pub params: Vec<ParamInfo>,
    /// Number of particles in the ensemble.
    pub n_particles: usize,
    /// One record per loading step reached so far, in step order.
    pub steps: Vec<StepRecord>,
    /// Ensembles at chosen steps (Figure 2); the last one is the "final posterior" of the
    /// corner plot.
    pub snapshots: Vec<PosteriorSnapshot>,
    /// Figure 3's curves, when the run's trajectories were read.
    pub fit: Option<FitCurves>,
    /// The passes of an iterative calibration, when it has run more than one.
    pub iterations: Option<IterationData>,
    /// Where each test after the first of a joint calibration starts: its first loading
    /// step and its label, marked on the per-step figures (empty: one test).
    pub test_starts: Vec<(u32, String)>,
}

/// One pass of an iterative calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct PassPoint {
    pub iteration: usize,
    /// Wall seconds of the calibration up to the end of this pass.
    pub cumulative_wall_s: f64,
    /// RMSE of the best particle so far: [stress ratio, eps_v in %].
    pub best_rmse: [f64; 2],
    /// ESS and ln evidence of the pooled posterior after this pass.
    pub ess: f64,
    pub log_evidence: f64,
}

/// A particle of the pooled posterior.
#[derive(Clone, Debug, PartialEq)]
pub struct PooledParticle {
    pub iteration: usize,
    /// Its index in its pass.
    pub index: usize,
    /// Parameters in the units of [`RunData::params`].
    pub values: Vec<f64>,
    /// Final normalised weight.
    pub weight: f64,
    /// It ran every loading step (not failed, not pruned).
    pub finished: bool,
}

/// A point to draw beside the passes, e.g. the incumbent workflow's result at a budget.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferencePoint {
    pub label: String,
    pub wall_s: f64,
    /// [stress ratio, eps_v in %].
    pub rmse: [f64; 2],
}

/// The passes of an iterative calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct IterationData {
    pub passes: Vec<PassPoint>,
    pub particles: Vec<PooledParticle>,
    pub references: Vec<ReferencePoint>,
}

/// Before/after overlay of a diagnosis: the recording, the base calibration and the
/// recalibration with the added physics.
#[derive(Clone, Debug, PartialEq)]
pub struct OverlayData {
    /// Figure title, e.g. "Toyoura 0.2 MPa: CL vs CL + localisation".
    pub title: String,
    /// Axial strain of each step [%].
    pub axial_strain_pct: Vec<f64>,
    /// Legend label of the base model's best fit.
    pub before_label: String,
    /// Legend label of the extended model's best fit.
    pub after_label: String,
    /// What the band about the base model's curve is, e.g. "5-95 % of 8 particles run"
    /// (used when an observable has `before_band`).
    pub band_label: String,
    /// One panel per observable.
    pub observables: Vec<OverlayObservable>,
    /// Axial-strain ranges [%] the diagnosis flagged, shaded in every panel.
    pub flagged_ranges_pct: Vec<(f64, f64)>,
}

/// One observable of an overlay.
#[derive(Clone, Debug, PartialEq)]
pub struct OverlayObservable {
    /// Name for the axis label.
    pub name: String,
    /// Unit.
    pub unit: String,
    /// The recording.
    pub recorded: Vec<f64>,
    /// The base model's prediction (best particle or weighted mean).
    pub before: Vec<f64>,
    /// The extended model's prediction, when a recalibration was run.
    pub after: Option<Vec<f64>>,
    /// A band about the base model's curve (lower, upper), e.g. a prediction's 5-95 %.
    pub before_band: Option<(Vec<f64>, Vec<f64>)>,
}

/// The residual map: signed mean bias (simulation minus recording) in noise units for each
/// observable and loading regime.
#[derive(Clone, Debug, PartialEq)]
pub struct ResidualMap {
    /// Title, e.g. "before: CL".
    pub title: String,
    /// Row labels (observables).
    pub observables: Vec<String>,
    /// Column labels (regimes), e.g. "I small strain (1-8)".
    pub regimes: Vec<String>,
    /// `bias_sigma[observable][regime]`, signed, in units of the noise std; NaN = empty block.
    pub bias_sigma: Vec<Vec<f64>>,
    /// `flagged[observable][regime]`: blocks the adequacy gate flagged (empty = none flagged).
    pub flagged: Vec<Vec<bool>>,
}

fn check_len(figure: &str, what: &str, got: usize, expected: usize) -> Result<(), PlotError> {
    if got == expected {
        Ok(())
    } else {
        Err(PlotError::invalid(
            figure,
            format!("{what} has {got} entries; expected {expected}"),
        ))
    }
}

impl RunData {
    /// Checks the shapes the figures rely on; the message names the run and the field.
    pub fn validate(&self) -> Result<(), PlotError> {
        let fig = format!("run '{}'", self.name);
        if self.params.is_empty() {
            return Err(PlotError::invalid(
                &fig,
                "no parameters; expected at least one",
            ));
        }
        for (i, p) in self.params.iter().enumerate() {
            if p.name.trim().is_empty() {
                return Err(PlotError::invalid(
                    &fig,
                    format!("parameter {i} has an empty name"),
                ));
            }
            if let Some((lo, hi)) = p.bounds {
                if !(lo.is_finite() && hi.is_finite() && hi > lo) || (p.log_axis && lo <= 0.0) {
                    return Err(PlotError::invalid(
                        &fig,
                        format!(
                            "parameter {} has bounds {lo}..{hi}; expected finite lower < upper{}",
                            p.name,
                            if p.log_axis {
                                ", lower > 0 on a log axis"
                            } else {
                                ""
                            }
                        ),
                    ));
                }
            }
        }
        let np = self.params.len();
        for (k, s) in self.steps.iter().enumerate() {
            check_len(&fig, &format!("step {} mean", s.step), s.mean.len(), np)?;
            check_len(&fig, &format!("step {} std", s.step), s.std.len(), np)?;
            if k > 0 && s.step <= self.steps[k - 1].step {
                return Err(PlotError::invalid(
                    &fig,
                    format!(
                        "step {} follows step {}; expected increasing step numbers",
                        s.step,
                        self.steps[k - 1].step
                    ),
                ));
            }
        }
        for snap in &self.snapshots {
            let what = format!("snapshot of step {}", snap.step);
            check_len(
                &fig,
                &format!("{what}: weights"),
                snap.weights.len(),
                snap.values.len(),
            )?;
            for (i, row) in snap.values.iter().enumerate() {
                check_len(&fig, &format!("{what}: particle {i}"), row.len(), np)?;
            }
        }
        if let Some(fit) = &self.fit {
            fit.validate(&fig)?;
        }
        Ok(())
    }

    /// The snapshot of a given step, if present.
    pub fn snapshot(&self, step: u32) -> Option<&PosteriorSnapshot> {
        self.snapshots.iter().find(|s| s.step == step)
    }
}

impl FitCurves {
    fn validate(&self, fig: &str) -> Result<(), PlotError> {
        let n = self.axial_strain_pct.len();
        let (lo, hi) = self.band_levels;
        if !(0.0..=1.0).contains(&lo) || !(0.0..=1.0).contains(&hi) || lo >= hi {
            return Err(PlotError::invalid(
                fig,
                format!("band levels {lo}..{hi}; expected 0 <= low < high <= 1"),
            ));
        }
        if let Some(t) = self
            .tests
            .iter()
            .find(|t| t.rows.end > n || t.rows.is_empty())
        {
            return Err(PlotError::invalid(
                fig,
                format!(
                    "test {} has steps {:?}; expected a non-empty range within the {n} steps",
                    t.label, t.rows
                ),
            ));
        }
        for o in &self.observables {
            check_len(fig, &format!("{} recording", o.name), o.recorded.len(), n)?;
            check_len(fig, &format!("{} band low", o.name), o.band_low.len(), n)?;
            check_len(fig, &format!("{} band high", o.name), o.band_high.len(), n)?;
            check_len(
                fig,
                &format!("{} top curves", o.name),
                o.top.len(),
                self.top_particles.len(),
            )?;
            if let Some(c) = o.top.iter().find(|c| c.len() > n) {
                return Err(PlotError::invalid(
                    fig,
                    format!(
                        "{}: a top curve has {} points; expected at most {n}",
                        o.name,
                        c.len()
                    ),
                ));
            }
        }
        Ok(())
    }
}

impl OverlayData {
    /// Checks that every series has one value per step.
    pub fn validate(&self) -> Result<(), PlotError> {
        let fig = format!("overlay '{}'", self.title);
        let n = self.axial_strain_pct.len();
        for o in &self.observables {
            check_len(&fig, &format!("{} recording", o.name), o.recorded.len(), n)?;
            check_len(&fig, &format!("{} before", o.name), o.before.len(), n)?;
            if let Some(a) = &o.after {
                check_len(&fig, &format!("{} after", o.name), a.len(), n)?;
            }
            if let Some((lo, hi)) = &o.before_band {
                check_len(&fig, &format!("{} band, lower", o.name), lo.len(), n)?;
                check_len(&fig, &format!("{} band, upper", o.name), hi.len(), n)?;
            }
        }
        Ok(())
    }
}

impl ResidualMap {
    /// Checks the map is a full observables x regimes table.
    pub fn validate(&self) -> Result<(), PlotError> {
        let fig = format!("residual map '{}'", self.title);
        check_len(
            &fig,
            "bias rows",
            self.bias_sigma.len(),
            self.observables.len(),
        )?;
        for (i, row) in self.bias_sigma.iter().enumerate() {
            check_len(
                &fig,
                &format!("bias row {i}"),
                row.len(),
                self.regimes.len(),
            )?;
        }
        if !self.flagged.is_empty() {
            check_len(
                &fig,
                "flag rows",
                self.flagged.len(),
                self.observables.len(),
            )?;
            for (i, row) in self.flagged.iter().enumerate() {
                check_len(
                    &fig,
                    &format!("flag row {i}"),
                    row.len(),
                    self.regimes.len(),
                )?;
            }
        }
        Ok(())
    }
}
