//! Stage files through the command line: atomic writes, byte identity, h5dump, YADE round trip.

mod common;
use common::*;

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
        .args(["--set", "packings.seed=7", "prepare"])
        .env("DEMCAL_TEST_DIE_BEFORE_RENAME", "1")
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

#[test]
fn inspect_refuses_damaged_and_foreign_files_with_exit_2() {
    let dir = scratch(|y| y.replace("grains: [1000]", "grains: [200]"));
    assert!(demcal(dir.path(), &["prepare"]).status.success());
    let bytes = std::fs::read(dir.path().join("stages/prepare/packing_N200.h5")).unwrap();
    std::fs::write(dir.path().join("cut.h5"), &bytes[..bytes.len() / 3]).unwrap();
    for (file, want) in [
        ("cut.h5", "not a readable HDF5 file"),
        ("pipeline.yaml", "not a readable HDF5 file"),
        ("none.h5", "no such file"),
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
    // A packing whose grain count is not configured is refused.
    let out = demcal(
        dir.path(),
        &[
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
