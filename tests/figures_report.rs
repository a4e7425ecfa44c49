//! `demcal plot` and `demcal report` on a small real run: files written, not blank, no
//! external references, and the report's numbers are the filter files' numbers.

mod common;
use common::*;

#[test]
fn plot_and_report_of_a_small_real_run() {
    let dir = scratch(|y| y);
    let set = [
        "--set",
        "packings.grains=[200]",
        "--set",
        "filter.particles=6",
        "--set",
        "experiment.steps=4",
    ];
    fn with<'a>(set: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
        let mut v = set.to_vec();
        v.extend_from_slice(extra);
        v
    }
    assert!(demcal(dir.path(), &with(&set, &["prepare"]))
        .status
        .success());
    let out = demcal(dir.path(), &with(&set, &["assimilate"]));
    assert!(out.status.success(), "{}", stderr(&out));
    let out = demcal(dir.path(), &with(&set, &["plot", "--steps", "2,4"]));
    assert!(out.status.success(), "{}", stderr(&out));
    let figs = dir.path().join("stages/figures");
    for stem in [
        "fig1_parameter_evolution",
        "fig3_fit_hm_200_grains",
        "filter_health",
        "dem_cost",
    ] {
        let png = std::fs::read(figs.join(format!("{stem}.png"))).unwrap();
        assert!(
            png.starts_with(b"\x89PNG") && png.len() > 10_000,
            "{stem}.png looks empty"
        );
        let svg = std::fs::read_to_string(figs.join(format!("{stem}.svg"))).unwrap();
        assert!(
            svg.contains("<svg") && svg.trim_end().ends_with("</svg>"),
            "{stem}.svg"
        );
        assert_eq!(
            svg.matches("<text").count(),
            svg.matches("</text>").count(),
            "{stem}.svg is not well formed"
        );
    }
    let out = demcal(dir.path(), &with(&set, &["report", "--steps", "2,4"]));
    assert!(out.status.success(), "{}", stderr(&out));
    let html = std::fs::read_to_string(dir.path().join("stages/report.html")).unwrap();
    assert!(
        !html.contains("http://") && !html.contains("https://") && !html.contains("<script"),
        "external reference in the report"
    );
    assert!(html.contains("data:image/png;base64,"));
    // The log evidence printed equals the one in the last filter file.
    let out = demcal(
        dir.path(),
        &["inspect", "--json", "stages/filter/N200/step_004.h5"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    let lz = v["filter"]["log_evidence"]
        .as_f64()
        .expect("inspect shows the filter's log evidence");
    assert!(
        html.contains(&format!("{lz:.2}")),
        "report lacks ln evidence {lz:.2}"
    );
    // h5dump reads every file of the run (stage files are plain HDF5).
    if std::process::Command::new("h5dump")
        .arg("--version")
        .output()
        .is_ok()
    {
        let mut stack = vec![dir.path().join("stages")];
        let mut n = 0;
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "h5") {
                    let o = std::process::Command::new("h5dump")
                        .arg("-H")
                        .arg(&p)
                        .output()
                        .unwrap();
                    assert!(o.status.success(), "h5dump -H {}", p.display());
                    n += 1;
                }
            }
        }
        assert!(n >= 12, "only {n} files checked");
    }
    // A stored state exports to VTK: 200 grains with radii, and one line per contact.
    let out = demcal(
        dir.path(),
        &[
            "export",
            "--vtk",
            "stages/states/N200/step_004.h5",
            "--particle",
            "3",
            "--out",
            "vtk",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let grains =
        std::fs::read_to_string(dir.path().join("vtk/step_004_particle3_grains.vtk")).unwrap();
    assert!(grains.contains("POINTS 200 double") && grains.contains("SCALARS radius double 1"));
    let contacts =
        std::fs::read_to_string(dir.path().join("vtk/step_004_particle3_contacts.vtk")).unwrap();
    let lines: usize = contacts
        .lines()
        .find_map(|l| l.strip_prefix("LINES "))
        .and_then(|l| l.split(' ').next()?.parse().ok())
        .unwrap();
    assert!(lines > 200, "only {lines} contacts in a packing at 0.2 MPa");
    let forces: Vec<f64> = contacts
        .lines()
        .skip_while(|l| !l.starts_with("LOOKUP_TABLE"))
        .skip(1)
        .map(|l| l.parse().unwrap())
        .collect();
    assert_eq!(forces.len(), lines);
    assert!(
        forces.iter().all(|f| *f >= 0.0) && forces.iter().sum::<f64>() > 0.0,
        "normal forces must be compressive"
    );
}
