//! `demcal plot` and `demcal report`: the figures and the HTML report of a finished or
//! partial run, read from the stage files (read-only: safe while `assimilate` writes, since
//! every file appears whole by rename).

use super::dem_steps;
use super::layout;
use super::records::Outcome;
use super::sample;
use super::setup;
use crate::config::{Observable, Resolved};
use crate::error::{Error, Result};
use crate::plot::data::*;
use crate::plot::stats;
use crate::store::{Expect, Reader};
use std::path::{Path, PathBuf};

/// A run read back from its files, up to the last loading step whose weights exist.
pub struct RunFiles {
    pub grains: usize,
    pub data: RunData,
    pub report: RunReport,
    pub sources: Vec<SourceFile>,
}

/// The ensemble's parameters as the figures show them, in ensemble order
/// ([`super::setup::param_names`]).
fn param_info(cfg: &Resolved) -> Vec<ParamInfo> {
    let p = &cfg.config.priors;
    let b = |x: &crate::config::PriorBounds| Some((x.lower, x.upper));
    let mut info = vec![
        ParamInfo {
            name: "Ec".into(),
            unit: "Pa".into(),
            log_axis: true,
            bounds: Some((
                10f64.powf(p.log10_young_pa.lower),
                10f64.powf(p.log10_young_pa.upper),
            )),
        },
        ParamInfo {
            name: "nu_c".into(),
            unit: "-".into(),
            log_axis: false,
            bounds: b(&p.poisson),
        },
        ParamInfo {
            name: "beta_m".into(),
            unit: "-".into(),
            log_axis: false,
            bounds: b(&p.rolling_stiffness),
        },
        ParamInfo {
            name: "eta_m".into(),
            unit: "-".into(),
            log_axis: false,
            bounds: b(&p.rolling_strength),
        },
        ParamInfo {
            name: "mu".into(),
            unit: "deg".into(),
            log_axis: false,
            bounds: b(&p.friction_deg),
        },
    ];
    info.extend(
        super::setup::calibrated_model_params(cfg).map(|m| ParamInfo {
            name: m.short.into(),
            unit: m.unit.into(),
            log_axis: false,
            bounds: m.prior(cfg).and_then(b),
        }),
    );
    info
}

/// Parameters in the figures' units (Ec in Pa rather than log10).
fn plot_units(theta: &[f64]) -> Vec<f64> {
    let mut v = theta.to_vec();
    v[0] = 10f64.powf(v[0]);
    v
}

fn observable_value(o: &Observable, rec: &crate::dem::triaxial::LoadingStepRecord) -> f64 {
    match o {
        Observable::StressRatio => rec.stress_ratio,
        Observable::VolumetricStrain => 100.0 * rec.volumetric_strain,
        Observable::RadialStrain => 100.0 * rec.radial_strain,
    }
}

fn recorded(cfg: &Resolved, o: &Observable, t: usize) -> f64 {
    let r = &cfg.recording;
    match o {
        Observable::StressRatio => r.stress_ratio[t],
        Observable::VolumetricStrain => 100.0 * r.volumetric_strain[t],
        Observable::RadialStrain => 100.0 * r.radial_strain[t],
    }
}

/// The recording of `o` on steps 1..=`last` in plot units, NaN on the masked steps.
pub(crate) fn recorded_series(cfg: &Resolved, o: &Observable, last: usize) -> Vec<f64> {
    (0..last)
        .map(|t| {
            if cfg.program.masked_steps.contains(&(t + 1)) {
                f64::NAN
            } else {
                recorded(cfg, o, t)
            }
        })
        .collect()
}

/// The fit figure's data: `observables` at steps 1..=`last`, the `top` particles with their
/// `weights`, the 5-95 % band.
pub(crate) fn fit_curves(
    cfg: &Resolved,
    last: usize,
    (top, weights): (&[usize], &[f64]),
    observables: Vec<ObservableFit>,
) -> FitCurves {
    FitCurves {
        weights_step: last as u32,
        axial_strain_pct: (0..last)
            .map(|t| 100.0 * cfg.recording.axial_strain[t])
            .collect(),
        band_levels: (0.05, 0.95),
        top_particles: top
            .iter()
            .map(|&i| RankedParticle {
                index: i,
                weight: weights[i],
            })
            .collect(),
        observables,
        tests: if cfg.program.is_joint() {
            cfg.program
                .tests
                .iter()
                .map(|t| crate::plot::data::FitTest {
                    // The label alone: a recording's path does not fit a panel's title.
                    label: t.label.clone(),
                    rows: t.first_step - 1..(t.first_step - 1 + t.steps).min(last),
                })
                .filter(|t| !t.rows.is_empty())
                .collect()
        } else {
            Vec::new()
        },
    }
}

fn noise_sigma(cfg: &Resolved, o: &Observable, t: usize) -> f64 {
    let model = setup::noise_model(cfg);
    let k = cfg
        .config
        .filter
        .observables
        .iter()
        .position(|x| x == o)
        .unwrap_or(0);
    let observed = setup::observed(cfg);
    match model.and_then(|m| {
        setup::covariance_at(cfg, &m, &observed, t).map_err(|e| Error::failed(e.to_string()))
    }) {
        Ok(crate::filter::Covariance::Diagonal(v)) => {
            v.get(k).map(|x| x.sqrt()).unwrap_or(f64::NAN)
        }
        Ok(crate::filter::Covariance::Full { dim, matrix }) => matrix
            .get(k * dim + k)
            .map(|x| x.sqrt())
            .unwrap_or(f64::NAN),
        Err(_) => f64::NAN,
    }
}

fn label(o: &Observable) -> (&'static str, &'static str) {
    match o {
        Observable::StressRatio => ("stress ratio sigma_a/sigma_r", "-"),
        Observable::VolumetricStrain => ("volumetric strain eps_v", "%"),
        Observable::RadialStrain => ("radial strain eps_r", "%"),
    }
}

fn timing(path: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(layout::timing_file(path)).ok()?;
    serde_json::from_str::<serde_json::Value>(&text).ok()?["wall_s"].as_f64()
}

/// Read one grain count's run back from its files.
pub fn read_run(cfg: &Resolved, grains: usize, density_steps: &[u32]) -> Result<RunFiles> {
    let ensemble = sample::load(cfg)?;
    let ckey = dem_steps::compact_key(cfg, grains)?;
    let n = ensemble.parameters.len();
    let values: Vec<Vec<f64>> = ensemble.parameters.iter().map(|t| plot_units(t)).collect();
    let params = param_info(cfg);
    let mut steps = Vec::new();
    let mut snapshots = Vec::new();
    let mut trajectories: Vec<Vec<Outcome>> = vec![Vec::new(); n];
    let mut sources = vec![SourceFile {
        path: layout::ensemble_file(cfg).display().to_string(),
        stage: "sample".into(),
        detail: format!("{n} particles"),
    }];
    let mut last_weights = vec![1.0 / n as f64; n];
    let mut log_evidence = 0.0;
    let (mut shear_steps, mut shear_wall) = (0u64, 0.0);
    let compact_path = layout::outcomes_file(cfg, grains, 0);
    let compact_steps: u64 = dem_steps::read_outcomes(cfg, grains, &ckey, 0)
        .map(|o| {
            o.iter()
                .filter_map(|x| x.record())
                .map(|r| r.dem_steps)
                .sum()
        })
        .unwrap_or(0);
    for t in 1..=cfg.program.steps() {
        let key = layout::filter_key(cfg, &ckey, t);
        let fpath = layout::filter_file(cfg, grains, t);
        let Ok(r) = Reader::open(
            &fpath,
            &Expect {
                stage: "filter",
                inputs_sha256: Some(&key),
                rerun: "",
                step: Some(t),
            },
        ) else {
            break;
        };
        let Ok(outcomes) = dem_steps::read_outcomes(cfg, grains, &ckey, t) else {
            break;
        };
        let weights = r.f64_array("weight")?.0;
        let ess = r.f64_attr("", "ess")?;
        let inc = r.f64_attr("", "log_evidence_increment")?;
        log_evidence = r.f64_attr("", "log_evidence")?;
        let (mut mean, mut std) = (Vec::new(), Vec::new());
        for k in 0..params.len() {
            let col: Vec<f64> = values.iter().map(|v| v[k]).collect();
            let (m, s) = stats::weighted_mean_std(&col, &weights).unwrap_or((f64::NAN, f64::NAN));
            mean.push(m);
            std.push(s);
        }
        let dem: u64 = outcomes
            .iter()
            .filter_map(|o| o.record())
            .map(|r| r.dem_steps)
            .sum();
        let spath = layout::outcomes_file(cfg, grains, t);
        let wall = timing(&spath);
        shear_steps += dem;
        shear_wall += wall.unwrap_or(0.0);
        steps.push(StepRecord {
            step: t as u32,
            axial_strain_pct: 100.0 * cfg.recording.axial_strain[t - 1],
            mean,
            std,
            ess,
            log_evidence_increment: inc,
            dem_steps: Some(dem),
            wall_time_s: wall,
        });
        if density_steps.contains(&(t as u32)) {
            snapshots.push(PosteriorSnapshot {
                step: t as u32,
                values: values.clone(),
                weights: weights.clone(),
            });
        }
        for (i, o) in outcomes.into_iter().enumerate().take(n) {
            trajectories[i].push(o);
        }
        last_weights = weights;
    }
    let last = steps.len();
    if last > 0 && !density_steps.contains(&(last as u32)) {
        snapshots.push(PosteriorSnapshot {
            step: last as u32,
            values: values.clone(),
            weights: last_weights.clone(),
        });
    }
    sources.push(SourceFile {
        path: compact_path.display().to_string(),
        stage: "compact".into(),
        detail: format!("loading step 0, {grains} grains"),
    });
    if last > 0 {
        for (stage, p) in [
            ("shear", layout::outcomes_file(cfg, grains, last)),
            ("filter", layout::filter_file(cfg, grains, last)),
        ] {
            sources.push(SourceFile {
                path: p.display().to_string(),
                stage: stage.into(),
                detail: format!("steps 1..{last} (last shown)"),
            });
        }
    }
    let top = stats::top_k(&last_weights, 5);
    let obs = &cfg.config.filter.observables;
    let mut fits = Vec::new();
    let mut quality = Vec::new();
    for o in obs {
        let curves: Vec<Vec<f64>> = trajectories
            .iter()
            .map(|tr| {
                tr.iter()
                    .map(|x| {
                        x.record()
                            .map(|r| observable_value(o, r))
                            .unwrap_or(f64::NAN)
                    })
                    .collect()
            })
            .collect();
        let (lo, hi) = if last > 0 {
            stats::ensemble_band(&curves, &last_weights, 0.05, 0.95)
                .unwrap_or((vec![f64::NAN; last], vec![f64::NAN; last]))
        } else {
            (Vec::new(), Vec::new())
        };
        let rec = recorded_series(cfg, o, last);
        let (name, unit) = label(o);
        if let Some(&best) = top.first() {
            let scale = if matches!(o, Observable::StressRatio) {
                1.0
            } else {
                100.0
            };
            let mut sq = 0.0;
            let mut m = 0;
            for t in 0..last {
                let (y, s) = (rec[t], scale * noise_sigma(cfg, o, t));
                let x = curves[best][t];
                if y.is_finite() && x.is_finite() && s > 0.0 {
                    sq += ((x - y) / s).powi(2);
                    m += 1;
                }
            }
            quality.push(FitQuality {
                observable: name.into(),
                rmse_noise_units: if m > 0 {
                    (sq / m as f64).sqrt()
                } else {
                    f64::NAN
                },
                n_points: m,
            });
        }
        fits.push(ObservableFit {
            name: name.into(),
            unit: unit.into(),
            recorded: rec,
            band_low: lo,
            band_high: hi,
            top: top.iter().map(|&i| curves[i].clone()).collect(),
        });
    }
    let fit = (last > 0).then(|| fit_curves(cfg, last, (&top, &last_weights), fits));
    let law = format!("{:?}", cfg.config.dem.contact_law).to_uppercase();
    let data = RunData {
        name: format!("{law}, {grains} grains"),
        params: params.clone(),
        n_particles: n,
        steps,
        snapshots,
        fit,
        iterations: None,
        test_starts: cfg
            .program
            .tests
            .iter()
            .skip(1)
            .map(|t| (t.first_step as u32, t.label.clone()))
            .collect(),
    };
    let prior = setup::prior(cfg)?;
    let lw: Vec<f64> = last_weights.iter().map(|w| w.ln()).collect();
    let summary = crate::filter::summarize(&prior, &ensemble.parameters, &lw, &Default::default())
        .map_err(|e| Error::failed(e.to_string()))?;
    let identified = summary
        .params
        .iter()
        .zip(&params)
        .enumerate()
        .map(|(k, (s, info))| {
            let conv = |x: f64| if k == 0 { 10f64.powf(x) } else { x };
            let q = |p: f64| {
                s.quantiles
                    .iter()
                    .find(|q| (q.probability - p).abs() < 1e-9)
                    .map(|q| conv(q.value))
                    .unwrap_or(f64::NAN)
            };
            let col: Vec<f64> = values.iter().map(|v| v[k]).collect();
            let (mean, std) =
                stats::weighted_mean_std(&col, &last_weights).unwrap_or((f64::NAN, f64::NAN));
            IdentifiedParameter {
                name: info.name.clone(),
                unit: info.unit.clone(),
                best: top.first().map(|&i| values[i][k]).unwrap_or(f64::NAN),
                mean,
                std,
                q025: q(0.025),
                q975: q(0.975),
            }
        })
        .collect();
    let report = RunReport {
        data: data.clone(),
        steps_planned: Some(cfg.program.steps() as u32),
        identified,
        best_particle: top.first().map(|&i| RankedParticle {
            index: i,
            weight: last_weights[i],
        }),
        fit_quality: quality,
        log_evidence,
        stage_costs: vec![
            StageCost {
                stage: "compact".into(),
                dem_steps: Some(compact_steps),
                wall_time_s: timing(&compact_path),
            },
            StageCost {
                stage: "shear".into(),
                dem_steps: Some(shear_steps),
                wall_time_s: Some(shear_wall),
            },
        ],
    };
    Ok(RunFiles {
        grains,
        data,
        report,
        sources,
    })
}

/// Read every grain count of the configuration.
pub fn read_runs(cfg: &Resolved, density_steps: &[u32]) -> Result<Vec<RunFiles>> {
    cfg.config
        .packings
        .grains
        .iter()
        .map(|&g| {
            let mut run = read_run(cfg, g, density_steps)?;
            super::figures_pooled::apply(cfg, g, &mut run)?;
            Ok(run)
        })
        .collect()
}

/// Write the standard figure set as PNG and SVG into `out`; returns the files written.
pub fn plot(runs: &[RunFiles], density_steps: &[u32], out: &Path) -> Result<Vec<PathBuf>> {
    let data: Vec<RunData> = runs.iter().map(|r| r.data.clone()).collect();
    let mut written = Vec::new();
    for format in [crate::plot::Format::Png, crate::plot::Format::Svg] {
        for fig in crate::plot::figures::standard_set(&data, density_steps, format) {
            match fig.result {
                Ok(bytes) => {
                    let p = out.join(format!("{}.{}", fig.file_stem, format.extension()));
                    crate::store::write_atomically(&p, &bytes)?;
                    written.push(p);
                }
                Err(e) => eprintln!("{}: not drawn: {e}", fig.title),
            }
        }
    }
    Ok(written)
}

/// The configuration file and the overrides the run was made with (those recorded in the
/// run directory when the report reads its record).
fn configuration(cfg: &Resolved) -> String {
    let o = cfg.origin();
    let mut words = vec![o.file.display().to_string()];
    words.extend(o.sets.iter().map(|s| format!("--set {s}")));
    words.join(" ")
}

/// The self-contained HTML report.
pub fn report(cfg: &Resolved, runs: Vec<RunFiles>, density_steps: &[u32]) -> String {
    let mut sources = Vec::new();
    let mut reports = Vec::new();
    for r in runs {
        sources.extend(r.sources);
        reports.push(r.report);
    }
    let d = &cfg.config;
    let settings = vec![
        Setting {
            key: "configuration".into(),
            value: configuration(cfg),
        },
        Setting {
            key: "config sha256".into(),
            value: cfg.config_sha256(),
        },
        Setting {
            key: "recording".into(),
            value: format!("{} ({})", d.experiment.recording, cfg.recording.grid),
        },
        Setting {
            key: "contact law".into(),
            value: format!(
                "{:?} (moment law {:?})",
                d.dem.contact_law, d.dem.moment_law
            ),
        },
        Setting {
            key: "particles".into(),
            value: format!(
                "{} ({:?} sampler, seed {})",
                d.filter.particles, d.filter.sampler, d.filter.seed
            ),
        },
        Setting {
            key: "loading steps".into(),
            value: format!(
                "{} x {} axial strain at {} Pa",
                d.experiment.steps,
                d.experiment.axial_strain_per_step,
                d.experiment.confining_stress_pa
            ),
        },
        Setting {
            key: "masked steps".into(),
            value: format!("{:?}", d.experiment.masked_steps),
        },
        Setting {
            key: "noise".into(),
            value: serde_json::to_string(&d.filter.noise).unwrap_or_default(),
        },
        Setting {
            key: "DEM".into(),
            value: format!(
                "damping {}, density x{}, time-step safety {}, tolerances {} / {}",
                d.dem.damping,
                d.dem.density_scaling,
                d.dem.timestep_safety,
                d.dem.unbalanced_tolerance,
                d.dem.stress_tolerance
            ),
        },
    ];
    let data = ReportData {
        title: "demcal calibration report".into(),
        generated: None,
        runs: reports,
        settings,
        density_steps: density_steps.to_vec(),
        sources,
        diagnosis: diagnosis_section(cfg),
    };
    crate::plot::report::render_html(&data)
}

/// The diagnosis of the first grain count that `demcal diagnose` has run on (its
/// `diagnosis.json` exists), redone from the stage files (cheap: nothing is rerun; the
/// predictions' DEM runs are cached) so the section matches the files: under the
/// configuration the diagnosis recorded (`config/diagnose.json`; it may have weighed the
/// trajectories against another recording), else the report's.
fn diagnosis_section(cfg: &Resolved) -> Option<crate::plot::data::DiagnosisReport> {
    let recorded = super::recorded::diagnosis(&cfg.root_dir).unwrap_or_else(|e| {
        eprintln!("report: {e}; the diagnosis is redone under the report's configuration");
        None
    });
    let cfg = recorded.as_ref().unwrap_or(cfg);
    let g = cfg.config.packings.grains.iter().copied().find(|&g| {
        super::diagnose_dem::out_dir(cfg, g)
            .join("diagnosis.json")
            .exists()
    })?;
    match super::diagnose_dem::run(cfg, g) {
        Ok((dd, d)) => {
            let f = super::diagnose_figures::build(
                &dd,
                &d,
                &super::diagnose_dem::layout(cfg),
                &super::diagnose_dem::observed(cfg),
            );
            Some(super::diagnose_figures::report_section(&dd, f))
        }
        Err(e) => {
            eprintln!("report: diagnosis of N{g} left out: {e}");
            None
        }
    }
}
