//! A joint calibration (`experiment.joint`): two tests at two confining stresses calibrated at
//! once. Its DEM runs each test as a calibration of that test alone would, bit for bit; its
//! likelihood is the product of the two; a run killed at the step where the second test starts
//! resumes with the same bytes; the figures draw each test in panels of its own.

mod common;
use common::*;
use demcal::stages::records::{read_outcomes, Outcome};
use demcal::store::Reader;
use std::path::Path;

const BASE: &[&str] = &[
    "--set",
    "packings.grains=[200]",
    // The loose cloud: the packing then does not depend on the first test's stress, so the
    // single-test run at 0.5 MPa starts from the same grains as the joint run's second test.
    "--set",
    "packings.densify=false",
    "--set",
    "filter.particles=4",
    "--set",
    "filter.pruning=null",
    "--set",
    "experiment.masked_steps=[]",
    "--set",
    "experiment.steps=3",
    "--set",
    "dem.moment_law=yade",
];

const HIGH: &str = "{recording: data/toyoura_dtc_0.5MPa_obs100.dat, confining_stress_pa: 5.0e5, \
                    axial_strain_per_step: 0.001, steps: 3, masked_steps: []}";

fn with(extra: &[&str]) -> Vec<String> {
    BASE.iter().chain(extra).map(|s| s.to_string()).collect()
}

fn joint_args() -> Vec<String> {
    with(&["--set", &format!("experiment.joint={{high: {HIGH}}}")])
}

fn high_alone_args() -> Vec<String> {
    with(&[
        "--set",
        "experiment.recording=data/toyoura_dtc_0.5MPa_obs100.dat",
        "--set",
        "experiment.confining_stress_pa=5.0e5",
        "--set",
        "experiment.axial_strain_per_step=0.001",
    ])
}

fn prepared(args: &[String]) -> tempfile::TempDir {
    let dir = scratch(|y| y);
    let o = demcal_env(dir.path(), args, "prepare", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    dir
}

fn calibrated(args: &[String]) -> tempfile::TempDir {
    let dir = prepared(args);
    let o = demcal_env(dir.path(), args, "assimilate", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    dir
}

fn outcomes(dir: &Path, step: usize) -> Vec<Outcome> {
    let p = dir.join(format!("stages/shear/N200/step_{step:03}.h5"));
    read_outcomes(&Reader::open_any(&p).unwrap()).unwrap()
}

fn ln_likelihood(dir: &Path, step: usize) -> Vec<f64> {
    let p = dir.join(format!("stages/filter/N200/step_{step:03}.h5"));
    Reader::open_any(&p)
        .unwrap()
        .f64_array("ln_likelihood")
        .unwrap()
        .0
}

/// Each particle's ln likelihood after the joint run's last step (6) is the sum of the two
/// tests' alone (step 3 of each), to 1e-9; a particle lost in either is lost in the joint
/// run. Returns the particles with a finite sum.
fn assert_joint_is_the_sum(joint: &Path, low: &Path, high: &Path) -> usize {
    let (j, a, b) = (
        ln_likelihood(joint, 6),
        ln_likelihood(low, 3),
        ln_likelihood(high, 3),
    );
    let mut compared = 0;
    for i in 0..j.len() {
        let sum = a[i] + b[i];
        if sum.is_finite() {
            assert!(
                (j[i] - sum).abs() <= 1e-9 * sum.abs().max(1.0),
                "particle {i}: {} against {sum}",
                j[i]
            );
            compared += 1;
        } else {
            assert!(
                !j[i].is_finite() || j[i] < -1e300,
                "particle {i}: {} against {sum}",
                j[i]
            );
        }
    }
    compared
}

#[test]
fn each_test_runs_as_alone_and_the_likelihood_is_their_product() {
    let low = calibrated(&with(&[]));
    let high = calibrated(&high_alone_args());
    let joint = calibrated(&joint_args());
    // The records of the particles that ran, bit for bit; the same particles failed (a
    // failure's reason names where it happened, so it may read differently).
    let records = |o: Vec<Outcome>| o.iter().map(|x| x.record().cloned()).collect::<Vec<_>>();
    for t in 1..=3 {
        assert_eq!(
            outcomes(joint.path(), t),
            outcomes(low.path(), t),
            "step {t}"
        );
        // The second test starts again from the packing at its own stress. A particle that
        // failed in the first test is not run in the second.
        let alone = records(outcomes(high.path(), t));
        let first_ok = records(outcomes(low.path(), 3));
        let expected: Vec<_> = alone
            .into_iter()
            .zip(&first_ok)
            .map(|(r, before)| before.as_ref().and(r))
            .collect();
        assert_eq!(
            records(outcomes(joint.path(), t + 3)),
            expected,
            "step {} (the second test's step {t})",
            t + 3
        );
    }
    let first = outcomes(joint.path(), 4);
    let ok = first.iter().filter_map(Outcome::record).collect::<Vec<_>>();
    assert!(!ok.is_empty(), "no particle reached the second test");
    for r in ok {
        assert!(
            (r.sigma_r_pa / 5.0e5 - 1.0).abs() < 0.01,
            "sigma_r {}",
            r.sigma_r_pa
        );
        assert!(
            (r.axial_strain - 0.001).abs() < 1e-4,
            "axial strain {}",
            r.axial_strain
        );
    }
    let compared = assert_joint_is_the_sum(joint.path(), low.path(), high.path());
    assert!(compared > 0, "no particle to compare");
}

#[test]
fn a_joint_run_killed_where_the_second_test_starts_resumes_with_the_same_bytes() {
    let whole = calibrated(&joint_args());
    let args = joint_args();
    let dir = prepared(&args);
    let o = demcal_env(
        dir.path(),
        &args,
        "assimilate",
        &[("DEMCAL_TEST_DIE_IN_STEP", "4")],
    );
    assert!(!o.status.success(), "the crash hook did not fire");
    let o = demcal_env(dir.path(), &args, "assimilate", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let h5 = |d: &Path| {
        files(&d.join("stages"))
            .into_iter()
            .filter(|(p, _)| p.extension().is_some_and(|x| x == "h5"))
            .collect::<Vec<_>>()
    };
    let (a, b) = (h5(whole.path()), h5(dir.path()));
    assert_eq!(
        a.iter().map(|x| &x.0).collect::<Vec<_>>(),
        b.iter().map(|x| &x.0).collect::<Vec<_>>()
    );
    for ((p, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{} differs after the resume", p.display());
    }
}

#[test]
fn the_fit_figure_has_panels_per_test() {
    let dir = calibrated(&joint_args());
    let o = demcal_env(dir.path(), &joint_args(), "plot", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let svg = std::fs::read_to_string(dir.path().join("stages/figures/fig3_fit_hm_200_grains.svg"))
        .unwrap();
    for label in ["(main)", "(high)"] {
        assert!(svg.contains(label), "Figure 3 has no panel titled {label}");
    }
}

/// A joint run of 6 steps per test (the diagnosis needs 4 per test), diagnosed at the
/// filter's own noise (model error included), with the high test also predicted.
fn diagnosable(extra: &[&str]) -> Vec<String> {
    let high = HIGH.replace("steps: 3", "steps: 6");
    let mut args = with(&[
        "--set",
        "experiment.steps=6",
        "--set",
        &format!("experiment.joint={{high: {high}}}"),
        "--set",
        "diagnose.with_model_error=true",
        "--set",
        "diagnose.refine_particles=0",
        "--set",
        "diagnose.dem_mechanisms=false",
        "--set",
        &format!("diagnose.predict={{again: {high}}}"),
        "--set",
        "diagnose.prediction_particles=2",
        "--set",
        "filter.particles=24",
    ]);
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

#[test]
fn a_joint_run_is_diagnosed_one_segment_per_test() {
    let args = diagnosable(&[]);
    let dir = calibrated(&args);
    let mut diagnose = args.clone();
    diagnose.push("diagnose".into());
    let o = demcal_env(dir.path(), &diagnose, "--json", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let d: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
    // Both tests, at their places in the sequence.
    let tests = d["tests"].as_array().expect("tests[]");
    assert_eq!(tests.len(), 2);
    assert_eq!(tests[0]["label"], "main");
    assert_eq!(tests[1]["label"], "high");
    assert_eq!(tests[1]["first_step"], 7);
    // The diagnosis weighs both tests' rows at the filter's noise, so its ln evidence is the
    // filter's after the last step of the second test.
    let o = demcal_env(
        dir.path(),
        &["inspect".into(), "stages/filter/N200/step_012.h5".into()],
        "--json",
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let filter: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let filter_ln_z = filter["filter"]["log_evidence"].as_f64().unwrap();
    let ln_z = d["base_log_evidence"].as_f64().unwrap();
    assert!(
        (ln_z - filter_ln_z).abs() < 1e-6 * filter_ln_z.abs().max(1.0),
        "diagnose ln evidence {ln_z} against the filter's {filter_ln_z}"
    );
    // Each test has its overlay and its residual maps.
    let out = dir.path().join("stages/diagnose/N200");
    for f in [
        "overlay.png",
        "overlay_1.png",
        "residual_maps.png",
        "prediction_0.png",
    ] {
        assert!(out.join(f).exists(), "{f} not written");
    }
    let svg = |f: &str| std::fs::read_to_string(out.join(f)).unwrap();
    assert!(svg("overlay_1.svg").contains("high (0.50 MPa)"));
    let maps = svg("residual_maps.svg");
    for label in ["main (0.20 MPa)", "high (0.50 MPa)"] {
        assert!(maps.contains(label), "no residual map of {label}");
    }
    // The prediction of a test left out of the calibration.
    let pred = &d["predictions"][0];
    assert_eq!(pred["label"], "again");
    assert!(pred["energy_base"].as_f64().unwrap().is_finite());
    assert_eq!(pred["base"].as_array().unwrap().len(), 6);
    // Its band: the 5 and 95 % weighted quantiles of the particles run, about the mean.
    let col = |k: &str, t: usize, c: usize| pred[k][t][c].as_f64().unwrap();
    assert_eq!(pred["base_particles"], 2);
    for t in 0..6 {
        for c in 0..2 {
            let (lo, mid, hi) = (
                col("base_lower", t, c),
                col("base", t, c),
                col("base_upper", t, c),
            );
            assert!(
                lo <= mid + 1e-12 && mid <= hi + 1e-12,
                "row {t}: {lo} {mid} {hi}"
            );
        }
    }
    assert!(
        col("base_upper", 5, 0) > col("base_lower", 5, 0),
        "a band of two runs is not empty"
    );
    assert!(svg("prediction_0.svg").contains("5-95 % of its 2 particles run"));
}

#[test]
fn a_test_of_its_own_noise_weighs_its_steps_and_diagnose_asks_for_one_noise() {
    // The second test's stress ratio at twice the filter's noise: its steps' ln likelihood is
    // that of the test calibrated alone at that noise, the first test's unchanged.
    let noisy = "{stress_ratio: {kind: absolute, value: 0.08, model_error: 0.35}}";
    let high = HIGH.replace(
        "masked_steps: []",
        &format!("masked_steps: [], noise: {noisy}"),
    );
    let joint = calibrated(&with(&[
        "--set",
        &format!("experiment.joint={{high: {high}}}"),
    ]));
    let low = calibrated(&with(&[]));
    let mut alone = high_alone_args();
    alone.extend([
        "--set".into(),
        "filter.noise.stress_ratio.value=0.08".into(),
    ]);
    let high_alone = calibrated(&alone);
    let compared = assert_joint_is_the_sum(joint.path(), low.path(), high_alone.path());
    assert!(compared > 0, "no particle to compare");
    // The summary states each test's noise.
    let o = demcal_env(
        joint.path(),
        &with(&["--set", &format!("experiment.joint={{high: {high}}}")]),
        "run",
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(joint.path().join("stages/summary.json")).unwrap(),
    )
    .unwrap();
    let tests = summary["calibrations"][0]["tests"].as_array().unwrap();
    assert_eq!(tests[1]["noise"]["stress_ratio"]["value"], 0.08);
    assert_eq!(tests[0]["noise"]["stress_ratio"]["value"], 0.04);
    // The diagnosis freezes one noise: it says which test differs and what to give.
    let args = diagnosable(&[
        "--set",
        "experiment.joint.high.noise={stress_ratio: {kind: absolute, value: 0.08}}",
    ]);
    let dir = calibrated(&args);
    let o = demcal_env(dir.path(), &args, "diagnose", &[]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("test high") && err.contains("one noise"),
        "{err}"
    );
}

#[test]
fn a_joint_test_is_checked_like_the_experiment() {
    let dir = scratch(|y| y);
    let bad = with(&[
        "--set",
        "experiment.joint={high: {recording: data/toyoura_dtc_0.5MPa_obs100.dat, steps: 0}}",
    ]);
    let o = demcal_env(dir.path(), &bad, "sample", &[]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("experiment.joint.high.steps"),
        "{}",
        stderr(&o)
    );
    let bad = with(&["--set", "experiment.joint={main: {}}"]);
    let o = demcal_env(dir.path(), &bad, "sample", &[]);
    assert!(
        stderr(&o).contains("names `experiment` itself"),
        "{}",
        stderr(&o)
    );
    let bad = with(&[
        "--set",
        "experiment.joint={high: {recording: data/no_such_file.dat}}",
    ]);
    let o = demcal_env(dir.path(), &bad, "sample", &[]);
    assert!(
        stderr(&o).contains("experiment.joint.high.recording"),
        "{}",
        stderr(&o)
    );
}

/// `synth --model dem` on a joint program writes one recording per test: the first test's
/// where `--out` says, the same bytes as the twin of that test alone, and each later test's
/// beside it as `<stem>_<label>.<ext>`, one row per step.
#[test]
fn a_dem_twin_of_a_joint_program_writes_each_tests_recording() {
    let twin = |args: Vec<String>| {
        let dir = prepared(&args);
        let synth = ["synth", "--model", "dem", "--param", "mu=30", "--seed", "5"];
        let all: Vec<&str> = args.iter().map(String::as_str).chain(synth).collect();
        let o = demcal(
            dir.path(),
            &[all.as_slice(), &["--out", "twin.dat"]].concat(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
        dir
    };
    let (low, joint) = (twin(with(&[])), twin(joint_args()));
    let read = |dir: &tempfile::TempDir, name: &str| {
        std::fs::read_to_string(dir.path().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    assert_eq!(read(&joint, "twin.dat"), read(&low, "twin.dat"));
    let high = read(&joint, "twin_high.dat");
    assert_eq!(high.lines().count(), 3, "{high}");
    assert_ne!(high, read(&joint, "twin.dat"));
}
