//! The loop on stand-in twins: the gate passes a base twin and flags a mechanism twin, the map
//! flags the right regime, the ranking picks the hidden mechanism, the report carries the
//! documented keys, and the whole diagnosis is deterministic.

use super::calibrate::{calibrate, CalibrationOptions};
use super::ensemble::Ensemble;
use super::gate::{gate, GateOptions};
use super::locate::{locate, LocateOptions, MismatchMap, Regime};
use super::mechanisms::{EPS_V, RATIO};
use super::model::ExtendedModel;
use super::procedure::{diagnose, DiagnoseOptions, Verdict};
use super::rank::{rank, RankOptions};
use super::report;
use super::standin::{StandinModel, StandinParams};
use super::synth::{make_twin, Hidden, Twin, TwinNoise};
use super::twin_suite::SuiteLayout;

fn twin(layout: SuiteLayout, hidden: &[(&str, &[f64])], seed: u64) -> (StandinModel, Twin) {
    let m = StandinModel::new(layout.layout()).unwrap();
    let h: Vec<Hidden> = hidden
        .iter()
        .map(|(n, v)| Hidden {
            mechanism: n.to_string(),
            values: v.to_vec(),
        })
        .collect();
    let t = make_twin(
        &m,
        &StandinParams::toyoura_like().to_vec(),
        &h,
        &TwinNoise::recording_gaussian(),
        seed,
    )
    .unwrap();
    (m, t)
}

fn calibrated(m: &StandinModel, t: &Twin) -> Ensemble {
    let base = ExtendedModel::new(m, &[]).unwrap();
    calibrate(
        &base,
        &StandinModel::base_prior(),
        &t.observed,
        &vec![false; t.layout.n_rows()],
        &t.noise.frozen(),
        &CalibrationOptions::default(),
        &[],
    )
    .unwrap()
}

fn map_of(m: &StandinModel, t: &Twin, e: &Ensemble) -> MismatchMap {
    locate(
        e,
        &t.observed,
        &t.noise.frozen(),
        m.layout(),
        &LocateOptions::default(),
    )
    .unwrap()
}

/// The whole loop on a stand-in twin (the base calibrated here), rows `masked` left out.
fn diagnose_twin(
    m: &StandinModel,
    t: &Twin,
    masked: &[bool],
    opts: &DiagnoseOptions,
) -> super::procedure::Diagnosis {
    diagnose(
        m,
        &StandinModel::base_prior(),
        &t.observed,
        masked,
        &t.noise.frozen(),
        None,
        opts,
    )
    .unwrap()
}

#[test]
fn gate_passes_base_twins_and_flags_a_mechanism_twin() {
    for seed in [21, 22] {
        let (m, t) = twin(SuiteLayout::OneStress, &[], seed);
        let e = calibrated(&m, &t);
        let g = gate(
            &e,
            &t.observed,
            &t.noise.frozen(),
            m.layout(),
            &GateOptions::default(),
        )
        .unwrap();
        assert!(
            g.passed,
            "seed {seed}: {:?}",
            g.checks.iter().filter(|c| c.flagged).collect::<Vec<_>>()
        );
        assert!(g.rmse_noise_units.iter().all(|r| (0.8..1.2).contains(r)));
    }
    let (m, t) = twin(SuiteLayout::OneStress, &[("localisation", &[0.4, 5.0])], 21);
    let e = calibrated(&m, &t);
    let g = gate(
        &e,
        &t.observed,
        &t.noise.frozen(),
        m.layout(),
        &GateOptions::default(),
    )
    .unwrap();
    assert!(!g.passed);
    // The base fit still looks good by eye: under twice the noise.
    assert!(
        g.rmse_noise_units.iter().all(|r| *r < 2.0),
        "{:?}",
        g.rmse_noise_units
    );
}

#[test]
fn map_flags_the_regime_the_mechanism_acts_in() {
    // Localisation: eps_v after the peak.
    let (m, t) = twin(SuiteLayout::OneStress, &[("localisation", &[0.4, 5.0])], 31);
    let e = calibrated(&m, &t);
    let map = map_of(&m, &t, &e);
    let flagged: Vec<_> = map.flagged().collect();
    assert!(!flagged.is_empty());
    let post_peak_v = flagged
        .iter()
        .filter(|b| b.regime == Regime::PostPeak && b.observable == EPS_V)
        .count();
    assert!(post_peak_v >= 1, "{:?}", map.flagged_keys());
    assert!(
        flagged.iter().all(|b| b.regime >= Regime::DilationToPeak),
        "{:?}",
        map.flagged_keys()
    );
    // A stiffer start: the stress ratio of the small-strain regime, recording above model.
    let (m, t) = twin(SuiteLayout::OneStress, &[("start_stiffness", &[0.3])], 31);
    let e = calibrated(&m, &t);
    let map = map_of(&m, &t, &e);
    let small = map
        .flagged()
        .find(|b| b.regime == Regime::SmallStrain && b.observable == RATIO)
        .unwrap_or_else(|| panic!("{:?}", map.flagged_keys()));
    assert!(small.bias > 0.0 && small.bias_sd > 1.0);
    // Edges in loading order inside the segment.
    let e0 = map.edges[0];
    assert!(e0[0] <= e0[1] && e0[1] <= e0[2] && e0[2] <= 100);
}

#[test]
fn ranking_picks_the_hidden_mechanism_on_clear_twins() {
    let cases: [(&str, &[f64]); 4] = [
        ("localisation", &[0.4, 5.0]),
        ("start_stiffness", &[0.25]),
        ("membrane", &[0.25]),
        ("cohesion", &[8.0]),
    ];
    for (name, values) in cases {
        let (m, t) = twin(SuiteLayout::TwoStress, &[(name, values)], 41);
        let e = calibrated(&m, &t);
        let map = map_of(&m, &t, &e);
        let r = rank(
            &m,
            &e,
            &t.observed,
            &t.noise.frozen(),
            &map,
            &RankOptions::default(),
        )
        .unwrap();
        let lead = r.leader().unwrap_or_else(|| panic!("{name}: no leader"));
        assert_eq!(lead.mechanism, name, "{:?}", r.candidates);
        assert!(lead.sign_ok && lead.score > lead.dim as f64 * (r.n_cells as f64).ln());
        // The estimate is near the hidden amplitude (within a factor 2).
        assert!(
            lead.estimate[0] > 0.5 * values[0] && lead.estimate[0] < 2.0 * values[0],
            "{name}: estimate {:?} vs {values:?}",
            lead.estimate
        );
        assert!(r.ambiguous.is_none());
    }
}

#[test]
fn loop_extends_a_mechanism_twin_and_stops_on_a_base_twin() {
    let opts = DiagnoseOptions::default();
    let (m, t) = twin(SuiteLayout::TwoStress, &[("membrane", &[0.25])], 51);
    let masked = vec![false; t.layout.n_rows()];
    let run = || diagnose_twin(&m, &t, &masked, &opts);
    let d = run();
    assert_eq!(d.verdict, Verdict::Extended);
    assert_eq!(d.added, vec!["membrane".to_string()]);
    assert!(d.ln_bayes_factor > 3.0);
    assert!(d.residual_energy_after < d.residual_energy_before);
    let ext = &d.rounds[0].tried[0];
    assert!(ext.accepted && ext.excess_energy_drop >= 0.5);
    let p = &ext.added_params[0];
    assert!(p.q025 <= 0.25 && 0.25 <= p.q975, "{p:?}");
    // Deterministic: the same inputs give the same bits.
    assert_eq!(run(), d);

    let r = report::build(&d, &t.layout);
    let json: serde_json::Value = serde_json::from_str(&r.to_json().unwrap()).unwrap();
    for key in [
        "verdict",
        "candidates",
        "mechanism_added",
        "ln_bayes_factor",
        "residual_energy_before",
        "residual_energy_after",
    ] {
        assert!(json.get(key).is_some(), "missing key {key}");
    }
    assert_eq!(json["verdict"], "extended");
    assert_eq!(json["mechanism_added"], "membrane");
    assert!(json["candidates"]
        .as_array()
        .is_some_and(|c| !c.is_empty() && c.len() <= 3));
    assert!(r.text().contains("membrane"));

    let (m, t) = twin(SuiteLayout::TwoStress, &[], 52);
    let d = diagnose_twin(&m, &t, &masked, &opts);
    assert_eq!(d.verdict, Verdict::NoDiscrepancy);
    assert!(d.added.is_empty() && d.rounds.len() == 1);
    let r = report::build(&d, &t.layout);
    assert!(r
        .summary
        .contains("No detectable discrepancy at this noise level"));
    assert_eq!(r.ln_bayes_factor, None);
}

#[test]
fn bad_inputs_are_refused_with_errors() {
    let (m, t) = twin(SuiteLayout::OneStress, &[], 61);
    let base = ExtendedModel::new(&m, &[]).unwrap();
    let noise = t.noise.frozen();
    let prior = StandinModel::base_prior();
    let opts = CalibrationOptions::default();
    let short = &t.observed[..50];
    assert!(calibrate(&base, &prior, short, &[false; 100], &noise, &opts, &[]).is_err());
    assert!(calibrate(&base, &prior, &t.observed, &[true; 100], &noise, &opts, &[]).is_err());
    let mut nan = t.observed.clone();
    nan[3][0] = f64::NAN;
    assert!(calibrate(&base, &prior, &nan, &[false; 100], &noise, &opts, &[]).is_err());
    let bad_noise = super::noise::FrozenNoise {
        ratio_sd: 0.0,
        eps_v_sd: 0.001,
    };
    assert!(calibrate(
        &base,
        &prior,
        &t.observed,
        &[false; 100],
        &bad_noise,
        &opts,
        &[]
    )
    .is_err());
    let few = CalibrationOptions {
        particles: 10,
        ..CalibrationOptions::default()
    };
    assert!(calibrate(&base, &prior, &t.observed, &[false; 100], &noise, &few, &[]).is_err());
}

#[test]
fn extension_calibrated_at_one_stress_predicts_the_other_better() {
    use super::calibrate::extended_prior;
    use super::extend::prediction_check;
    use super::layout::TestLayout;
    let hidden: [(&str, &[f64]); 1] = [("localisation", &[0.4, 5.0])];
    let (m02, t02) = twin(SuiteLayout::OneStress, &hidden, 71);
    let m05 = StandinModel::new(TestLayout::single(0.5e6, 0.001, 100)).unwrap();
    let h = [Hidden {
        mechanism: "localisation".into(),
        values: vec![0.4, 5.0],
    }];
    let truth = StandinParams::toyoura_like().to_vec();
    let t05 = make_twin(&m05, &truth, &h, &TwinNoise::recording_gaussian(), 72).unwrap();
    let noise = t02.noise.frozen();
    let base = calibrated(&m02, &t02);
    let ext02 = ExtendedModel::new(&m02, &["localisation"]).unwrap();
    let prior = extended_prior(&StandinModel::base_prior(), &ext02).unwrap();
    let ext = calibrate(
        &ext02,
        &prior,
        &t02.observed,
        &[false; 100],
        &noise,
        &CalibrationOptions::default(),
        &[],
    )
    .unwrap();
    assert!(ext.log_evidence - base.log_evidence > 3.0);
    let base05 = ExtendedModel::new(&m05, &[]).unwrap();
    let ext05 = ExtendedModel::new(&m05, &["localisation"]).unwrap();
    let check = prediction_check(&base05, &base, &ext05, &ext, &t05.observed, &noise).unwrap();
    assert!(check.improved, "{check:?}");
    assert!(check.energy_extended < 0.8 * check.energy_base, "{check:?}");
}

#[test]
fn stored_trajectories_extend_without_rerun_and_agree_with_a_rerun() {
    use super::calibrate::extended_prior;
    use super::stored::{calibrate_stored, StoredOptions};
    let (m, t) = twin(SuiteLayout::TwoStress, &[("membrane", &[0.25])], 81);
    let noise = t.noise.frozen();
    let n = t.layout.n_rows();
    let base = calibrated(&m, &t);
    let stored = calibrate_stored(
        &base,
        &t.layout,
        &["membrane"],
        &t.observed,
        &noise,
        &StoredOptions::default(),
    )
    .unwrap();
    assert_eq!(stored.n_model_runs, 0);
    let ext = ExtendedModel::new(&m, &["membrane"]).unwrap();
    let prior = extended_prior(&StandinModel::base_prior(), &ext).unwrap();
    let rerun = calibrate(
        &ext,
        &prior,
        &t.observed,
        &vec![false; n],
        &noise,
        &CalibrationOptions::default(),
        &[],
    )
    .unwrap();
    let (bf_stored, bf_rerun) = (
        stored.log_evidence - base.log_evidence,
        rerun.log_evidence - base.log_evidence,
    );
    assert!(bf_stored > 3.0, "stored ln BF {bf_stored}");
    // The stored path holds the base parameters at their base-posterior draws, so it can
    // only fall short of a full recalibration, by a bounded amount here.
    assert!(bf_stored <= bf_rerun + 2.0, "{bf_stored} vs {bf_rerun}");
    // Reweighting cannot move the base parameters off their (biased) base posterior, so the
    // stored estimate points the right way but falls short of the hidden 0.25 % when the base
    // had absorbed part of it: a screening step, the rerun gives the final numbers.
    let pos = |e: &Ensemble| {
        e.param_names
            .iter()
            .position(|p| p == "membrane.pct")
            .unwrap()
    };
    let (est, est_rerun) = (stored.mean()[pos(&stored)], rerun.mean()[pos(&rerun)]);
    println!(
        "membrane: stored ln BF {bf_stored:.1} est {est:.3}; rerun ln BF {bf_rerun:.1} est {est_rerun:.3}"
    );
    assert!(
        est > 0.02 && est <= est_rerun + 0.02,
        "{est} vs {est_rerun}"
    );
    // Model-level mechanisms cannot ride on stored trajectories.
    assert!(calibrate_stored(
        &base,
        &t.layout,
        &["cohesion"],
        &t.observed,
        &noise,
        &StoredOptions::default()
    )
    .is_err());

    // The loop in DEM mode: an end artefact found and handled without a rerun.
    let (m, t) = twin(SuiteLayout::TwoStress, &[("end_artefact", &[15.0])], 82);
    let opts = DiagnoseOptions {
        rerun_base: false,
        ..DiagnoseOptions::default()
    };
    let d = diagnose_twin(&m, &t, &vec![false; n], &opts);
    assert_eq!(d.verdict, Verdict::Extended, "{:?}", d.rounds[0].tried);
    assert_eq!(d.added, vec!["end_artefact".to_string()]);
    assert!(report::build(&d, &t.layout)
        .summary
        .contains("mask those last"));
}

#[test]
fn unexplained_flag_at_one_stress_ends_ambiguous_and_asks_for_another_stress() {
    // Cohesion at one stress is absorbed by the friction; in this twin the gate still flags
    // (noise), no candidate has support, and the loop must not add anything.
    let (m, t) = twin(SuiteLayout::OneStress, &[("cohesion", &[8.0])], 200_003);
    let d = diagnose_twin(
        &m,
        &t,
        &[false; 100],
        &super::twin_suite::SuiteOptions::reduced().diagnose,
    );
    assert!(!d.rounds[0].gate.passed);
    assert_eq!(d.verdict, Verdict::Ambiguous);
    assert!(d.added.is_empty());
    let c = d
        .confounded
        .iter()
        .find(|c| c.mechanism == "cohesion")
        .unwrap();
    assert!(c.absorbed_fraction > 0.99, "{c:?}");
    let r = report::build(&d, &t.layout);
    assert!(
        r.summary.contains("add a test at another confining stress"),
        "{}",
        r.summary
    );
}

#[test]
fn confounded_pair_ties_at_one_stress_and_a_second_stress_resolves_it() {
    // Debonding (80 kPa from 5 %) is localisation with band fraction 0.4 at 0.2 MPa: the gate
    // flags, the two explain the residual equally well, and the loop asks for another stress.
    let opts = super::twin_suite::SuiteOptions::reduced().diagnose;
    let hidden: [(&str, &[f64]); 1] = [("debonding", &[80.0, 5.0])];
    let run = |layout: SuiteLayout| {
        let (m, t) = twin(layout, &hidden, 61);
        let masked = vec![false; t.layout.n_rows()];
        let d = diagnose_twin(&m, &t, &masked, &opts);
        (d, t)
    };
    let (d, t) = run(SuiteLayout::OneStress);
    assert!(!d.rounds[0].gate.passed);
    assert_eq!(d.verdict, Verdict::Ambiguous, "{:?}", d.rounds[0].ranking);
    assert!(d.added.is_empty());
    let (a, b) = d.ambiguous_between.clone().unwrap();
    let mut pair = [a.as_str(), b.as_str()];
    pair.sort_unstable();
    assert_eq!(pair, ["debonding", "localisation"]);
    let ranking = d.rounds[0].ranking.as_ref().unwrap();
    let score = |name: &str| {
        ranking
            .candidates
            .iter()
            .find(|c| c.mechanism == name)
            .map(|c| c.score)
            .unwrap()
    };
    assert!((score("debonding") - score("localisation")).abs() < 1e-6 * score("debonding"));
    // Both verify, and their evidences agree within the tie margin.
    let tried = &d.rounds[0].tried;
    assert_eq!(tried.len(), 2, "{tried:?}");
    assert!(tried.iter().all(|e| e.accepted && e.ln_bayes_factor > 3.0));
    assert!((tried[0].ln_bayes_factor - tried[1].ln_bayes_factor).abs() < 1.0);
    let r = report::build(&d, &t.layout);
    assert!(
        r.summary.contains("explain the mismatch equally well")
            && r.summary.contains("add a test at another confining stress"),
        "{}",
        r.summary
    );
    // With the 0.5 MPa test the destructured share falls to 0.16 and debonding is added.
    let (d, _) = run(SuiteLayout::TwoStress);
    assert_eq!(d.verdict, Verdict::Extended, "{:?}", d.rounds[0].ranking);
    assert_eq!(d.added, vec!["debonding".to_string()]);
    assert!(d.ln_bayes_factor > 3.0);
}

/// A stand-in that diagnose does not rerun, recalibrated through a port instead (as the DEM
/// is through its stage pipeline): the port's ensemble comes back with its parameters in
/// another order, and is put in the extended model's.
struct PortedStandin<'a> {
    inner: &'a StandinModel,
    observed: &'a [Vec<f64>],
    noise: super::noise::FrozenNoise,
    calls: std::sync::Mutex<Vec<Vec<String>>>,
}

impl super::model::DiagnosableModel for PortedStandin<'_> {
    fn base_param_names(&self) -> Vec<String> {
        self.inner.base_param_names()
    }
    fn layout(&self) -> &super::layout::TestLayout {
        self.inner.layout()
    }
    fn supports(&self, name: &str) -> bool {
        self.inner.supports(name)
    }
    fn recalibration_port(&self) -> Option<&dyn super::extend::RecalibrationPort> {
        Some(self)
    }
    fn simulate_model(
        &self,
        theta: &[f64],
        terms: &[(&str, &[f64])],
    ) -> Result<Vec<Vec<f64>>, super::DiagnoseError> {
        self.inner.simulate_model(theta, terms)
    }
}

impl super::extend::RecalibrationPort for PortedStandin<'_> {
    fn recalibrate(&self, mechanisms: &[&str]) -> Result<Ensemble, super::DiagnoseError> {
        self.calls
            .lock()
            .unwrap()
            .push(mechanisms.iter().map(|s| s.to_string()).collect());
        let ext = ExtendedModel::new(self.inner, mechanisms)?;
        let prior = super::calibrate::extended_prior(&StandinModel::base_prior(), &ext)?;
        let e = calibrate(
            &ext,
            &prior,
            self.observed,
            &vec![false; self.observed.len()],
            &self.noise,
            &CalibrationOptions::default(),
            &[],
        )?;
        let mut reversed = e.param_names.clone();
        reversed.reverse();
        e.in_param_order(&reversed)
    }
}

#[test]
fn a_model_level_mechanism_is_recalibrated_through_the_port() {
    use super::model::DiagnosableModel;
    let (m, t) = twin(SuiteLayout::TwoStress, &[("cohesion", &[8.0])], 91);
    let masked = vec![false; t.layout.n_rows()];
    let opts = DiagnoseOptions {
        rerun_base: false,
        ..DiagnoseOptions::default()
    };
    let base = calibrated(&m, &t);
    let ported = PortedStandin {
        inner: &m,
        observed: &t.observed,
        noise: t.noise.frozen(),
        calls: Default::default(),
    };
    let run = |model: &dyn DiagnosableModel| {
        diagnose(
            model,
            &StandinModel::base_prior(),
            &t.observed,
            &masked,
            &t.noise.frozen(),
            Some(base.clone()),
            &opts,
        )
        .unwrap()
    };
    let d = run(&ported);
    assert_eq!(d.verdict, Verdict::Extended, "{:?}", d.rounds[0].tried);
    assert_eq!(d.added, vec!["cohesion".to_string()]);
    assert_eq!(
        ported.calls.lock().unwrap()[0],
        vec!["cohesion".to_string()]
    );
    assert!(d.ln_bayes_factor > 3.0);
    // Back in the extended model's order, base parameters first.
    let names = ExtendedModel::new(&m, &["cohesion"]).unwrap().param_names();
    assert_eq!(d.final_ensemble.param_names, names);
    let p = &d.rounds[0].tried[0].added_params[0];
    assert!(p.q025 <= 8.0 && 8.0 <= p.q975, "{p:?}");
    // Without a port, a model diagnose does not rerun never tries a model-level mechanism.
    let d = run(&m);
    assert!(!d.added.iter().any(|a| a == "cohesion"), "{:?}", d.added);
    assert!(d
        .rounds
        .iter()
        .all(|r| r.tried.iter().all(|e| e.mechanism != "cohesion")));
}

/// A stand-in that cannot run one model-level term (as the DEM cannot prepare a specimen its
/// material cannot reach).
struct CannotRun<'a> {
    inner: &'a StandinModel,
    term: &'static str,
}

impl super::model::DiagnosableModel for CannotRun<'_> {
    fn base_param_names(&self) -> Vec<String> {
        self.inner.base_param_names()
    }
    fn layout(&self) -> &super::layout::TestLayout {
        self.inner.layout()
    }
    fn supports(&self, name: &str) -> bool {
        self.inner.supports(name)
    }
    fn simulate_model(
        &self,
        theta: &[f64],
        terms: &[(&str, &[f64])],
    ) -> Result<Vec<Vec<f64>>, super::DiagnoseError> {
        if terms.iter().any(|(n, _)| *n == self.term) {
            return Err(super::DiagnoseError::Model(format!(
                "{} cannot be run here",
                self.term
            )));
        }
        self.inner.simulate_model(theta, terms)
    }
}

#[test]
fn a_candidate_the_model_cannot_run_is_left_out_with_its_reason_and_the_diagnosis_goes_on() {
    let (m, t) = twin(SuiteLayout::TwoStress, &[("cohesion", &[8.0])], 91);
    let masked = vec![false; t.layout.n_rows()];
    let model = CannotRun {
        inner: &m,
        term: "crushing",
    };
    let d = diagnose(
        &model,
        &StandinModel::base_prior(),
        &t.observed,
        &masked,
        &t.noise.frozen(),
        Some(calibrated(&m, &t)),
        &DiagnoseOptions::default(),
    )
    .unwrap();
    assert_eq!(d.verdict, Verdict::Extended, "{:?}", d.rounds[0].ranking);
    assert_eq!(d.added, vec!["cohesion".to_string()]);
    let ranking = d.rounds[0].ranking.as_ref().unwrap();
    assert_eq!(
        ranking.not_run,
        vec![(
            "crushing".to_string(),
            "crushing cannot be run here".to_string()
        )]
    );
    assert!(ranking.candidates.iter().all(|c| c.mechanism != "crushing"));
    let r = report::build(&d, &t.layout);
    assert!(r.text().contains("not run: crushing"), "{}", r.text());
}
