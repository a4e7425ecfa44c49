//! A table of malformed configurations, recordings and stage files, each run through the
//! binary in a copy of a small finished run: each must exit 2 with one message that starts
//! with the file (and line) or the `--set` at fault and names the key or what is wrong, never
//! panic, and leave every file as it was.

mod common;
use common::*;
use std::path::Path;

// The small run every case starts from.
use common::SMALL_RUN as SMALL;

/// One malformed input: what it is, what it writes into the run's folder, the arguments, the
/// start of the message after `demcal: error: ` (the file, line or `--set` at fault) and
/// words it must contain (the key, or what is wrong).
struct Case {
    what: &'static str,
    setup: Box<dyn Fn(&Path)>,
    args: Vec<String>,
    starts: String,
    names: Vec<&'static str>,
}

fn words(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

/// 1-based line of the first line of `text` that contains `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .unwrap_or_else(|| panic!("{needle:?} not in the text"))
        + 1
}

fn default_yaml() -> String {
    test_default_yaml()
}

/// `bad.yaml`: the default configuration with `from` replaced by `to`, run with `sample`; the
/// message must point at the line holding `at` (in the edited text).
fn config(
    what: &'static str,
    from: &'static str,
    to: &'static str,
    at: &str,
    names: &[&'static str],
) -> Case {
    let yaml = default_yaml();
    assert!(yaml.contains(from), "{what}: {from:?} not in pipeline.yaml");
    let bad = yaml.replacen(from, to, 1);
    let line = line_of(&bad, at);
    Case {
        what,
        setup: Box::new(move |d| std::fs::write(d.join("bad.yaml"), &bad).unwrap()),
        args: words(&["--config", "bad.yaml", "sample"]),
        starts: format!("bad.yaml:{line}:"),
        names: names.to_vec(),
    }
}

/// An override on the small run's command line.
fn set(what: &'static str, value: &'static str, names: &[&'static str]) -> Case {
    let mut args = words(SMALL);
    args.extend(words(&["--set", value, "sample"]));
    Case {
        what,
        setup: Box::new(|_| {}),
        args,
        starts: format!("--set {value}:"),
        names: names.to_vec(),
    }
}

/// `data/bad.dat` as the run's recording (given by `--set`), read with `sample`: the message
/// names the key, then the file and `at` (`:LINE: ...`, or `: what`).
fn recording(
    what: &'static str,
    bytes: Vec<u8>,
    extra: &[&'static str],
    at: &str,
    names: &[&'static str],
) -> Case {
    let mut args = words(SMALL);
    args.extend(words(&["--set", "experiment.recording=data/bad.dat"]));
    args.extend(words(extra));
    args.push("sample".into());
    Case {
        what,
        setup: Box::new(move |d| std::fs::write(d.join("data/bad.dat"), &bytes).unwrap()),
        args,
        starts: format!(
            "--set experiment.recording=data/bad.dat: experiment.recording: data/bad.dat{at}"
        ),
        names: names.to_vec(),
    }
}

/// The default recording's lines with `edit` applied to them.
fn toyoura(edit: impl Fn(&mut Vec<String>)) -> Vec<u8> {
    let text =
        std::fs::read_to_string(root().join("data/toyoura_dtc_0.2MPa_obs100_HM.dat")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    edit(&mut lines);
    (lines.join("\n") + "\n").into_bytes()
}

/// A stage file damaged by `setup`, then the small run's `cmd`.
fn stage(
    what: &'static str,
    setup: impl Fn(&Path) + 'static,
    cmd: &[&str],
    starts: &str,
    names: &[&'static str],
) -> Case {
    let mut args = words(SMALL);
    args.extend(words(cmd));
    Case {
        what,
        setup: Box::new(setup),
        args,
        starts: starts.to_string(),
        names: names.to_vec(),
    }
}

fn truncate(p: &Path) {
    let b = std::fs::read(p).unwrap();
    std::fs::write(p, &b[..b.len() / 2]).unwrap();
}

/// An HDF5 file with the given text and integer root attributes and nothing else.
fn foreign_h5(p: &Path, text: &[(&str, &str)], ints: &[(&str, u64)]) {
    use hdf5::types::VarLenUnicode;
    let f = hdf5::File::create(p).unwrap();
    for (k, v) in text {
        let v: VarLenUnicode = v.parse().unwrap();
        f.new_attr::<VarLenUnicode>()
            .create(*k)
            .unwrap()
            .write_scalar(&v)
            .unwrap();
    }
    for (k, v) in ints {
        f.new_attr::<u64>()
            .create(*k)
            .unwrap()
            .write_scalar(v)
            .unwrap();
    }
    f.close().unwrap();
}

/// A mask over the default file's 100 steps.
fn every_step() -> &'static str {
    let all: Vec<String> = (1..=100).map(|t| t.to_string()).collect();
    Box::leak(format!("masked_steps: [{}]", all.join(", ")).into_boxed_str())
}

fn cases() -> Vec<Case> {
    let header = "axial_pct ratio ev_pct";
    vec![
        // Configurations: the file's line, the key.
        config("unknown section", "experiment:", "experimnt:", "experimnt:", &["unknown field `experimnt`"]),
        config("unknown key", "  particles: 64", "  particels: 64", "particels:", &["unknown field `particels`"]),
        config("wrong type", "  particles: 64", "  particles: many", "particles: many", &["expected a whole number"]),
        config("negative stress", "confining_stress_pa: 2.0e5", "confining_stress_pa: -2.0e5", "confining_stress_pa:", &["experiment.confining_stress_pa", "positive stress"]),
        config("prior bounds crossed", "{kind: uniform, lower: 0.0, upper: 60.0}", "{kind: uniform, lower: 60.0, upper: 10.0}", "  friction_deg: {", &["priors.friction_deg.lower", "lower < upper"]),
        config("log-uniform prior at 0", "poisson: {kind: uniform, lower: 0.0", "poisson: {kind: log_uniform, lower: 0.0", "poisson:", &["priors.poisson.lower", "log_uniform"]),
        config("unknown contact law", "contact_law: hm", "contact_law: hertz", "contact_law:", &["unknown variant `hertz`"]),
        config("unknown sampler", "sampler: halton", "sampler: sobel", "sampler:", &["unknown variant `sobel`"]),
        config("void ratio below random close packing", "target_void_ratio: 0.68", "target_void_ratio: 0.2", "target_void_ratio:", &["packings.target_void_ratio", "random close packing"]),
        config("HM Poisson prior above 0.5", "lower: 0.0, upper: 0.5}", "lower: 0.0, upper: 0.9}", "poisson:", &["priors.poisson.upper", "Hertz-Mindlin"]),
        config("every step masked", "masked_steps: [96, 97, 98, 99, 100]", every_step(), "masked_steps: [1", &["experiment.masked_steps", "likelihood is empty"]),
        config("a billion particles", "  particles: 64", "  particles: 1000000000", "particles:", &["filter.particles", "GB of memory"]),
        config("10^12 loading steps", "  steps: 100 ", "  steps: 1000000000000 ", "  steps:", &["experiment.steps", "TB of memory"]),
        config("steps beyond the recording", "  steps: 100 ", "  steps: 150 ", "  steps:", &["experiment.steps", "has 100 data rows"]),
        config("missing recording", "recording: data/toyoura_dtc_0.2MPa_obs100_HM.dat", "recording: data/none.dat", "recording:", &["experiment.recording", "data/none.dat", "No such file"]),
        config("correlation not positive definite", "# correlation: [[1, 0], [0, 1]]", "correlation: [[1, 1.5], [1.5, 1]]", "correlation:", &["filter.noise.correlation", "not positive definite"]),
        config("correlation of the wrong size", "# correlation: [[1, 0], [0, 1]]", "correlation: [[1]]", "correlation:", &["filter.noise.correlation", "2 x 2"]),
        config("unclosed [", "grains: [1000]  ", "grains: [1000   ", "grains: [1000", &["unclosed '['"]),
        config("line indented too far", "  seed: 1\n  densify", "   seed: 1\n  densify", "   seed: 1", &["indented more than `cloud_solid_fraction`"]),
        config("keys not under their section", "\n  particles: 64", "\nparticles: 64", "particles: 64", &["keys of `filter:`", "expected a section of `key: value` lines"]),
        config("tab indentation", "  particles: 64", "\tparticles: 64", "\tparticles", &["tabs"]),
        config("unclosed quote", "  dir: stages", "  dir: \"stages", "dir: \"stages", &["unclosed \": the quoted text opened here runs on"]),
        config("no grain count", "grains: [1000]", "grains: []", "grains:", &["packings.grains", "at least one"]),
        config("one grain", "grains: [1000]", "grains: [1]", "grains:", &["packings.grains", "2..=1000000"]),
        config("sieves decreasing", "[5.75, 6.85, 8.16", "[6.85, 5.75, 8.16", "sieve_diameters_mm:", &["packings.grading.sieve_diameters_mm", "increasing"]),
        config("grading not ending at 1", "0.927, 1.0]", "0.927, 0.95]", "cumulative_mass_fraction:", &["packings.grading.cumulative_mass_fraction", "ending at 1"]),
        config("damping above 1", "damping: 0.2 ", "damping: 1.5 ", "damping:", &["dem.damping", "[0, 0.99]"]),
        config("unknown boundary", "boundary: periodic", "boundary: cylinder", "boundary:", &["unknown variant `cylinder`", "periodic, walls"]),
        config("no observable", "observables: [stress_ratio, volumetric_strain]", "observables: []", "observables:", &["filter.observables", "at least one"]),
        config("negative noise", "stress_ratio: {kind: absolute, value: 0.04,", "stress_ratio: {kind: absolute, value: -0.04,", "stress_ratio: {kind: absolute, value: -", &["filter.noise.stress_ratio.value", "positive noise"]),
        config("ESS target above 1", "# ess_target: 0.2", "ess_target: 2", "ess_target:", &["filter.ess_target", "(0, 1]"]),
        config("no pass", "iterations: 1 ", "iterations: 0 ", "iterations:", &["filter.iterations", "1..=99"]),
        config("no state kept", "keep_state_every: 10", "keep_state_every: 0", "keep_state_every:", &["run.keep_state_every", "positive"]),
        config("Slurm time limit", "time_limit: \"01:00:00\"", "time_limit: \"1h\"", "time_limit:", &["run.slurm.time_limit", "Slurm time limit"]),
        config("strain per step in percent", "axial_strain_per_step: 0.00085", "axial_strain_per_step: 0.5", "axial_strain_per_step: 0.5", &["experiment.axial_strain_per_step", "0.05"]),
        config("step 0 masked", "masked_steps: [96,", "masked_steps: [0,", "masked_steps: [0", &["experiment.masked_steps", "numbered from 1"]),
        config("prediction label with a space", "    toyoura_0.5MPa:", "    toyoura 0.5MPa:", "  predict:", &["diagnose.predict", "label 'toyoura 0.5MPa'"]),
        Case {
            what: "configuration missing",
            setup: Box::new(|_| {}),
            args: words(&["--config", "nope.yaml", "sample"]),
            starts: "nope.yaml: cannot read the configuration".into(),
            names: vec!["--config FILE"],
        },
        Case {
            what: "configuration that is a list",
            setup: Box::new(|d| std::fs::write(d.join("bad.yaml"), "- a\n- b\n").unwrap()),
            args: words(&["--config", "bad.yaml", "sample"]),
            starts: "bad.yaml:1:1: expected a section of `key: value` lines".into(),
            names: vec![],
        },
        // Overrides: the --set argument, the key.
        set("--set without =", "filter.particles", &["expected KEY=VALUE"]),
        set("--set unknown key", "filter.partcles=3", &["unknown key 'partcles' under 'filter'"]),
        set("--set wrong type", "packings.grains=lots", &["packings.grains", "expected a sequence"]),
        set("--set unclosed YAML", "packings.grains=[1,", &["not valid YAML"]),
        set("--set particles huge", "filter.particles=1000000000", &["filter.particles", "at most 100000"]),
        // Recordings: the file and line.
        recording("a word in a data row", toyoura(|l| l[4] = "   -8.98280E-02    two    1.14342E-01".into()), &[], ":5: column 2", &["expected a finite number, got \"two\""]),
        recording("a short row", toyoura(|l| l[2] = "   -9.02645E-02    1.83490E+00".into()), &[], ":3: no column 3", &["volumetric_strain"]),
        recording("NaN", toyoura(|l| l[1] = "   -8.49157E-02    nan    4.76060E-02".into()), &[], ":2: column 2", &["finite number"]),
        recording("empty", Vec::new(), &[], ": no data rows", &[]),
        recording("UTF-16", [vec![0xFF, 0xFE], toyoura(|_| {})].concat(), &[], ": UTF-16", &["UTF-8"]),
        recording("named column not in the header", format!("{header}\n1 2 3\n2 3 4\n").into_bytes(), &["--set", "experiment.columns.stress_ratio=strength"], ": no column named \"strength\"", &["the header has"]),
        recording("named column without a header", toyoura(|_| {}), &["--set", "experiment.columns.stress_ratio=ratio"], ": no header line", &["use a column number"]),
        recording("axial strain going back", format!("{header}\n0.1 2 3\n0.05 3 4\n0.2 3 4\n").into_bytes(), &["--set", "experiment.columns={axial_strain: 1, stress_ratio: 2, volumetric_strain: 3}"], ":3: axial strain 0.05 % below the 0.1 % of line 2: the axial strain is the loading variable and must not decrease", &[]),
        recording("no row selected", format!("id {header}\nA 0.1 2 3\nA 0.2 3 4\n").into_bytes(), &["--set", "experiment.select={column: id, equals: B}"], ": no row has column \"id\" = \"B\" (experiment.select)", &[]),
        Case {
            what: "too few rows",
            setup: Box::new(|d| std::fs::write(d.join("data/bad.dat"), toyoura(|l| l.truncate(1))).unwrap()),
            args: [words(SMALL), words(&["--set", "experiment.recording=data/bad.dat", "sample"])].concat(),
            starts: "--set experiment.steps=2: experiment.steps: data/bad.dat: has 1 data rows but experiment.steps = 2".into(),
            names: vec![],
        },
        // Stage files: the file, what is wrong with it, the command that remakes it.
        stage("truncated weights (inspect)", |d| truncate(&d.join("stages/filter/N200/step_001.h5")), &["inspect", "stages/filter/N200/step_001.h5"], "stages/filter/N200/step_001.h5: not a readable HDF5 file: an HDF5 file, but damaged or truncated (HDF5: ", &["truncated file"]),
        stage("a text file (inspect)", |_| {}, &["inspect", "pipeline.yaml"], "pipeline.yaml: not a readable HDF5 file: no HDF5 signature", &["file signature not found"]),
        stage("a folder (inspect)", |_| {}, &["inspect", "stages/shear"], "stages/shear: is a directory", &[]),
        stage("missing (inspect)", |_| {}, &["inspect", "stages/none.h5"], "stages/none.h5: no such file", &[]),
        stage("HDF5 from elsewhere (inspect)", |d| foreign_h5(&d.join("other.h5"), &[("title", "x")], &[]), &["inspect", "other.h5"], "other.h5: an HDF5 file, but not one written by demcal", &["demcal_version"]),
        stage("a newer schema (inspect)", |d| foreign_h5(&d.join("new.h5"), &[("demcal_version", "9.0.0"), ("stage", "sample")], &[("schema_version", 99)]), &["inspect", "new.h5"], "new.h5: written with schema version 99 by demcal 9.0.0", &["reads version 1"]),
        stage("truncated outcomes (filter)", |d| truncate(&d.join("stages/shear/N200/step_001.h5")), &["filter", "--step", "1"], "stages/shear/N200/step_001.h5: not a readable HDF5 file", &["rerun `demcal shear --step 1`"]),
        stage("outcomes of step 1 as step 2 (filter)", |d| {
            let s = d.join("stages/shear/N200");
            std::fs::copy(s.join("step_001.h5"), s.join("step_002.h5")).unwrap();
        }, &["filter", "--step", "2"], "stages/shear/N200/step_002.h5: the `shear` file of loading step 1, not of step 2", &["rerun `demcal shear --step 2`"]),
        stage("weights as the ensemble (compact)", |d| {
            std::fs::copy(d.join("stages/filter/N200/step_001.h5"), d.join("stages/sample/ensemble.h5")).unwrap();
        }, &["compact"], "stages/sample/ensemble.h5: a `filter` file where a `sample` file was expected", &[]),
        // Another configuration than the run recorded: the keys and both values, and the way
        // on that loses nothing (a writer: --force; a reader: the recorded one).
        stage("ensemble of other priors (compact)", |_| {}, &["--set", "filter.seed=2", "compact"], "stages/config/resolved.json: the files of this run were made under a different configuration:\n  filter.seed: recorded 1, given 2\n", &["pass --force", "--run-dir DIR"]),
        stage("another configuration (plot)", |_| {}, &["--set", "filter.seed=2", "plot"], "stages/config/resolved.json: the run was made under another configuration than the one given:\n  filter.seed: recorded 1, given 2\n", &["drop --config/--set to use the recorded one"]),
        stage("--force with a reader (status)", |_| {}, &["--force", "status"], "--force goes with run, prepare, sample, compact,", &[]),
        // A run without a record (made before demcal recorded configurations): its files' own
        // checks refuse, and nothing is recorded.
        stage("ensemble of other priors, no record (compact)", |d| std::fs::remove_file(d.join("stages/config/resolved.json")).unwrap(), &["--set", "filter.seed=2", "compact"], "stages/sample/ensemble.h5: made under a different configuration", &["rerun `demcal sample`"]),
        stage("ensemble of other priors, no record (sample)", |d| std::fs::remove_file(d.join("stages/config/resolved.json")).unwrap(), &["--set", "filter.seed=2", "sample"], "stages/sample/ensemble.h5: made under a different configuration", &["pass --force to `demcal sample`"]),
        stage("truncated states (shear)", |d| truncate(&d.join("stages/states/N200/step_001.h5")), &["shear", "--step", "2"], "stages/states/N200/step_001.h5: not a readable HDF5 file", &["rerun `demcal shear --step 1`"]),
        stage("an ensemble as a packing (export)", |_| {}, &["export", "--yade", "stages/sample/ensemble.h5", "--out", "p.txt"], "stages/sample/ensemble.h5: a `sample` file; export --yade takes a packing", &[]),
        stage("YADE text with a word (prepare)", |d| std::fs::write(d.join("p.txt"), "##PERIODIC:: 1 1 1\n0.1 0.2 0.3 0.01\n0.1 zero 0.3 0.01\n").unwrap(), &["prepare", "--from-yade", "p.txt"], "p.txt:3: column 2: expected a number", &["\"zero\""]),
        stage("YADE text with three columns (triax)", |d| std::fs::write(d.join("p.txt"), "##PERIODIC:: 1 1 1\n0.1 0.2 0.3\n").unwrap(), &["triax", "--packing", "p.txt"], "p.txt:2: expected `x y z r`", &["3 column(s)"]),
        stage("run.json damaged (sample)", |d| std::fs::write(d.join("stages/run.json"), "{started").unwrap(), &["sample"], "stages/run.json: not valid JSON", &["delete it"]),
    ]
}

fn copy_tree(from: &Path, to: &Path) {
    for (rel, bytes) in files(from) {
        let dest = to.join(rel);
        std::fs::create_dir_all(dest.parent().unwrap()).unwrap();
        std::fs::write(dest, bytes).unwrap();
    }
}

#[test]
fn every_malformed_input_exits_2_with_one_located_message_and_changes_nothing() {
    let base = scratch(|y| y);
    for cmd in [
        &["prepare"][..],
        &["sample"],
        &["compact"],
        &["shear", "--step", "1"],
        &["filter", "--step", "1"],
    ] {
        let out = demcal(base.path(), &[SMALL, cmd].concat());
        assert!(out.status.success(), "{cmd:?}: {}", stderr(&out));
    }
    let cases = cases();
    assert!(cases.len() >= 40, "{} cases", cases.len());
    let mut failures = Vec::new();
    for case in &cases {
        let dir = tempfile::tempdir().unwrap();
        copy_tree(base.path(), dir.path());
        (case.setup)(dir.path());
        let before = files(dir.path());
        let args: Vec<&str> = case.args.iter().map(String::as_str).collect();
        let out = demcal(dir.path(), &args);
        let err = stderr(&out);
        let mut wrong = Vec::new();
        if out.status.code() != Some(2) {
            wrong.push(format!("exit {:?}", out.status.code()));
        }
        if err.contains("panicked") || err.contains("RUST_BACKTRACE") || err.contains("HDF5-DIAG") {
            wrong.push("a panic or a library's trace".into());
        }
        if err.matches("demcal: error: ").count() != 1 {
            wrong.push("not exactly one message".into());
        }
        if !err.starts_with(&format!("demcal: error: {}", case.starts)) {
            wrong.push(format!("does not start with {:?}", case.starts));
        }
        for n in &case.names {
            if !err.contains(n) {
                wrong.push(format!("does not name {n:?}"));
            }
        }
        let after = files(dir.path());
        if after != before {
            let changed: Vec<_> = after
                .keys()
                .chain(before.keys())
                .filter(|k| after.get(*k) != before.get(*k))
                .collect();
            wrong.push(format!("files changed: {changed:?}"));
        }
        if !wrong.is_empty() {
            failures.push(format!(
                "{}: {}\n  stderr: {}",
                case.what,
                wrong.join("; "),
                err.trim_end()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
