//! Helpers for the command-line tests: a scratch folder with the default configuration and data.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The default `pipeline.yaml` as the command-line tests start from it: their small packings
/// (`--set packings.grains=[200]`) are made, not imported from YADE's 1000-grain file, and
/// they calibrate in one pass unless they set `filter.iterations` (the iterative
/// calibration's own tests do).
pub fn test_default_yaml() -> String {
    let yaml =
        std::fs::read_to_string(root().join("pipeline.yaml")).expect("default pipeline.yaml");
    let from = yaml
        .lines()
        .find(|l| l.trim_start().starts_with("from_yade:"))
        .expect("pipeline.yaml imports YADE's packing")
        .to_string();
    let passes = yaml
        .lines()
        .find(|l| l.trim_start().starts_with("iterations:"))
        .expect("pipeline.yaml sets filter.iterations")
        .to_string();
    yaml.replace(&format!("{from}\n"), "").replace(
        &passes,
        "  iterations: 1                         # the tests: one pass",
    )
}

/// A temporary folder holding `pipeline.yaml` (`test_default_yaml`, edited by `edit`) and
/// `data/`.
pub fn scratch(edit: impl FnOnce(String) -> String) -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("temp dir");
    let yaml = test_default_yaml();
    std::fs::write(dir.path().join("pipeline.yaml"), edit(yaml)).expect("write config");
    std::fs::create_dir_all(dir.path().join("data")).expect("data dir");
    for f in std::fs::read_dir(root().join("data")).expect("data") {
        let f = f.expect("entry").path();
        std::fs::copy(
            &f,
            dir.path().join("data").join(f.file_name().expect("name")),
        )
        .expect("copy");
    }
    dir
}

/// A small run: 200 grains, 4 particles, 2 loading steps.
pub const SMALL_RUN: &[&str] = &[
    "--set",
    "packings.grains=[200]",
    "--set",
    "filter.particles=4",
    "--set",
    "experiment.steps=2",
];

/// A small calibration for DEM twins (200 grains, 24 particles, 20 loading steps of 0.25 %).
// The filter's weights at the measurement noise alone (no model error), so diagnose, which
// weighs against that noise, must reproduce them; no pruning, so the trajectories do not
// depend on the recording and twins can be diagnosed on them; the settings these tests
// were sized on (scaled moment law, proposals at ESS fraction 0.3).
pub const DEM_TWIN_RUN: [&str; 22] = [
    "--set",
    "packings.grains=[200]",
    "--set",
    "filter.particles=24",
    "--set",
    "experiment.steps=20",
    "--set",
    "experiment.axial_strain_per_step=0.0025",
    "--set",
    "experiment.masked_steps=[]",
    "--set",
    "diagnose.predict={}",
    "--set",
    "filter.noise.stress_ratio.model_error=0",
    "--set",
    "filter.noise.volumetric_strain.model_error=0",
    "--set",
    "filter.pruning=null",
    "--set",
    "dem.moment_law=scaled",
    "--set",
    "filter.proposal.ess_fraction=0.3",
];

/// Run demcal in `dir` with `args`.
pub fn demcal(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_demcal"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run demcal")
}

/// Run demcal in `dir` with `args` then `cmd`, under a fixed `SOURCE_DATE_EPOCH` and the
/// extra environment `env` (e.g. a crash hook).
pub fn demcal_env(dir: &Path, args: &[String], cmd: &str, env: &[(&str, &str)]) -> Output {
    let mut all: Vec<&str> = args.iter().map(String::as_str).collect();
    all.push(cmd);
    demcal_in(dir, &all, env)
}

/// Run demcal in `dir` with `args`, under a fixed `SOURCE_DATE_EPOCH` and the extra
/// environment `env` (e.g. a crash hook).
pub fn demcal_in(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_demcal"));
    c.current_dir(dir)
        .args(args)
        .env("SOURCE_DATE_EPOCH", "1797033600");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run demcal")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// Every file under `dir` with its bytes, by path relative to `dir`.
pub fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read dir") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).expect("under dir").to_path_buf();
                out.insert(rel, std::fs::read(&p).expect("read"));
            }
        }
    }
    out
}

/// A small calibration (`SMALL_RUN`) with the settings `sets` (each a `--set`, one of them
/// the prior) carries parameter `name` through the stages: its best value lies in `range`,
/// the posterior has its mean, and the figures draw it. Returns the run's scratch folder.
pub fn assert_a_calibrated_parameter(
    sets: &[&str],
    name: &str,
    range: std::ops::RangeInclusive<f64>,
) -> tempfile::TempDir {
    let dir = scratch(|y| y);
    let with = |args: &[&'static str]| -> Vec<String> {
        SMALL_RUN
            .iter()
            .map(|s| s.to_string())
            .chain(
                sets.iter()
                    .flat_map(|s| ["--set".to_string(), s.to_string()]),
            )
            .chain(args.iter().map(|s| s.to_string()))
            .collect()
    };
    let run = |args: &[&'static str]| {
        let args = with(args);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        demcal(dir.path(), &args)
    };
    let out = run(&["run", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value =
        serde_json::from_str(&stdout(&out)).unwrap_or_else(|e| panic!("{e}: {}", stdout(&out)));
    let cal = &v["calibrations"][0];
    let x = cal["best"]["parameters"][name]
        .as_f64()
        .unwrap_or_else(|| panic!("no {name} in {}", cal["best"]));
    assert!(
        range.contains(&x),
        "{name} = {x} outside its prior {range:?}"
    );
    assert!(cal["posterior"][name]["mean"].is_number(), "{cal}");
    let plot = run(&["plot"]);
    assert!(plot.status.success(), "{}", stderr(&plot));
    let said = format!("{}{}", stdout(&plot), stderr(&plot));
    assert!(!said.contains("not drawn"), "{said}");
    dir
}
