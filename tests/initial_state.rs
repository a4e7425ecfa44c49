//! The initial state as a parameter (issue 15): `triax --param e0=...` prepares the specimen
//! from the packing to that void ratio before its compaction, and a calibration with
//! `priors.initial_void_ratio` carries it by name through the stages, the summary and the
//! figures.

mod common;
use common::*;

use common::SMALL_RUN as SMALL;

fn with_small<'a>(args: &[&'a str]) -> Vec<&'a str> {
    SMALL.iter().copied().chain(args.iter().copied()).collect()
}

fn triax(dir: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["triax", "--steps", "1", "--json"];
    args.extend_from_slice(extra);
    let out = demcal(dir, &with_small(&args));
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_str(&stdout(&out)).unwrap_or_else(|e| panic!("{e}: {}", stdout(&out)))
}

#[test]
fn a_specimen_prepared_denser_compacts_denser_and_counts_its_preparation() {
    let dir = scratch(|y| y);
    let prepare = demcal(dir.path(), &with_small(&["prepare"]));
    assert!(prepare.status.success(), "{}", stderr(&prepare));
    let plain = triax(dir.path(), &[]);
    let dense = triax(dir.path(), &["--param", "e0=0.63"]);
    assert!(plain["prepared_void_ratio"].is_null(), "{plain}");
    let e0 = dense["prepared_void_ratio"].as_f64().expect("prepared e");
    // At or below the target, at most one friction cycle's densification past it.
    assert!((0.60..=0.63).contains(&e0), "prepared e = {e0}");
    let (e_plain, e_dense) = (
        plain["void_ratio_after_compaction"].as_f64().unwrap(),
        dense["void_ratio_after_compaction"].as_f64().unwrap(),
    );
    assert!(e_dense < e_plain - 0.01, "{e_dense} against {e_plain}");
    assert!(
        e_dense < e0,
        "the compaction densifies further: {e_dense}, {e0}"
    );
    // The preparation is the specimen's cost: its DEM steps count as the compaction's.
    let steps = |v: &serde_json::Value| v["compaction_dem_steps"].as_u64().unwrap();
    assert!(steps(&dense) > steps(&plain) + 1000, "{dense} {plain}");

    // Friction reduction cannot loosen the packing: refused with the reason.
    let out = demcal(
        dir.path(),
        &with_small(&["triax", "--param", "e0=0.70", "--steps", "1"]),
    );
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("looser than the packing's"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn a_calibrated_initial_void_ratio_is_a_named_parameter_of_the_run() {
    assert_a_calibrated_parameter(
        &["priors.initial_void_ratio={kind: uniform, lower: 0.62, upper: 0.645}"],
        "initial_void_ratio",
        0.62..=0.645,
    );
}

/// The diagnosis's `initial_density` mechanism is the engine's initial void ratio: a DEM twin
/// with de0 hidden is, row for row, the twin of `dem.initial_void_ratio` = the packing's
/// void ratio less de0, and not the plain one.
#[test]
fn a_hidden_denser_start_is_the_initial_void_ratio_below_the_packings() {
    let dir = scratch(|y| y);
    let prepare = demcal(dir.path(), &with_small(&["prepare"]));
    assert!(prepare.status.success(), "{}", stderr(&prepare));
    let path = demcal::store::packing_file::path(&dir.path().join("stages"), 200);
    let packing = demcal::store::packing_file::read(&path, None).unwrap();
    let e0 = format!("dem.initial_void_ratio={:?}", packing.void_ratio() - 0.04);
    let twin = |name: &str, sets: &[&str], extra: &[&str]| {
        let mut args = sets.to_vec();
        args.extend_from_slice(&["synth", "--model", "dem", "--seed", "3", "--out", name]);
        args.extend_from_slice(&["--param", "mu=30"]);
        args.extend_from_slice(extra);
        let out = demcal(dir.path(), &with_small(&args));
        assert!(out.status.success(), "{}", stderr(&out));
        let text = std::fs::read_to_string(dir.path().join(name)).unwrap();
        text.lines()
            .filter(|l| !l.starts_with('#'))
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    let hidden = twin("hidden.dat", &[], &["--mechanism", "initial_density=0.04"]);
    let direct = twin("direct.dat", &["--set", &e0], &[]);
    let plain = twin("plain.dat", &[], &[]);
    assert!(hidden.len() >= 2, "{hidden:?}");
    // A twin of a configuration that calibrates e0 must be given one.
    let prior = "priors.initial_void_ratio={kind: uniform, lower: 0.6, upper: 0.65}";
    let args = [
        "--set", prior, "synth", "--model", "dem", "--param", "mu=30", "--out", "x.dat",
    ];
    let out = demcal(dir.path(), &with_small(&args));
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--param e0="), "{}", stderr(&out));
    assert_eq!(hidden, direct);
    assert_ne!(hidden, plain);
}
