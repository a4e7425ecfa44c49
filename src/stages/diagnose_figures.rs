//! The figures of `demcal diagnose` on a DEM calibration, filled from the diagnosis: the
//! overlay of the recording, the base and the extended model (flagged strain ranges shaded),
//! the residual maps before and after, and one overlay per predicted recording; and the
//! diagnosis section of `demcal report`.

use super::diagnose_dem::DemDiagnosis;
use super::diagnose_predict::Prediction;
use crate::diagnose::ensemble::Ensemble;
use crate::diagnose::layout::TestLayout;
use crate::diagnose::locate::{MismatchMap, Regime};
use crate::diagnose::noise::FrozenNoise;
use crate::diagnose::procedure::Diagnosis;
use crate::error::{Error, Result};
use crate::plot::data::{
    CandidateScore, DiagnosisReport, OverlayData, OverlayObservable, ResidualMap,
};
use crate::plot::figures;
use crate::plot::Format;
use std::path::{Path, PathBuf};

/// Everything drawn for one diagnosis.
pub struct DiagnosisFigures {
    /// One per test (segment) of the recording.
    pub overlays: Vec<OverlayData>,
    pub maps: Vec<ResidualMap>,
    pub predictions: Vec<OverlayData>,
}

fn column(h: &[Vec<f64>], c: usize, scale: f64) -> Vec<f64> {
    h.iter().map(|r| scale * r[c]).collect()
}

/// Rows (global) of each regime of segment `seg`, whose rows are `rows`, from the map's edges
/// (first rows of II, III, IV).
fn regime_rows(
    map: &MismatchMap,
    seg: usize,
    rows: std::ops::Range<usize>,
) -> Vec<(Regime, std::ops::Range<usize>)> {
    let e = map.edges.get(seg).copied().unwrap_or([rows.end; 3]);
    let bounds = [rows.start, e[0], e[1], e[2], rows.end];
    Regime::ALL
        .iter()
        .enumerate()
        .map(|(k, r)| {
            (
                *r,
                bounds[k].clamp(rows.start, rows.end)..bounds[k + 1].clamp(rows.start, rows.end),
            )
        })
        .collect()
}

/// Signed mean bias (simulation minus recording, noise units) per observable and regime of
/// the posterior-mean history of `e`.
fn residual_map(
    title: &str,
    e: &Ensemble,
    (observed, noise): (&[Vec<f64>], &FrozenNoise),
    (map, seg, rows): (&MismatchMap, usize, std::ops::Range<usize>),
    flag: bool,
) -> ResidualMap {
    let mean = e.mean_history();
    let z = noise.standardise(observed, &mean);
    let first = rows.start;
    let regimes = regime_rows(map, seg, rows);
    let mut bias = vec![Vec::new(), Vec::new()];
    let mut flagged = vec![Vec::new(), Vec::new()];
    for (obs, (b, f)) in bias.iter_mut().zip(flagged.iter_mut()).enumerate() {
        for (_, rows) in &regimes {
            let cells: Vec<f64> = rows
                .clone()
                .filter(|&t| !e.masked[t])
                .map(|t| -z[t][obs])
                .collect();
            b.push(if cells.is_empty() {
                f64::NAN
            } else {
                cells.iter().sum::<f64>() / cells.len() as f64
            });
            f.push(
                flag && map.flagged().any(|bl| {
                    bl.segment == seg
                        && bl.observable == obs
                        && bl.start < rows.end
                        && bl.end > rows.start
                }),
            );
        }
    }
    ResidualMap {
        title: title.to_string(),
        observables: vec!["stress ratio".into(), "eps_v".into()],
        regimes: regimes
            .iter()
            .map(|(r, rows)| {
                format!(
                    "{} ({}-{})",
                    r.label(),
                    rows.start - first + 1,
                    rows.end - first
                )
            })
            .collect(),
        bias_sigma: bias,
        flagged: if flag { flagged } else { Vec::new() },
    }
}

/// A band about the base model's curve: its lower and upper rows, and what it is.
type Band<'a> = (&'a [Vec<f64>], &'a [Vec<f64>], String);

fn overlay(
    title: String,
    strain_step: f64,
    observed: &[Vec<f64>],
    (before, band): (&[Vec<f64>], Option<Band>),
    after: Option<Vec<Vec<f64>>>,
    after_label: String,
    flagged: Vec<(f64, f64)>,
) -> OverlayData {
    let n = observed.len();
    let band_of = |c: usize, scale: f64| {
        band.as_ref()
            .map(|(lo, hi, _)| (column(lo, c, scale), column(hi, c, scale)))
    };
    OverlayData {
        title,
        axial_strain_pct: (1..=n).map(|k| 100.0 * k as f64 * strain_step).collect(),
        before_label: "DEM (base)".into(),
        after_label,
        band_label: band.as_ref().map(|b| b.2.clone()).unwrap_or_default(),
        observables: vec![
            OverlayObservable {
                name: "stress ratio".into(),
                unit: "-".into(),
                recorded: column(observed, 0, 1.0),
                before: column(before, 0, 1.0),
                after: after.as_ref().map(|h| column(h, 0, 1.0)),
                before_band: band_of(0, 1.0),
            },
            OverlayObservable {
                name: "volumetric strain".into(),
                unit: "%".into(),
                recorded: column(observed, 1, 100.0),
                before: column(before, 1, 100.0),
                after: after.as_ref().map(|h| column(h, 1, 100.0)),
                before_band: band_of(1, 100.0),
            },
        ],
        flagged_ranges_pct: flagged,
    }
}

fn rows(h: &[[f64; 2]]) -> Vec<Vec<f64>> {
    h.iter().map(|r| r.to_vec()).collect()
}

fn prediction_overlay(p: &Prediction, added: &[String]) -> OverlayData {
    let (lower, upper) = (rows(&p.base_lower), rows(&p.base_upper));
    overlay(
        format!(
            "prediction of {} ({:.2} MPa)",
            p.label,
            p.confining_stress_pa / 1e6
        ),
        p.axial_strain_per_step,
        &rows(&p.observed),
        (
            &rows(&p.base),
            (p.base_lower.len() == p.base.len()).then(|| {
                (
                    &lower[..],
                    &upper[..],
                    format!("5-95 % of its {} particles run", p.base_particles),
                )
            }),
        ),
        p.extended.as_deref().map(rows),
        format!("DEM + {}", added.join(" + ")),
        Vec::new(),
    )
}

/// The figures of diagnosis `d` of the calibration against `observed` (layout `layout`).
pub fn build(
    dd: &DemDiagnosis,
    d: &Diagnosis,
    layout: &TestLayout,
    observed: &[Vec<f64>],
) -> Option<DiagnosisFigures> {
    let map = d.rounds.first()?.map.clone()?;
    let extended = !d.added.is_empty();
    let after_label = format!("DEM + {}", d.added.join(" + "));
    let base_mean = d.base.mean_history();
    let ext_mean = extended.then(|| d.final_ensemble.mean_history());
    let joint = layout.segments.len() > 1;
    let (mut overlays, mut maps) = (Vec::new(), Vec::new());
    for (s, seg) in layout.segments.iter().enumerate() {
        let rows = layout.rows_of(s);
        if rows.end > observed.len() {
            return None;
        }
        let step = seg.axial_strain_step;
        // Flagged blocks of this segment, at their strains within it.
        let flagged: Vec<(f64, f64)> = map
            .flagged()
            .filter(|b| b.segment == s)
            .map(|b| {
                (
                    100.0 * (b.start - rows.start) as f64 * step,
                    100.0 * (b.end - rows.start) as f64 * step,
                )
            })
            .collect();
        let recording = dd
            .tests
            .get(s)
            .map(|t| t.recording.as_str())
            .unwrap_or(&dd.recording);
        overlays.push(overlay(
            format!("{recording} ({})", seg.label),
            step,
            &observed[rows.clone()],
            (&base_mean[rows.clone()], None),
            ext_mean.as_ref().map(|m| m[rows.clone()].to_vec()),
            after_label.clone(),
            flagged,
        ));
        let of = |what: String| {
            if joint {
                format!("{what}, {}", seg.label)
            } else {
                what
            }
        };
        maps.push(residual_map(
            &of("before: DEM (base)".into()),
            &d.base,
            (observed, &dd.noise),
            (&map, s, rows.clone()),
            true,
        ));
        if extended {
            maps.push(residual_map(
                &of(format!("after: {after_label}")),
                &d.final_ensemble,
                (observed, &dd.noise),
                (&map, s, rows),
                false,
            ));
        }
    }
    Some(DiagnosisFigures {
        overlays,
        maps,
        predictions: dd
            .predictions
            .iter()
            .map(|p| prediction_overlay(p, &d.added))
            .collect(),
    })
}

/// Write every figure as PNG and SVG into `dir`; returns the files written.
pub fn write(dir: &Path, f: &DiagnosisFigures) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut items: Vec<(String, std::result::Result<Vec<u8>, _>, Format)> = Vec::new();
    for format in [Format::Png, Format::Svg] {
        // `overlay` for the first test, `overlay_<k>` for the later tests of a joint one.
        for (k, o) in f.overlays.iter().enumerate() {
            items.push((
                if k == 0 {
                    "overlay".into()
                } else {
                    format!("overlay_{k}")
                },
                figures::diagnose_overlay(o, format),
                format,
            ));
        }
        items.push((
            "residual_maps".into(),
            figures::residual_maps(&f.maps, format),
            format,
        ));
        for (p, o) in f.predictions.iter().enumerate() {
            items.push((
                format!("prediction_{p}"),
                figures::diagnose_overlay(o, format),
                format,
            ));
        }
    }
    for (stem, bytes, format) in items {
        let bytes = bytes.map_err(|e| Error::failed(format!("figure {stem}: {e}")))?;
        let path = dir.join(format!("{stem}.{}", format.extension()));
        crate::store::write_atomically(&path, &bytes)?;
        out.push(path);
    }
    Ok(out)
}

/// The diagnosis section of the HTML report.
pub fn report_section(dd: &DemDiagnosis, f: Option<DiagnosisFigures>) -> DiagnosisReport {
    let r = &dd.report;
    let mut findings: Vec<String> = r.mismatch.iter().map(|m| m.text.clone()).collect();
    for p in &dd.predictions {
        findings.push(match p.energy_extended {
            Some(e) => format!(
                "prediction of {}: residual energy {:.1} (base) -> {:.1} (extended) over {} cells",
                p.label, p.energy_base, e, p.cells
            ),
            None => format!(
                "prediction of {}: residual energy {:.1} over {} cells (RMSE {:.2} and {:.2} noise sd)",
                p.label, p.energy_base, p.cells, p.rmse_sd_base[0], p.rmse_sd_base[1]
            ),
        });
    }
    let (overlays, residual_maps) = match f {
        Some(f) => (f.overlays, f.maps),
        None => (Vec::new(), Vec::new()),
    };
    DiagnosisReport {
        verdict: format!("{}: {}", r.verdict.as_str(), r.summary),
        findings,
        candidates: r
            .candidates
            .iter()
            .map(|c| CandidateScore {
                name: c.mechanism.clone(),
                score: c.score,
                log_odds: c.log_odds,
                parameters: crate::diagnose::mechanisms::find(&c.mechanism)
                    .map(|m| {
                        m.params()
                            .iter()
                            .map(|p| p.name.to_string())
                            .collect::<Vec<_>>()
                            .join(", ")
                    })
                    .unwrap_or_default(),
            })
            .collect(),
        ln_bayes_factor: r.ln_bayes_factor,
        overlays,
        residual_maps,
    }
}
