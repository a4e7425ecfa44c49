//! `demcal synth` and `demcal diagnose --twin-suite` through the command line.

mod common;
use common::*;

#[test]
fn synth_writes_a_recording_the_experiment_section_reads() {
    let dir = scratch(|y| y);
    let out = demcal(
        dir.path(),
        &[
            "synth",
            "--mechanism",
            "localisation=0.4,5",
            "--seed",
            "3",
            "--out",
            "twin.dat",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let text = std::fs::read_to_string(dir.path().join("twin.dat")).unwrap();
    assert_eq!(text.lines().count(), 100);
    // The twin loads like a real recording (prepare validates the experiment section).
    let out = demcal(
        dir.path(),
        &[
            "--set",
            "experiment.recording=twin.dat",
            "--set",
            "packings.grains=[20]",
            "--set",
            "packings.densify=false",
            "prepare",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let out = demcal(
        dir.path(),
        &["synth", "--mechanism", "bogus=1", "--out", "x.dat"],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("unknown mechanism 'bogus'"),
        "{}",
        stderr(&out)
    );
    // A cohesion the configuration neither fixes nor calibrates is refused, not dropped.
    let out = demcal(
        dir.path(),
        &[
            "synth", "--model", "dem", "--param", "C=1e5", "--out", "x.dat",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("dem.cohesion_pa = 0 Pa"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn twin_suite_json_has_the_issue_keys() {
    let dir = scratch(|y| y);
    let out = demcal(
        dir.path(),
        &["diagnose", "--twin-suite", "--seeds", "1", "--json"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    for k in [
        "top1_accuracy",
        "false_addition_rate",
        "flag_overlap",
        "ln_bayes_factor",
    ] {
        assert!(v.get(k).is_some(), "missing {k} in {v}");
    }
    assert!(v["top1_accuracy"].get("overall").is_some());
}
