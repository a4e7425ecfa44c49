//! The iterative calibration (`filter.iterations` > 1) through the command line: a run
//! killed anywhere, in any pass, resumes with the same bytes; the thread count changes no
//! byte; `--iteration k --from-step t` and the per-step commands of a later pass reproduce
//! the in-memory run; pruned particles are kept in the files with their step.

mod common;
use common::*;
use std::collections::BTreeMap;
use std::path::Path;

const SMALL: &[&str] = &[
    "--set",
    "packings.grains=[200]",
    "--set",
    "experiment.steps=5",
    "--set",
    "experiment.masked_steps=[]",
    "--set",
    "filter.particles=6",
    "--set",
    "filter.iterations=3",
    "--set",
    "filter.particles_per_iteration=4",
    "--set",
    "filter.pruning={at_steps: [2, 3], gap_per_step: 0.5}",
    "--set",
    "filter.noise.stress_ratio.model_error=0.2",
    "--set",
    "filter.noise.volumetric_strain.model_error=0.002",
    "--set",
    "dem.moment_law=yade",
    "--set",
    "run.keep_state_every=2",
];

fn args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut v: Vec<&str> = SMALL.to_vec();
    v.extend_from_slice(extra);
    v
}

/// Every stage file (.h5) and manifest (.json under calibration/) with its bytes.
fn files(run: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![run.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(run).unwrap().display().to_string();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "h5")
                || (rel.starts_with("calibration") && p.extension().is_some_and(|x| x == "json"))
            {
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn assimilate(dir: &Path, threads: &str, env: &[(&str, &str)]) -> std::process::Output {
    let set = format!("run.threads={threads}");
    demcal_in(dir, &args(&["--set", &set, "assimilate"]), env)
}

fn prepared() -> tempfile::TempDir {
    let dir = scratch(|y| y);
    let out = demcal_in(dir.path(), &args(&["prepare"]), &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    dir
}

fn reference() -> (tempfile::TempDir, BTreeMap<String, Vec<u8>>) {
    let dir = prepared();
    let out = assimilate(dir.path(), "2", &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let f = files(&dir.path().join("stages"));
    (dir, f)
}

fn same(got: &BTreeMap<String, Vec<u8>>, want: &BTreeMap<String, Vec<u8>>, what: &str) {
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        want.keys().collect::<Vec<_>>(),
        "{what}: other files"
    );
    for (k, v) in want {
        assert!(got[k] == *v, "{what}: {k} differs");
    }
}

#[test]
fn an_iterative_run_writes_every_pass_its_manifest_and_the_pooled_posterior() {
    let (dir, want) = reference();
    for f in [
        "calibration/N200/iteration_01.json",
        "calibration/N200/iteration_02.json",
        "calibration/N200/iteration_03.json",
        "calibration/N200/posterior.h5",
        "sample/ensemble.h5",
        "iterations/N200/iteration_02/sample/ensemble.h5",
        "iterations/N200/iteration_03/filter/N200/step_005.h5",
    ] {
        assert!(want.contains_key(f), "{f} missing: {:?}", want.keys());
    }
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("stages/summary.json")).unwrap())
            .unwrap();
    let c = &s["calibrations"][0];
    assert_eq!(c["dem_runs"], 14);
    assert_eq!(c["iterations"].as_array().unwrap().len(), 3);
    for k in ["stress_ratio", "volumetric_strain"] {
        assert!(c["rmse"][k].as_f64().unwrap() > 0.0, "{k}");
    }
    assert!(c["ess"].as_f64().unwrap() >= 1.0);
    let best = &c["best"]["parameters"];
    assert!(best["friction_deg"].as_f64().is_some(), "{best}");
    // inspect explains the manifest and the posterior
    for f in [
        "stages/calibration/N200/iteration_02.json",
        "stages/calibration/N200/posterior.h5",
    ] {
        let out = demcal(dir.path(), &["inspect", f]);
        assert!(out.status.success(), "{f}: {}", stderr(&out));
        assert!(stdout(&out).contains("iteration"), "{f}: {}", stdout(&out));
    }
}

#[test]
fn crash_anywhere_in_any_pass_then_resume_gives_identical_files() {
    let (_ref_dir, want) = reference();
    // Rename counts of this process: pass 1 writes its files first, later passes later.
    let crashes: [(&str, &str); 6] = [
        ("DEMCAL_TEST_DIE_IN_STEP", "3"),
        ("DEMCAL_TEST_DIE_AFTER_RENAME", "12"),
        ("DEMCAL_TEST_DIE_AFTER_RENAME", "30"),
        ("DEMCAL_TEST_DIE_BEFORE_RENAME", "38"),
        ("DEMCAL_TEST_DIE_AFTER_RENAME", "47"),
        ("DEMCAL_TEST_DIE_AFTER_RENAME", "60"),
    ];
    for (var, at) in crashes {
        let dir = prepared();
        let crashed = assimilate(dir.path(), "2", &[(var, at)]);
        assert!(
            !crashed.status.success(),
            "{var}={at}: the run was meant to crash"
        );
        let out = assimilate(dir.path(), "2", &[]);
        assert!(
            out.status.success(),
            "{var}={at}: resume failed: {}",
            stderr(&out)
        );
        same(
            &files(&dir.path().join("stages")),
            &want,
            &format!("{var}={at}"),
        );
    }
}

#[test]
fn the_thread_count_changes_no_byte_and_from_step_in_a_later_pass_recomputes_it() {
    let (_ref_dir, want) = reference();
    let dir = prepared();
    let out = assimilate(dir.path(), "1", &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    same(&files(&dir.path().join("stages")), &want, "one thread");
    let out = demcal_in(
        dir.path(),
        &args(&["--iteration", "2", "assimilate", "--from-step", "3"]),
        &[],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    same(
        &files(&dir.path().join("stages")),
        &want,
        "--iteration 2 --from-step 3",
    );
}

#[test]
fn a_later_pass_by_per_step_commands_gives_the_bytes_of_the_in_memory_run() {
    let (ref_dir, want) = reference();
    let dir = prepared();
    // Pass 1 and the manifest of pass 2 from the in-memory run; pass 2 by hand. (One pass is
    // another configuration than the three the run recorded: --force, and back again.)
    let out = demcal_in(
        dir.path(),
        &args(&["--force", "--set", "filter.iterations=1", "assimilate"]),
        &[],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let m = "stages/calibration/N200/iteration_02.json";
    std::fs::copy(ref_dir.path().join(m), dir.path().join(m)).unwrap();
    let it = ["--iteration", "2"];
    let step = |cmd: &[&str]| {
        let mut a = it.to_vec();
        a.extend_from_slice(cmd);
        let out = demcal_in(dir.path(), &args(&a), &[]);
        assert!(out.status.success(), "{cmd:?}: {}", stderr(&out));
    };
    step(&["--force", "compact"]);
    for t in 1..=5 {
        let t = t.to_string();
        step(&["shear", "--step", &t]);
        step(&["filter", "--step", &t]);
    }
    let got = files(&dir.path().join("stages"));
    for (k, v) in &want {
        if k.starts_with("iterations/N200/iteration_02/")
            && !k.contains("/states/")
            && got.contains_key(k)
        {
            assert!(got[k] == *v, "{k} differs from the in-memory run");
        }
    }
    assert!(got.contains_key("iterations/N200/iteration_02/filter/N200/step_005.h5"));
}

#[test]
fn pruned_particles_are_kept_with_their_step() {
    let (dir, _) = reference();
    let out = demcal(
        dir.path(),
        &["inspect", "--json", "stages/calibration/N200/posterior.h5"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let post = std::fs::read(dir.path().join("stages/calibration/N200/posterior.h5")).unwrap();
    assert!(!post.is_empty());
    // Some particle of some pass was pruned (status 2) in the shear files, with its step.
    let mut pruned = 0;
    for pass in [
        "",
        "iterations/N200/iteration_02/",
        "iterations/N200/iteration_03/",
    ] {
        let f = format!("stages/{pass}shear/N200/step_005.h5");
        let out = demcal(dir.path(), &["inspect", "--json", &f]);
        assert!(out.status.success(), "{f}: {}", stderr(&out));
        pruned += stdout(&out).matches("pruned after loading step").count();
    }
    assert!(pruned > 0, "no particle was pruned");
}

#[test]
fn diagnose_predicts_another_test_with_particles_of_every_pass() {
    // The pooled ensemble's particles of largest weight may come from any pass; the
    // prediction must run their parameters, not pass 1's particle of the same index.
    let bigger = [
        "--set",
        "filter.particles=12",
        "--set",
        "filter.particles_per_iteration=8",
        "--set",
        "filter.pruning=null",
    ];
    let dir = scratch(|y| y);
    for cmd in ["prepare", "assimilate"] {
        let out = demcal_in(dir.path(), &args(&[&bigger[..], &[cmd]].concat()), &[]);
        assert!(out.status.success(), "{cmd}: {}", stderr(&out));
    }
    let predict = "diagnose.predict={p05: {recording: data/toyoura_dtc_0.5MPa_obs100.dat, confining_stress_pa: 5.0e5, axial_strain_per_step: 0.001, steps: 5, masked_steps: []}}";
    let out = demcal_in(
        dir.path(),
        &args(
            &[
                &bigger[..],
                &[
                    "--set",
                    predict,
                    "--set",
                    "diagnose.prediction_particles=3",
                    "--set",
                    "diagnose.refine_particles=4",
                    "diagnose",
                    "--json",
                ],
            ]
            .concat(),
        ),
        &[],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    let p = &v["predictions"][0];
    let run: Vec<u64> = p["particles_run"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert!(!run.is_empty(), "{p:#}");
    // 12 particles in pass 1, 8 in each later one (and the refinement's 4); on this seed
    // the best lie in the later passes, the case that once ran pass 1's particles.
    assert!(run.iter().all(|&i| i < 12 + 8 + 8 + 4), "{run:?}");
    assert!(run.iter().any(|&i| i >= 12), "{run:?}");
}
