# demcal pipeline: the one configuration, the default main job. Every key is optional: an
# absent one takes its built-in default, the paper's single pass (README, "Configuration",
# gives both where they differ); relative paths resolve against this file's folder.
# Override any key on the command line, e.g.
#   demcal --set filter.particles=64 --set packings.grains=[500] --set experiment.steps=10 prepare
# Units are SI unless the key says otherwise; strains are fractions, compression positive.

experiment:
  # The laboratory recording (Toyoura sand, drained triaxial, 0.2 MPa; data/SOURCES.md).
  recording: data/toyoura_dtc_0.2MPa_obs100_HM.dat
  # Columns, 1-based or by header name. No axial_strain column: row k is at k x axial_strain_per_step.
  # Give stress_ratio (sigma_a/sigma_r) or deviator_stress (q, then ratio = 1 + q/sigma_r).
  columns:
    radial_strain: 1
    stress_ratio: 2
    volumetric_strain: 3
  strain_unit: percent                  # percent | fraction
  volumetric_sign: contraction_positive # contraction_positive | dilation_positive
  stress_unit: kpa                      # pa | kpa | mpa (of a deviator_stress column)
  # select: {column: test_id, equals: CID-REC-1}   # keep one test of a multi-test file
  confining_stress_pa: 2.0e5            # lateral stress held during shear, Pa
  axial_strain_per_step: 0.00085        # axial strain per loading step (0.085 %)
  steps: 100                            # loading steps (must be covered by the recording)
  masked_steps: [96, 97, 98, 99, 100]   # left out of the likelihood: interpolation artefact
  before_first_point: mask              # a curve starting after the first step (digitised): mask the steps
                                        # before its first point, or anchor (interpolate from 0 %, ratio 1)
  axial_strain_decreases: refuse        # a row whose axial strain falls below an earlier row's (a logger's jitter): refuse, naming the line, or drop such rows
  # joint:                              # more tests calibrated at once, by label (README: "A joint
  #   toyoura_0.5MPa:                   # calibration"): the same parameters, the product of the likelihoods
  #     recording: data/toyoura_dtc_0.5MPa_obs100.dat
  #     confining_stress_pa: 5.0e5
  #     axial_strain_per_step: 0.001
  #     masked_steps: []

packings:
  grains: [1000]                        # one packing per grain count (paper: [1000, 2000, 5000])
  grading:                              # the authors' scaled Toyoura grading (by mass)
    sieve_diameters_mm: [5.75, 6.85, 8.16, 9.69, 11.50, 13.69, 16.26]
    cumulative_mass_fraction: [0.013, 0.021, 0.058, 0.174, 0.811, 0.927, 1.0]
  target_void_ratio: 0.68               # e0 the packing is densified to
  specimen_size_m: [0.05, 0.05, 0.10]   # specimen once at e0; the grains are scaled to fill it
  cloud_solid_fraction: 0.30            # solid fraction of the loose cloud (0.01-0.45)
  seed: 1
  densify: true                         # densify the cloud to e0 with the DEM (false: keep the loose cloud)
  # The incumbent's packing (YADE, 1000 grains, e0 0.68; data/SOURCES.md): demcal's own packing
  # of the same grading and e0 has another fabric and fits the recording far worse (best hand
  # fit 0.42 in stress ratio, 0.76 % in eps_v; docs/calibration.md). Remove to make one.
  from_yade: data/yade_pack_N1000_seed1_e0.68.txt

dem:
  contact_law: hm                       # cl (linear + moments) | hm (Hertz-Mindlin + moments)
  moment_law: yade                      # scaled: kr = beta_m ks R1 R2, caps eta_m min(R1,R2) Fn (both laws)
                                        # yade: YADE's HM meaning (krot = beta_m N m/rad, twist uncapped);
                                        # the default, as the incumbent's prior of beta_m is in YADE's meaning
  boundary: periodic                    # periodic cell (the paper's), or walls: six rigid walls, platen friction dem.platen_friction_deg (README)
  damping: 0.2                          # Cundall local non-viscous damping
  density_kg_m3: 2650.0
  density_scaling: 1000.0               # the authors' x1000 (inertial number 2.3e-3 at 0.1/s, 0.2 MPa, YADE's packing)
  # adaptive_density: {inertial_number: 1.0e-3}
                                        # instead of density_scaling: the density that gives this inertial
                                        # number I = rate d_mean sqrt(rho/sigma_c). Density only enters through
                                        # I, so at equal I it saves no DEM step; I = 1e-3 is nearer the
                                        # quasi-static limit (authors' HM peak +0.2) but not the YADE
                                        # reference (docs/performance.md, "Density scaling")
  timestep_safety: 1.0                  # fraction of the critical time step (YADE, paper.yaml: 0.8)
  unbalanced_tolerance: 2.5e-3          # a loading step is relaxed below this unbalanced force ratio (YADE, paper.yaml: 1e-3; 1.5x fewer DEM steps within the DEM's chaos: docs/performance.md)
  stress_tolerance: 1.0e-3              # ... and this relative error of the controlled stresses
  strain_rate_per_s: 0.1                # axial strain rate cap (lateral: 10x)
  servo_cell_mass_factor: 1.0           # cell mass / grain mass of the servo (YADE: 1; 0.1 takes fewer DEM steps but raises the peak: docs/performance.md)
  step_budget: 200000                   # DEM steps per loading step before it is declared failed
  mean_overlap_bound: 0.05              # mean overlap / mean pair radius beyond which a particle is invalid
  preparation_friction_factor: 0.75     # densification: friction x this at each equilibrium
  preparation_friction_deg: 29.0        # densification starts from this friction
  cohesion_pa: 0.0                      # C of fragile bonds on the contacts at the end of the isotropic
                                        # compaction (YADE CohFrictMat, setCohesionNow): adhesion C min(R1,R2)^2
                                        # in tension and shear; 0: no bonds (the paper's model)
  # initial_void_ratio: 0.62            # given: each specimen is first prepared from the packing to this e
                                        # (friction reduction with its own material at 0.1 sigma_c; below the
                                        # packing's e); absent: the packing as it is (the paper's model)

priors:                                 # uniform | log_uniform on [lower, upper] (METHOD.md Table 1)
  log10_young_pa: {kind: uniform, lower: 7.0, upper: 11.0}
  poisson: {kind: uniform, lower: 0.0, upper: 0.5}           # nu_c: CL ks/kn, HM Poisson ratio
  rolling_stiffness: {kind: uniform, lower: 0.0, upper: 1.0} # beta_m
  rolling_strength: {kind: uniform, lower: 0.0, upper: 1.0}  # eta_m
  friction_deg: {kind: uniform, lower: 0.0, upper: 60.0}     # mu
  # cohesion_pa: {kind: uniform, lower: 0.0, upper: 5.0e6}   # given: C is calibrated (a sixth parameter)
  # initial_void_ratio: {kind: uniform, lower: 0.58, upper: 0.65}  # given: e0 is calibrated (after C)

filter:
  particles: 64                         # parameter samples, each a whole DEM simulation
  sampler: halton                       # halton | scrambled_halton | sobol | lhs
  observables: [stress_ratio, volumetric_strain]
  noise:                                # per observable: absolute | relative_to_measurement | relative_to_max
    # value: the measurement's noise; model_error: the DEM's own error (its chaos: replicates
    # a 1e-9 perturbation apart differ by 0.027 in ratio), added in quadrature so that weights
    # are not decided by chaos (docs/calibration.md, "Noise"). diagnose weighs value alone.
    stress_ratio: {kind: absolute, value: 0.04, model_error: 0.35}
    volumetric_strain: {kind: absolute, value: 0.0009, model_error: 0.0035}
    radial_strain: {kind: absolute, value: 0.0009}
    # correlation: [[1, 0], [0, 1]]     # full correlation, in `observables` order
  iterations: 12                        # passes at most (1 = the paper's single pass)
  particles_per_iteration: 24           # particles of each pass after the first
  stop_ess: 20                          # stop once the pooled posterior's ESS at the stated noise reaches this
  stop_shift: 0.25                      # ... and the last pass moved no mean by > 0.25 sd, no sd by > 28 %
  proposal:                             # how a later pass's particles are drawn (docs/calibration.md)
    kind: moved                         # moved: elites moved by an ensemble-smoother update, then a KDE | kde
    update_inflation: 1.0               # the smoother's alpha (1: a full step)
    ess_fraction: 0.1                   # temper the pooled weights until ESS = this x the pass's particles
    bandwidth_factor: 1.0               # x Scott's rule
    defensive_fraction: 0.1             # share drawn from the prior
    posterior_share: 0.75               # share drawn from the linearised posterior x spread, once ESS >= from_ess
    posterior_spread: 1.5
    posterior_from_ess: 2
    # posterior_dof: 4                  # Student-t tails for the posterior component (absent: Gaussian)
    # posterior_covariance: cover_pooled  # widen it to cover the pooled particles' covariance (default: linearised)
  pruning: {at_steps: [4, 12], gap_per_step: 5}   # stop particles > 5 nats/step behind the best
  weighting: posterior                  # posterior (all passes, stated noise) | tempered (GrainLearning's)
  # ess_target: 0.2                     # scale the covariance to this ESS/N (evidences then not comparable)
  seed: 1

run:
  dir: stages                           # run directory
  threads: 0                            # threads across the ensemble; 0 = all cores
  keep_state_every: 10                  # full DEM states kept every k steps (and the latest)
  executor: local                       # local (this machine's cores) | slurm (job arrays); same files either way
  slurm:                                # the slurm executor (README: Running on a cluster)
    # partition: compute                # sbatch --partition; absent: the cluster's default
    time_limit: "01:00:00"              # sbatch --time of every job: M, M:S, H:M:S, D-H, D-H:M, D-H:M:S
    cpus_per_task: 1                    # sbatch --cpus-per-task; the task's particles share them
    particles_per_task: 4               # particles of one array task: ceil(filter.particles / this) tasks a step
    extra_sbatch_flags: []              # more #SBATCH lines, e.g. ["--account=geo", "--mem-per-cpu=2G"]
    max_retries: 2                      # resubmissions of a failed task before its particles are recorded as failed
    steps_ahead: 2                      # loading steps queued beyond the first unfinished one (afterok chain)
    poll_seconds: 10                    # seconds between two looks of the driver at squeue
    # demcal: apptainer exec demcal.sif demcal   # command the jobs run; absent: this demcal binary

diagnose:                               # `demcal diagnose` after a calibration (docs/diagnose.md)
  predict:                              # other recordings to predict, by label (default: none);
    toyoura_0.5MPa:                     # each an experiment section, its keys defaulting as there
      recording: data/toyoura_dtc_0.5MPa_obs100.dat
      confining_stress_pa: 5.0e5
      axial_strain_per_step: 0.001      # 100 steps of 0.1 %
      masked_steps: []
  prediction_particles: 8               # particles of largest weight run through the DEM per prediction (mean and 5-95 % band)
  dem_mechanisms: true                  # once converged, try DEM-level ones (bonds): a calibration of its own under diagnose/N<g>/
