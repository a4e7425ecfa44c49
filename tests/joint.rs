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
    let (j, a, b) = (
        ln_likelihood(joint.path(), 6),
        ln_likelihood(low.path(), 3),
        ln_likelihood(high.path(), 3),
    );
    for i in 0..j.len() {
        let sum = a[i] + b[i];
        if sum.is_finite() {
            assert!(
                (j[i] - sum).abs() <= 1e-9 * sum.abs().max(1.0),
                "particle {i}: {} against {sum}",
                j[i]
            );
        } else {
            assert!(
                !j[i].is_finite() || j[i] < -1e300,
                "particle {i}: {} against {sum}",
                j[i]
            );
        }
    }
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
fn the_fit_figure_has_panels_per_test_and_diagnose_refuses() {
    let dir = calibrated(&joint_args());
    let o = demcal_env(dir.path(), &joint_args(), "plot", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let svg = std::fs::read_to_string(dir.path().join("stages/figures/fig3_fit_hm_200_grains.svg"))
        .unwrap();
    for label in ["(main)", "(high)"] {
        assert!(svg.contains(label), "Figure 3 has no panel titled {label}");
    }
    let o = demcal_env(dir.path(), &joint_args(), "diagnose", &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("experiment.joint"), "{}", stderr(&o));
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
