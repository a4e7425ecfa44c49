//! End-to-end figure tests on realistic data (see `fixture`): every figure renders as PNG with
//! a drawn plot region and as well-formed SVG carrying its labels; bad input gives errors.
//!
//! Set `DEMCAL_PLOT_OUT` to a folder to keep the rendered figures for looking at them.

use super::figures::{self, DEFAULT_DENSITY_STEPS};
use super::fixture;
use super::image_checks::{assert_png_has_plot, check_xml, count_colour, decode_png, stats};
use super::style::PALETTE;
use super::Format;

fn keep(name: &str, bytes: &[u8]) {
    if let Ok(dir) = std::env::var("DEMCAL_PLOT_OUT") {
        let _ = std::fs::create_dir_all(&dir);
        let _ = std::fs::write(std::path::Path::new(&dir).join(name), bytes);
    }
}

/// Checks the SVG parses and contains every label.
fn assert_svg(bytes: &[u8], labels: &[&str], what: &str) {
    let text = std::str::from_utf8(bytes).expect("SVG is UTF-8");
    let names = check_xml(text).unwrap_or_else(|e| panic!("{what}: SVG not well formed: {e}"));
    assert_eq!(
        names.first().map(String::as_str),
        Some("svg"),
        "{what}: root element"
    );
    for label in labels {
        let escaped = label
            .replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        assert!(
            text.contains(&escaped),
            "{what}: SVG lacks the text '{label}'"
        );
    }
}

fn colour(i: usize) -> [u8; 3] {
    let c = PALETTE[i];
    [c.0, c.1, c.2]
}

#[test]
fn figure1_parameter_evolution_two_runs() {
    let runs = fixture::two_runs();
    let png = figures::parameter_evolution(&runs, Format::Png).unwrap();
    keep("fig1.png", &png);
    let img = assert_png_has_plot(&png, 2, "figure 1");
    assert!(
        count_colour(&img, colour(0), 10) > 2000,
        "run 1's black curves missing"
    );
    // Both runs' curves are drawn: black (run 1) and blue (run 2) pixels in quantity.
    assert!(
        count_colour(&img, colour(1), 10) > 500,
        "run 2's blue curves missing"
    );
    let svg = figures::parameter_evolution(&runs, Format::Svg).unwrap();
    keep("fig1.svg", &svg);
    assert_svg(
        &svg,
        &[
            "loading step",
            "Ec [Pa]",
            "nu_c [-]",
            "mu [deg]",
            "CL, 1000 grains",
            "HM, 1000 grains",
            "± 1 std",
        ],
        "figure 1",
    );
    // The log axis is labelled in powers of ten.
    assert!(
        std::str::from_utf8(&svg).unwrap().contains("10⁹"),
        "Ec axis not in powers of ten"
    );
}

#[test]
fn figure2_densities_and_corner() {
    let run = &fixture::two_runs()[0];
    let png = figures::posterior_densities(run, &DEFAULT_DENSITY_STEPS, Format::Png).unwrap();
    keep("fig2_densities.png", &png);
    assert_png_has_plot(&png, 4, "figure 2 densities");
    let svg = figures::posterior_densities(run, &DEFAULT_DENSITY_STEPS, Format::Svg).unwrap();
    assert_svg(
        &svg,
        &[
            "step 20",
            "step 100",
            "density [1/deg]",
            "density [1/decade]",
            "mu [deg]",
        ],
        "figure 2 densities",
    );

    let png = figures::corner(run, Format::Png).unwrap();
    keep("fig2_corner.png", &png);
    let img = assert_png_has_plot(&png, 2, "corner plot");
    assert!(
        count_colour(&img, colour(4), 10) > 50,
        "best-particle crosses missing"
    );
    let svg = figures::corner(run, Format::Svg).unwrap();
    keep("fig2_corner.svg", &svg);
    assert_svg(
        &svg,
        &["ρ = ", "Ec [Pa]", "mu [deg]", "step 100", "best particle"],
        "corner",
    );
    // The wider-likelihood run keeps many weighted particles: correlations without a caveat.
    let broad = &fixture::two_runs()[1];
    let png = figures::corner(broad, Format::Png).unwrap();
    keep("fig2_corner_broad.png", &png);
    assert_png_has_plot(&png, 2, "corner plot, broad posterior");
    let svg = figures::corner(broad, Format::Svg).unwrap();
    assert_svg(&svg, &["ρ = "], "corner, broad posterior");
    let text = String::from_utf8(svg).unwrap();
    assert!(
        !text.contains("too few"),
        "broad posterior flagged as degenerate"
    );
}

#[test]
fn figure2_posterior_comparison_of_runs() {
    let runs = fixture::two_runs();
    let png = figures::posterior_comparison(&runs, Format::Png).unwrap();
    keep("fig2_comparison.png", &png);
    let img = assert_png_has_plot(&png, 1, "posterior comparison");
    assert!(
        count_colour(&img, colour(1), 10) > 300,
        "second run's curves missing"
    );
    let svg = figures::posterior_comparison(&runs, Format::Svg).unwrap();
    assert_svg(
        &svg,
        &["CL, 1000 grains, step 100", "HM, 1000 grains, step 100"],
        "comparison",
    );
}

#[test]
fn figure3_fit_curves() {
    let run = &fixture::two_runs()[0];
    let png = figures::fit_curves(run, Format::Png).unwrap();
    keep("fig3.png", &png);
    let img = assert_png_has_plot(&png, 3, "figure 3");
    assert!(
        count_colour(&img, colour(1), 12) > 500,
        "best particle's curve missing"
    );
    let svg = figures::fit_curves(run, Format::Svg).unwrap();
    keep("fig3.svg", &svg);
    // The broad posterior has a visible band (grey 150 at 35 % over white).
    let png = figures::fit_curves(&fixture::two_runs()[1], Format::Png).unwrap();
    keep("fig3_broad.png", &png);
    let img = assert_png_has_plot(&png, 3, "figure 3, broad posterior");
    assert!(
        count_colour(&img, [218, 218, 218], 3) > 5000,
        "weighted band not drawn"
    );
    assert_svg(
        &svg,
        &[
            "axial strain εa [%]",
            "stress ratio σa/σr [-]",
            "volumetric strain εv [%]",
            "recording",
            "weighted 5-95 % band",
        ],
        "figure 3",
    );
}

#[test]
fn filter_health_and_cost() {
    let runs = fixture::two_runs();
    let png = figures::filter_health(&runs, Format::Png).unwrap();
    keep("filter_health.png", &png);
    assert_png_has_plot(&png, 1, "filter health");
    let svg = figures::filter_health(&runs, Format::Svg).unwrap();
    assert_svg(
        &svg,
        &["ESS [particles]", "ln p(y_t | y_1:t-1) [-]", "loading step"],
        "health",
    );

    let png = figures::dem_cost(&runs, Format::Png).unwrap();
    keep("dem_cost.png", &png);
    assert_png_has_plot(&png, 1, "cost");
    let svg = figures::dem_cost(&runs, Format::Svg).unwrap();
    assert_svg(
        &svg,
        &["wall time [s]", "DEM steps, all particles [-]"],
        "cost",
    );
}

#[test]
fn diagnosis_overlay_and_residual_maps() {
    let overlay = fixture::overlay();
    let png = figures::diagnose_overlay(&overlay, Format::Png).unwrap();
    keep("diagnose_overlay.png", &png);
    assert_png_has_plot(&png, 3, "overlay");
    let svg = figures::diagnose_overlay(&overlay, Format::Svg).unwrap();
    assert_svg(
        &svg,
        &[
            "CL + localisation, best particle",
            "flagged by the diagnosis",
        ],
        "overlay",
    );

    let maps = fixture::residual_maps();
    let png = figures::residual_maps(&maps, Format::Png).unwrap();
    keep("residual_maps.png", &png);
    let img = assert_png_has_plot(&png, 3, "residual maps");
    // The +5.3 cell is strongly red, the -4.2 cell strongly blue.
    let strong = |f: &dyn Fn(&[u8]) -> bool| img.rgb.chunks_exact(3).filter(|p| f(p)).count();
    assert!(
        strong(&|p| p[0] > 150 && p[1] < 90 && p[2] < 100) > 1000,
        "no strong red cell"
    );
    assert!(
        strong(&|p| p[2] > 170 && p[0] < 120) > 1000,
        "no strong blue cell"
    );
    let svg = figures::residual_maps(&maps, Format::Svg).unwrap();
    keep("residual_maps.svg", &svg);
    assert_svg(
        &svg,
        &[
            "+5.3",
            "-4.2",
            "no data",
            "before: CL",
            "IV post-peak",
            "bias [noise std]",
        ],
        "maps",
    );
}

#[test]
fn partial_and_empty_runs_draw_marked_panels() {
    let runs: Vec<_> = fixture::two_runs()
        .into_iter()
        .map(|r| fixture::partial(r, 30))
        .collect();
    for fig in figures::standard_set(&runs, &DEFAULT_DENSITY_STEPS, Format::Svg) {
        let bytes = fig
            .result
            .unwrap_or_else(|e| panic!("{}: {e}", fig.file_stem));
        check_xml(std::str::from_utf8(&bytes).unwrap()).unwrap();
        if fig.file_stem.starts_with("fig2_densities") {
            assert_svg(
                &bytes,
                &["no snapshot for step 40, 60, 80, 100"],
                &fig.file_stem,
            );
        }
    }
    // Zero steps: the figures say so instead of failing.
    let empty: Vec<_> = fixture::two_runs()
        .into_iter()
        .map(|r| fixture::partial(r, 0))
        .collect();
    let svg = figures::parameter_evolution(&empty, Format::Svg).unwrap();
    assert_svg(&svg, &["no loading step recorded yet"], "empty figure 1");
    let svg = figures::corner(&empty[0], Format::Svg).unwrap();
    assert_svg(&svg, &["no posterior snapshot stored yet"], "empty corner");
    let png = figures::filter_health(&empty, Format::Png).unwrap();
    keep("filter_health_empty.png", &png);
}

#[test]
fn bad_input_gives_errors_that_say_what_was_expected() {
    let mut run = fixture::two_runs().remove(0);
    run.snapshots[0].weights[3] = f64::NAN;
    let e = figures::posterior_densities(&run, &[20], Format::Png).unwrap_err();
    assert!(e.to_string().contains("expected finite weights"), "{e}");

    let mut run = fixture::two_runs().remove(0);
    run.steps[5].mean.pop();
    let e = figures::parameter_evolution(&[run], Format::Svg).unwrap_err();
    assert!(
        e.to_string()
            .contains("step 6 mean has 4 entries; expected 5"),
        "{e}"
    );

    let mut run = fixture::two_runs().remove(0);
    run.fit = None;
    assert!(figures::fit_curves(&run, Format::Png).is_err());
    assert!(figures::parameter_evolution(&[], Format::Png).is_err());
    assert!(figures::residual_maps(&[], Format::Png).is_err());

    // NaN in a curve is a gap, not an error.
    let mut run = fixture::two_runs().remove(0);
    if let Some(fit) = &mut run.fit {
        fit.observables[0].recorded[10] = f64::NAN;
        fit.observables[1].top[0][50] = f64::NAN;
    }
    run.steps[7].mean[0] = f64::NAN;
    assert!(figures::fit_curves(&run, Format::Png).is_ok());
    assert!(figures::parameter_evolution(&[run], Format::Png).is_ok());
}

#[test]
fn rendering_is_deterministic() {
    let runs = fixture::two_runs();
    let a = figures::parameter_evolution(&runs, Format::Png).unwrap();
    let b = figures::parameter_evolution(&runs, Format::Png).unwrap();
    assert!(a == b, "PNG bytes differ between two renders");
    let a = figures::corner(&runs[1], Format::Svg).unwrap();
    let b = figures::corner(&runs[1], Format::Svg).unwrap();
    assert!(a == b, "SVG bytes differ between two renders");
}

#[test]
fn standard_set_names_every_figure() {
    let runs = fixture::two_runs();
    let stems: Vec<String> = figures::standard_set(&runs, &DEFAULT_DENSITY_STEPS, Format::Svg)
        .into_iter()
        .map(|f| {
            assert!(f.result.is_ok(), "{}: {:?}", f.file_stem, f.result.err());
            f.file_stem
        })
        .collect();
    for s in [
        "fig1_parameter_evolution",
        "filter_health",
        "dem_cost",
        "fig2_densities_cl_1000_grains",
        "fig2_posterior_comparison",
        "fig2_corner_hm_1000_grains",
        "fig3_fit_hm_1000_grains",
    ] {
        assert!(stems.iter().any(|x| x == s), "missing {s} in {stems:?}");
    }
}

#[test]
fn odd_values_never_panic() {
    use crate::plot::data::RunData;
    let odd = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        -1e300,
        1e300,
        0.0,
        -5.0,
        1e-300,
    ];
    for (k, &v) in odd.iter().enumerate() {
        let mut run: RunData = fixture::two_runs().remove(1);
        for s in run.steps.iter_mut().skip(k).step_by(7) {
            s.mean[0] = v;
            s.std[k % 5] = v;
            s.ess = v;
            s.log_evidence_increment = v;
            s.wall_time_s = Some(v);
        }
        for snap in run.snapshots.iter_mut() {
            snap.values[k][0] = v;
            snap.values[k + 1][4] = v;
        }
        if let Some(fit) = &mut run.fit {
            fit.axial_strain_pct[k] = v;
            fit.observables[0].recorded[k + 3] = v;
            fit.observables[1].band_low[k] = v;
            fit.observables[0].top[0][k + 1] = v;
        }
        let runs = vec![run.clone()];
        for format in [Format::Png, Format::Svg] {
            // Either drawn or refused with a message; never a panic.
            for fig in figures::standard_set(&runs, &DEFAULT_DENSITY_STEPS, format) {
                if let Err(e) = &fig.result {
                    assert!(!e.to_string().is_empty());
                }
            }
        }
        let mut maps = fixture::residual_maps();
        maps[0].bias_sigma[0][0] = v;
        let _ = figures::residual_maps(&maps, Format::Png);
        let mut overlay = fixture::overlay();
        overlay.observables[0].before[k] = v;
        overlay.flagged_ranges_pct.push((v, 2.0));
        let _ = figures::diagnose_overlay(&overlay, Format::Png);
    }
}

#[test]
fn a_single_parameter_run_draws_every_figure() {
    let mut run = fixture::two_runs().remove(1);
    let keep_only = |v: &mut Vec<f64>| *v = vec![v[4]];
    run.params = vec![run.params[4].clone()];
    for s in &mut run.steps {
        keep_only(&mut s.mean);
        keep_only(&mut s.std);
    }
    for snap in &mut run.snapshots {
        snap.values.iter_mut().for_each(keep_only);
    }
    if let Some(fit) = &mut run.fit {
        fit.observables.truncate(1);
    }
    for fig in figures::standard_set(&[run], &DEFAULT_DENSITY_STEPS, Format::Png) {
        let png = fig
            .result
            .unwrap_or_else(|e| panic!("{}: {e}", fig.file_stem));
        keep(&format!("single_{}.png", fig.file_stem), &png);
        // One panel leaves much white: ask for ink, not the fill of a multi-panel figure.
        let img = decode_png(&png);
        let ink = stats(&img, 0.03, 0.25, 0.97, 0.97).ink;
        assert!(ink > 0.01, "{}: {:.1} % ink", fig.file_stem, 100.0 * ink);
    }
}

#[test]
fn the_per_step_figures_mark_where_a_later_test_starts() {
    let mut runs = fixture::two_runs();
    let plain = figures::filter_health(&runs, Format::Svg).unwrap();
    assert!(!std::str::from_utf8(&plain)
        .unwrap()
        .contains("toyoura_0.5MPa"));
    runs[0].test_starts = vec![(40, "toyoura_0.5MPa".into())];
    for (what, svg) in [
        (
            "health",
            figures::filter_health(&runs, Format::Svg).unwrap(),
        ),
        (
            "evolution",
            figures::parameter_evolution(&runs, Format::Svg).unwrap(),
        ),
    ] {
        assert_svg(&svg, &[" toyoura_0.5MPa"], what);
    }
    let png = figures::filter_health(&runs, Format::Png).unwrap();
    keep("filter_health_joint.png", &png);
    assert_png_has_plot(&png, 1, "filter health, joint");
}
