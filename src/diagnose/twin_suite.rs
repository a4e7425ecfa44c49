//! Twin experiments on the stand-in model: for each catalogue mechanism, twins with that
//! mechanism hidden (several noise seeds), negative controls with none, and the confounded
//! pair ([`confounded_pair`]: debonding, which one confining stress cannot tell from
//! localisation, at one stress and then at two). Scores: the confusion matrix of the
//! top-ranked candidate, top-1 accuracy per mechanism and overall, the overlap of the flagged
//! region with the truly affected one, ln Bayes factor after the extension, whether the hidden
//! value lies in its 95 % interval, the bias of the base parameters before and after, and the
//! false-addition rate of the negative controls.

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::layout::{Segment, TestLayout};
use super::procedure::{diagnose, DiagnoseOptions, Diagnosis, Verdict};
use super::standin::{StandinModel, StandinParams};
pub use super::suite_report::{LnBfSummary, SuiteReport};
use super::synth::{make_twin, Hidden, Twin, TwinNoise};
use super::DiagnoseError;

/// Which tests a twin has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SuiteLayout {
    /// The 0.2 MPa Toyoura test alone (100 steps of 0.085 %).
    OneStress,
    /// 0.2 MPa (100 x 0.085 %) and 0.5 MPa (100 x 0.1 %), as the two Toyoura recordings.
    TwoStress,
}

impl SuiteLayout {
    /// The layout.
    pub fn layout(&self) -> TestLayout {
        let mut l = TestLayout::toyoura_02();
        if *self == SuiteLayout::TwoStress {
            l.segments.push(Segment {
                label: "0.50 MPa".into(),
                confining_pa: 0.5e6,
                axial_strain_step: 0.001,
                n_steps: 100,
            });
        }
        l
    }
}

/// The hidden mechanisms of the suite and their sizes: each big enough to matter, small
/// enough that the base fit still looks good by eye (RMSE under twice the noise).
pub fn hidden_cases() -> Vec<Hidden> {
    let h = |m: &str, v: &[f64]| Hidden {
        mechanism: m.to_string(),
        values: v.to_vec(),
    };
    vec![
        h("compliance", &[3.0]),
        h("membrane", &[0.25]),
        h("localisation", &[0.4, 5.0]),
        h("end_artefact", &[15.0]),
        h("cohesion", &[8.0]),
        h("crushing", &[0.04]),
        h("start_stiffness", &[0.25]),
    ]
}

/// The confounded pair: the hidden truth (loss of cementation bonds, c_b = 80 kPa from 5 %
/// strain: a destructured share 0.4 at 0.2 MPa, 0.16 at 0.5 MPa) and its rival, shear-band
/// localisation, which gives the same response at one confining stress (band fraction 0.4)
/// but does not fall with the stress.
pub fn confounded_pair() -> (Hidden, &'static str) {
    (
        Hidden {
            mechanism: "debonding".to_string(),
            values: vec![80.0, 5.0],
        },
        "localisation",
    )
}

/// The key of a confounded-pair outcome: `verdict:added` when something was added,
/// `ambiguous:X|Y` (names sorted) when ambiguous between two mechanisms, else the verdict.
pub fn pair_key(o: &TwinOutcome) -> String {
    if !o.added.is_empty() {
        format!("{}:{}", o.verdict.as_str(), o.added.join("+"))
    } else if let Some((a, b)) = o.ambiguous_between.as_ref().filter(|(_, b)| !b.is_empty()) {
        let (x, y) = if a <= b { (a, b) } else { (b, a) };
        format!("{}:{x}|{y}", o.verdict.as_str())
    } else {
        o.verdict.as_str().to_string()
    }
}

/// Options of the suite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteOptions {
    pub layout: SuiteLayout,
    /// Noise seeds per mechanism.
    pub seeds: usize,
    /// Negative controls (no hidden mechanism).
    pub control_seeds: usize,
    /// Seeds of the confounded-pair experiment (0 to skip it).
    pub confounded_seeds: usize,
    pub noise: TwinNoise,
    pub diagnose: DiagnoseOptions,
    /// Restrict to these mechanisms (empty = all of [`hidden_cases`]).
    pub only: Vec<String>,
}

impl SuiteOptions {
    /// The full suite: 10 seeds per mechanism, 40 negative controls, 10 confounded pairs.
    pub fn full() -> Self {
        SuiteOptions {
            layout: SuiteLayout::TwoStress,
            seeds: 10,
            control_seeds: 40,
            confounded_seeds: 10,
            noise: TwinNoise::recording_gaussian(),
            diagnose: DiagnoseOptions::default(),
            only: Vec::new(),
        }
    }

    /// The reduced suite of the CI test.
    pub fn reduced() -> Self {
        SuiteOptions {
            seeds: 3,
            control_seeds: 8,
            confounded_seeds: 3,
            diagnose: DiagnoseOptions {
                calibration: super::calibrate::CalibrationOptions {
                    particles: 600,
                    ..Default::default()
                },
                ..DiagnoseOptions::default()
            },
            ..SuiteOptions::full()
        }
    }
}

/// One twin's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TwinOutcome {
    /// Hidden mechanism, or `none` for a negative control.
    pub hidden: String,
    pub layout: SuiteLayout,
    pub seed: u64,
    pub verdict: Verdict,
    /// The tied explanations when the verdict is `ambiguous`.
    pub ambiguous_between: Option<(String, String)>,
    pub gate_passed: bool,
    /// The first round's top-ranked supported candidate; `none` if the gate passed or no
    /// candidate has support.
    pub top_ranked: String,
    pub added: Vec<String>,
    /// Candidates listed as confounded with the base parameters (absorbed).
    pub confounded: Vec<String>,
    /// ln BF of the extension by the hidden mechanism when it was tried (else of the final
    /// model over the base, when something was added).
    pub ln_bayes_factor: Option<f64>,
    /// Every extension tried (all rounds): mechanism and its ln BF.
    pub tried: Vec<(String, f64)>,
    /// Overlap of the flagged region F with the truly affected one M: the share of the
    /// flagged cells inside the true mismatch ([`true_mismatch`]), |F & M| / |F|.
    pub flag_overlap: Option<f64>,
    /// Jaccard overlap |F & M| / |F | M| (also penalises true mismatch left unflagged).
    pub flag_jaccard: Option<f64>,
    /// |F & A| / |F| for the cells A the mechanism changes directly by more than one noise
    /// standard deviation (before any absorption by the base parameters).
    pub direct_overlap: Option<f64>,
    /// Jaccard overlap with those directly changed cells.
    pub direct_jaccard: Option<f64>,
    /// Each hidden value inside its 95 % interval (when the hidden mechanism was added).
    pub hidden_in_95: Option<bool>,
    /// Sum over base parameters of |posterior mean - truth| / prior width.
    pub base_bias_before: f64,
    pub base_bias_after: f64,
    /// RMSE of the base fit in noise units (both observables).
    pub base_rmse: f64,
}

fn base_bias(mean: &[f64], truth: &[f64]) -> f64 {
    StandinModel::base_prior_box()
        .iter()
        .zip(mean.iter().zip(truth))
        .map(|((_, lo, hi, _), (m, t))| (m - t).abs() / (hi - lo))
        .sum()
}

/// (|F & A| / |F|, |F & A| / |F | A|) of flagged cells F and affected cells A.
fn overlaps(flagged: &[[bool; 2]], affected: &[[bool; 2]]) -> (f64, f64) {
    let (mut inter, mut union, mut nf) = (0usize, 0usize, 0usize);
    for (x, y) in flagged.iter().zip(affected) {
        for c in 0..2 {
            inter += usize::from(x[c] && y[c]);
            union += usize::from(x[c] || y[c]);
            nf += usize::from(x[c]);
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    (ratio(inter, nf), ratio(inter, union))
}

/// Threshold (noise standard deviations) of the true mismatch.
pub const MISMATCH_SD: f64 = 0.5;

/// The true mismatch of a twin: cells where the base model at its best fit to the noise-free
/// truth (Levenberg-Marquardt from the true parameters) still misses it by more than
/// [`MISMATCH_SD`] noise standard deviations. This is the part of a hidden mechanism that no choice of base
/// parameters absorbs, so the part a residual-based locator can find.
pub fn true_mismatch(model: &StandinModel, twin: &Twin) -> Result<Vec<[bool; 2]>, DiagnoseError> {
    use super::model::DiagnosableModel;
    use super::optimise::{levenberg_marquardt, logit, sigmoid};
    let prior = StandinModel::base_prior();
    let sd = twin.noise.frozen();
    let residual = |z: &[f64]| -> Option<Vec<f64>> {
        let u: Vec<f64> = z.iter().map(|&v| sigmoid(v)).collect();
        let theta = prior.from_unit(&u).ok()?;
        let h = model.simulate_model(&theta, &[]).ok()?;
        Some(
            sd.standardise(&twin.noise_free, &h)
                .iter()
                .flat_map(|r| [r[0], r[1]])
                .collect(),
        )
    };
    let u0 = prior
        .to_unit(&twin.theta)
        .map_err(|e| DiagnoseError::Filter(e.to_string()))?;
    let z0: Vec<f64> = u0.iter().map(|&u| logit(u)).collect();
    let best = levenberg_marquardt(&residual, &z0, 100)
        .ok_or_else(|| DiagnoseError::Model("base fit to the noise-free twin failed".into()))?;
    let r = residual(&best.z)
        .ok_or_else(|| DiagnoseError::Model("base fit to the noise-free twin failed".into()))?;
    Ok(r.chunks(2)
        .map(|c| [c[0].abs() > MISMATCH_SD, c[1].abs() > MISMATCH_SD])
        .collect())
}

/// Scores one diagnosis of a twin; `mismatch` is [`true_mismatch`].
pub fn score_twin(
    twin: &Twin,
    d: &Diagnosis,
    layout: SuiteLayout,
    mismatch: &[[bool; 2]],
) -> TwinOutcome {
    let hidden = twin
        .hidden
        .first()
        .map(|h| h.mechanism.clone())
        .unwrap_or_else(|| "none".into());
    let first = &d.rounds[0];
    let top_ranked = first
        .ranking
        .as_ref()
        .and_then(|r| r.leader())
        .map(|c| c.mechanism.clone())
        .unwrap_or_else(|| "none".into());
    let tried_hidden = d
        .rounds
        .iter()
        .flat_map(|r| r.tried.iter())
        .find(|e| e.mechanism == hidden);
    let ln_bayes_factor = tried_hidden
        .map(|e| e.ln_bayes_factor)
        .or((!d.added.is_empty()).then_some(d.ln_bayes_factor));
    let n_rows = twin.layout.n_rows();
    let focus = first
        .map
        .as_ref()
        .filter(|_| hidden != "none")
        .map(|m| m.focus_cells(n_rows));
    let ov = focus.as_ref().map(|f| overlaps(f, mismatch));
    let ov_direct = focus.as_ref().map(|f| overlaps(f, &twin.affected));
    let hidden_in_95 = if d.added.contains(&hidden) {
        let e = &d.final_ensemble;
        let values = &twin.hidden[0].values;
        let names = super::mechanisms::find(&hidden)
            .map(|m| m.full_param_names())
            .unwrap_or_default();
        Some(names.iter().zip(values).all(|(n, v)| {
            e.param_names
                .iter()
                .position(|p| p == n)
                .is_some_and(|j| e.quantile(j, 0.025) <= *v && *v <= e.quantile(j, 0.975))
        }))
    } else {
        None
    };
    let nb = twin.theta.len();
    let z = twin
        .noise
        .frozen()
        .standardise(&twin.observed, &d.base.mean_history());
    let used: Vec<&[f64; 2]> = z
        .iter()
        .zip(&d.base.masked)
        .filter(|(_, m)| !**m)
        .map(|(r, _)| r)
        .collect();
    let base_rmse = (used.iter().map(|r| r[0] * r[0] + r[1] * r[1]).sum::<f64>()
        / (2 * used.len()) as f64)
        .sqrt();
    TwinOutcome {
        hidden,
        layout,
        seed: twin.seed,
        verdict: d.verdict,
        ambiguous_between: d.ambiguous_between.clone(),
        gate_passed: first.gate.passed,
        top_ranked,
        added: d.added.clone(),
        confounded: d.confounded.iter().map(|c| c.mechanism.clone()).collect(),
        ln_bayes_factor,
        tried: d
            .rounds
            .iter()
            .flat_map(|r| r.tried.iter())
            .map(|e| (e.mechanism.clone(), e.ln_bayes_factor))
            .collect(),
        flag_overlap: ov.map(|o| o.0),
        flag_jaccard: ov.map(|o| o.1),
        direct_overlap: ov_direct.map(|o| o.0),
        direct_jaccard: ov_direct.map(|o| o.1),
        hidden_in_95,
        base_bias_before: base_bias(&d.base.mean()[..nb], &twin.theta),
        base_bias_after: base_bias(&d.final_ensemble.mean()[..nb], &twin.theta),
        base_rmse,
    }
}

/// Builds and diagnoses one twin.
pub fn run_twin(
    layout: SuiteLayout,
    hidden: &[Hidden],
    seed: u64,
    noise: &TwinNoise,
    opts: &DiagnoseOptions,
) -> Result<TwinOutcome, DiagnoseError> {
    let model = StandinModel::new(layout.layout())?;
    let truth = StandinParams::toyoura_like().to_vec();
    let twin = make_twin(&model, &truth, hidden, noise, seed)?;
    let mismatch = true_mismatch(&model, &twin)?;
    let masked = vec![false; twin.layout.n_rows()];
    let d = diagnose(
        &model,
        &StandinModel::base_prior(),
        &twin.observed,
        &masked,
        &noise.frozen(),
        None,
        opts,
    )?;
    Ok(score_twin(&twin, &d, layout, &mismatch))
}

fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        f64::NAN
    } else {
        xs.iter().sum::<f64>() / xs.len() as f64
    }
}

/// Runs the suite.
pub fn run_suite(opts: &SuiteOptions) -> Result<SuiteReport, DiagnoseError> {
    let cases: Vec<Hidden> = hidden_cases()
        .into_iter()
        .filter(|h| opts.only.is_empty() || opts.only.contains(&h.mechanism))
        .collect();
    // (layout, hidden, seed); seeds of different groups are disjoint.
    let mut jobs: Vec<(SuiteLayout, Vec<Hidden>, u64)> = Vec::new();
    for (k, h) in cases.iter().enumerate() {
        for s in 0..opts.seeds as u64 {
            jobs.push((opts.layout, vec![h.clone()], 1000 * (k as u64 + 1) + s));
        }
    }
    for s in 0..opts.control_seeds as u64 {
        jobs.push((opts.layout, Vec::new(), 100_000 + s));
    }
    // The confounded pair: debonding (rival: localisation), at one stress and at two.
    let (truth, rival) = confounded_pair();
    for s in 0..opts.confounded_seeds as u64 {
        jobs.push((SuiteLayout::OneStress, vec![truth.clone()], 200_000 + s));
        jobs.push((SuiteLayout::TwoStress, vec![truth.clone()], 200_000 + s));
    }
    let results: Vec<Result<TwinOutcome, DiagnoseError>> = jobs
        .par_iter()
        .map(|(l, h, s)| run_twin(*l, h, *s, &opts.noise, &opts.diagnose))
        .collect();
    let all: Vec<TwinOutcome> = results.into_iter().collect::<Result<_, _>>()?;
    let n_main = cases.len() * opts.seeds;
    let (main, rest) = all.split_at(n_main);
    let (controls, confounded) = rest.split_at(opts.control_seeds);

    let mut confusion: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    for o in main.iter().chain(controls) {
        *confusion
            .entry(o.hidden.clone())
            .or_default()
            .entry(o.top_ranked.clone())
            .or_default() += 1;
    }
    let mut top1 = BTreeMap::new();
    let overlap_metric = |f: fn(&TwinOutcome) -> Option<f64>| {
        let mut out = BTreeMap::new();
        let mut every = Vec::new();
        for h in &cases {
            let v: Vec<f64> = main
                .iter()
                .filter(|o| o.hidden == h.mechanism)
                .filter_map(f)
                .collect();
            every.extend(v.iter().copied());
            out.insert(h.mechanism.clone(), mean(&v));
        }
        out.insert("overall".to_string(), mean(&every));
        out
    };
    let mut lnbf = BTreeMap::new();
    let mut in95 = BTreeMap::new();
    let mut bias = BTreeMap::new();
    let mut bias_means = BTreeMap::new();
    let mut rmse = BTreeMap::new();
    for h in &cases {
        let os: Vec<&TwinOutcome> = main.iter().filter(|o| o.hidden == h.mechanism).collect();
        let n = os.len().max(1) as f64;
        top1.insert(
            h.mechanism.clone(),
            os.iter().filter(|o| o.top_ranked == h.mechanism).count() as f64 / n,
        );
        let mut bfs: Vec<f64> = os.iter().filter_map(|o| o.ln_bayes_factor).collect();
        bfs.sort_by(f64::total_cmp);
        lnbf.insert(
            h.mechanism.clone(),
            LnBfSummary {
                n: bfs.len(),
                min: bfs.first().copied().unwrap_or(f64::NAN),
                median: bfs.get(bfs.len() / 2).copied().unwrap_or(f64::NAN),
                share_above_3: bfs.iter().filter(|b| **b > 3.0).count() as f64 / n,
            },
        );
        let cov: Vec<f64> = os
            .iter()
            .filter_map(|o| o.hidden_in_95.map(|b| f64::from(u8::from(b))))
            .collect();
        in95.insert(h.mechanism.clone(), mean(&cov));
        let before: Vec<f64> = os.iter().map(|o| o.base_bias_before).collect();
        let after: Vec<f64> = os.iter().map(|o| o.base_bias_after).collect();
        bias_means.insert(h.mechanism.clone(), [mean(&before), mean(&after)]);
        bias.insert(
            h.mechanism.clone(),
            os.iter()
                .filter(|o| o.base_bias_after < o.base_bias_before)
                .count() as f64
                / n,
        );
        rmse.insert(
            h.mechanism.clone(),
            os.iter().map(|o| o.base_rmse).fold(0.0, f64::max),
        );
    }
    top1.insert(
        "overall".into(),
        main.iter().filter(|o| o.top_ranked == o.hidden).count() as f64 / main.len().max(1) as f64,
    );
    let false_addition_rate = controls
        .iter()
        .filter(|o| o.verdict == Verdict::Extended)
        .count() as f64
        / controls.len().max(1) as f64;
    let count = |l: SuiteLayout| {
        let mut m = BTreeMap::new();
        for o in confounded.iter().filter(|o| o.layout == l) {
            *m.entry(pair_key(o)).or_default() += 1;
        }
        m
    };
    Ok(SuiteReport {
        layout: opts.layout,
        seeds: opts.seeds,
        confusion,
        top1_accuracy: top1,
        false_addition_rate,
        negative_controls: controls.len(),
        flag_overlap: overlap_metric(|o| o.flag_overlap),
        flag_jaccard: overlap_metric(|o| o.flag_jaccard),
        direct_overlap: overlap_metric(|o| o.direct_overlap),
        direct_jaccard: overlap_metric(|o| o.direct_jaccard),
        ln_bayes_factor: lnbf,
        hidden_in_95: in95,
        bias_reduced: bias,
        base_bias: bias_means,
        base_rmse_max: rmse,
        confounded_truth: truth.mechanism.clone(),
        confounded_rival: rival.to_string(),
        confounded_one_stress: count(SuiteLayout::OneStress),
        confounded_two_stress: count(SuiteLayout::TwoStress),
        outcomes: all.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Checks the bars of issue 6 on a suite report ([`SuiteReport::missed_bars`]), the
    /// confounded pair included: at one stress ambiguous between debonding and localisation,
    /// at two stresses extended by debonding, each in at least 80 % of its twins.
    fn assert_bars(r: &SuiteReport) {
        let missed = r.missed_bars();
        assert!(missed.is_empty(), "{missed:#?}\n{}", r.tables_markdown());
        let pair = r
            .outcomes
            .iter()
            .filter(|o| o.hidden == r.confounded_truth)
            .collect::<Vec<_>>();
        assert!(!pair.is_empty());
        // Nothing is ever added at one stress, and no twin is attributed to a third mechanism.
        for o in &pair {
            if o.layout == SuiteLayout::OneStress {
                assert!(o.added.is_empty(), "one stress: {o:?}");
            }
            assert!(o.added.iter().all(|a| *a == r.confounded_truth), "{o:?}");
        }
    }

    #[test]
    fn reduced_twin_suite_meets_the_bars() {
        let r = run_suite(&SuiteOptions::reduced()).unwrap();
        assert_eq!(r.outcomes.len(), 7 * 3 + 8 + 2 * 3);
        assert_bars(&r);
        let json = serde_json::to_value(&r).unwrap();
        for key in [
            "top1_accuracy",
            "false_addition_rate",
            "flag_overlap",
            "ln_bayes_factor",
            "confounded_one_stress",
            "confounded_two_stress",
        ] {
            assert!(json.get(key).is_some(), "missing {key}");
        }
        assert!(json["top1_accuracy"].get("overall").is_some());
    }

    /// The full suite of docs/diagnose.md (10 seeds per mechanism, 40 negative controls, 10
    /// confounded pairs): `cargo test --release --lib full_twin_suite -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn full_twin_suite() {
        let r = run_suite(&SuiteOptions::full()).unwrap();
        println!("{}", r.tables_markdown());
        println!("missed bars: {:#?}", r.missed_bars());
        assert_bars(&r);
    }

    /// The same mechanisms at one confining stress only (docs/diagnose.md, second table):
    /// several are absorbed by the base parameters there. Checks what must still hold: no
    /// false additions, and every mechanism that is never found is listed as confounded.
    #[test]
    #[ignore]
    fn full_twin_suite_one_stress() {
        let opts = SuiteOptions {
            layout: SuiteLayout::OneStress,
            control_seeds: 20,
            confounded_seeds: 0,
            ..SuiteOptions::full()
        };
        let r = run_suite(&opts).unwrap();
        println!("{}", r.tables_markdown());
        assert!(r.false_addition_rate <= 0.05);
        for (m, a) in &r.top1_accuracy {
            if *a == 0.0 && m != "overall" {
                let listed = r
                    .outcomes
                    .iter()
                    .filter(|o| &o.hidden == m)
                    .all(|o| o.confounded.contains(m) || !o.gate_passed);
                assert!(listed, "{m} never found and not listed as confounded");
            }
        }
    }
}
