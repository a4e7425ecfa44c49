//! `<run>/config/resolved.json`: every writer records the configuration it resolved; the
//! readers (`plot`, `report`, `status`, `diagnose`) use it when given none and refuse another,
//! naming the keys; a writer given another is refused unless `--force`, and nothing is ever
//! deleted.

mod common;
use common::*;
use sha2::{Digest, Sha256};
use std::path::Path;

/// The overrides of a small calibration: two passes of 4 particles over 2 steps.
fn sets() -> Vec<&'static str> {
    [SMALL_RUN, &["--set", "filter.iterations=2"]].concat()
}

fn with<'a>(head: &[&'a str], tail: &[&'a str]) -> Vec<&'a str> {
    [head, tail].concat()
}

fn ok(dir: &Path, args: &[&str]) -> std::process::Output {
    let out = demcal(dir, args);
    assert!(
        out.status.success(),
        "demcal {args:?}: {}{}",
        stdout(&out),
        stderr(&out)
    );
    out
}

/// Exit 2 with one message naming every `want`, and no file changed.
fn refused(dir: &Path, args: &[&str], want: &[&str]) -> String {
    let before = files(dir);
    let out = demcal(dir, args);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "demcal {args:?}: {err}");
    assert_eq!(err.matches("demcal: error: ").count(), 1, "{err}");
    for w in want {
        assert!(
            err.contains(w),
            "demcal {args:?}: stderr lacks {w:?}:\n{err}"
        );
    }
    assert!(files(dir) == before, "demcal {args:?} changed files");
    err
}

fn record(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("stages/config/resolved.json"))
        .expect("the run records its configuration");
    serde_json::from_str(&text).expect("the record is JSON")
}

/// A scratch folder with the small calibration done under `sets()`.
fn calibrated() -> tempfile::TempDir {
    let dir = scratch(|y| y);
    ok(dir.path(), &with(&sets(), &["prepare"]));
    ok(dir.path(), &with(&sets(), &["assimilate"]));
    dir
}

#[test]
fn the_record_holds_the_resolved_configuration_and_where_it_came_from() {
    let dir = calibrated();
    let d = dir.path();
    let r = record(d);
    assert_eq!(r["demcal_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(r["config"]["filter"]["particles"], 4);
    assert_eq!(r["config"]["packings"]["grains"], serde_json::json!([200]));
    // Defaults the file leaves out are there too: the configuration is whole.
    assert_eq!(r["config"]["filter"]["seed"], 1);
    assert_eq!(
        r["sets"],
        serde_json::json!([
            "packings.grains=[200]",
            "filter.particles=4",
            "experiment.steps=2",
            "filter.iterations=2"
        ])
    );
    let file = Path::new(r["config_file"].as_str().unwrap());
    assert!(
        file.is_absolute() && file.ends_with("pipeline.yaml"),
        "{file:?}"
    );
    let bytes = std::fs::read(d.join("pipeline.yaml")).unwrap();
    let sha: String = Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(r["config_file_sha256"], sha.as_str());
    // The configuration hash is the one the stage files carry.
    let out = ok(d, &["inspect", "--json", "stages/sample/ensemble.h5"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(r["config_sha256"], v["config_sha256"]);
    // One record, at the run directory: the later passes run under the same configuration.
    let nested: Vec<_> = files(&d.join("stages"))
        .into_keys()
        .filter(|p| p.to_string_lossy().contains("resolved.json"))
        .collect();
    assert_eq!(
        nested,
        vec![Path::new("config/resolved.json").to_path_buf()]
    );
    // Written atomically: no temporary left beside it.
    let left: Vec<_> = std::fs::read_dir(d.join("stages/config"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("resolved.json")]);
}

#[test]
fn readers_given_no_configuration_use_the_recorded_one() {
    let dir = calibrated();
    let d = dir.path();
    // pipeline.yaml says 1000 grains, 64 particles, 100 steps: the run says otherwise.
    ok(d, &["plot", "--steps", "1,2"]);
    assert!(d.join("stages/figures/fig3_fit_hm_200_grains.png").exists());
    ok(d, &["report", "--steps", "1,2"]);
    let html = std::fs::read_to_string(d.join("stages/report.html")).unwrap();
    assert!(
        html.contains("--set filter.particles=4"),
        "the report names the run's overrides"
    );
    let out = ok(d, &["status"]);
    let s = stdout(&out);
    assert!(
        s.contains("N200: compaction done, loading steps done: 1..=2 of 2"),
        "{s}"
    );
    assert!(s.contains("N200 iteration 2"), "{s}");
    // From elsewhere, with the run directory only (and no pipeline.yaml there).
    let other = tempfile::tempdir().unwrap();
    let run = d.join("stages");
    let out = ok(
        other.path(),
        &["--run-dir", run.to_str().unwrap(), "status"],
    );
    assert!(stdout(&out).contains("1..=2 of 2"), "{}", stdout(&out));
    // Given explicitly and equal, it is used as well; run.threads is no difference.
    ok(
        d,
        &with(&sets(), &["--set", "run.threads=1", "plot", "--steps", "2"]),
    );
}

#[test]
fn a_reader_given_another_configuration_is_refused_naming_the_keys() {
    let dir = calibrated();
    let d = dir.path();
    let err = refused(
        d,
        &["--set", "filter.particles=8", "plot"],
        &[
            "stages/config/resolved.json: the run was made under another configuration than the one given",
            "filter.particles: recorded 4, given 8",
            "drop --config/--set to use the recorded one",
        ],
    );
    assert!(
        !err.contains("rerun"),
        "a reader never advises a rerun: {err}"
    );
    // pipeline.yaml, given explicitly, is not what the run was made under.
    let err = refused(
        d,
        &["--config", "pipeline.yaml", "report"],
        &[
            "packings.grains: recorded [200], given [1000]",
            "filter.particles: recorded 4, given 64",
            "experiment.steps: recorded 2, given 100",
            "filter.iterations: recorded 2, given 1",
            "drop --config/--set",
        ],
    );
    assert!(!err.contains("rerun"), "{err}");
    std::fs::write(
        d.join("other.yaml"),
        std::fs::read_to_string(d.join("pipeline.yaml"))
            .unwrap()
            .replace("damping: 0.2", "damping: 0.3"),
    )
    .unwrap();
    refused(
        d,
        &with(&["--config", "other.yaml"], &with(&sets(), &["status"])),
        &["dem.damping: recorded 0.2, given 0.3"],
    );
    refused(
        d,
        &["--set", "dem.contact_law=cl", "diagnose"],
        &[
            "dem.contact_law: recorded hm, given cl",
            "drop --config/--set",
        ],
    );
    // --with names the configuration of another run: held to that run's record too.
    refused(
        d,
        &["plot", "--with", "other.yaml"],
        &["--with other.yaml: give the configuration that run was made under"],
    );
}

#[test]
fn sample_over_a_run_of_another_configuration_needs_force() {
    let dir = calibrated();
    let d = dir.path();
    let reseeded = with(&sets(), &["--set", "filter.seed=2"]);
    let err = refused(
        d,
        &with(&reseeded, &["sample"]),
        &[
            "stages/config/resolved.json: the files of this run were made under a different configuration",
            "filter.seed: recorded 1, given 2",
            "pass --force",
        ],
    );
    assert!(!err.contains("delete"), "{err}");
    // The other writers alike.
    for cmd in [&["assimilate"][..], &["compact"], &["run"], &["prepare"]] {
        refused(
            d,
            &with(&reseeded, cmd),
            &["filter.seed: recorded 1, given 2", "--force"],
        );
    }
    let ensemble = d.join("stages/sample/ensemble.h5");
    let before = std::fs::read(&ensemble).unwrap();
    ok(d, &with(&reseeded, &["--force", "sample"]));
    assert!(std::fs::read(&ensemble).unwrap() != before, "not redrawn");
    let r = record(d);
    assert_eq!(r["config"]["filter"]["seed"], 2);
    assert_eq!(
        r["sets"].as_array().unwrap().last().unwrap(),
        "filter.seed=2"
    );
    // The run goes on under the new configuration: its stale files are recomputed and
    // replaced as the stages reach them, without --force now.
    let compaction = d.join("stages/compact/N200/step_000.h5");
    let old = std::fs::read(&compaction).unwrap();
    ok(d, &with(&reseeded, &["assimilate"]));
    assert!(std::fs::read(&compaction).unwrap() != old, "not recomputed");
    ok(d, &["plot", "--steps", "2"]);
    // And the old configuration is now the other one.
    refused(
        d,
        &with(&sets(), &["sample"]),
        &["filter.seed: recorded 2, given 1"],
    );
}

#[test]
fn a_run_without_a_record_is_never_replaced_silently() {
    let dir = calibrated();
    let d = dir.path();
    // A run made before demcal recorded configurations.
    std::fs::remove_file(d.join("stages/config/resolved.json")).unwrap();
    refused(
        d,
        &with(&sets(), &["--set", "filter.seed=2", "sample"]),
        &[
            "stages/sample/ensemble.h5: made under a different configuration",
            "pass --force to `demcal sample`",
        ],
    );
    refused(
        d,
        &with(&sets(), &["--set", "packings.seed=2", "prepare"]),
        &[
            "stages/prepare/packing_N200.h5: made under a different configuration",
            "pass --force to `demcal prepare`",
        ],
    );
    // Resumed under its own configuration, it gets its record.
    ok(d, &with(&sets(), &["assimilate"]));
    assert_eq!(record(d)["config"]["filter"]["particles"], 4);
    // A damaged record is named, by readers and writers alike; --force records anew.
    let rec = d.join("stages/config/resolved.json");
    std::fs::write(&rec, "{\"demcal_version\": ").unwrap();
    let damaged = "stages/config/resolved.json: not a record of a configuration";
    refused(d, &["plot"], &[damaged, "with --config/--set"]);
    refused(
        d,
        &with(&sets(), &["assimilate"]),
        &[damaged, "pass --force"],
    );
    ok(d, &with(&sets(), &["--force", "assimilate"]));
    assert_eq!(record(d)["config"]["filter"]["particles"], 4);
    ok(d, &["plot", "--steps", "2"]);
}

#[test]
fn diagnose_reads_the_recorded_calibration() {
    // (That a diagnosis records its configuration in config/diagnose.json, and the report
    // redoes it under that one: tests/diagnose_dem.rs, on a calibration big enough.)
    let dir = calibrated();
    let d = dir.path();
    // Too small a calibration to diagnose, but read under the recorded configuration: the
    // failure is about the ensemble, not about a configuration or a missing file.
    let out = demcal(d, &["diagnose"]);
    let err = stderr(&out);
    assert!(!out.status.success(), "{err}");
    assert!(
        (err.contains("needs an ESS") || err.contains("too few unmasked rows"))
            && !err.contains("different configuration"),
        "{err}"
    );
    // Another recording is the diagnosis's own business: no refusal of the configuration,
    // and the calibration's record is left as it was.
    let before = record(d);
    let out = demcal(
        d,
        &[
            "--set",
            "experiment.recording=data/toyoura_dtc_0.5MPa_obs100_HM.dat",
            "diagnose",
        ],
    );
    assert!(
        !stderr(&out).contains("another configuration"),
        "{}",
        stderr(&out)
    );
    assert_eq!(record(d), before);
}

/// The default `pipeline.yaml` is the main job, not the built-in defaults: every key where the
/// two differ is a row of the README's configuration table whose default column says
/// "pipeline.yaml: ...", and no other row does.
#[test]
fn the_readme_names_every_key_where_pipeline_yaml_leaves_the_built_in_default() {
    let job =
        demcal::config::load(&root().join("pipeline.yaml"), &[], None).expect("pipeline.yaml");
    let differ =
        demcal::config::diff::in_any_but_placement(&demcal::config::Config::default(), &job.config);
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README.md");
    // Rows of the table: (keys of the first cell, the default cell).
    let rows: Vec<(Vec<String>, String)> = readme
        .lines()
        .filter(|l| l.starts_with("| `"))
        .filter_map(|l| {
            let cells: Vec<&str> = l.split(" | ").collect();
            let keys = cells[0]
                .trim_start_matches("| ")
                .split(", ")
                .map(|k| k.trim_matches('`').to_string())
                .collect();
            Some((keys, cells.get(1)?.to_string()))
        })
        .collect();
    // The row of a key: its own, else its nearest enclosing key's (a noise's observable is
    // `<observable>`).
    let row_of = |key: &str| -> Option<usize> {
        let parts: Vec<&str> = key.split('.').collect();
        (1..=parts.len()).rev().find_map(|n| {
            let mut k = parts[..n].to_vec();
            if k.len() >= 3 && k[0] == "filter" && k[1] == "noise" {
                k[2] = "<observable>";
            }
            let k = k.join(".");
            rows.iter().position(|(keys, _)| keys.contains(&k))
        })
    };
    let mut flagged = std::collections::BTreeSet::new();
    for d in &differ {
        let r = row_of(&d.key).unwrap_or_else(|| panic!("{d}: no README row"));
        assert!(
            rows[r].1.contains("pipeline.yaml:"),
            "{d}: the README's default column says nothing of pipeline.yaml: {}",
            rows[r].1
        );
        flagged.insert(r);
    }
    for (r, (keys, default)) in rows.iter().enumerate() {
        if default.contains("pipeline.yaml:") {
            assert!(
                flagged.contains(&r),
                "{keys:?}: pipeline.yaml keeps the built-in default, yet the README says {default}"
            );
        }
    }
}
