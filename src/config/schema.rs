//! The schema of `pipeline.yaml`: one struct per section, every key documented.
//!
//! Defaults reproduce the paper's set-up (METHOD.md) at a size this machine finishes in minutes;
//! `paper.yaml` holds the paper's full size. Unknown keys are refused (`deny_unknown_fields`) so a
//! typo never silently falls back to a default.

use serde::{Deserialize, Serialize};

/// The whole configuration, as read from `pipeline.yaml` plus `--set` overrides.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub experiment: Experiment,
    pub packings: Packings,
    pub dem: Dem,
    pub priors: Priors,
    pub filter: Filter,
    pub run: Run,
    pub diagnose: Diagnose,
}

/// Which column of the recording holds what, as a 1-based index or a header name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ColumnRef {
    Index(usize),
    Name(String),
}

/// The laboratory recording and the loading program derived from it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Experiment {
    /// Recording file (CSV or whitespace columns), relative to the configuration file.
    pub recording: String,
    /// Columns of the recording. Absent `axial_strain`: row k lies at k x `axial_strain_per_step`.
    pub columns: Columns,
    /// Unit of the strain columns: `percent` or `fraction`.
    pub strain_unit: StrainUnit,
    /// Sign convention of the recording's volumetric strain.
    pub volumetric_sign: VolumetricSign,
    /// Unit of a deviator-stress column (used with `columns.deviator_stress`).
    pub stress_unit: StressUnit,
    /// Keep only rows whose `column` equals `equals` (e.g. one test of a multi-test file).
    pub select: Option<RowSelect>,
    /// Confining (radial) stress held during shear, Pa.
    pub confining_stress_pa: f64,
    /// Axial strain per loading step (fraction). The paper's 0.2 MPa set: 0.00085.
    pub axial_strain_per_step: f64,
    /// Number of loading steps; must not exceed what the recording covers.
    pub steps: usize,
    /// Loading steps (1-based) left out of the likelihood (known artefacts of the recording).
    pub masked_steps: Vec<usize>,
    /// A recording whose first point lies after the first loading step (a digitised curve):
    /// `mask` the steps before it, or `anchor` the curve at the isotropic state (zero strain,
    /// stress ratio 1). Absent from the stage keys while `mask`.
    #[serde(default, skip_serializing_if = "BeforeFirstPoint::is_mask")]
    pub before_first_point: BeforeFirstPoint,
    /// Rows whose axial strain falls below an earlier row's (a logger's jitter): `refuse` the
    /// recording, naming the line, or `drop` those rows. Absent from the stage keys while
    /// `refuse`.
    #[serde(default, skip_serializing_if = "AxialStrainDecreases::is_refuse")]
    pub axial_strain_decreases: AxialStrainDecreases,
    /// This test's own noise, per observable, in place of `filter.noise`'s (each one absent
    /// keeps `filter.noise`'s; the correlation is always `filter.noise`'s). Absent from the
    /// stage keys while absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<TestNoise>,
    /// More tests calibrated at once with this one (a joint calibration), by label: each an
    /// experiment section of its own (its keys defaulting as here, not to this test's), run
    /// from the same packing with the same parameters; the likelihood is the product over
    /// the tests. Their loading steps follow this test's (`LoadingProgram`). Absent from the
    /// stage keys while empty, so a single test keeps its files.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub joint: std::collections::BTreeMap<String, Experiment>,
}

/// What a recording's rows whose axial strain falls below an earlier row's get.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AxialStrainDecreases {
    /// The recording is refused, the first such line named.
    #[default]
    Refuse,
    /// The rows are left out; the rest are interpolated as usual.
    Drop,
}

impl AxialStrainDecreases {
    pub fn is_refuse(&self) -> bool {
        *self == AxialStrainDecreases::Refuse
    }
}

/// What the loading steps before a recording's first point are given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BeforeFirstPoint {
    /// Left out of the likelihood (added to the masked steps); nothing is invented.
    #[default]
    Mask,
    /// Interpolated from the isotropic state (0 strain, stress ratio 1, no volume change).
    Anchor,
}

impl BeforeFirstPoint {
    pub fn is_mask(&self) -> bool {
        *self == BeforeFirstPoint::Mask
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Columns {
    pub axial_strain: Option<ColumnRef>,
    pub stress_ratio: Option<ColumnRef>,
    pub deviator_stress: Option<ColumnRef>,
    pub volumetric_strain: Option<ColumnRef>,
    pub radial_strain: Option<ColumnRef>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RowSelect {
    pub column: ColumnRef,
    pub equals: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StrainUnit {
    Percent,
    Fraction,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VolumetricSign {
    ContractionPositive,
    DilationPositive,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StressUnit {
    Pa,
    Kpa,
    Mpa,
}

impl Default for Experiment {
    fn default() -> Self {
        Experiment {
            recording: "data/toyoura_dtc_0.2MPa_obs100_HM.dat".into(),
            columns: Columns {
                axial_strain: None,
                stress_ratio: Some(ColumnRef::Index(2)),
                deviator_stress: None,
                volumetric_strain: Some(ColumnRef::Index(3)),
                radial_strain: Some(ColumnRef::Index(1)),
            },
            strain_unit: StrainUnit::Percent,
            volumetric_sign: VolumetricSign::ContractionPositive,
            stress_unit: StressUnit::Kpa,
            select: None,
            confining_stress_pa: 2.0e5,
            axial_strain_per_step: 0.00085,
            steps: 100,
            masked_steps: vec![96, 97, 98, 99, 100],
            before_first_point: BeforeFirstPoint::Mask,
            axial_strain_decreases: AxialStrainDecreases::Refuse,
            noise: None,
            joint: Default::default(),
        }
    }
}

/// The grain packings, one per grain count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Packings {
    /// Grain counts, one packing each (the paper: 1000, 2000, 5000).
    pub grains: Vec<usize>,
    /// Grain size distribution; scaled as a whole so the grains fill `specimen_size_m`.
    pub grading: Grading,
    /// Void ratio the packing is densified to (before isotropic compaction).
    pub target_void_ratio: f64,
    /// Specimen size [x, y, z] in metres once at the target void ratio.
    pub specimen_size_m: [f64; 3],
    /// Solid fraction of the loose cloud made by random sequential addition (0.05-0.45).
    pub cloud_solid_fraction: f64,
    /// Seed of the cloud generator.
    pub seed: u64,
    /// Densify the cloud with the DEM to `target_void_ratio` (the authors' protocol); false
    /// keeps the loose cloud (for quick tests).
    pub densify: bool,
    /// A YADE text packing to import instead of making one (relative to the configuration
    /// file): its grain count must be in `grains`; the other grain counts are made.
    pub from_yade: Option<String>,
}

/// A sieve curve: diameters (mm, increasing) and the cumulative mass fraction passing each.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Grading {
    pub sieve_diameters_mm: Vec<f64>,
    pub cumulative_mass_fraction: Vec<f64>,
}

impl Default for Grading {
    /// The authors' scaled Toyoura grading (peers/yade/RESULTS.md).
    fn default() -> Self {
        Grading {
            sieve_diameters_mm: vec![5.75, 6.85, 8.16, 9.69, 11.50, 13.69, 16.26],
            cumulative_mass_fraction: vec![0.013, 0.021, 0.058, 0.174, 0.811, 0.927, 1.0],
        }
    }
}

impl Default for Packings {
    fn default() -> Self {
        Packings {
            grains: vec![1000],
            grading: Grading::default(),
            target_void_ratio: 0.68,
            specimen_size_m: [0.05, 0.05, 0.10],
            cloud_solid_fraction: 0.30,
            seed: 1,
            densify: true,
            from_yade: None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactLawChoice {
    /// Classical linear with rolling/twisting moments (YADE CohFrictMat without cohesion).
    Cl,
    /// Hertz-Mindlin with moments (YADE MindlinPhys).
    Hm,
}

/// The meaning of beta_m and eta_m in the moment law.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MomentLawChoice {
    /// Both laws: kr = ktw = beta_m ks R1 R2, caps eta_m min(R1, R2) Fn on rolling and twisting.
    Scaled,
    /// YADE's own definitions (HM: krot = ktwist = beta_m absolute, rolling cap eta_m Rmean Fn,
    /// twisting uncapped; CL as scaled), for comparisons with YADE and the paper's HM numbers.
    Yade,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Boundary {
    Periodic,
    Walls,
}

/// DEM settings shared by every particle of the ensemble.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Dem {
    pub contact_law: ContactLawChoice,
    /// What beta_m and eta_m mean: `scaled` (dimensionless, both laws alike) or `yade`.
    pub moment_law: MomentLawChoice,
    pub boundary: Boundary,
    /// Cundall local non-viscous damping coefficient (0 <= d < 1).
    pub damping: f64,
    /// Grain density, kg/m3, before scaling.
    pub density_kg_m3: f64,
    /// Density scaling factor (the authors: 1000).
    pub density_scaling: f64,
    /// Density scaling from an inertial-number target instead of the fixed `density_scaling`
    /// (absent: the fixed factor). The density enters the test only through the inertial number
    /// at the strain-rate cap, so this is the one density choice that can be made per packing.
    pub adaptive_density: Option<AdaptiveDensity>,
    /// Time step as a fraction of the critical one from the global stiffness.
    pub timestep_safety: f64,
    /// Unbalanced force ratio below which a loading step is relaxed.
    pub unbalanced_tolerance: f64,
    /// Relative error of the controlled stresses below which a loading step is relaxed.
    pub stress_tolerance: f64,
    /// Axial strain rate cap during shear, 1/s (lateral cap: 10x).
    pub strain_rate_per_s: f64,
    /// Mass of the servo-controlled cell over the grains' mass (YADE PeriTriaxController: 1).
    /// 0.1 relaxes each loading step in 1.3-1.45x fewer DEM steps but raises the peak stress
    /// ratio beyond YADE's seed scatter (docs/performance.md): it changes the physics.
    pub servo_cell_mass_factor: f64,
    /// DEM steps after which a loading step without equilibrium is declared failed.
    pub step_budget: u64,
    /// Mean overlap / mean pair radius above which a particle is marked physically invalid
    /// (the largest overlap belongs to one force chain: 5 % at peak with the authors' HM
    /// posterior, while the mean stays near 1.5 %; the soft end of the prior gives tens of %).
    pub mean_overlap_bound: f64,
    /// Friction-reduction factor of the densification protocol.
    pub preparation_friction_factor: f64,
    /// Friction (deg) the densification starts from.
    pub preparation_friction_deg: f64,
    /// Cohesion C [Pa] of fragile bonds on the contacts present at the end of the isotropic
    /// compaction (YADE `CohFrictMat` `normalCohesion = shearCohesion`, `setCohesionNow`):
    /// adhesion `C min(R1, R2)^2` in tension and shear. 0 (the default): no bonds, the
    /// paper's model. `priors.cohesion_pa` calibrates it instead.
    #[serde(skip_serializing_if = "is_zero")]
    pub cohesion_pa: f64,
    /// Void ratio each specimen is prepared to from the packing before its isotropic
    /// compaction, by the authors' friction reduction with the particle's own material at
    /// the packing's preparation stress (0.1 x the first test's confining stress). Absent (the
    /// default): the packing as it is, the paper's model. Friction reduction only densifies,
    /// so it must lie below the packing's void ratio. `priors.initial_void_ratio`
    /// calibrates it instead.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_void_ratio: Option<f64>,
    /// Friction angle between the grains and the two platens [deg], with `boundary: walls`
    /// (the four lateral walls are frictionless). 0 (the default): smooth platens.
    #[serde(skip_serializing_if = "is_zero")]
    pub platen_friction_deg: f64,
    /// Rolling strength eta_w of the grains against the platens, with `boundary: walls` (the
    /// meaning of eta_m, the grains' beta_m as the stiffness). 0 (the default): none.
    #[serde(skip_serializing_if = "is_zero")]
    pub wall_rolling_strength: f64,
}

/// Keeps a key that is off out of the serialised configuration, so that the input keys of
/// run directories made before the key existed stay valid.
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Density scaling from an inertial-number target (issue 8, "Speed"). With every mass scaled by
/// lambda the time step grows as sqrt(lambda) and the DEM-step trajectory is the one of the
/// unscaled masses at strain-rate caps times sqrt(lambda): the density enters only through
/// the inertial number `I = rate d_mean sqrt(rho_scaled / sigma_c)`. The curve therefore
/// changes with any density that changes I (the authors' x1000 at 0.1/s is I = 2.3e-3, not yet
/// quasi-static), and a time-step target saves nothing at equal I (docs/performance.md,
/// "Density scaling"). The old form `{target_time_step_s, max_inertial_number}` is refused.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveDensity {
    /// Inertial number to hold at `dem.strain_rate_per_s` and the confining stress.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertial_number: Option<f64>,
    /// Old form, refused with an explanation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_time_step_s: Option<f64>,
    /// Old form, refused with an explanation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_inertial_number: Option<f64>,
}

impl Default for Dem {
    fn default() -> Self {
        Dem {
            contact_law: ContactLawChoice::Hm,
            moment_law: MomentLawChoice::Scaled,
            boundary: Boundary::Periodic,
            damping: 0.2,
            density_kg_m3: 2650.0,
            density_scaling: 1000.0,
            adaptive_density: None,
            timestep_safety: 0.8,
            unbalanced_tolerance: 1e-3,
            stress_tolerance: 1e-3,
            strain_rate_per_s: 0.1,
            servo_cell_mass_factor: 1.0,
            step_budget: 200_000,
            mean_overlap_bound: 0.05,
            preparation_friction_factor: 0.75,
            preparation_friction_deg: 29.0,
            cohesion_pa: 0.0,
            initial_void_ratio: None,
            platen_friction_deg: 0.0,
            wall_rolling_strength: 0.0,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PriorShape {
    Uniform,
    LogUniform,
}

/// One parameter's prior: uniform or log-uniform on [lower, upper].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorBounds {
    pub kind: PriorShape,
    pub lower: f64,
    pub upper: f64,
}

impl PriorBounds {
    fn uniform(lower: f64, upper: f64) -> Self {
        PriorBounds {
            kind: PriorShape::Uniform,
            lower,
            upper,
        }
    }
}

/// The priors of the calibrated micro-parameters (METHOD.md Table 1: uniform on mean +/-
/// stdev), and of the cohesion when it is calibrated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Priors {
    /// log10 of the contact Young's modulus Ec [Pa].
    pub log10_young_pa: PriorBounds,
    /// nu_c: ks/kn for CL, Poisson ratio for HM.
    pub poisson: PriorBounds,
    /// beta_m: rolling/twisting stiffness factor.
    pub rolling_stiffness: PriorBounds,
    /// eta_m: rolling/twisting strength factor.
    pub rolling_strength: PriorBounds,
    /// mu: inter-particle friction angle [deg].
    pub friction_deg: PriorBounds,
    /// C: cohesion of the bonds [Pa] (`dem.cohesion_pa`). Absent (the default): not
    /// calibrated; given, a sixth parameter `cohesion_pa` of the ensemble.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cohesion_pa: Option<PriorBounds>,
    /// e0: the void ratio each specimen is prepared to (`dem.initial_void_ratio`). Absent
    /// (the default): not calibrated; given, a parameter `initial_void_ratio` of the
    /// ensemble, after the cohesion.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_void_ratio: Option<PriorBounds>,
    /// phi_p: the platens' friction angle between rigid walls (`dem.platen_friction_deg`),
    /// in degrees. Absent (the default): not calibrated; given, a parameter
    /// `platen_friction_deg` of the ensemble after the others. Needs `dem.boundary: walls`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub platen_friction_deg: Option<PriorBounds>,
    /// eta_w: the grains' rolling strength against the platens (`dem.wall_rolling_strength`).
    /// Absent (the default): not calibrated; given, a parameter `wall_rolling_strength` of
    /// the ensemble, last. Needs `dem.boundary: walls`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_rolling_strength: Option<PriorBounds>,
}

impl Default for Priors {
    fn default() -> Self {
        Priors {
            log10_young_pa: PriorBounds::uniform(7.0, 11.0),
            poisson: PriorBounds::uniform(0.0, 0.5),
            rolling_stiffness: PriorBounds::uniform(0.0, 1.0),
            rolling_strength: PriorBounds::uniform(0.0, 1.0),
            friction_deg: PriorBounds::uniform(0.0, 60.0),
            cohesion_pa: None,
            initial_void_ratio: None,
            platen_friction_deg: None,
            wall_rolling_strength: None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplerChoice {
    Halton,
    ScrambledHalton,
    Sobol,
    Lhs,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseKind {
    /// sigma in the observable's own unit (fraction for strains).
    Absolute,
    /// sigma = value x |measurement at that step|.
    RelativeToMeasurement,
    /// sigma = value x max |measurement| over the recording.
    RelativeToMax,
}

/// The noise of one observable.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseTerm {
    pub kind: NoiseKind,
    pub value: f64,
    /// Standard deviation of the model's own error, in the observable's units, added in
    /// quadrature to the measurement's (`value`): the likelihood's sigma^2 = value^2 +
    /// model_error^2. `demcal diagnose` weighs misfits against the measurement alone.
    #[serde(default)]
    pub model_error: f64,
}

/// One test's own noise (`experiment.noise`, `experiment.joint.<label>.noise`): the terms
/// given replace `filter.noise`'s for that test's loading steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TestNoise {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stress_ratio: Option<NoiseTerm>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub volumetric_strain: Option<NoiseTerm>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radial_strain: Option<NoiseTerm>,
}

impl Noise {
    /// This noise with the terms `test` gives in place of its own (a test's noise).
    pub fn for_test(&self, test: Option<&TestNoise>) -> Noise {
        let mut n = self.clone();
        if let Some(t) = test {
            for (mine, theirs) in [
                (&mut n.stress_ratio, &t.stress_ratio),
                (&mut n.volumetric_strain, &t.volumetric_strain),
                (&mut n.radial_strain, &t.radial_strain),
            ] {
                if let Some(x) = theirs {
                    *mine = x.clone();
                }
            }
        }
        n
    }
}

/// Observation noise, per observable (diagonal covariance, or with `correlation`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    pub stress_ratio: NoiseTerm,
    pub volumetric_strain: NoiseTerm,
    /// Used only when listed in `filter.observables`.
    pub radial_strain: NoiseTerm,
    /// Correlation between the observables in `filter.observables` order; absent: diagonal.
    pub correlation: Option<Vec<Vec<f64>>>,
}

impl Default for Noise {
    /// The digitised Toyoura curves' resolution (DISCREPANCY.md): 0.04 in ratio, 0.09 % strain.
    fn default() -> Self {
        Noise {
            stress_ratio: NoiseTerm {
                kind: NoiseKind::Absolute,
                value: 0.04,
                model_error: 0.0,
            },
            volumetric_strain: NoiseTerm {
                kind: NoiseKind::Absolute,
                value: 0.0009,
                model_error: 0.0,
            },
            radial_strain: NoiseTerm {
                kind: NoiseKind::Absolute,
                value: 0.0009,
                model_error: 0.0,
            },
            correlation: None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Observable {
    StressRatio,
    VolumetricStrain,
    RadialStrain,
}

/// The particle filter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Filter {
    /// Number of particles (parameter samples, each a whole DEM simulation).
    pub particles: usize,
    pub sampler: SamplerChoice,
    /// Observables in the likelihood (DISCREPANCY.md: eps_r is nearly redundant given eps_a).
    pub observables: Vec<Observable>,
    pub noise: Noise,
    /// Passes at most: pass 1 from the prior, each later one from a proposal fitted to the
    /// passes before (1 = the paper's single pass; `docs/calibration.md`).
    pub iterations: usize,
    /// Particles of each pass after the first (absent: `particles`).
    pub particles_per_iteration: Option<usize>,
    /// How the proposal of the next pass is fitted.
    pub proposal: ProposalSettings,
    /// Stop before `iterations` once the pooled posterior's ESS at the stated noise reaches
    /// this (absent: run every pass).
    pub stop_ess: Option<f64>,
    /// With `stop_ess`: stop only once the pass also moved no posterior mean by more than
    /// this many posterior sds and no sd by more than this in |ln ratio| (absent: ESS alone).
    pub stop_shift: Option<f64>,
    /// Stop shearing particles whose fit has fallen hopelessly behind (absent: never).
    pub pruning: Option<Pruning>,
    /// The final weights: `posterior` (every pass pooled at the stated noise) or `tempered`
    /// (GrainLearning's: the last pass, ESS-targeted; for comparison only).
    pub weighting: Weighting,
    /// ESS/N the covariance is scaled to reach (GrainLearning); absent: fixed noise model.
    pub ess_target: Option<f64>,
    pub seed: u64,
}

/// The proposal of a pass after the first: a weighted kernel density fitted to the pooled
/// posterior tempered until its ESS reaches `ess_fraction` x the pass's particles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProposalSettings {
    /// `moved`: the kept particles first moved by one ensemble-smoother update towards the
    /// recording (ES-MDA), then the kernel density; `kde`: the kernel density on the
    /// particles where they are.
    pub kind: ProposalKind,
    /// The ensemble-smoother update's inflation alpha (1: a full step; larger: shorter).
    pub update_inflation: f64,
    pub ess_fraction: f64,
    /// Multiplies Scott's kernel bandwidth.
    pub bandwidth_factor: f64,
    /// Share of the prior in the proposal (keeps every importance weight bounded).
    pub defensive_fraction: f64,
    /// Share of a pass drawn from the posterior component (a Gaussian from the particles'
    /// sensitivities, `filter::mixture`) once the pooled ESS reaches `posterior_from_ess`;
    /// 0: the search component alone.
    pub posterior_share: f64,
    /// The posterior component's sd as a multiple of the linearised posterior's.
    pub posterior_spread: f64,
    pub posterior_from_ess: f64,
    /// Where the posterior component's Gaussian is centred: `gauss_newton` (the
    /// linearisation's step) or `pooled_mean` (the pooled particles' weighted mean).
    #[serde(skip_serializing_if = "PosteriorCentre::is_gauss_newton")]
    pub posterior_centre: PosteriorCentre,
    /// Student-t tails of this many degrees of freedom for the posterior component, so that
    /// a draw far out cannot take a weight thousands of times the others' (absent: Gaussian).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub posterior_dof: Option<u32>,
    /// The posterior component's covariance before the spread: `linearised` (the
    /// Gauss-Newton one) or `cover_pooled` (widened to cover the pooled particles' own
    /// weighted covariance as well, once their ESS reaches twice the dimension).
    #[serde(skip_serializing_if = "PosteriorCovariance::is_linearised")]
    pub posterior_covariance: PosteriorCovariance,
}

/// The posterior component's centre and covariance: the filter's own choices, named in the
/// configuration as they are in the filter.
pub use crate::filter::mixture::{Centre as PosteriorCentre, Covariance as PosteriorCovariance};

impl Default for ProposalSettings {
    fn default() -> Self {
        ProposalSettings {
            kind: ProposalKind::Moved,
            update_inflation: 1.0,
            ess_fraction: 0.3,
            bandwidth_factor: 1.0,
            defensive_fraction: 0.1,
            posterior_share: 0.75,
            posterior_spread: 1.5,
            posterior_from_ess: 2.0,
            posterior_centre: PosteriorCentre::GaussNewton,
            posterior_dof: None,
            posterior_covariance: PosteriorCovariance::Linearised,
        }
    }
}

/// How a pass's proposal is placed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProposalKind {
    #[default]
    Moved,
    Kde,
}

/// Pruning: after each of `at_steps`, a particle whose cumulative ln likelihood at the
/// stated noise is below the best at that step (of its pass or the passes before) by more
/// than `gap_per_step` nats per unmasked step so far stops shearing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pruning {
    pub at_steps: Vec<usize>,
    pub gap_per_step: f64,
}

/// The final weights of a calibration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    /// Every particle of every pass, deterministic-mixture weights at the stated noise.
    #[default]
    Posterior,
    /// GrainLearning's: the last pass alone, its noise scaled to an ESS target (tempered).
    Tempered,
}

impl Default for Filter {
    fn default() -> Self {
        Filter {
            particles: 64,
            sampler: SamplerChoice::Halton,
            observables: vec![Observable::StressRatio, Observable::VolumetricStrain],
            noise: Noise::default(),
            iterations: 1,
            particles_per_iteration: None,
            proposal: ProposalSettings::default(),
            stop_ess: None,
            stop_shift: None,
            pruning: None,
            weighting: Weighting::Posterior,
            ess_target: None,
            seed: 1,
        }
    }
}

/// Where and how a run is executed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Run {
    /// Run directory, relative to the configuration file.
    pub dir: String,
    /// Worker threads across the ensemble; 0 = all cores.
    pub threads: usize,
    /// Keep every particle's full DEM state every `keep_state_every` steps (the latest is always kept).
    pub keep_state_every: usize,
    /// How `assimilate` (and `run`) runs the particles: `local` (this machine's cores) or
    /// `slurm` (job arrays on a Slurm cluster). Never changes the files' bytes.
    pub executor: Executor,
    /// Options of the `slurm` executor.
    pub slurm: SlurmOptions,
}

impl Default for Run {
    fn default() -> Self {
        Run {
            dir: "stages".into(),
            threads: 0,
            keep_state_every: 10,
            executor: Executor::Local,
            slurm: SlurmOptions::default(),
        }
    }
}

/// Where the particles of a loading step run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Executor {
    /// This machine: a thread pool across the ensemble.
    Local,
    /// A Slurm cluster: one job array per loading step, then a dependent merge-and-filter job.
    Slurm,
}

/// The `slurm` executor: what every job asks of the scheduler, and how the driver follows them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmOptions {
    /// Partition (`sbatch --partition`); absent: the cluster's default partition.
    pub partition: Option<String>,
    /// Wall-time limit of each job (`sbatch --time`): `minutes`, `MM:SS`, `HH:MM:SS`,
    /// `D-HH`, `D-HH:MM` or `D-HH:MM:SS`.
    pub time_limit: String,
    /// CPUs of each array task (`sbatch --cpus-per-task`); the task's particles share them.
    pub cpus_per_task: usize,
    /// Particles of one array task: a loading step of N particles is ceil(N / this) tasks.
    pub particles_per_task: usize,
    /// More sbatch options, one per entry, put in every job script as `#SBATCH` lines
    /// (e.g. `--account=geo`, `--qos=normal`, `--mem-per-cpu=2G`).
    pub extra_sbatch_flags: Vec<String>,
    /// Times a failed or cancelled array task is resubmitted before its particles are recorded
    /// as failed (with Slurm's reason) and the run goes on.
    pub max_retries: usize,
    /// Loading steps queued beyond the first unfinished one, each waiting for the one before
    /// (`afterok`), so Slurm starts the next step without waiting for the driver.
    pub steps_ahead: usize,
    /// Seconds between two looks of the driver at the queue (`squeue`).
    pub poll_seconds: f64,
    /// Shell command the jobs run demcal with, inserted verbatim in the job scripts (e.g.
    /// `apptainer exec demcal.sif demcal`); absent: the demcal binary that submits them.
    pub demcal: Option<String>,
}

impl Default for SlurmOptions {
    fn default() -> Self {
        SlurmOptions {
            partition: None,
            time_limit: "01:00:00".into(),
            cpus_per_task: 1,
            particles_per_task: 4,
            extra_sbatch_flags: Vec::new(),
            max_retries: 2,
            steps_ahead: 2,
            poll_seconds: 10.0,
            demcal: None,
        }
    }
}

/// `demcal diagnose` on a calibration: other recordings the calibrated model must predict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Diagnose {
    /// Recordings of the same soil at other confining stresses, by a short label (used in file
    /// names and reports): each an `experiment` section (every key optional, defaults as
    /// there). The base and the extended model are both run on them (the DEM for the
    /// best particles, then the added measurement mechanism) and their fits compared.
    pub predict: std::collections::BTreeMap<String, Experiment>,
    /// Particles of largest posterior weight run on each `predict` recording.
    pub prediction_particles: usize,
    /// Particles of the refinement pass that checks the base calibration has converged
    /// before any physics is named (0: no check).
    pub refine_particles: usize,
    /// The base counts as not converged when the refinement lowers the residual energy of
    /// the flagged blocks by at least this fraction.
    pub refine_improvement: f64,
    /// Try the DEM-level mechanisms (the engine's cohesive bonds and denser initial state,
    /// each unless the configuration already has it) once the base calibration
    /// has converged: 1-2 DEM runs at the best particle for each one's signature, and for one
    /// tried a calibration of its own through the stage pipeline, under
    /// `<run>/diagnose/N<g>/extend_<mechanism>/`. false: measurement-level ones only.
    pub dem_mechanisms: bool,
    /// Weigh misfits against the measurement noise and the model's own error together
    /// (`filter.noise.<observable>.model_error`, in quadrature, as the filter does) instead of
    /// the measurement alone: for a DEM whose chaotic scatter exceeds the recording's noise.
    pub with_model_error: bool,
}

impl Default for Diagnose {
    fn default() -> Self {
        Diagnose {
            predict: Default::default(),
            prediction_particles: 8,
            refine_particles: 16,
            refine_improvement: 0.25,
            dem_mechanisms: true,
            with_model_error: false,
        }
    }
}
