# demcal: the paper's full set-up (Cheng et al. 2017): 2000 particles, 1000/2000/5000 grains.
# Days of CPU on this machine; run one law per run directory:
#   demcal --config paper.yaml --run-dir stages_hm run
#   demcal --config paper.yaml --set dem.contact_law=cl --run-dir stages_cl run
# Everything else as in pipeline.yaml, whose comments document every key.
#
# demcal pipeline: the one configuration. Every key is optional (defaults shown); relative
# paths resolve against this file's folder. Override any key on the command line, e.g.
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

packings:
  grains: [1000, 2000, 5000]            # one packing per grain count
  grading:                              # the authors' scaled Toyoura grading (by mass)
    sieve_diameters_mm: [5.75, 6.85, 8.16, 9.69, 11.50, 13.69, 16.26]
    cumulative_mass_fraction: [0.013, 0.021, 0.058, 0.174, 0.811, 0.927, 1.0]
  target_void_ratio: 0.68               # e0 the packing is densified to
  specimen_size_m: [0.05, 0.05, 0.10]   # specimen once at e0; the grains are scaled to fill it
  cloud_solid_fraction: 0.30            # solid fraction of the loose cloud (0.01-0.45)
  seed: 1
  densify: true                         # densify the cloud to e0 with the DEM (false: keep the loose cloud)

dem:
  contact_law: hm                       # cl (linear + moments) | hm (Hertz-Mindlin + moments)
  moment_law: yade                      # the authors' HM was YADE's MindlinPhys with includeMoment: krot = ktwist
                                        # = beta_m in N m/rad, rolling capped at eta_m (R1+R2)/2 Fn, twist uncapped,
                                        # so their beta_m = 0.148 means 0.148 N m/rad (under `scaled`, the authors'
                                        # set on YADE's packing peaks at 5.48 against YADE's 4.37). For CL the two
                                        # modes are the same law (their CL: kr = beta_m ks R1 R2, caps eta_m min(R1,R2) Fn)
  boundary: periodic                    # periodic cell (the paper's), or walls: six rigid walls, platen friction dem.platen_friction_deg (README)
  damping: 0.2                          # Cundall local non-viscous damping
  density_kg_m3: 2650.0
  density_scaling: 1000.0               # the authors' x1000
  timestep_safety: 0.8                  # fraction of the critical time step
  unbalanced_tolerance: 1.0e-3          # a loading step is relaxed below this unbalanced force ratio
  stress_tolerance: 1.0e-3              # ... and this relative error of the controlled stresses
  strain_rate_per_s: 0.1                # axial strain rate cap (lateral: 10x)
  servo_cell_mass_factor: 1.0           # cell mass / grain mass of the servo (YADE: 1; 0.1: ~22 % fewer DEM steps)
  step_budget: 200000                   # DEM steps per loading step before it is declared failed
  mean_overlap_bound: 0.05              # mean overlap / mean pair radius beyond which a particle is invalid
  preparation_friction_factor: 0.75     # densification: friction x this at each equilibrium
  preparation_friction_deg: 29.0        # densification starts from this friction

priors:                                 # uniform | log_uniform on [lower, upper] (METHOD.md Table 1)
  log10_young_pa: {kind: uniform, lower: 7.0, upper: 11.0}
  poisson: {kind: uniform, lower: 0.0, upper: 0.5}           # nu_c: CL ks/kn, HM Poisson ratio
  rolling_stiffness: {kind: uniform, lower: 0.0, upper: 1.0} # beta_m
  rolling_strength: {kind: uniform, lower: 0.0, upper: 1.0}  # eta_m
  friction_deg: {kind: uniform, lower: 0.0, upper: 60.0}     # mu

filter:
  particles: 2000                       # parameter samples, each a whole DEM simulation
  sampler: halton                       # halton | scrambled_halton | sobol | lhs
  observables: [stress_ratio, volumetric_strain]
  noise:                                # per observable: absolute | relative_to_measurement | relative_to_max
    stress_ratio: {kind: absolute, value: 0.04}
    volumetric_strain: {kind: absolute, value: 0.0009}
    radial_strain: {kind: absolute, value: 0.0009}
    # correlation: [[1, 0], [0, 1]]     # full correlation, in `observables` order
  iterations: 1                         # resampling iterations (1 = the paper's single pass)
  # ess_target: 0.2                     # scale the covariance to this ESS/N (evidences then not comparable)
  seed: 1

run:
  dir: stages                           # run directory
  threads: 0                            # threads across the ensemble; 0 = all cores
  keep_state_every: 10                  # full DEM states kept every k steps (and the latest)
