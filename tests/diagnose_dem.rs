//! `demcal diagnose` on a DEM calibration's stage files, proven on DEM twins: a small real
//! calibration (200 grains, 24 particles, 20 loading steps), then recordings made by the DEM
//! itself from the best particle, with a hidden measurement mechanism (found, its value
//! recovered, ln BF > 3) or without one (no discrepancy), and the figures and report.

mod common;
use common::*;
use std::path::Path;

const SMALL: [&str; 12] = [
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
];

fn run(dir: &Path, extra: &[&str]) -> std::process::Output {
    let mut args: Vec<&str> = SMALL.to_vec();
    args.extend_from_slice(extra);
    demcal(dir, &args)
}

fn diagnose_json(dir: &Path, recording: &str) -> serde_json::Value {
    let set = format!("experiment.recording={recording}");
    let out = run(dir, &["--set", &set, "diagnose", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_str(&stdout(&out)).expect("diagnose --json prints JSON")
}

#[test]
fn dem_twins_are_diagnosed_from_the_stage_files() {
    let dir = scratch(|y| y);
    let d = dir.path();

    // Before any calibration: a clear refusal, exit 2.
    let out = run(d, &["diagnose"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));

    let out = run(d, &["run"]);
    assert!(out.status.success(), "{}", stderr(&out));

    // The real recording: whatever it finds, the JSON names the verdict and the ensemble.
    let real = diagnose_json(d, "data/toyoura_dtc_0.2MPa_obs100_HM.dat");
    let verdict = real["report"]["verdict"].as_str().unwrap();
    assert!(
        ["no_discrepancy", "extended", "ambiguous"].contains(&verdict),
        "{verdict}"
    );
    assert_eq!(real["particles"], 24);
    let best = real["best_particle"].as_u64().unwrap().to_string();

    // A DEM twin of the best particle with hidden membrane penetration of 0.3 %.
    for (file, mech, seed) in [("twin_m.dat", "membrane=0.3", "1"), ("twin_0.dat", "", "2")] {
        let mut args = vec![
            "synth",
            "--model",
            "dem",
            "--particle",
            &best,
            "--seed",
            seed,
            "--out",
            file,
        ];
        if !mech.is_empty() {
            args.extend(["--mechanism", mech]);
        }
        let out = run(d, &args);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let m = diagnose_json(d, "twin_m.dat");
    let r = &m["report"];
    assert_eq!(r["verdict"], "extended", "{:#}", r["summary"]);
    assert_eq!(r["mechanism_added"], "membrane");
    assert!(r["ln_bayes_factor"].as_f64().unwrap() > 3.0);
    let p = &r["added_parameters"][0];
    let (lo, hi) = (p["q025"].as_f64().unwrap(), p["q975"].as_f64().unwrap());
    assert!(lo <= 0.3 && 0.3 <= hi, "hidden 0.3 outside [{lo}, {hi}]");
    assert!(
        r["residual_energy_after"].as_f64().unwrap()
            < r["residual_energy_before"].as_f64().unwrap()
    );
    let out_dir = d.join("stages/diagnose/N200");
    for f in [
        "diagnosis.json",
        "diagnosis.txt",
        "overlay.png",
        "residual_maps.svg",
    ] {
        let len = std::fs::metadata(out_dir.join(f))
            .map(|m| m.len())
            .unwrap_or(0);
        assert!(len > 100, "{f}: {len} bytes");
    }
    // The report carries the diagnosis.
    let out = run(d, &["--set", "experiment.recording=twin_m.dat", "report"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let html = std::fs::read_to_string(d.join("stages/report.html")).unwrap();
    assert!(html.contains("id=\"diagnosis\""));
    assert!(html.contains("membrane"));

    // Negative control: the same particle, no hidden mechanism.
    let c = diagnose_json(d, "twin_0.dat");
    assert_eq!(
        c["report"]["verdict"], "no_discrepancy",
        "{:#}",
        c["report"]["summary"]
    );
}
