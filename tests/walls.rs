//! The rigid-wall boundary through the command line (issue 15, item 2): `dem.boundary: walls`
//! carries through `triax` and the stages, a calibration between walls resumes after a crash
//! with the same bytes and does not depend on the thread count, and the platens' friction is
//! refused where there are no platens.

mod common;
use common::*;
use std::collections::BTreeMap;
use std::path::Path;

const WALLS: &[&str] = &[
    "--set",
    "packings.grains=[200]",
    "--set",
    "filter.particles=4",
    "--set",
    "experiment.steps=4",
    "--set",
    "run.keep_state_every=2",
    "--set",
    "dem.boundary=walls",
    "--set",
    "dem.platen_friction_deg=15",
];

fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
    base.iter().chain(extra).copied().collect()
}

/// Every .h5 file under `dir` with its bytes.
fn h5_files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    files(dir)
        .into_iter()
        .filter(|(p, _)| p.extension().is_some_and(|x| x == "h5"))
        .map(|(p, b)| (p.display().to_string(), b))
        .collect()
}

fn assimilated(base: &[&str], threads: &str, env: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = scratch(|y| y);
    let out = demcal_in(dir.path(), &with(base, &["prepare"]), &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let t = format!("run.threads={threads}");
    let a = with(base, &["--set", &t, "assimilate"]);
    let out = demcal_in(dir.path(), &a, env);
    if env.is_empty() {
        assert!(out.status.success(), "{}", stderr(&out));
    } else {
        assert!(!out.status.success(), "the run was meant to crash");
        let out = demcal_in(dir.path(), &with(base, &["--set", &t, "assimilate"]), &[]);
        assert!(out.status.success(), "resume: {}", stderr(&out));
    }
    dir
}

#[test]
fn a_calibration_between_walls_resumes_with_the_same_bytes_for_any_thread_count() {
    let want = h5_files(&assimilated(WALLS, "2", &[]).path().join("stages"));
    assert!(
        want.contains_key("states/N200/step_004.h5"),
        "{:?}",
        want.keys()
    );
    let crashed = assimilated(WALLS, "2", &[("DEMCAL_TEST_DIE_IN_STEP", "3")]);
    assert!(
        h5_files(&crashed.path().join("stages")) == want,
        "a crash in a loading step, then resume"
    );
    let one = assimilated(WALLS, "1", &[]);
    assert!(
        h5_files(&one.path().join("stages")) == want,
        "one thread against two"
    );
    exported_walls_hold_the_grains(one.path());
    // The walls are what the run used: the periodic run's states differ.
    let periodic: Vec<&str> = WALLS[..WALLS.len() - 4].to_vec();
    let plain = h5_files(&assimilated(&periodic, "2", &[]).path().join("stages"));
    assert!(plain["states/N200/step_004.h5"] != want["states/N200/step_004.h5"]);
}

#[test]
fn triax_between_walls_measures_a_looser_specimen_on_the_walls() {
    let dir = scratch(|y| y);
    let out = demcal_in(dir.path(), &with(WALLS, &["prepare"]), &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let triax = |base: &[&str]| -> serde_json::Value {
        let out = demcal_in(
            dir.path(),
            &with(base, &["triax", "--steps", "3", "--json"]),
            &[],
        );
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_str(&stdout(&out)).unwrap()
    };
    let walls = triax(WALLS);
    let periodic = triax(&WALLS[..WALLS.len() - 4]);
    assert!(walls["failure"].is_null(), "{walls}");
    // The voids along six flat walls make the specimen looser than the periodic one.
    let e = |v: &serde_json::Value| v["void_ratio_after_compaction"].as_f64().unwrap();
    assert!(e(&walls) > e(&periodic) + 0.05, "{walls} {periodic}");
    assert!(
        walls["peak_stress_ratio"].as_f64().unwrap() > 1.0,
        "{walls}"
    );
    assert!(
        (walls["final_axial_strain"].as_f64().unwrap()
            - periodic["final_axial_strain"].as_f64().unwrap())
        .abs()
            < 1e-9,
        "the platens move by the programme's increments"
    );
}

#[test]
fn platen_friction_without_platens_is_refused_by_its_key() {
    let dir = scratch(|y| y);
    for given in ["phi_p=10", "eta_w=0.2"] {
        let out = demcal_in(
            dir.path(),
            &["triax", "--param", given, "--steps", "1"],
            &[],
        );
        assert!(!out.status.success());
        let err = stderr(&out);
        assert!(err.contains("--set dem.boundary=walls"), "{given}: {err}");
    }
    let out = demcal_in(
        dir.path(),
        &[
            "--set",
            "dem.platen_friction_deg=10",
            "triax",
            "--steps",
            "1",
        ],
        &[],
    );
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("dem.platen_friction_deg") && err.contains("dem.boundary: walls"),
        "{err}"
    );
    let out = demcal_in(
        dir.path(),
        &[
            "--set",
            "dem.boundary=walls",
            "--set",
            "dem.platen_friction_deg=95",
            "triax",
            "--steps",
            "1",
        ],
        &[],
    );
    assert!(!out.status.success());
    assert!(stderr(&out).contains("[0, 90)"), "{}", stderr(&out));
}

#[test]
fn a_calibrated_platen_friction_is_a_named_parameter_of_the_run() {
    assert_a_calibrated_parameter(
        &[
            "dem.boundary=walls",
            "priors.platen_friction_deg={kind: uniform, lower: 5.0, upper: 20.0}",
        ],
        "platen_friction_deg",
        5.0..=20.0,
    );
}

/// A DEM twin of `base` plus `extra` in `dir`, its data rows.
fn twin(dir: &Path, name: &str, base: &[&str], extra: &[&str]) -> Result<Vec<String>, String> {
    let mut args: Vec<&str> = base.to_vec();
    args.extend_from_slice(&["synth", "--model", "dem", "--seed", "3", "--out", name]);
    args.extend_from_slice(&["--param", "mu=30"]);
    args.extend_from_slice(extra);
    let out = demcal_in(dir, &args, &[]);
    if !out.status.success() {
        return Err(stderr(&out));
    }
    let text = std::fs::read_to_string(dir.join(name)).unwrap();
    Ok(text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(str::to_string)
        .collect())
}

/// The diagnosis's DEM mechanisms between walls are the engine's parameters: a DEM twin
/// between smooth walls with `platen_friction.phi_p` (or `wall_rolling.eta_w`) hidden is, row
/// for row, the twin of `dem.platen_friction_deg` = phi_p (`dem.wall_rolling_strength` =
/// eta_w), and not the plain one; a periodic cell cannot hide either.
#[test]
fn the_mechanisms_at_the_platens_are_the_platens_parameters() {
    let dir = scratch(|y| y);
    let small = &WALLS[..WALLS.len() - 2];
    let out = demcal_in(dir.path(), &with(small, &["prepare"]), &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let d = dir.path();
    let smooth = twin(d, "smooth.dat", small, &[]).unwrap();
    for (mechanism, key) in [
        ("platen_friction=15", "dem.platen_friction_deg=15"),
        ("wall_rolling=0.5", "dem.wall_rolling_strength=0.5"),
    ] {
        let hidden = twin(d, "hidden.dat", small, &["--mechanism", mechanism]).unwrap();
        let direct = twin(d, "direct.dat", &with(small, &["--set", key]), &[]).unwrap();
        assert!(hidden.len() >= 2, "{hidden:?}");
        assert_eq!(hidden, direct, "{mechanism}");
        assert_ne!(hidden, smooth, "{mechanism}");
        let periodic = &small[..small.len() - 2];
        let err = twin(d, "p.dat", periodic, &["--mechanism", mechanism]).unwrap_err();
        let name = mechanism.split('=').next().unwrap();
        assert!(err.contains(name), "{err}");
    }
}

/// The `POINTS` block of a legacy VTK file.
fn vtk_points(text: &str) -> Vec<[f64; 3]> {
    let mut lines = text.lines().skip_while(|l| !l.starts_with("POINTS "));
    let n: usize = lines
        .next()
        .and_then(|l| l.split(' ').nth(1)?.parse().ok())
        .expect("POINTS n");
    lines
        .take(n)
        .map(|l| {
            let v: Vec<f64> = l.split(' ').map(|x| x.parse().expect("number")).collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

/// `export --vtk` of a state between walls writes the walls too: six faces of one box, each
/// face's four corners on its wall's plane, and every grain's centre inside the box.
fn exported_walls_hold_the_grains(dir: &Path) {
    let state = "stages/states/N200/step_004.h5";
    let out = demcal(
        dir,
        &["export", "--vtk", state, "--particle", "1", "--out", "vtk"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let read = |f: &str| std::fs::read_to_string(dir.join("vtk").join(f)).expect(f);
    let walls = read("step_004_particle1_walls.vtk");
    let corners = vtk_points(&walls);
    assert_eq!(corners.len(), 8);
    let lo: Vec<f64> = (0..3)
        .map(|a| corners.iter().map(|c| c[a]).fold(f64::INFINITY, f64::min))
        .collect();
    let hi: Vec<f64> = (0..3)
        .map(|a| {
            corners
                .iter()
                .map(|c| c[a])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    let faces: Vec<Vec<usize>> = walls
        .lines()
        .skip_while(|l| !l.starts_with("POLYGONS 6 30"))
        .skip(1)
        .take(6)
        .map(|l| l.split(' ').skip(1).map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(faces.len(), 6, "{walls}");
    for (w, face) in faces.iter().enumerate() {
        let (axis, plane) = (w / 2, if w % 2 == 0 { lo[w / 2] } else { hi[w / 2] });
        assert!(
            face.iter().all(|&k| corners[k][axis] == plane),
            "wall {w}: {face:?}"
        );
    }
    let grains = vtk_points(&read("step_004_particle1_grains.vtk"));
    assert_eq!(grains.len(), 200);
    for g in &grains {
        assert!(
            (0..3).all(|a| lo[a] < g[a] && g[a] < hi[a]),
            "a grain outside the walls: {g:?}"
        );
    }
}
