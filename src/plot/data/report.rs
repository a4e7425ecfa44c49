//! Inputs of the HTML report: the numbers it prints, as the stage files hold them. The report
//! prints them as given (it recomputes nothing), so they equal the files'.

use super::{OverlayData, RankedParticle, ResidualMap, RunData};

/// Everything one report shows.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportData {
    /// Page title, e.g. "demcal calibration: Toyoura 0.2 MPa".
    pub title: String,
    /// A provenance line supplied by the caller (e.g. the demcal version and run directory).
    /// The report reads no clock, so the same inputs give the same bytes.
    pub generated: Option<String>,
    /// The runs, compared side by side in Figure 1 and the summary table.
    pub runs: Vec<RunReport>,
    /// The settings that produced the runs (key, value), as the caller words them.
    pub settings: Vec<Setting>,
    /// Steps of Figure 2's densities; empty = the default 20, 40, 60, 80, 100.
    pub density_steps: Vec<u32>,
    /// The files the report was made from.
    pub sources: Vec<SourceFile>,
    /// The diagnosis, when `demcal diagnose` has run.
    pub diagnosis: Option<DiagnosisReport>,
}

/// One setting, e.g. ("particles", "2000") or ("noise, stress ratio", "0.04 absolute").
#[derive(Clone, Debug, PartialEq)]
pub struct Setting {
    /// What the setting is.
    pub key: String,
    /// Its value, with unit.
    pub value: String,
}

/// One run's figures' data and its summary numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct RunReport {
    /// The data its figures are drawn from.
    pub data: RunData,
    /// Loading steps the run will have when finished (None if unknown): a run with fewer
    /// steps done is reported as partial.
    pub steps_planned: Option<u32>,
    /// The identified parameters at the last step reached.
    pub identified: Vec<IdentifiedParameter>,
    /// The particle with the largest weight at the last step reached.
    pub best_particle: Option<RankedParticle>,
    /// Fit quality per observable.
    pub fit_quality: Vec<FitQuality>,
    /// ln p(y_1:T), the log evidence up to the last step reached.
    pub log_evidence: f64,
    /// Cost per stage (compact, shear, filter, ...).
    pub stage_costs: Vec<StageCost>,
}

/// One identified parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct IdentifiedParameter {
    /// Parameter name.
    pub name: String,
    /// Unit.
    pub unit: String,
    /// Value of the best particle.
    pub best: f64,
    /// Weighted mean.
    pub mean: f64,
    /// Weighted standard deviation.
    pub std: f64,
    /// Lower end of the weighted 95 % interval (2.5 % quantile).
    pub q025: f64,
    /// Upper end of the weighted 95 % interval (97.5 % quantile).
    pub q975: f64,
}

/// Fit quality of one observable.
#[derive(Clone, Debug, PartialEq)]
pub struct FitQuality {
    /// Observable name.
    pub observable: String,
    /// Root-mean-square residual of the best particle, in units of the noise std.
    pub rmse_noise_units: f64,
    /// Number of (unmasked) steps it was computed over.
    pub n_points: usize,
}

/// Cost of one stage.
#[derive(Clone, Debug, PartialEq)]
pub struct StageCost {
    /// Stage name, e.g. "shear".
    pub stage: String,
    /// DEM time steps over all particles (None for stages that run no DEM).
    pub dem_steps: Option<u64>,
    /// Wall-clock time, in seconds.
    pub wall_time_s: Option<f64>,
}

/// One input file of the report.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceFile {
    /// Path as the user should see it (relative to the run directory, say).
    pub path: String,
    /// Stage that wrote it.
    pub stage: String,
    /// Anything else worth knowing (schema version, configuration hash, step).
    pub detail: String,
}

/// The diagnosis section.
#[derive(Clone, Debug, PartialEq)]
pub struct DiagnosisReport {
    /// The conclusion in one or two sentences.
    pub verdict: String,
    /// Findings, one sentence each (where the mismatch is, how large).
    pub findings: Vec<String>,
    /// Ranked candidates of missing physics, best first.
    pub candidates: Vec<CandidateScore>,
    /// ln Bayes factor of the extended model over the base model, when recalibrated.
    pub ln_bayes_factor: Option<f64>,
    /// Before/after overlays, one per test of the recording.
    pub overlays: Vec<OverlayData>,
    /// Residual maps (before, and after when recalibrated).
    pub residual_maps: Vec<ResidualMap>,
}

/// One candidate of missing physics.
#[derive(Clone, Debug, PartialEq)]
pub struct CandidateScore {
    /// Candidate, e.g. "shear-band localisation".
    pub name: String,
    /// Its score S_c (drop in misfit explained).
    pub score: f64,
    /// Its log-odds.
    pub log_odds: f64,
    /// The extension's parameters, e.g. "eps_loc, band fraction".
    pub parameters: String,
}
