//! Range checks that types cannot express. Each problem is (dotted key, what was expected).

use super::schema::*;

type Problems = Vec<(String, String)>;

/// Most particles of an ensemble. Each is a whole DEM simulation (the paper: 2000), and memory
/// is allocated from the count before any DEM runs: the ensemble, the weights, the states.
pub const MAX_PARTICLES: usize = 100_000;

/// Most loading steps (the paper's recordings: 100); arrays of steps are allocated up front.
pub const MAX_STEPS: usize = 100_000;

pub use crate::dem::params::MIN_VOID_RATIO;

/// Bytes in words for messages: "3 GB", "512 MB".
fn bytes_in_words(b: f64) -> String {
    let units = [(1e15, "PB"), (1e12, "TB"), (1e9, "GB"), (1e6, "MB")];
    for (scale, unit) in units {
        if b >= scale {
            return format!("{:.0} {unit}", b / scale);
        }
    }
    format!("{:.0} kB", (b / 1e3).max(1.0))
}

/// Memory the ensemble of `n` particles takes (unit points and parameters, 5 each, as vectors,
/// and their copies when written), and one loading step's DEM states at `grains` grains
/// (about 0.5 MB a particle at 1000 grains, `stages/README.md`).
fn ensemble_memory(n: usize, grains: usize) -> String {
    let ensemble = n as f64 * 208.0;
    let states = n as f64 * grains as f64 * 500.0;
    format!(
        "the ensemble alone would need about {} of memory, one loading step's DEM states about {} at {grains} grains",
        bytes_in_words(ensemble),
        bytes_in_words(states)
    )
}

/// True when the symmetric matrix `r` is positive definite (its Cholesky factor exists).
fn positive_definite(r: &[Vec<f64>]) -> bool {
    let m = r.len();
    let mut l = vec![vec![0.0; m]; m];
    for i in 0..m {
        for j in 0..=i {
            let s = r[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return false;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    true
}

fn positive(p: &mut Problems, key: &str, v: f64, what: &str) {
    if !(v.is_finite() && v > 0.0) {
        p.push((key.into(), format!("expected a positive {what}, got {v}")));
    }
}

fn in_range(p: &mut Problems, key: &str, v: f64, lo: f64, hi: f64) {
    if !(v.is_finite() && v >= lo && v <= hi) {
        p.push((
            key.into(),
            format!("expected a value in [{lo}, {hi}], got {v}"),
        ));
    }
}

/// An initial void ratio at `key`: denser than random close packing is out of reach, and a
/// packing demcal densifies ends at its target, which friction reduction cannot loosen.
fn initial_void_ratio(p: &mut Problems, key: &str, e: f64, k: &Packings) {
    if !(e.is_finite() && e >= MIN_VOID_RATIO) {
        p.push((
            key.into(),
            format!("expected a void ratio of at least {MIN_VOID_RATIO}, got {e}"),
        ));
    } else if k.from_yade.is_none() && k.densify && e >= k.target_void_ratio {
        p.push((
            key.into(),
            format!(
                "expected a void ratio below the packing's, packings.target_void_ratio = {}, \
                 got {e}: the preparation only densifies (raise packings.target_void_ratio \
                 for a looser start)",
                k.target_void_ratio
            ),
        ));
    }
}

fn prior(p: &mut Problems, key: &str, b: &PriorBounds) {
    if !(b.lower.is_finite() && b.upper.is_finite()) {
        p.push((format!("{key}.lower"), "expected finite bounds".into()));
    } else if b.lower >= b.upper {
        p.push((
            format!("{key}.lower"),
            format!(
                "expected lower < upper, got lower = {} >= upper = {}",
                b.lower, b.upper
            ),
        ));
    } else if b.kind == PriorShape::LogUniform && b.lower <= 0.0 {
        p.push((
            format!("{key}.lower"),
            format!("a log_uniform prior needs lower > 0, got {}", b.lower),
        ));
    }
}

/// A prior of a platens' parameter (`key`): a valid prior whose bounds are `in_range` (else
/// `expected`, at `key.bound`), for a specimen between walls.
fn platen_prior(
    p: &mut Problems,
    c: &Config,
    key: &str,
    b: &PriorBounds,
    in_range: bool,
    bound: &str,
    expected: &str,
) {
    prior(p, key, b);
    if !in_range {
        p.push((format!("{key}.{bound}"), expected.into()));
    } else if c.dem.boundary != Boundary::Walls {
        p.push((
            key.into(),
            "platens exist only between rigid walls: set dem.boundary: walls".into(),
        ));
    }
}

/// All problems found, in schema order; the first one is reported.
pub fn check(c: &Config) -> Problems {
    let mut p = Problems::new();
    experiment(&mut p, "experiment", &c.experiment);
    for (label, e) in &c.experiment.joint {
        let key = format!("experiment.joint.{label}");
        if let Some(m) = label_problem(label) {
            p.push(("experiment.joint".into(), m));
        } else if label == crate::experiment::program::MAIN_LABEL {
            p.push((
                "experiment.joint".into(),
                format!("label '{label}' names `experiment` itself; choose another"),
            ));
        }
        experiment(&mut p, &key, e);
        if !e.joint.is_empty() {
            p.push((
                format!("{key}.joint"),
                "a joint test cannot have joint tests of its own; list them all under experiment.joint".into(),
            ));
        }
    }
    if let Some(steps) = c
        .experiment
        .joint
        .values()
        .try_fold(c.experiment.steps, |n, e| n.checked_add(e.steps))
        .filter(|&n| n > MAX_STEPS)
    {
        p.push((
            "experiment.joint".into(),
            format!("the tests have {steps} loading steps in all; expected at most {MAX_STEPS}"),
        ));
    }
    diagnose(&mut p, &c.diagnose);

    let k = &c.packings;
    if k.grains.is_empty() {
        p.push((
            "packings.grains".into(),
            "expected at least one grain count".into(),
        ));
    }
    for &n in &k.grains {
        if !(2..=1_000_000).contains(&n) {
            p.push((
                "packings.grains".into(),
                format!("expected grain counts in 2..=1000000, got {n}"),
            ));
            break;
        }
    }
    let g = &k.grading;
    if g.sieve_diameters_mm.len() < 2
        || g.sieve_diameters_mm.len() != g.cumulative_mass_fraction.len()
    {
        p.push((
            "packings.grading".into(),
            "expected at least two sieve diameters and as many cumulative mass fractions".into(),
        ));
    } else {
        let inc_d =
            g.sieve_diameters_mm.windows(2).all(|w| w[0] < w[1]) && g.sieve_diameters_mm[0] > 0.0;
        let inc_f = g.cumulative_mass_fraction.windows(2).all(|w| w[0] <= w[1]);
        let last = *g.cumulative_mass_fraction.last().unwrap_or(&0.0);
        if !inc_d {
            p.push((
                "packings.grading.sieve_diameters_mm".into(),
                "expected positive, increasing diameters".into(),
            ));
        } else if !inc_f || g.cumulative_mass_fraction[0] < 0.0 || (last - 1.0).abs() > 1e-9 {
            p.push((
                "packings.grading.cumulative_mass_fraction".into(),
                "expected non-decreasing fractions in [0, 1] ending at 1".into(),
            ));
        }
    }
    if k.target_void_ratio.is_finite() && k.target_void_ratio < MIN_VOID_RATIO {
        p.push((
            "packings.target_void_ratio".into(),
            format!(
                "expected a void ratio of at least {MIN_VOID_RATIO}, got {}: no random packing of spheres is that dense (random close packing has a solid fraction of 0.64 to 0.66 for gradings like Toyoura's, e = 0.52 to 0.56), so the friction-reduction preparation cannot reach it",
                k.target_void_ratio
            ),
        ));
    } else {
        in_range(
            &mut p,
            "packings.target_void_ratio",
            k.target_void_ratio,
            MIN_VOID_RATIO,
            3.0,
        );
    }
    for (i, &s) in k.specimen_size_m.iter().enumerate() {
        if !(s.is_finite() && s > 0.0) {
            p.push((
                "packings.specimen_size_m".to_string(),
                format!("expected positive sizes, got {s} at index {i}"),
            ));
        }
    }
    in_range(
        &mut p,
        "packings.cloud_solid_fraction",
        k.cloud_solid_fraction,
        0.01,
        0.45,
    );

    let d = &c.dem;
    if !(0.0..90.0).contains(&d.platen_friction_deg) {
        p.push((
            "dem.platen_friction_deg".into(),
            format!(
                "expected a friction angle in [0, 90) degrees, got {}",
                d.platen_friction_deg
            ),
        ));
    } else if d.platen_friction_deg != 0.0 && d.boundary != Boundary::Walls {
        p.push((
            "dem.platen_friction_deg".into(),
            "platens exist only between rigid walls: set dem.boundary: walls".into(),
        ));
    }
    if !(d.wall_rolling_strength.is_finite() && d.wall_rolling_strength >= 0.0) {
        p.push((
            "dem.wall_rolling_strength".into(),
            format!(
                "expected a rolling strength >= 0, got {}",
                d.wall_rolling_strength
            ),
        ));
    } else if d.wall_rolling_strength != 0.0 && d.boundary != Boundary::Walls {
        p.push((
            "dem.wall_rolling_strength".into(),
            "platens exist only between rigid walls: set dem.boundary: walls".into(),
        ));
    }
    in_range(&mut p, "dem.damping", d.damping, 0.0, 0.99);
    positive(&mut p, "dem.density_kg_m3", d.density_kg_m3, "density");
    positive(&mut p, "dem.density_scaling", d.density_scaling, "factor");
    if let Some(a) = &d.adaptive_density {
        let old = [
            ("target_time_step_s", a.target_time_step_s),
            ("max_inertial_number", a.max_inertial_number),
        ];
        for (name, v) in old {
            if v.is_some() {
                p.push((
                    format!("dem.adaptive_density.{name}"),
                    "no longer accepted: the density only sets the inertial number at the \
                     strain-rate cap, and a time-step target moved the authors' HM peak by +0.2 \
                     (docs/performance.md, \"Density scaling\"); expected \
                     {inertial_number: I}, e.g. 2.3e-3 for the authors' x1000 at 0.1/s"
                        .into(),
                ));
            }
        }
        match a.inertial_number {
            Some(i) => in_range(&mut p, "dem.adaptive_density.inertial_number", i, 1e-6, 0.1),
            None => {
                if old.iter().all(|(_, v)| v.is_none()) {
                    p.push((
                        "dem.adaptive_density".into(),
                        "expected {inertial_number: I} (I in [1e-6, 0.1])".into(),
                    ))
                }
            }
        }
    }
    in_range(&mut p, "dem.timestep_safety", d.timestep_safety, 1e-3, 1.0);
    positive(
        &mut p,
        "dem.unbalanced_tolerance",
        d.unbalanced_tolerance,
        "ratio",
    );
    positive(
        &mut p,
        "dem.stress_tolerance",
        d.stress_tolerance,
        "relative tolerance",
    );
    positive(&mut p, "dem.strain_rate_per_s", d.strain_rate_per_s, "rate");
    positive(
        &mut p,
        "dem.servo_cell_mass_factor",
        d.servo_cell_mass_factor,
        "mass ratio",
    );
    if d.step_budget == 0 {
        p.push((
            "dem.step_budget".into(),
            "expected a positive number of DEM steps".into(),
        ));
    }
    positive(
        &mut p,
        "dem.mean_overlap_bound",
        d.mean_overlap_bound,
        "ratio",
    );
    in_range(
        &mut p,
        "dem.preparation_friction_factor",
        d.preparation_friction_factor,
        0.01,
        0.999,
    );
    in_range(
        &mut p,
        "dem.preparation_friction_deg",
        d.preparation_friction_deg,
        0.0,
        89.0,
    );
    if !(d.cohesion_pa.is_finite() && d.cohesion_pa >= 0.0) {
        p.push((
            "dem.cohesion_pa".into(),
            format!("expected a cohesion >= 0 Pa, got {}", d.cohesion_pa),
        ));
    }

    if let Some(e) = d.initial_void_ratio {
        initial_void_ratio(&mut p, "dem.initial_void_ratio", e, &c.packings);
    }

    let pr = &c.priors;
    if let Some(b) = &pr.initial_void_ratio {
        prior(&mut p, "priors.initial_void_ratio", b);
        initial_void_ratio(
            &mut p,
            "priors.initial_void_ratio.lower",
            b.lower,
            &c.packings,
        );
        initial_void_ratio(
            &mut p,
            "priors.initial_void_ratio.upper",
            b.upper,
            &c.packings,
        );
    }
    if let Some(b) = &pr.platen_friction_deg {
        let angles = b.lower >= 0.0 && b.upper < 90.0;
        platen_prior(
            &mut p,
            c,
            "priors.platen_friction_deg",
            b,
            angles,
            "upper",
            "expected friction angles in [0, 90) degrees",
        );
    }
    if let Some(b) = &pr.wall_rolling_strength {
        let positive = b.lower >= 0.0;
        platen_prior(
            &mut p,
            c,
            "priors.wall_rolling_strength",
            b,
            positive,
            "lower",
            "expected a rolling strength >= 0",
        );
    }
    if let Some(b) = &pr.cohesion_pa {
        prior(&mut p, "priors.cohesion_pa", b);
        if b.lower < 0.0 {
            p.push((
                "priors.cohesion_pa.lower".into(),
                "expected a cohesion >= 0 Pa".into(),
            ));
        }
    }
    prior(&mut p, "priors.log10_young_pa", &pr.log10_young_pa);
    prior(&mut p, "priors.poisson", &pr.poisson);
    prior(&mut p, "priors.rolling_stiffness", &pr.rolling_stiffness);
    prior(&mut p, "priors.rolling_strength", &pr.rolling_strength);
    prior(&mut p, "priors.friction_deg", &pr.friction_deg);
    if pr.friction_deg.upper >= 90.0 || pr.friction_deg.lower < 0.0 {
        p.push((
            "priors.friction_deg.upper".into(),
            "expected friction angles in [0, 90) degrees".into(),
        ));
    }
    if pr.poisson.lower < 0.0 {
        p.push((
            "priors.poisson.lower".into(),
            "expected a non-negative lower bound".into(),
        ));
    }
    // A draw above 0.5 is no material for Hertz-Mindlin (E/(1 - nu^2) and the shear modulus
    // lose their meaning): every such particle would fail at compaction, unannounced.
    if c.dem.contact_law == ContactLawChoice::Hm && pr.poisson.upper > 0.5 {
        p.push((
            "priors.poisson.upper".into(),
            format!(
                "expected an upper bound of at most 0.5 with dem.contact_law: hm, got {}: Hertz-Mindlin reads nu as the grains' Poisson ratio, which must be below 0.5 (with cl it is ks/kn and may be larger)",
                pr.poisson.upper
            ),
        ));
    }

    let f = &c.filter;
    if f.particles == 0 {
        p.push((
            "filter.particles".into(),
            "expected at least one particle".into(),
        ));
    } else if f.particles > MAX_PARTICLES {
        let grains = k.grains.iter().copied().max().unwrap_or(1000);
        p.push((
            "filter.particles".into(),
            format!(
                "expected at most {MAX_PARTICLES} particles (each one is a whole DEM simulation; the paper uses 2000), got {}: {}",
                f.particles,
                ensemble_memory(f.particles, grains)
            ),
        ));
    }
    iterations(&mut p, c);
    if f.observables.is_empty() {
        p.push((
            "filter.observables".into(),
            "expected at least one observable".into(),
        ));
    }
    for (name, t) in [
        ("stress_ratio", &f.noise.stress_ratio),
        ("volumetric_strain", &f.noise.volumetric_strain),
        ("radial_strain", &f.noise.radial_strain),
    ] {
        positive(
            &mut p,
            &format!("filter.noise.{name}.value"),
            t.value,
            "noise level",
        );
    }
    if let Some(r) = &f.noise.correlation {
        if let Some(msg) = correlation_problem(r, f.observables.len()) {
            p.push(("filter.noise.correlation".into(), msg));
        }
    }
    if let Some(t) = f.ess_target {
        if !(t > 0.0 && t <= 1.0) {
            p.push((
                "filter.ess_target".into(),
                format!("expected ESS/N in (0, 1], got {t}"),
            ));
        }
    }
    if c.run.dir.trim().is_empty() {
        p.push(("run.dir".into(), "expected a run directory".into()));
    }
    if c.run.keep_state_every == 0 {
        p.push((
            "run.keep_state_every".into(),
            "expected a positive step interval".into(),
        ));
    }
    slurm(&mut p, &c.run.slurm);
    p
}

/// What is wrong with correlation matrix `r` for `m` observables, if anything: its shape, its
/// symmetry and diagonal, then whether it is positive definite (a correlation matrix of
/// Gaussian noise must be, and the likelihood needs its Cholesky factor).
fn correlation_problem(r: &[Vec<f64>], m: usize) -> Option<String> {
    let square = r.len() == m && r.iter().all(|row| row.len() == m);
    if !square {
        return Some(format!(
            "expected a {m} x {m} matrix (one row and column per filter.observables entry), got {} rows of {:?} entries",
            r.len(),
            r.iter().map(|row| row.len()).collect::<Vec<_>>()
        ));
    }
    let finite = r.iter().flatten().all(|x| x.is_finite());
    let unit = (0..m).all(|i| (r[i][i] - 1.0).abs() < 1e-12);
    let symmetric = (0..m).all(|i| (0..m).all(|j| (r[i][j] - r[j][i]).abs() < 1e-12));
    if !(finite && unit && symmetric) {
        return Some(format!(
            "expected a symmetric {m} x {m} matrix with unit diagonal (one row per filter.observables entry)"
        ));
    }
    if !positive_definite(r) {
        return Some(format!(
            "symmetric with unit diagonal but not positive definite, so no noise has these correlations (with two observables: |r| < 1; with more, the correlations must also agree with each other), got {r:?}"
        ));
    }
    None
}

/// What is wrong with a test's label, which names files and figure panels.
fn label_problem(label: &str) -> Option<String> {
    (label.is_empty()
        || !label
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c)))
    .then(|| format!("label '{label}': expected letters, digits, '.', '_' or '-' (it names files)"))
}

/// An experiment section (`experiment`, one of `experiment.joint` or of `diagnose.predict`)
/// at key `prefix`.
fn experiment(p: &mut Problems, prefix: &str, e: &Experiment) {
    if e.recording.trim().is_empty() {
        p.push((
            format!("{prefix}.recording"),
            "expected a recording file name".into(),
        ));
    }
    positive(
        p,
        &format!("{prefix}.confining_stress_pa"),
        e.confining_stress_pa,
        "stress in Pa",
    );
    positive(
        p,
        &format!("{prefix}.axial_strain_per_step"),
        e.axial_strain_per_step,
        "strain (fraction)",
    );
    if e.axial_strain_per_step > 0.05 {
        p.push((
            format!("{prefix}.axial_strain_per_step"),
            format!(
                "expected a fraction well below 0.05 (0.00085 is 0.085 %), got {}",
                e.axial_strain_per_step
            ),
        ));
    }
    if e.steps == 0 {
        p.push((
            format!("{prefix}.steps"),
            "expected at least one loading step".into(),
        ));
    } else if e.steps > MAX_STEPS {
        p.push((
            format!("{prefix}.steps"),
            format!(
                "expected at most {MAX_STEPS} loading steps (the paper's recordings have 100), got {}: the step grid alone would need about {} of memory",
                e.steps,
                bytes_in_words(e.steps as f64 * 8.0 * 6.0)
            ),
        ));
    }
    if e.columns.stress_ratio.is_none() && e.columns.deviator_stress.is_none() {
        p.push((
            format!("{prefix}.columns"),
            "expected a stress_ratio or a deviator_stress column".into(),
        ));
    }
    if e.columns.stress_ratio.is_some() && e.columns.deviator_stress.is_some() {
        p.push((
            format!("{prefix}.columns"),
            "give either stress_ratio or deviator_stress, not both".into(),
        ));
    }
    if e.columns.volumetric_strain.is_none() {
        p.push((
            format!("{prefix}.columns"),
            "expected a volumetric_strain column".into(),
        ));
    }
    if let Some(n) = &e.noise {
        for (name, t) in [
            ("stress_ratio", &n.stress_ratio),
            ("volumetric_strain", &n.volumetric_strain),
            ("radial_strain", &n.radial_strain),
        ] {
            let Some(t) = t else { continue };
            positive(
                p,
                &format!("{prefix}.noise.{name}.value"),
                t.value,
                "noise level",
            );
            if !(t.model_error >= 0.0 && t.model_error.is_finite()) {
                p.push((
                    format!("{prefix}.noise.{name}.model_error"),
                    format!("expected a standard deviation >= 0, got {}", t.model_error),
                ));
            }
        }
    }
    // Masked steps beyond `steps` are allowed (ignored), so a shortened run keeps the file's mask.
    if e.masked_steps.contains(&0) {
        p.push((
            format!("{prefix}.masked_steps"),
            "loading steps are numbered from 1".into(),
        ));
    } else if e.steps > 0 && (1..=e.steps).all(|t| e.masked_steps.contains(&t)) {
        p.push((
            format!("{prefix}.masked_steps"),
            format!(
                "masks every loading step 1..={}, so the likelihood is empty and the weights never leave the prior; expected at least one step left unmasked",
                e.steps
            ),
        ));
    }
}

fn diagnose(p: &mut Problems, d: &Diagnose) {
    for (label, e) in &d.predict {
        if let Some(m) = label_problem(label) {
            p.push(("diagnose.predict".into(), m));
        }
        experiment(p, &format!("diagnose.predict.{label}"), e);
        if !e.joint.is_empty() {
            p.push((
                format!("diagnose.predict.{label}.joint"),
                "a prediction is one test; give each its own label".into(),
            ));
        }
    }
    if d.prediction_particles == 0 {
        p.push((
            "diagnose.prediction_particles".into(),
            "expected at least one particle".into(),
        ));
    }
    if !(d.refine_improvement > 0.0 && d.refine_improvement < 1.0) {
        p.push((
            "diagnose.refine_improvement".into(),
            format!(
                "expected a fraction in (0, 1) of the flagged residual energy, got {}",
                d.refine_improvement
            ),
        ));
    }
}

/// The `run.slurm` options: what sbatch would refuse, or what would break a job script.
fn slurm(p: &mut Problems, s: &SlurmOptions) {
    if let Some(part) = &s.partition {
        if part.is_empty()
            || part
                .chars()
                .any(|c| c.is_whitespace() || c == '\'' || c == '"')
        {
            p.push((
                "run.slurm.partition".into(),
                format!("expected a partition name (no spaces or quotes), got {part:?}"),
            ));
        }
    }
    if !valid_time_limit(&s.time_limit) {
        p.push((
            "run.slurm.time_limit".into(),
            format!(
                "expected a Slurm time limit (minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS), got {:?}",
                s.time_limit
            ),
        ));
    }
    if s.cpus_per_task == 0 {
        p.push((
            "run.slurm.cpus_per_task".into(),
            "expected at least one CPU per task".into(),
        ));
    }
    if s.particles_per_task == 0 {
        p.push((
            "run.slurm.particles_per_task".into(),
            "expected at least one particle per task".into(),
        ));
    }
    for f in &s.extra_sbatch_flags {
        if !f.starts_with('-') || f.contains('\n') || f.contains('\r') {
            p.push((
                "run.slurm.extra_sbatch_flags".into(),
                format!("expected sbatch options such as \"--account=geo\" (one line each, starting with -), got {f:?}"),
            ));
            break;
        }
    }
    if !(s.poll_seconds.is_finite() && (0.1..=3600.0).contains(&s.poll_seconds)) {
        p.push((
            "run.slurm.poll_seconds".into(),
            format!("expected seconds in [0.1, 3600], got {}", s.poll_seconds),
        ));
    }
    if let Some(d) = &s.demcal {
        if d.trim().is_empty() || d.contains('\n') {
            p.push((
                "run.slurm.demcal".into(),
                "expected a one-line shell command that runs demcal".into(),
            ));
        }
    }
}

/// Slurm's time formats: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S` (whole numbers).
fn valid_time_limit(t: &str) -> bool {
    let num = |x: &str| !x.is_empty() && x.len() <= 6 && x.bytes().all(|b| b.is_ascii_digit());
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, t),
    };
    if days.is_some_and(|d| !num(d)) {
        return false;
    }
    let parts: Vec<&str> = rest.split(':').collect();
    if !parts.iter().all(|x| num(x)) {
        return false;
    }
    (1..=3).contains(&parts.len())
}

/// The iterative calibration's keys (`filter.iterations` and what goes with it).
fn iterations(p: &mut Vec<(String, String)>, c: &crate::config::Config) {
    let f = &c.filter;
    if f.iterations == 0 || f.iterations > 99 {
        p.push((
            "filter.iterations".into(),
            format!("expected 1..=99 passes, got {}", f.iterations),
        ));
    }
    if f.particles_per_iteration == Some(0) {
        p.push((
            "filter.particles_per_iteration".into(),
            "expected at least one particle".into(),
        ));
    }
    let q = &f.proposal;
    if !(q.ess_fraction > 0.0 && q.ess_fraction <= 1.0) {
        p.push((
            "filter.proposal.ess_fraction".into(),
            format!("expected a fraction in (0, 1], got {}", q.ess_fraction),
        ));
    }
    positive(
        p,
        "filter.proposal.update_inflation",
        q.update_inflation,
        "inflation of the ensemble update",
    );
    positive(
        p,
        "filter.proposal.bandwidth_factor",
        q.bandwidth_factor,
        "bandwidth factor",
    );
    if !(q.defensive_fraction > 0.0 && q.defensive_fraction < 1.0) {
        p.push((
            "filter.proposal.defensive_fraction".into(),
            format!(
                "expected a share of the prior in (0, 1) (0 would leave importance weights unbounded), got {}",
                q.defensive_fraction
            ),
        ));
    }
    if !(0.0..=1.0).contains(&q.posterior_share) {
        p.push((
            "filter.proposal.posterior_share".into(),
            format!(
                "expected a share of the pass in [0, 1], got {}",
                q.posterior_share
            ),
        ));
    }
    positive(
        p,
        "filter.proposal.posterior_spread",
        q.posterior_spread,
        "multiple of the posterior's sd",
    );
    if q.posterior_dof == Some(0) {
        p.push((
            "filter.proposal.posterior_dof".into(),
            "expected >= 1 degree of freedom for the Student-t tails (absent: Gaussian), got 0"
                .into(),
        ));
    }
    if !(q.posterior_from_ess >= 0.0 && q.posterior_from_ess.is_finite()) {
        p.push((
            "filter.proposal.posterior_from_ess".into(),
            format!(
                "expected an effective sample size >= 0, got {}",
                q.posterior_from_ess
            ),
        ));
    }
    if let Some(s) = f.stop_shift {
        if !(s > 0.0 && s.is_finite()) {
            p.push((
                "filter.stop_shift".into(),
                format!("expected a positive shift (posterior sds), got {s}"),
            ));
        } else if f.stop_ess.is_none() {
            p.push((
                "filter.stop_shift".into(),
                "needs filter.stop_ess: the shift is checked once the ESS is reached".into(),
            ));
        }
    }
    if let Some(e) = f.stop_ess {
        if !(e >= 1.0 && e.is_finite()) {
            p.push((
                "filter.stop_ess".into(),
                format!("expected an effective sample size >= 1, got {e}"),
            ));
        }
    }
    if let Some(r) = &f.pruning {
        // Steps at or beyond the last are never reached by the check (the last step is
        // never pruned), so a shortened experiment keeps the default rule.
        if r.at_steps.is_empty() || r.at_steps.contains(&0) {
            p.push((
                "filter.pruning.at_steps".into(),
                format!(
                    "expected loading steps >= 1 after which to prune (null: no pruning), got {:?}",
                    r.at_steps
                ),
            ));
        }
        if !(r.gap_per_step > 0.0 && r.gap_per_step.is_finite()) {
            p.push((
                "filter.pruning.gap_per_step".into(),
                format!(
                    "expected a positive gap in nats per step, got {}",
                    r.gap_per_step
                ),
            ));
        }
    }
    for (name, t) in [
        ("stress_ratio", &f.noise.stress_ratio),
        ("volumetric_strain", &f.noise.volumetric_strain),
        ("radial_strain", &f.noise.radial_strain),
    ] {
        if !(t.model_error >= 0.0 && t.model_error.is_finite()) {
            p.push((
                format!("filter.noise.{name}.model_error"),
                format!("expected a standard deviation >= 0, got {}", t.model_error),
            ));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::valid_time_limit;

    #[test]
    fn slurm_time_limits() {
        for ok in ["30", "30:00", "01:00:00", "2-0", "2-12:30", "1-00:00:00"] {
            assert!(valid_time_limit(ok), "{ok}");
        }
        for bad in ["", "1h", "1:2:3:4", "-1", "1-", "a-1", "1:xx", "1 hour"] {
            assert!(!valid_time_limit(bad), "{bad}");
        }
    }
}
