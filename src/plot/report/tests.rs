//! Report tests: every number given is printed, nothing refers outside the page, figures are
//! embedded PNGs, text is escaped, partial runs and failed figures are marked.

use super::render_html;
use crate::plot::data::*;
use crate::plot::fixture;
use crate::plot::image_checks::assert_png_has_plot;

fn identified(name: &str, unit: &str, v: [f64; 5]) -> IdentifiedParameter {
    IdentifiedParameter {
        name: name.into(),
        unit: unit.into(),
        best: v[0],
        mean: v[1],
        std: v[2],
        q025: v[3],
        q975: v[4],
    }
}

fn report() -> ReportData {
    let mut runs = fixture::two_runs().into_iter();
    let cl = runs.next().unwrap();
    let hm = fixture::partial(runs.next().unwrap(), 30);
    let cl_report = RunReport {
        data: cl,
        steps_planned: Some(100),
        identified: vec![
            identified("Ec", "Pa", [2.512e9, 2.3e9, 4.1e8, 1.61e9, 3.07e9]),
            identified("nu_c", "-", [0.3127, 0.2981, 0.04213, 0.2204, 0.3766]),
            identified("mu", "deg", [28.43, 29.07, 1.337, 26.5, 31.92]),
        ],
        best_particle: Some(RankedParticle {
            index: 149,
            weight: 0.9462,
        }),
        fit_quality: vec![
            FitQuality {
                observable: "stress ratio".into(),
                rmse_noise_units: 1.234,
                n_points: 100,
            },
            FitQuality {
                observable: "eps_v".into(),
                rmse_noise_units: 0.8765,
                n_points: 95,
            },
        ],
        log_evidence: -1234.5678,
        stage_costs: vec![
            StageCost {
                stage: "compact".into(),
                dem_steps: Some(4_500_321),
                wall_time_s: Some(812.5),
            },
            StageCost {
                stage: "shear".into(),
                dem_steps: Some(123_456_789),
                wall_time_s: Some(7384.0),
            },
            StageCost {
                stage: "filter".into(),
                dem_steps: None,
                wall_time_s: Some(3.217),
            },
        ],
    };
    let hm_report = RunReport {
        data: hm,
        steps_planned: Some(100),
        identified: vec![identified("mu", "deg", [24.06, 24.51, 2.875, 19.88, 30.12])],
        best_particle: None,
        fit_quality: vec![],
        log_evidence: 87.004,
        stage_costs: vec![],
    };
    ReportData {
        title: "demcal calibration: twin <test> & co".into(),
        generated: Some("demcal 0.1.0, run directory stages".into()),
        runs: vec![cl_report, hm_report],
        settings: vec![
            Setting {
                key: "particles".into(),
                value: "500".into(),
            },
            Setting {
                key: "noise, stress ratio".into(),
                value: "0.08 absolute".into(),
            },
        ],
        density_steps: vec![],
        sources: vec![SourceFile {
            path: "filter/step_100.h5".into(),
            stage: "filter".into(),
            detail: "schema 1, config 3f9a0c".into(),
        }],
        diagnosis: Some(DiagnosisReport {
            verdict: "eps_v, steps 51-100 (post-peak): simulation dilates more than the recording"
                .into(),
            findings: vec!["stress ratio 5.3 sigma high after the peak".into()],
            candidates: vec![
                CandidateScore {
                    name: "shear-band localisation".into(),
                    score: 41.0,
                    log_odds: 12.3,
                    parameters: "eps_loc, band fraction".into(),
                },
                CandidateScore {
                    name: "platen friction".into(),
                    score: 17.25,
                    log_odds: 3.75,
                    parameters: "mu_w".into(),
                },
            ],
            ln_bayes_factor: Some(12.3456),
            overlays: vec![fixture::overlay()],
            residual_maps: fixture::residual_maps(),
        }),
    }
}

/// Decodes standard base64 (test only).
fn decode_base64(s: &str) -> Vec<u8> {
    let val = |c: u8| -> u32 {
        match c {
            b'A'..=b'Z' => (c - b'A') as u32,
            b'a'..=b'z' => (c - b'a' + 26) as u32,
            b'0'..=b'9' => (c - b'0' + 52) as u32,
            b'+' => 62,
            b'/' => 63,
            other => panic!("not base64: {other}"),
        }
    };
    let mut out = Vec::new();
    for chunk in s.as_bytes().chunks(4) {
        let pad = chunk.iter().filter(|&&c| c == b'=').count();
        let n = chunk
            .iter()
            .map(|&c| if c == b'=' { 0 } else { val(c) })
            .fold(0u32, |a, v| (a << 6) | v);
        let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&bytes[..3 - pad]);
    }
    out
}

const DATA_PREFIX: &str = "data:image/png;base64,";

/// The page with every data URI's payload removed, and the payloads.
fn split_data_uris(html: &str) -> (String, Vec<String>) {
    let mut text = String::new();
    let mut payloads = Vec::new();
    let mut rest = html;
    while let Some(k) = rest.find(DATA_PREFIX) {
        text.push_str(&rest[..k + DATA_PREFIX.len()]);
        let after = &rest[k + DATA_PREFIX.len()..];
        let end = after.find('"').expect("data URI ends with a quote");
        payloads.push(after[..end].to_string());
        rest = &after[end..];
    }
    text.push_str(rest);
    (text, payloads)
}

#[test]
fn report_contains_every_number_it_was_given() {
    let data = report();
    let html = render_html(&data);
    let expected = [
        // identified parameters: best, mean ± std, 95 % interval
        "2.512e9",
        "2.3e9 ± 4.1e8",
        "[1.61e9, 3.07e9]",
        "0.3127",
        "0.2981 ± 0.04213",
        "[0.2204, 0.3766]",
        "28.43",
        "29.07 ± 1.337",
        "[26.5, 31.92]",
        "24.06",
        "24.51 ± 2.875",
        "[19.88, 30.12]",
        // best particle, fit quality, evidence
        "Best particle: 149 (weight 0.9462)",
        "1.234",
        "0.8765",
        ">100<",
        ">95<",
        "-1234.57",
        "87.00",
        // cost per stage and totals
        "4500321",
        "123456789",
        "812.5 s",
        "7384 s (2 h 3 min)",
        "3.217 s",
        "127957110",
        // progress, particles, settings, files, diagnosis
        "100 of 100",
        "30 of 100",
        "(partial)",
        ">500<",
        "0.08 absolute",
        "filter/step_100.h5",
        "schema 1, config 3f9a0c",
        ">41<",
        ">12.3<",
        ">17.25<",
        ">3.75<",
        "12.35",
        "eps_loc, band fraction",
        "simulation dilates more than the recording",
        "5.3 sigma high",
    ];
    let (text, _) = split_data_uris(&html);
    for e in expected {
        assert!(text.contains(e), "report lacks '{e}'");
    }
    // The ESS of each run's last step, as given in its step records.
    for r in &data.runs {
        let ess = r.data.steps.last().unwrap().ess;
        assert!(text.contains(&super::html::num(ess)), "ESS {ess} missing");
    }
}

#[test]
fn report_is_self_contained() {
    let html = render_html(&report());
    if let Ok(dir) = std::env::var("DEMCAL_PLOT_OUT") {
        let _ = std::fs::create_dir_all(&dir);
        let _ = std::fs::write(std::path::Path::new(&dir).join("report.html"), &html);
    }
    let (text, payloads) = split_data_uris(&html);
    let lower = text.to_lowercase();
    for banned in [
        "http:", "https:", "//", "<link", "<script", "@import", "url(", "<iframe", "<object",
    ] {
        assert!(
            !lower.contains(banned),
            "report refers outside itself: '{banned}' found"
        );
    }
    for attr in [" src=\"", " href=\""] {
        for (k, _) in text.match_indices(attr) {
            let value = &text[k + attr.len()..];
            let ok = if attr.contains("src") {
                value.starts_with(DATA_PREFIX)
            } else {
                value.starts_with('#')
            };
            assert!(ok, "external{attr}{}", &value[..value.len().min(40)]);
        }
    }
    // Figure 1, health, cost, comparison, 3 per run (both have fit curves), overlay, maps.
    assert_eq!(payloads.len(), 4 + 3 + 3 + 2, "embedded figures");
    for p in &payloads {
        // Ink in the plot region (a partial run's density figure may hold one black curve only).
        assert_png_has_plot(&decode_base64(p), 0, "embedded figure");
    }
}

#[test]
fn report_escapes_text_and_marks_failed_figures() {
    let mut data = report();
    data.runs[0].data.name = "CL <b>bold</b> & \"quoted\"".into();
    data.runs[0].data.snapshots[0].weights[0] = f64::NAN;
    let html = render_html(&data);
    assert!(html.contains("CL &lt;b&gt;bold&lt;/b&gt; &amp; &quot;quoted&quot;"));
    assert!(!html.contains("<b>bold"), "run name not escaped");
    assert!(
        html.contains("twin &lt;test&gt; &amp; co"),
        "title not escaped"
    );
    assert!(
        html.contains("not drawn"),
        "a figure that failed is not marked"
    );
    assert!(
        html.contains("expected finite weights"),
        "the reason is not given"
    );
}

#[test]
fn report_is_deterministic_and_handles_no_runs() {
    let data = report();
    assert!(
        render_html(&data) == render_html(&data),
        "two renders differ"
    );
    let empty = ReportData {
        title: "empty".into(),
        generated: None,
        runs: vec![],
        settings: vec![],
        density_steps: vec![],
        sources: vec![],
        diagnosis: None,
    };
    let html = render_html(&empty);
    assert!(html.contains("No run given."));
    assert!(html.ends_with("</html>\n"));
}
