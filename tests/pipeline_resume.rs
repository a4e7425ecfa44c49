//! The assimilation pipeline through the command line: resume after a crash anywhere gives
//! the same bytes, the thread count never changes them, and stale or missing inputs are refused.

mod common;
use common::*;
use std::collections::BTreeMap;
use std::path::Path;

const SMALL: &[&str] = &[
    "--set",
    "packings.grains=[200]",
    "--set",
    "filter.particles=4",
    "--set",
    "experiment.steps=5",
    "--set",
    "run.keep_state_every=2",
];

fn args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut v: Vec<&str> = SMALL.to_vec();
    v.extend_from_slice(extra);
    v
}

/// Every .h5 file under the run directory with its bytes (timing sidecars excluded).
fn h5_files(run: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![run.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "h5") {
                out.insert(
                    p.strip_prefix(run).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

fn assimilate(dir: &Path, threads: &str, env: &[(&str, &str)]) -> std::process::Output {
    let set = format!("run.threads={threads}");
    let a = args(&["--set", &set, "assimilate"]);
    demcal_in(dir, &a, env)
}

fn reference() -> (tempfile::TempDir, BTreeMap<String, Vec<u8>>) {
    let dir = scratch(|y| y);
    assert!(demcal_in(dir.path(), &args(&["prepare"]), &[])
        .status
        .success());
    let out = assimilate(dir.path(), "2", &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let files = h5_files(&dir.path().join("stages"));
    (dir, files)
}

#[test]
fn crash_anywhere_then_resume_gives_identical_files() {
    let (_ref_dir, want) = reference();
    // Kept: the packing, the ensemble, steps 0..5 of compact/shear/filter, states 0, 2, 4, 5.
    assert!(
        want.contains_key("states/N200/step_004.h5")
            && !want.contains_key("states/N200/step_003.h5")
    );
    assert!(want.contains_key("filter/N200/step_005.h5"));
    let crashes: [(&str, &str); 5] = [
        ("DEMCAL_TEST_DIE_IN_STEP", "3"), // in the middle of a loading step
        ("DEMCAL_TEST_DIE_BEFORE_RENAME", "4"), // during a write
        ("DEMCAL_TEST_DIE_AFTER_RENAME", "6"), // between two files
        ("DEMCAL_TEST_DIE_AFTER_RENAME", "9"), // between two steps
        ("DEMCAL_TEST_DIE_BEFORE_RENAME", "13"),
    ];
    for (var, at) in crashes {
        let dir = scratch(|y| y);
        assert!(demcal_in(dir.path(), &args(&["prepare"]), &[])
            .status
            .success());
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
        let got = h5_files(&dir.path().join("stages"));
        assert_eq!(
            got.keys().collect::<Vec<_>>(),
            want.keys().collect::<Vec<_>>(),
            "{var}={at}: other files"
        );
        for (k, v) in &want {
            assert!(got[k] == *v, "{var}={at}: {k} differs after the resume");
        }
    }
}

#[test]
fn a_real_sigkill_then_resume_gives_identical_files() {
    let (_ref_dir, want) = reference();
    let dir = scratch(|y| y);
    assert!(demcal_in(dir.path(), &args(&["prepare"]), &[])
        .status
        .success());
    let a = args(&["--set", "run.threads=2", "assimilate"]);
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_demcal"))
        .current_dir(dir.path())
        .args(&a)
        .env("SOURCE_DATE_EPOCH", "1797033600")
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(400));
    let _ = child.kill(); // SIGKILL
    let _ = child.wait();
    let out = assimilate(dir.path(), "2", &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        h5_files(&dir.path().join("stages")) == want,
        "files differ after a SIGKILL and resume"
    );
}

#[test]
fn the_thread_count_does_not_change_a_byte() {
    let (_ref_dir, want) = reference();
    let dir = scratch(|y| y);
    assert!(demcal_in(dir.path(), &args(&["prepare"]), &[])
        .status
        .success());
    assert!(assimilate(dir.path(), "1", &[]).status.success());
    assert!(
        h5_files(&dir.path().join("stages")) == want,
        "1 thread and 2 threads differ"
    );
}

#[test]
fn from_step_recomputes_identically_and_missing_or_stale_inputs_are_refused() {
    let (dir, want) = reference();
    let out = demcal_in(dir.path(), &args(&["assimilate", "--from-step", "5"]), &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        h5_files(&dir.path().join("stages")) == want,
        "--from-step 5 changed the files"
    );
    // Step 3's states were not kept (retention every 2): --from-step 4 replays step 3 from
    // the states of step 2 and gives the same bytes, as does --from-step 2 (from step 0).
    for from in ["4", "2"] {
        let out = demcal_in(dir.path(), &args(&["assimilate", "--from-step", from]), &[]);
        assert!(out.status.success(), "{}", stderr(&out));
        assert!(
            stderr(&out).contains("replaying from the states of step"),
            "{}",
            stderr(&out)
        );
        assert!(
            h5_files(&dir.path().join("stages")) == want,
            "--from-step {from} changed the files"
        );
    }
    // A DEM state made under another configuration is refused, and nothing is overwritten.
    let before = h5_files(&dir.path().join("stages"));
    let mut a = args(&["--set", "dem.damping=0.3", "shear", "--step", "5"]);
    let out = demcal_in(dir.path(), &a, &[]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("different configuration"),
        "{}",
        stderr(&out)
    );
    assert!(h5_files(&dir.path().join("stages")) == before);
    a = args(&["shear", "--step", "9"]);
    let out = demcal_in(dir.path(), &a, &[]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
}

#[test]
fn a_run_killed_between_retained_steps_resumes_from_the_last_retained_states() {
    let (_ref_dir, want) = reference();
    // The states stay in memory between retained steps: the reference wrote none for 1 and 3.
    assert!(
        !want.contains_key("states/N200/step_001.h5")
            && !want.contains_key("states/N200/step_003.h5")
    );
    let dir = scratch(|y| y);
    assert!(demcal_in(dir.path(), &args(&["prepare"]), &[])
        .status
        .success());
    // Killed in step 4: steps 1..3 are complete, the latest states on disk are step 2's.
    let crashed = assimilate(dir.path(), "2", &[("DEMCAL_TEST_DIE_IN_STEP", "4")]);
    assert!(!crashed.status.success(), "the run was meant to crash");
    let mid = h5_files(&dir.path().join("stages"));
    for f in ["shear/N200/step_003.h5", "filter/N200/step_003.h5"] {
        assert!(mid.contains_key(f), "{f} missing before the resume");
    }
    assert!(!mid.contains_key("states/N200/step_003.h5"));
    assert!(!mid.contains_key("shear/N200/step_004.h5"));
    let out = assimilate(dir.path(), "2", &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("resuming from the states of step 2, recomputing steps 3..3"),
        "{}",
        stderr(&out)
    );
    let got = h5_files(&dir.path().join("stages"));
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        want.keys().collect::<Vec<_>>()
    );
    for (k, v) in &want {
        assert!(got[k] == *v, "{k} differs after the resume");
    }
}

#[test]
fn the_longest_first_order_does_not_change_a_byte() {
    let (_ref_dir, want) = reference();
    let dir = scratch(|y| y);
    assert!(demcal_in(dir.path(), &args(&["prepare"]), &[])
        .status
        .success());
    let a = args(&["--set", "run.threads=2", "assimilate", "--to-step", "2"]);
    let out = demcal_in(dir.path(), &a, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    // Step 3 runs its particles by decreasing wall time at step 2: make that the reverse of
    // the particle order, on one thread (which then runs them in exactly that order).
    let sidecar = dir.path().join("stages/shear/N200/step_002.timing.json");
    let mut t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sidecar).unwrap()).unwrap();
    assert_eq!(t["particle_wall_s"].as_array().unwrap().len(), 4);
    t["particle_wall_s"] = serde_json::json!([0.1, 0.2, 0.3, 0.4]);
    std::fs::write(&sidecar, t.to_string()).unwrap();
    let out = assimilate(dir.path(), "1", &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        h5_files(&dir.path().join("stages")) == want,
        "another order of the particles changed the files"
    );
    let t: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("stages/shear/N200/step_003.timing.json"))
            .unwrap(),
    )
    .unwrap();
    assert_eq!(t["threads"], 1);
    assert_eq!(t["resident"], true);
    assert_eq!(t["states_written"], false);
}

#[test]
fn per_step_commands_give_the_bytes_of_the_in_memory_run() {
    let (_ref_dir, want) = reference();
    let dir = scratch(|y| y);
    for c in [&["prepare"][..], &["sample"], &["compact"]] {
        let out = demcal_in(dir.path(), &args(c), &[]);
        assert!(out.status.success(), "{c:?}: {}", stderr(&out));
    }
    for t in ["1", "2", "3", "4", "5"] {
        for c in ["shear", "filter"] {
            let out = demcal_in(dir.path(), &args(&[c, "--step", t]), &[]);
            assert!(out.status.success(), "{c} {t}: {}", stderr(&out));
        }
    }
    // Restored from its file at every step or kept in memory: the same bytes (the pooled
    // posterior under calibration/ is assimilate's own summary of the passes).
    let got = h5_files(&dir.path().join("stages"));
    for (k, v) in want.iter().filter(|(k, _)| !k.starts_with("calibration/")) {
        assert!(got.get(k) == Some(v), "{k} differs from the in-memory run");
    }
    assert!(
        got.contains_key("states/N200/step_003.h5"),
        "shear keeps every state"
    );
}
