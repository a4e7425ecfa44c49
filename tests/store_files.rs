//! Stage files through the command line: atomic writes, byte identity, h5dump, YADE round trip.

mod common;
use common::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[test]
fn prepare_is_byte_identical_on_rerun_and_inspect_reports() {
    let dir = scratch(|y| y.replace("grains: [1000]", "grains: [300, 500]"));
    assert!(demcal(dir.path(), &["prepare"]).status.success());
    let f = dir.path().join("stages/prepare/packing_N300.h5");
    let first = std::fs::read(&f).unwrap();
    assert!(demcal(dir.path(), &["prepare"]).status.success());
    assert_eq!(
        first,
        std::fs::read(&f).unwrap(),
        "a rerun changed the bytes"
    );
    let out = demcal(dir.path(), &["inspect", "stages/prepare/packing_N500.h5"]);
    let text = stdout(&out);
    assert!(
        text.contains("packing: 500 grains") && text.contains("densified to e = 0.6"),
        "{text}"
    );
    let out = demcal(
        dir.path(),
        &["inspect", "--json", "stages/prepare/packing_N300.h5"],
    );
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(v["packing"]["grains"], 300);
    assert_eq!(v["stage"], "prepare");
}

#[test]
fn a_write_killed_before_the_rename_leaves_the_old_file_intact() {
    let dir = scratch(|y| y.replace("grains: [1000]", "grains: [200]"));
    assert!(demcal(dir.path(), &["prepare"]).status.success());
    let f = dir.path().join("stages/prepare/packing_N200.h5");
    let before = std::fs::read(&f).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_demcal"))
        .current_dir(dir.path())
        .args(["--force", "--set", "packings.seed=7", "prepare"])
        // Rename 1 records the new configuration (config/resolved.json); 2 is the packing.
        .env("DEMCAL_TEST_DIE_BEFORE_RENAME", "2")
        .output()
        .unwrap();
    assert!(!out.status.success(), "the writer was meant to die");
    assert_eq!(before, std::fs::read(&f).unwrap(), "the old file changed");
    let ok = demcal(
        dir.path(),
        &["inspect", "--json", "stages/prepare/packing_N200.h5"],
    );
    let v: serde_json::Value = serde_json::from_str(&stdout(&ok)).unwrap();
    assert_eq!(v["packing"]["seed"], 1);
}

/// The stage commands of a one-step run on 200 grains and 4 particles.
const SMALL: &[&str] = &[
    "--set",
    "packings.grains=[200]",
    "--set",
    "filter.particles=4",
    "--set",
    "experiment.steps=1",
];
const ONE_STEP: [&[&str]; 5] = [
    &["prepare"],
    &["sample"],
    &["compact"],
    &["shear", "--step", "1"],
    &["filter", "--step", "1"],
];

/// demcal in `dir` with the small configuration, the clock pinned (byte-identical files), and
/// `env` set.
fn small_run(dir: &Path, cmd: &[&str], env: &[(&str, String)]) -> std::process::Output {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_demcal"));
    c.current_dir(dir)
        .args(SMALL)
        .args(cmd)
        .env("SOURCE_DATE_EPOCH", "1797033600");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

/// Every .h5 file under `dir` with its bytes, by relative path.
fn h5_bytes(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    files(dir)
        .into_iter()
        .filter(|(p, _)| p.extension().is_some_and(|e| e == "h5"))
        .collect()
}

#[test]
fn a_write_killed_right_after_the_rename_leaves_a_complete_file() {
    // The packing, the ensemble, the step files and the weights of an uninterrupted run.
    let reference = scratch(|y| y);
    for cmd in ONE_STEP {
        let out = small_run(reference.path(), cmd, &[]);
        assert!(out.status.success(), "{cmd:?}: {}", stderr(&out));
    }
    let want = h5_bytes(&reference.path().join("stages"));
    assert_eq!(want.len(), 7, "{:?}", want.keys());
    // Each command killed right after its 1st, 2nd... rename, until it runs through: every
    // file under its final name is then the complete file (HDF5 used to write the data after
    // the rename, and such a kill left ensembles and weights unreadable).
    let dir = scratch(|y| y);
    for cmd in ONE_STEP {
        for n in 1.. {
            let die = [("DEMCAL_TEST_DIE_AFTER_RENAME", n.to_string())];
            let out = small_run(dir.path(), cmd, &die);
            for (name, bytes) in h5_bytes(&dir.path().join("stages")) {
                assert!(
                    want.get(&name) == Some(&bytes),
                    "{cmd:?} killed after rename {n}: {} is not the complete file ({} bytes, want {})",
                    name.display(),
                    bytes.len(),
                    want.get(&name).map(|b| b.len()).unwrap_or(0)
                );
            }
            if out.status.success() {
                break;
            }
            assert!(n < 10, "{cmd:?}: still dying after {n} renames");
        }
    }
    assert_eq!(h5_bytes(&dir.path().join("stages")), want);
}

#[test]
fn inspect_refuses_damaged_and_foreign_files_with_exit_2() {
    let dir = scratch(|y| y.replace("grains: [1000]", "grains: [200]"));
    assert!(demcal(dir.path(), &["prepare"]).status.success());
    let bytes = std::fs::read(dir.path().join("stages/prepare/packing_N200.h5")).unwrap();
    std::fs::write(dir.path().join("cut.h5"), &bytes[..bytes.len() / 3]).unwrap();
    std::fs::create_dir(dir.path().join("folder.h5")).unwrap();
    // HDF5's own cause is kept (it was dropped, and a directory was "damaged, truncated").
    for (file, want) in [
        (
            "cut.h5",
            "cut.h5: not a readable HDF5 file: an HDF5 file, but damaged or truncated (HDF5: H5Fopen(): unable to open file: truncated file: eof = ",
        ),
        (
            "pipeline.yaml",
            "pipeline.yaml: not a readable HDF5 file: no HDF5 signature, so another format (HDF5: H5Fopen(): unable to open file: file signature not found)",
        ),
        ("none.h5", "none.h5: no such file"),
        ("folder.h5", "folder.h5: is a directory, not a demcal file"),
        ("stages", "stages: is a directory, not a demcal file"),
    ] {
        let out = demcal(dir.path(), &["inspect", file]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{file}: {err}");
        assert!(
            err.contains(want) && err.contains(file) && !err.contains("panicked"),
            "{file}: {err}"
        );
    }
}

#[test]
fn h5dump_reads_every_file_written() {
    if std::process::Command::new("h5dump")
        .arg("--version")
        .output()
        .is_err()
    {
        eprintln!("h5dump not installed: skipped");
        return;
    }
    let dir = scratch(|y| y.replace("grains: [1000]", "grains: [200]"));
    assert!(demcal(dir.path(), &["prepare"]).status.success());
    for entry in walk(&dir.path().join("stages")) {
        if entry.extension().is_some_and(|e| e == "h5") {
            let out = std::process::Command::new("h5dump")
                .arg("-H")
                .arg(&entry)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "h5dump -H {}: {}",
                entry.display(),
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(String::from_utf8_lossy(&out.stdout).contains("DATASET \"radius\""));
        }
    }
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            v.extend(walk(&p));
        } else {
            v.push(p);
        }
    }
    v
}

#[test]
fn yade_text_round_trip_through_export_and_import() {
    let dir = scratch(|y| y.replace("grains: [1000]", "grains: [200]"));
    assert!(demcal(dir.path(), &["prepare"]).status.success());
    let out = demcal(
        dir.path(),
        &[
            "export",
            "--yade",
            "stages/prepare/packing_N200.h5",
            "--out",
            "pack.txt",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let text = std::fs::read_to_string(dir.path().join("pack.txt")).unwrap();
    assert!(text.starts_with("##PERIODIC:: "));
    assert_eq!(text.lines().count(), 201);
    let out = demcal(
        dir.path(),
        &[
            "--run-dir",
            "imported",
            "prepare",
            "--from-yade",
            "pack.txt",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let a = demcal(
        dir.path(),
        &["inspect", "--json", "stages/prepare/packing_N200.h5"],
    );
    let b = demcal(
        dir.path(),
        &["inspect", "--json", "imported/prepare/packing_N200.h5"],
    );
    let (a, b): (serde_json::Value, serde_json::Value) = (
        serde_json::from_str(&stdout(&a)).unwrap(),
        serde_json::from_str(&stdout(&b)).unwrap(),
    );
    for k in [
        "grains",
        "radius_min_m",
        "radius_max_m",
        "cell_size_m",
        "porosity",
    ] {
        assert_eq!(a["packing"][k], b["packing"][k], "{k}");
    }
    // A packing whose grain count is not configured is refused (in a run of its own: in
    // `stages`, 300 grains would first be refused as another configuration than the run's).
    let out = demcal(
        dir.path(),
        &[
            "--run-dir",
            "other",
            "--set",
            "packings.grains=[300]",
            "prepare",
            "--from-yade",
            "pack.txt",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("holds 200 grains"),
        "{}",
        stderr(&out)
    );
}

/// Every file under `dir` whose name says it is a temporary (`NAME.tmp.<pid>...`).
fn temporaries(dir: &Path) -> Vec<std::path::PathBuf> {
    walk(dir)
        .into_iter()
        .filter(|p| p.to_string_lossy().contains(".tmp."))
        .collect()
}

#[test]
fn a_second_writer_on_one_run_directory_is_refused_naming_the_first() {
    let dir = scratch(|y| y);
    let lock = dir.path().join("stages/.lock");
    // Five loading steps take seconds: time for a second writer and a reader to come.
    let mut first = std::process::Command::new(env!("CARGO_BIN_EXE_demcal"))
        .current_dir(dir.path())
        .args(SMALL)
        .args(["--set", "experiment.steps=5", "run"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while std::fs::read_to_string(&lock)
        .unwrap_or_default()
        .is_empty()
    {
        assert!(
            start.elapsed().as_secs() < 60,
            "the first run never took the lock"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let second = demcal(dir.path(), &[SMALL, &["run"]].concat());
    // A reader takes the configuration the run recorded (SMALL alone is another: 1 step).
    let status = demcal(dir.path(), &["status"]);
    let still_running = first.try_wait().unwrap().is_none();
    let err = stderr(&second);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(
        err.contains("stages: another demcal is writing into this run directory")
            && err.contains(&format!("pid {} on host", first.id()))
            && err.contains("run`, started 20")
            && err.contains("stages/.lock")
            && !err.contains("panicked"),
        "{err}"
    );
    // Reading is never locked out.
    assert!(status.status.success(), "status: {}", stderr(&status));
    assert!(
        still_running,
        "the first run ended before the checks: inconclusive"
    );
    let out = first.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Released: the lock file is empty again and the next writer goes ahead.
    assert_eq!(std::fs::read_to_string(&lock).unwrap(), "");
    let again = demcal(
        dir.path(),
        &[SMALL, &["--set", "experiment.steps=5", "run"]].concat(),
    );
    assert!(again.status.success(), "{}", stderr(&again));
}

#[test]
fn temporaries_of_killed_writers_are_removed_by_the_next_writer() {
    let dir = scratch(|y| y);
    assert!(small_run(dir.path(), &["sample"], &[]).status.success());
    // A storm of writers killed during their write: each leaves its temporary behind, and
    // each removes the one of the writer killed before it (they used to pile up).
    let die = [("DEMCAL_TEST_DIE_BEFORE_RENAME", "1".to_string())];
    let stages = dir.path().join("stages");
    for _ in 0..4 {
        assert!(!small_run(dir.path(), &["sample"], &die).status.success());
        assert_eq!(temporaries(&stages).len(), 1, "{:?}", temporaries(&stages));
    }
    // One from a demcal that did not record its host, one of a live writer (this test).
    let dead = {
        let mut c = std::process::Command::new("true").spawn().unwrap();
        c.wait().unwrap();
        c.id()
    };
    let old = stages.join(format!("run.json.tmp.{dead}"));
    let live = stages.join(format!("sample/ensemble.h5.tmp.{}", std::process::id()));
    std::fs::write(&old, b"x").unwrap();
    std::fs::write(&live, b"x").unwrap();
    // A read-only command removes nothing.
    assert!(
        demcal(dir.path(), &["inspect", "stages/sample/ensemble.h5"])
            .status
            .success()
    );
    assert_eq!(temporaries(&stages).len(), 3);
    let out = small_run(dir.path(), &["sample"], &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("removed 2 temporary file(s) left by interrupted writes"),
        "{}",
        stderr(&out)
    );
    assert_eq!(temporaries(&stages), vec![live]);
}

#[test]
fn a_step_file_copied_from_another_step_is_named_as_such() {
    let dir = scratch(|y| y);
    let two = ["--set", "experiment.steps=2"];
    for cmd in [
        &["prepare"][..],
        &["sample"],
        &["compact"],
        &["shear", "--step", "1"],
        &["filter", "--step", "1"],
    ] {
        let out = small_run(dir.path(), &[&two[..], cmd].concat(), &[]);
        assert!(out.status.success(), "{cmd:?}: {}", stderr(&out));
    }
    let shear = dir.path().join("stages/shear/N200");
    std::fs::copy(shear.join("step_001.h5"), shear.join("step_002.h5")).unwrap();
    let out = small_run(
        dir.path(),
        &[&two[..], &["filter", "--step", "2"]].concat(),
        &[],
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert_eq!(
        stderr(&out).trim_end(),
        "demcal: error: stages/shear/N200/step_002.h5: the `shear` file of loading step 1, not of step 2 (copied or renamed from another step?); rerun `demcal shear --step 2`"
    );
    // Under another configuration it is still the configuration that is named.
    let out = small_run(
        dir.path(),
        &[
            &two[..],
            &["--set", "dem.damping=0.3", "filter", "--step", "1"],
        ]
        .concat(),
        &[],
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("made under a different configuration"),
        "{}",
        stderr(&out)
    );
}
