//! `demcal diagnose` on a DEM calibration's stage files, proven on DEM twins: a small real
//! calibration (200 grains, 24 particles, 20 loading steps) whose weights diagnose must
//! reproduce from the stored trajectories, then recordings made by the DEM
//! itself from the best particle, with a hidden measurement mechanism (found, its value
//! recovered, ln BF > 3), without one (no discrepancy), or with hidden bonds (ranked first
//! from DEM runs, recalibrated through the stage pipeline), and the figures and report.

mod common;
use common::*;
use std::path::Path;

fn run(dir: &Path, extra: &[&str]) -> std::process::Output {
    let mut args: Vec<&str> = DEM_TWIN_RUN.to_vec();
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

    // The real recording: diagnose re-weights the stored trajectories under the frozen noise,
    // which is the filter's here, so its best particle and ln evidence are the filter's.
    let real = diagnose_json(d, "data/toyoura_dtc_0.2MPa_obs100_HM.dat");
    assert_eq!(real["particles"], 24);
    // A periodic cell takes the bonds and a denser start, not the platens' mechanisms.
    assert_eq!(
        real["dem_candidates"],
        serde_json::json!(["bonds", "initial_density"])
    );
    let out = demcal(d, &["inspect", "stages/filter/N200/step_020.h5", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let filt: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(
        real["best_particle"],
        filt["filter"]["top_particles"][0]["particle"]
    );
    let (ln_z, ln_z_filter) = (
        real["base_log_evidence"].as_f64().unwrap(),
        filt["filter"]["log_evidence"].as_f64().unwrap(),
    );
    assert!(
        (ln_z - ln_z_filter).abs() <= 1e-9 * ln_z_filter.abs(),
        "{ln_z} vs the filter's {ln_z_filter}"
    );
    let best = real["best_particle"].as_u64().unwrap().to_string();

    // DEM twins of the best particle: hidden membrane penetration of 0.3 %, none, and (the
    // DEM level, below) bonds of 1 MPa.
    for (file, mech, seed) in [
        ("twin_m.dat", "membrane=0.3", "1"),
        ("twin_0.dat", "", "2"),
        ("twin_b.dat", "bonds=1", "3"),
    ] {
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
    // The diagnosis recorded its configuration (the twin recording) beside the calibration's,
    // which stays the real recording's.
    let recorded = |f: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("stages/config").join(f)).unwrap())
            .unwrap()
    };
    assert_eq!(
        recorded("diagnose.json")["config"]["experiment"]["recording"],
        "twin_m.dat"
    );
    assert_eq!(
        recorded("resolved.json")["config"]["experiment"]["recording"],
        "data/toyoura_dtc_0.2MPa_obs100_HM.dat"
    );
    // The report (of the calibration: with the twin recording it is refused, naming the
    // key) carries the diagnosis, redone under the diagnosis's configuration.
    let out = run(d, &["--set", "experiment.recording=twin_m.dat", "report"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("experiment.recording: recorded data/toyoura_dtc_0.2MPa_obs100_HM.dat, given twin_m.dat"),
        "{}",
        stderr(&out)
    );
    let out = demcal(d, &["report"]);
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
    assert_eq!(c["dem_level"], false);
    assert_eq!(c["noise"]["ratio_sd"].as_f64(), Some(0.04));
    // The model's own error joins the frozen noise in quadrature when asked.
    let out = run(
        d,
        &[
            "--set",
            "experiment.recording=twin_0.dat",
            "--set",
            "filter.noise.stress_ratio.model_error=0.3",
            "--set",
            "diagnose.with_model_error=true",
            "diagnose",
            "--json",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let wide: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    let sd = wide["noise"]["ratio_sd"].as_f64().unwrap();
    assert!((sd - 0.04f64.hypot(0.3)).abs() < 1e-12, "{sd}");
    assert_eq!(wide["noise"]["eps_v_sd"].as_f64(), Some(0.0009));

    // The DEM-level mechanism hidden: bonds of 1 MPa on the best particle. A single pass of 24
    // prior particles is no converged calibration of this twin (the adequacy test below), so
    // the check is switched off here (`diagnose.refine_particles=0`): what is tested is the
    // DEM level's machinery. The DEM-level candidates are ranked from DEM runs at the best
    // particle, and bonds, the leader, is recalibrated through the stage pipeline in a run
    // directory of its own; its result comes back through the port.
    let unchecked = ["--set", "diagnose.refine_particles=0"];
    let diagnose_b = |extra: &[&str]| {
        let mut a = vec!["--set", "experiment.recording=twin_b.dat"];
        a.extend_from_slice(&unchecked);
        a.extend_from_slice(extra);
        a.extend(["diagnose", "--json"]);
        let out = run(d, &a);
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_str::<serde_json::Value>(&stdout(&out)).unwrap()
    };
    let b = diagnose_b(&[]);
    assert_eq!(b["adequacy"]["converged"], true, "{:#}", b["adequacy"]);
    let text = std::fs::read_to_string(out_dir.join("diagnosis.txt")).unwrap();
    assert!(
        text.contains("bonds") && text.contains("DEM run(s)"),
        "{text}"
    );
    assert_eq!(b["dem_level"], true);
    assert_eq!(
        b["report"]["candidates"][0]["mechanism"], "bonds",
        "{:#}",
        b["report"]["candidates"]
    );
    let bonds = &b["rankings"][0]
        .as_array()
        .and_then(|c| c.iter().find(|c| c["mechanism"] == "bonds").cloned())
        .expect("bonds ranked");
    assert!(bonds["model_runs"].as_u64().unwrap() >= 1, "{bonds:#}");
    let ext = b["extensions"]
        .as_array()
        .and_then(|x| x.iter().find(|e| e["mechanism"] == "bonds"))
        .unwrap_or_else(|| panic!("bonds not tried: {:#}", b["extensions"]));
    assert!(ext["ln_bayes_factor"].as_f64().unwrap().is_finite());
    let c_mpa = &ext["added_params"][0];
    assert_eq!(c_mpa["name"], "bonds.c_mpa");
    let (lo, hi) = (
        c_mpa["q025"].as_f64().unwrap(),
        c_mpa["q975"].as_f64().unwrap(),
    );
    assert!(
        (0.0..=5.0).contains(&lo) && lo <= hi && hi <= 5.0,
        "{c_mpa:#}"
    );
    let sub = d.join("stages/diagnose/N200/extend_bonds");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sub.join("summary.json")).unwrap()).unwrap();
    let best_c = summary["calibrations"][0]["best"]["parameters"]["cohesion_pa"]
        .as_f64()
        .expect("the recalibration calibrates the bonds' cohesion");
    assert!((0.0..=5e6).contains(&best_c));
    // Its own run: `status` reads it; a second diagnosis reuses its DEM and filter stage files
    // (none is written again: the same modification times, the pooled posterior under
    // calibration/ too, recomputed from them with the same bytes) and gives the same
    // extensions.
    let out = demcal(d, &["--run-dir", sub.to_str().unwrap(), "status"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let stamps = || -> Vec<(std::path::PathBuf, std::time::SystemTime)> {
        files(&sub)
            .into_keys()
            .filter(|p| p.extension().is_some_and(|e| e == "h5"))
            .map(|p| {
                let t = std::fs::metadata(sub.join(&p)).unwrap().modified().unwrap();
                (p, t)
            })
            .collect()
    };
    let before = stamps();
    assert!(before.len() > 5, "{before:?}");
    let again = diagnose_b(&[]);
    assert_eq!(stamps(), before, "the second diagnosis rewrote stage files");
    assert_eq!(again["extensions"], b["extensions"]);
    // Switched off, only the measurement-level candidates are tried.
    let off = diagnose_b(&["--set", "diagnose.dem_mechanisms=false"]);
    assert_eq!(off["dem_level"], false);
    assert!(off["report"]["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .all(|c| c["mechanism"] != "bonds"));
}

/// Adequacy before attribution: a single pass of 24 prior particles on a DEM twin with no hidden
/// physics misfits it, and diagnose must blame the sampler (`not_converged`, with the
/// refinement pass that fits better), never physics.
#[test]
fn an_unconverged_calibration_is_not_read_as_missing_physics() {
    let dir = scratch(|y| y);
    let d = dir.path();
    let few = ["--set", "diagnose.refine_particles=12"];
    let with = |extra: &[&str]| {
        let mut a: Vec<&str> = few.to_vec();
        a.extend_from_slice(extra);
        run(d, &a)
    };
    let out = with(&["prepare"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = with(&[
        "synth",
        "--model",
        "dem",
        "--param",
        "Ec=2e9",
        "--param",
        "nu=0.25",
        "--param",
        "beta_m=0.3",
        "--param",
        "eta_m=0.4",
        "--param",
        "mu=28",
        "--seed",
        "3",
        "--out",
        "twin.dat",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = with(&["--set", "experiment.recording=twin.dat", "--force", "run"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = with(&[
        "--set",
        "experiment.recording=twin.dat",
        "diagnose",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    let r = &v["report"];
    assert_eq!(r["verdict"], "not_converged", "{:#}", r["summary"]);
    assert!(r["mechanism_added"].is_null());
    // Nothing tried is carried as a fit: the residual energy after is the base's.
    assert_eq!(r["residual_energy_after"], r["residual_energy_before"]);
    assert!(v["extensions"].as_array().is_some_and(|x| x.is_empty()));
    let a = &v["adequacy"]["refinement"];
    assert!(
        a["refined_energy"].as_f64().unwrap() < 0.75 * a["base_energy"].as_f64().unwrap(),
        "{a:#}"
    );
    assert!(r["summary"].as_str().unwrap().contains("iterations"));
}
