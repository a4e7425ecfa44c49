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
    pub overlay: OverlayData,
    pub maps: Vec<ResidualMap>,
    pub predictions: Vec<OverlayData>,
}

fn column(h: &[Vec<f64>], c: usize, scale: f64) -> Vec<f64> {
    h.iter().map(|r| scale * r[c]).collect()
}

/// Rows of each regime of segment 0 from the map's edges (first rows of II, III, IV).
fn regime_rows(map: &MismatchMap, n_rows: usize) -> Vec<(Regime, std::ops::Range<usize>)> {
    let e = map.edges.first().copied().unwrap_or([n_rows; 3]);
    let bounds = [0, e[0], e[1], e[2], n_rows];
    Regime::ALL
        .iter()
        .enumerate()
        .map(|(k, r)| (*r, bounds[k].min(n_rows)..bounds[k + 1].min(n_rows)))
        .collect()
}

/// Signed mean bias (simulation minus recording, noise units) per observable and regime of
/// the posterior-mean history of `e`.
fn residual_map(
    title: &str,
    e: &Ensemble,
    observed: &[Vec<f64>],
    noise: &FrozenNoise,
    map: &MismatchMap,
    flag: bool,
) -> ResidualMap {
    let mean = e.mean_history();
    let z = noise.standardise(observed, &mean);
    let regimes = regime_rows(map, observed.len());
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
                flag && map
                    .flagged()
                    .any(|bl| bl.observable == obs && bl.start < rows.end && bl.end > rows.start),
            );
        }
    }
    ResidualMap {
        title: title.to_string(),
        observables: vec!["stress ratio".into(), "eps_v".into()],
        regimes: regimes
            .iter()
            .map(|(r, rows)| format!("{} ({}-{})", r.label(), rows.start + 1, rows.end))
            .collect(),
        bias_sigma: bias,
        flagged: if flag { flagged } else { Vec::new() },
    }
}

fn overlay(
    title: String,
    strain_step: f64,
    observed: &[Vec<f64>],
    before: &[Vec<f64>],
    after: Option<Vec<Vec<f64>>>,
    after_label: String,
    flagged: Vec<(f64, f64)>,
) -> OverlayData {
    let n = observed.len();
    OverlayData {
        title,
        axial_strain_pct: (1..=n).map(|k| 100.0 * k as f64 * strain_step).collect(),
        before_label: "DEM (base)".into(),
        after_label,
        observables: vec![
            OverlayObservable {
                name: "stress ratio".into(),
                unit: "-".into(),
                recorded: column(observed, 0, 1.0),
                before: column(before, 0, 1.0),
                after: after.as_ref().map(|h| column(h, 0, 1.0)),
            },
            OverlayObservable {
                name: "volumetric strain".into(),
                unit: "%".into(),
                recorded: column(observed, 1, 100.0),
                before: column(before, 1, 100.0),
                after: after.as_ref().map(|h| column(h, 1, 100.0)),
            },
        ],
        flagged_ranges_pct: flagged,
    }
}

fn rows(h: &[[f64; 2]]) -> Vec<Vec<f64>> {
    h.iter().map(|r| r.to_vec()).collect()
}

fn prediction_overlay(p: &Prediction, added: &[String]) -> OverlayData {
    overlay(
        format!(
            "prediction of {} ({:.2} MPa)",
            p.label,
            p.confining_stress_pa / 1e6
        ),
        p.axial_strain_per_step,
        &rows(&p.observed),
        &rows(&p.base),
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
    let seg = layout.segments.first()?;
    let step = seg.axial_strain_step;
    let flagged: Vec<(f64, f64)> = map
        .flagged()
        .map(|b| (100.0 * b.start as f64 * step, 100.0 * b.end as f64 * step))
        .collect();
    let extended = !d.added.is_empty();
    let after_label = format!("DEM + {}", d.added.join(" + "));
    let mut maps = vec![residual_map(
        "before: DEM (base)",
        &d.base,
        observed,
        &dd.noise,
        &map,
        true,
    )];
    if extended {
        maps.push(residual_map(
            &format!("after: {after_label}"),
            &d.final_ensemble,
            observed,
            &dd.noise,
            &map,
            false,
        ));
    }
    Some(DiagnosisFigures {
        overlay: overlay(
            format!("{} ({})", dd.recording, seg.label),
            step,
            observed,
            &d.base.mean_history(),
            extended.then(|| d.final_ensemble.mean_history()),
            after_label,
            flagged,
        ),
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
        items.push((
            "overlay".into(),
            figures::diagnose_overlay(&f.overlay, format),
            format,
        ));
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
    let (overlay, residual_maps) = match f {
        Some(f) => (Some(f.overlay), f.maps),
        None => (None, Vec::new()),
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
        overlay,
        residual_maps,
    }
}
