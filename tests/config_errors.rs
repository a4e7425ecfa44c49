//! Golden tests: every bad configuration exits 2 with one message naming where and what.

mod common;
use common::*;

/// (what, edit of the default pipeline.yaml, --set arguments, expected stderr)
/// One golden case: what, edit of the default file, `--set` arguments, expected stderr.
type Case = (
    &'static str,
    Box<dyn Fn(String) -> String>,
    Vec<&'static str>,
    &'static str,
);

fn cases() -> Vec<Case> {
    vec![
        (
            "unknown key",
            Box::new(|y: String| y.replace("  particles: 64", "  particels: 64")),
            vec![],
            "demcal: error: pipeline.yaml:{L:particels:}:3: unknown field `particels`, expected one of particles, sampler, observables, noise, iterations, particles_per_iteration, proposal, stop_ess, stop_shift, pruning, weighting, ess_target, seed",
        ),
        (
            "wrong type",
            Box::new(|y: String| y.replace("  particles: 64", "  particles: many")),
            vec![],
            "demcal: error: pipeline.yaml:{L:particles: many}:14: expected a whole number >= 0",
        ),
        (
            "negative stress",
            Box::new(|y: String| y.replace("confining_stress_pa: 2.0e5", "confining_stress_pa: -2.0e5")),
            vec![],
            "demcal: error: pipeline.yaml:{L:confining_stress_pa:}:3: experiment.confining_stress_pa: expected a positive stress in Pa, got -200000",
        ),
        (
            "lower >= upper",
            Box::new(|y: String| y.replace("{kind: uniform, lower: 0.0, upper: 60.0}", "{kind: uniform, lower: 60.0, upper: 10.0}")),
            vec![],
            "demcal: error: pipeline.yaml:{L:friction_deg: {kind}:3: priors.friction_deg.lower: expected lower < upper, got lower = 60 >= upper = 10",
        ),
        ("zero particles (from --set)", Box::new(|y| y), vec!["--set", "filter.particles=0"], "demcal: error: --set filter.particles=0: filter.particles: expected at least one particle"),
        ("steps beyond the recording", Box::new(|y: String| y.replace("  steps: 100 ", "  steps: 150 ")), vec![], "demcal: error: pipeline.yaml:{L:  steps: 150}:3: experiment.steps: data/toyoura_dtc_0.2MPa_obs100_HM.dat: has 100 data rows but experiment.steps = 150; lower experiment.steps or give an axial_strain column"),
        (
            "missing data file",
            Box::new(|y: String| y.replace("data/toyoura_dtc_0.2MPa_obs100_HM.dat", "data/missing.dat")),
            vec![],
            "demcal: error: pipeline.yaml:{L:recording:}:3: experiment.recording: data/missing.dat: cannot read the recording: No such file or directory (os error 2)",
        ),
        ("stop_shift not positive", Box::new(|y| y), vec!["--set", "filter.stop_shift=-1"], "demcal: error: --set filter.stop_shift=-1: filter.stop_shift: expected a positive shift (posterior sds), got -1"),
        ("stop_shift without stop_ess", Box::new(|y| y), vec!["--set", "filter.stop_ess=null", "--set", "filter.stop_shift=0.3"], "demcal: error: --set filter.stop_shift=0.3: filter.stop_shift: needs filter.stop_ess: the shift is checked once the ESS is reached"),
        ("posterior share above 1", Box::new(|y| y), vec!["--set", "filter.proposal.posterior_share=1.5"], "demcal: error: --set filter.proposal.posterior_share=1.5: filter.proposal.posterior_share: expected a share of the pass in [0, 1], got 1.5"),
        ("t tails of no degree of freedom", Box::new(|y| y), vec!["--set", "filter.proposal.posterior_dof=0"], "demcal: error: --set filter.proposal.posterior_dof=0: filter.proposal.posterior_dof: expected >= 1 degree of freedom for the Student-t tails (absent: Gaussian), got 0"),
        ("unknown posterior covariance", Box::new(|y| y), vec!["--set", "filter.proposal.posterior_covariance=bogus"], "demcal: error: --set filter.proposal.posterior_covariance=bogus: wrong value for filter.proposal.posterior_covariance: unknown variant `bogus`, expected `linearised` or `cover_pooled`"),
        ("negative cohesion", Box::new(|y| y), vec!["--set", "dem.cohesion_pa=-1"], "demcal: error: --set dem.cohesion_pa=-1: dem.cohesion_pa: expected a cohesion >= 0 Pa, got -1"),
        ("cohesion prior below zero", Box::new(|y| y), vec!["--set", "priors.cohesion_pa={kind: uniform, lower: -1.0e3, upper: 1.0e5}"], "demcal: error: --set priors.cohesion_pa={kind: uniform, lower: -1.0e3, upper: 1.0e5}: priors.cohesion_pa.lower: expected a cohesion >= 0 Pa"),
        ("initial void ratio denser than random close packing", Box::new(|y| y), vec!["--set", "dem.initial_void_ratio=0.3"], "demcal: error: --set dem.initial_void_ratio=0.3: dem.initial_void_ratio: expected a void ratio of at least 0.45, got 0.3"),
        ("initial void ratio prior looser than the packing", Box::new(|y| y), vec!["--set", "priors.initial_void_ratio={kind: uniform, lower: 0.6, upper: 0.7}"], "demcal: error: --set priors.initial_void_ratio={kind: uniform, lower: 0.6, upper: 0.7}: priors.initial_void_ratio.upper: expected a void ratio below the packing's, packings.target_void_ratio = 0.68, got 0.7: the preparation only densifies (raise packings.target_void_ratio for a looser start)"),
        ("platen friction without platens", Box::new(|y| y), vec!["--set", "dem.platen_friction_deg=10"], "demcal: error: --set dem.platen_friction_deg=10: dem.platen_friction_deg: platens exist only between rigid walls: set dem.boundary: walls"),
        ("platen friction prior without platens", Box::new(|y| y), vec!["--set", "priors.platen_friction_deg={kind: uniform, lower: 0.0, upper: 20.0}"], "demcal: error: --set priors.platen_friction_deg={kind: uniform, lower: 0.0, upper: 20.0}: priors.platen_friction_deg: platens exist only between rigid walls: set dem.boundary: walls"),
        ("negative rolling strength at the platens", Box::new(|y| y), vec!["--set", "dem.boundary=walls", "--set", "dem.wall_rolling_strength=-0.1"], "demcal: error: --set dem.wall_rolling_strength=-0.1: dem.wall_rolling_strength: expected a rolling strength >= 0, got -0.1"),
        ("malformed --set", Box::new(|y| y), vec!["--set", "filter.particles"], "demcal: error: --set filter.particles: expected KEY=VALUE, e.g. --set filter.particles=64"),
        ("unknown --set key", Box::new(|y| y), vec!["--set", "filter.partcles=3"], "demcal: error: --set filter.partcles=3: unknown key 'partcles' under 'filter'; expected one of: ess_target, iterations, noise, observables, particles, particles_per_iteration, proposal, pruning, sampler, seed, stop_ess, stop_shift, weighting"),
        ("wrong --set type", Box::new(|y| y), vec!["--set", "packings.grains=lots"], "demcal: error: --set packings.grains=lots: wrong value for packings.grains: invalid type: string \"lots\", expected a sequence"),
        (
            "log-uniform prior at zero",
            Box::new(|y: String| y.replace("poisson: {kind: uniform, lower: 0.0", "poisson: {kind: log_uniform, lower: 0.0")),
            vec![],
            "demcal: error: pipeline.yaml:{L:poisson: {kind}:3: priors.poisson.lower: a log_uniform prior needs lower > 0, got 0",
        ),
        ("unknown contact law", Box::new(|y: String| y.replace("contact_law: hm", "contact_law: hertz")), vec![], "demcal: error: pipeline.yaml:{L:contact_law:}:16: unknown variant `hertz`, expected one of cl, hm"),
        ("old density band", Box::new(|y| y), vec!["--set", "dem.adaptive_density={target_time_step_s: 1.2e-4}"], "demcal: error: --set dem.adaptive_density={target_time_step_s: 1.2e-4}: dem.adaptive_density.target_time_step_s: no longer accepted: the density only sets the inertial number at the strain-rate cap, and a time-step target moved the authors' HM peak by +0.2 (docs/performance.md, \"Density scaling\"); expected {inertial_number: I}, e.g. 2.3e-3 for the authors' x1000 at 0.1/s"),
        ("missing configuration", Box::new(|y| y), vec!["--config", "nope.yaml"], "demcal: error: nope.yaml: cannot read the configuration (No such file or directory (os error 2)); pass --config FILE"),
        // Sizes that would be allocated before anything runs (a 10^9 ensemble aborted, rc 134).
        ("a billion particles", Box::new(|y| y), vec!["--set", "filter.particles=1000000000"], "demcal: error: --set filter.particles=1000000000: filter.particles: expected at most 100000 particles (each one is a whole DEM simulation; the paper uses 2000), got 1000000000: the ensemble alone would need about 208 GB of memory, one loading step's DEM states about 500 TB at 1000 grains"),
        ("10^12 loading steps", Box::new(|y: String| y.replace("  steps: 100 ", "  steps: 1000000000000 ")), vec![], "demcal: error: pipeline.yaml:{L:  steps: 1000000000000}:3: experiment.steps: expected at most 100000 loading steps (the paper's recordings have 100), got 1000000000000: the step grid alone would need about 48 TB of memory"),
        // Accepted without a word before.
        (
            "void ratio below random close packing",
            Box::new(|y: String| y.replace("target_void_ratio: 0.68", "target_void_ratio: 0.2 ")),
            vec![],
            "demcal: error: pipeline.yaml:{L:target_void_ratio:}:3: packings.target_void_ratio: expected a void ratio of at least 0.45, got 0.2: no random packing of spheres is that dense (random close packing has a solid fraction of 0.64 to 0.66 for gradings like Toyoura's, e = 0.52 to 0.56), so the friction-reduction preparation cannot reach it",
        ),
        (
            "Hertz-Mindlin Poisson ratio above 0.5",
            Box::new(|y: String| y.replace("poisson: {kind: uniform, lower: 0.0, upper: 0.5}", "poisson: {kind: uniform, lower: 0.0, upper: 0.7}")),
            vec![],
            "demcal: error: pipeline.yaml:{L:poisson: {kind}:3: priors.poisson.upper: expected an upper bound of at most 0.5 with dem.contact_law: hm, got 0.7: Hertz-Mindlin reads nu as the grains' Poisson ratio, which must be below 0.5 (with cl it is ks/kn and may be larger)",
        ),
        (
            "every loading step masked",
            Box::new(|y: String| y.replace("  steps: 100 ", "  steps: 3   ").replace("masked_steps: [96, 97, 98, 99, 100]", "masked_steps: [3, 1, 2]")),
            vec![],
            "demcal: error: pipeline.yaml:{L:masked_steps: [3}:3: experiment.masked_steps: masks every loading step 1..=3, so the likelihood is empty and the weights never leave the prior; expected at least one step left unmasked",
        ),
        // Misleading before.
        ("correlation not positive definite", Box::new(|y| y), vec!["--set", "filter.noise.correlation=[[1, 1.2], [1.2, 1]]"], "demcal: error: --set filter.noise.correlation=[[1, 1.2], [1.2, 1]]: filter.noise.correlation: symmetric with unit diagonal but not positive definite, so no noise has these correlations (with two observables: |r| < 1; with more, the correlations must also agree with each other), got [[1.0, 1.2], [1.2, 1.0]]"),
        ("correlation of the wrong shape", Box::new(|y| y), vec!["--set", "filter.noise.correlation=[[1, 0], [0]]"], "demcal: error: --set filter.noise.correlation=[[1, 0], [0]]: filter.noise.correlation: expected a 2 x 2 matrix (one row and column per filter.observables entry), got 2 rows of [2, 1] entries"),
        (
            "unclosed [ (the parser stops at the next key)",
            Box::new(|y: String| y.replace("grains: [1000]  ", "grains: [1000   ")),
            vec![],
            "demcal: error: pipeline.yaml:{L:grains: [1000 }:11: unclosed '[': this list has no closing ']' (line {L:  grading:}: illegal placement of ':' indicator)",
        ),
        (
            "a line indented too far (read as the value above)",
            Box::new(|y: String| y.replace("  seed: 1\n  densify", "   seed: 1\n  densify")),
            vec![],
            "demcal: error: pipeline.yaml:{L:   seed: 1}:4: indented more than `cloud_solid_fraction` on line {L:cloud_solid_fraction:}, so YAML reads it as more of that key's value; indent `seed` like the keys beside it (line {L:cloud_solid_fraction:}: comment intercepting the multiline text)",
        ),
        (
            "keys not indented under their section",
            Box::new(|y: String| y.replace("\n  particles: 64", "\nparticles: 64")),
            vec![],
            "demcal: error: pipeline.yaml:{L:particles: 64}:1: the keys of `filter:` (line {L:filter:}) go on the lines after it, indented more; `particles` is not, so `filter` is left empty (line {L:filter:}: expected a section of `key: value` lines)",
        ),
    ]
}

/// Replace each `{L:needle}` by the 1-based number of the first line containing `needle`,
/// so the goldens survive edits of the default file elsewhere.
fn with_lines(golden: &str, yaml: &str) -> String {
    let mut out = golden.to_string();
    while let Some(start) = out.find("{L:") {
        let end = start + out[start..].find('}').expect("closing brace");
        let needle = &out[start + 3..end];
        let needle = needle
            .strip_suffix(" {kind")
            .map(|n| format!("{n} {{kind"))
            .unwrap_or(needle.to_string());
        let line = yaml
            .lines()
            .position(|l| l.contains(&needle))
            .expect("needle in yaml")
            + 1;
        out.replace_range(start..=end, &line.to_string());
    }
    out
}

#[test]
fn each_bad_input_exits_2_with_a_located_message() {
    let mut failures = Vec::new();
    for (what, edit, sets, want) in cases() {
        let dir = scratch(&edit);
        let yaml = std::fs::read_to_string(dir.path().join("pipeline.yaml")).unwrap();
        let want = &with_lines(want, &yaml);
        let mut args: Vec<&str> = sets.clone();
        args.push("prepare");
        let out = demcal(dir.path(), &args);
        let err = stderr(&out);
        if out.status.code() != Some(2) || err.trim_end() != want || err.contains("panicked") {
            failures.push(format!(
                "{what}: exit {:?}\n  got:  {}\n  want: {want}",
                out.status.code(),
                err.trim_end()
            ));
        }
        // Nothing was written for a refused configuration.
        assert!(
            !dir.path().join("stages/prepare").exists(),
            "{what}: wrote output"
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_shipped_configurations_are_valid() {
    for f in ["pipeline.yaml", "paper.yaml"] {
        let cfg = demcal::config::load(&root().join(f), &[], None);
        assert!(
            cfg.is_ok(),
            "{f}: {}",
            cfg.err().map(|e| e.to_string()).unwrap_or_default()
        );
    }
    let paper = demcal::config::load(&root().join("paper.yaml"), &[], None).unwrap();
    assert_eq!(paper.config.filter.particles, 2000);
    assert_eq!(paper.config.packings.grains, vec![1000, 2000, 5000]);
}

#[test]
fn a_recording_starting_after_zero_strain_masks_or_anchors_the_steps_before_it() {
    // The digitised Toyoura curve without its first two points: it starts at 0.4587 %.
    let dir = tempfile::tempdir().unwrap();
    let text =
        std::fs::read_to_string(root().join("data/toyoura_dtc_0.2MPa_digitised.data")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let late = [&lines[..1], &lines[3..]].concat().join("\n");
    std::fs::write(dir.path().join("late.data"), late).unwrap();
    std::fs::copy(
        root().join("pipeline.yaml"),
        dir.path().join("pipeline.yaml"),
    )
    .unwrap();
    std::fs::create_dir(dir.path().join("data")).unwrap();
    std::fs::copy(
        root().join("data/yade_pack_N1000_seed1_e0.68.txt"),
        dir.path().join("data/yade_pack_N1000_seed1_e0.68.txt"),
    )
    .unwrap();
    let mut sets: Vec<String> = [
        "experiment.recording=late.data",
        "experiment.columns={axial_strain: e_z, stress_ratio: s33_over_s11, volumetric_strain: e_v, radial_strain: e_x}",
        "experiment.steps=20",
        "experiment.axial_strain_per_step=0.001",
        "experiment.masked_steps=[7]",
    ]
    .map(String::from)
    .to_vec();
    let cfg = demcal::config::load(&dir.path().join("pipeline.yaml"), &sets, None).unwrap();
    assert_eq!(cfg.config.experiment.masked_steps, vec![1, 2, 3, 4, 7]);
    assert!(
        cfg.recording.grid.contains("masked"),
        "{}",
        cfg.recording.grid
    );
    sets.push("experiment.before_first_point=anchor".into());
    let cfg = demcal::config::load(&dir.path().join("pipeline.yaml"), &sets, None).unwrap();
    assert_eq!(cfg.config.experiment.masked_steps, vec![7]);
    assert!(
        cfg.recording.grid.contains("anchored"),
        "{}",
        cfg.recording.grid
    );
    // A typo in the rule is an error naming the key.
    sets.pop();
    sets.push("experiment.before_first_point=drop".into());
    let err = demcal::config::load(&dir.path().join("pipeline.yaml"), &sets, None).unwrap_err();
    assert!(err.to_string().contains("before_first_point"), "{err}");
}

/// Flags named as the user types them (a refactor once printed `--ctx.iteration`).
#[test]
fn an_iteration_without_a_step_to_start_from_is_refused_by_its_flag_name() {
    let dir = scratch(|y| y);
    let out = demcal(dir.path(), &["--iteration", "2", "assimilate"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("assimilate --iteration K goes with --from-step t"),
        "{err}"
    );
    assert!(!dir.path().join("stages/prepare").exists(), "wrote output");
}
