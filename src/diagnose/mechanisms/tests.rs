//! Each mechanism: its null value reproduces the base model exactly, and its signature has the
//! sign and shape its physics says.

use super::*;
use crate::diagnose::layout::TestLayout;
use crate::diagnose::model::DiagnosableModel;
use crate::diagnose::standin::{StandinModel, StandinParams};

fn base() -> (StandinModel, Vec<f64>, Vec<Vec<f64>>) {
    let m = StandinModel::new(TestLayout::toyoura_02()).unwrap();
    let theta = StandinParams::toyoura_like().to_vec();
    let h = m.simulate_model(&theta, &[]).unwrap();
    (m, theta, h)
}

fn measured(name: &str, phi: &[f64]) -> Vec<Vec<f64>> {
    let (m, _, mut h) = base();
    find(name)
        .unwrap()
        .apply_measurement(phi, m.layout(), &mut h)
        .unwrap();
    h
}

fn peak_step(h: &[Vec<f64>]) -> usize {
    (0..h.len())
        .max_by(|&a, &b| h[a][RATIO].total_cmp(&h[b][RATIO]))
        .unwrap()
}

#[test]
fn every_null_value_reproduces_the_base_model_exactly() {
    let (m, theta, h) = base();
    for mech in catalogue() {
        if mech.level() == Level::Model && !m.supports(mech.name()) {
            continue; // a DEM-only mechanism (bonds)
        }
        let null = mech.null_values();
        assert!(mech.is_null(&null), "{}", mech.name());
        check_values(mech, &null).unwrap();
        let out = match mech.level() {
            Level::Measurement => {
                let mut x = h.clone();
                mech.apply_measurement(&null, m.layout(), &mut x).unwrap();
                x
            }
            Level::Model => m.simulate_model(&theta, &[(mech.name(), &null)]).unwrap(),
        };
        assert_eq!(
            out,
            h,
            "{} at its null value changed the history",
            mech.name()
        );
    }
}

#[test]
fn catalogue_is_consistent() {
    let names: Vec<&str> = catalogue().iter().map(|m| m.name()).collect();
    for (i, n) in names.iter().enumerate() {
        assert_eq!(catalogue_index(n), i);
        assert!(!names[..i].contains(n), "duplicate {n}");
        let m = find(n).unwrap();
        let params = m.params();
        assert!(
            !params.is_empty() && params.len() <= 2,
            "{n}: 1-2 parameters"
        );
        let amplitudes = params
            .iter()
            .filter(|p| matches!(p.role, ParamRole::Amplitude { .. }))
            .count();
        assert_eq!(amplitudes, 1, "{n}: one amplitude parameter");
        for p in &params {
            assert!(
                p.lower <= p.null_value && p.null_value <= p.upper,
                "{n}.{}",
                p.name
            );
            match &p.role {
                ParamRole::Amplitude { probe } => {
                    assert!(*probe != p.null_value && *probe >= p.lower && *probe <= p.upper)
                }
                ParamRole::Shape { grid } => {
                    assert!(grid.iter().all(|g| *g >= p.lower && *g <= p.upper))
                }
            }
        }
        let plaus = m.plausibility(&TestLayout::toyoura_02());
        assert!(plaus > 0.0 && plaus < 1.0);
    }
    assert!(find("nonsense").is_err());
    let m = find("compliance").unwrap();
    assert!(check_values(m, &[-1.0]).is_err());
    assert!(check_values(m, &[1.0, 2.0]).is_err());
    assert!(check_values(m, &[f64::NAN]).is_err());
    let (s, _, mut h) = base();
    assert!(find("cohesion")
        .unwrap()
        .apply_measurement(&[1.0], s.layout(), &mut h)
        .is_err());
}

#[test]
fn compliance_softens_the_start_and_reads_the_specimen_at_eps_minus_q_over_k() {
    let (m, _, h) = base();
    let c_per_gpa = 3.0;
    let out = measured("compliance", &[c_per_gpa]);
    let seg = &m.layout().segments[0];
    let peak = peak_step(&h);
    for k in 0..peak {
        assert!(out[k][RATIO] < h[k][RATIO], "step {}: not softer", k + 1);
    }
    // Each measured point lies on the base curve at the specimen strain eps - q/K_m.
    let (eps_a, ratio, eps_v) = with_origin(&h, seg.axial_strain_step);
    for (j, row) in out.iter().enumerate().take(60) {
        let eps_meas = (j + 1) as f64 * seg.axial_strain_step;
        let specimen = eps_meas - (row[RATIO] - 1.0) * seg.confining_pa * c_per_gpa * 1e-9;
        let k = eps_a.iter().rposition(|e| *e <= specimen).unwrap();
        let t = (specimen - eps_a[k]) / (eps_a[k + 1] - eps_a[k]);
        let r = ratio[k] + t * (ratio[k + 1] - ratio[k]);
        let v = eps_v[k] + t * (eps_v[k + 1] - eps_v[k]);
        assert!(
            (r - row[RATIO]).abs() < 1e-9,
            "step {}: {r} vs {}",
            j + 1,
            row[RATIO]
        );
        assert!((v - row[EPS_V]).abs() < 1e-12);
    }
    // Twice the compliance, a larger effect at the start.
    let out2 = measured("compliance", &[2.0 * c_per_gpa]);
    assert!(out2[2][RATIO] < out[2][RATIO]);
}

#[test]
fn membrane_offsets_eps_v_by_m_times_the_stress_change() {
    let (_, _, h) = base();
    let out = measured("membrane", &[0.2]);
    for (a, b) in out.iter().zip(&h) {
        assert_eq!(a[RATIO], b[RATIO]);
        let expected = 0.002 * (b[RATIO] - 1.0) / 3.0;
        assert!((a[EPS_V] - b[EPS_V] - expected).abs() < 1e-15);
        assert!(a[EPS_V] > b[EPS_V]);
    }
}

#[test]
fn localisation_leaves_the_pre_onset_alone_then_softens_and_flattens() {
    let (_, _, h) = base();
    let onset_pct = 5.0;
    let out = measured("localisation", &[0.5, onset_pct]);
    let onset_step = (onset_pct / 0.085) as usize; // last step at or before the onset
    for k in 0..onset_step {
        assert_eq!(out[k], h[k], "step {} before onset changed", k + 1);
    }
    let band_ratio = h[99][RATIO];
    for k in onset_step + 1..100 {
        // The ratio moves towards the band's, never past it.
        let (a, b) = (out[k][RATIO], h[k][RATIO]);
        assert!((a - band_ratio).abs() < (b - band_ratio).abs() + 1e-12);
        // The volumetric increment is a fraction (1 - w) of the base one.
        let di = out[k][EPS_V] - out[k - 1][EPS_V];
        let db = h[k][EPS_V] - h[k - 1][EPS_V];
        assert!(di.abs() < db.abs() && di * db > 0.0, "step {}", k + 1);
    }
    // Global eps_v flattens: less dilation at the end.
    assert!(out[99][EPS_V] > h[99][EPS_V] + 0.003);
}

#[test]
fn end_artefact_flattens_only_the_last_steps() {
    let (_, _, h) = base();
    let n = 5.0;
    let out = measured("end_artefact", &[n]);
    for k in 0..95 {
        assert_eq!(out[k], h[k]);
    }
    // Increments taper linearly to zero: 4/5, 3/5, 2/5, 1/5, 0 of the base ones.
    for (j, k) in (95..100).enumerate() {
        let di = out[k][EPS_V] - out[k - 1][EPS_V];
        let db = h[k][EPS_V] - h[k - 1][EPS_V];
        let factor = (4 - j) as f64 / 5.0;
        assert!((di - factor * db).abs() < 1e-15, "step {}", k + 1);
        assert_eq!(out[k][RATIO], h[k][RATIO]);
    }
}

#[test]
fn cohesion_raises_the_ratio_more_at_low_confining_stress() {
    let theta = StandinParams::toyoura_like().to_vec();
    let gain = |pa: f64| {
        let m = StandinModel::new(TestLayout::single(pa, 0.00085, 100)).unwrap();
        let a = m.simulate_model(&theta, &[]).unwrap();
        let b = m.simulate_model(&theta, &[("cohesion", &[10.0])]).unwrap();
        (b[80][RATIO] - a[80][RATIO], b[80][EPS_V] - a[80][EPS_V])
    };
    let (low, low_v) = gain(0.1e6);
    let (high, high_v) = gain(0.5e6);
    assert!(
        low > 0.0 && high > 0.0 && low > 3.0 * high,
        "{low} vs {high}"
    );
    assert_eq!((low_v, high_v), (0.0, 0.0));
}

#[test]
fn crushing_adds_contraction_growing_with_stress_and_lowers_the_peak() {
    let theta = StandinParams::toyoura_like().to_vec();
    let effect = |pa: f64| {
        let m = StandinModel::new(TestLayout::single(pa, 0.00085, 100)).unwrap();
        let a = m.simulate_model(&theta, &[]).unwrap();
        let b = m.simulate_model(&theta, &[("crushing", &[0.05])]).unwrap();
        let peak = |h: &[Vec<f64>]| h[peak_step(h)][RATIO];
        (b[99][EPS_V] - a[99][EPS_V], peak(&a) - peak(&b))
    };
    let (low_c, low_drop) = effect(0.2e6);
    let (high_c, high_drop) = effect(0.8e6);
    assert!(low_c > 0.001 && high_c > 2.0 * low_c, "{low_c} {high_c}");
    assert!(low_drop > 0.0 && high_drop > low_drop);
}

#[test]
fn start_stiffness_changes_the_start_and_fades() {
    let (m, theta, h) = base();
    let stiff = m
        .simulate_model(&theta, &[("start_stiffness", &[0.3])])
        .unwrap();
    let soft = m
        .simulate_model(&theta, &[("start_stiffness", &[-0.3])])
        .unwrap();
    assert!(stiff[0][RATIO] > h[0][RATIO] + 0.1 && soft[0][RATIO] < h[0][RATIO] - 0.1);
    let late = |x: &[Vec<f64>]| (x[99][RATIO] - h[99][RATIO]).abs();
    assert!(late(&stiff) < 0.1 * (stiff[0][RATIO] - h[0][RATIO]));
    assert!(late(&soft) < 0.1 * (h[0][RATIO] - soft[0][RATIO]));
}

#[test]
fn debonding_is_localisation_with_a_share_falling_as_one_over_the_confining_stress() {
    let theta = StandinParams::toyoura_like().to_vec();
    let onset_pct = 5.0;
    let at = |pa: f64, name: &str, phi: &[f64]| {
        let m = StandinModel::new(TestLayout::single(pa, 0.00085, 100)).unwrap();
        let base = m.simulate_model(&theta, &[]).unwrap();
        let mut h = base.clone();
        find(name)
            .unwrap()
            .apply_measurement(phi, m.layout(), &mut h)
            .unwrap();
        (base, h)
    };
    // At 0.2 MPa, 80 kPa of bonds give the response of a band fraction 0.4 (the confound).
    let (base, bonded) = at(0.2e6, "debonding", &[80.0, onset_pct]);
    let (_, band) = at(0.2e6, "localisation", &[0.4, onset_pct]);
    for (a, b) in bonded.iter().zip(&band) {
        assert!((a[RATIO] - b[RATIO]).abs() < 1e-12 && (a[EPS_V] - b[EPS_V]).abs() < 1e-12);
    }
    // Before the onset nothing changes; after it the ratio softens and eps_v flattens.
    let onset_step = (onset_pct / 0.085) as usize;
    assert_eq!(bonded[..onset_step], base[..onset_step]);
    assert!(bonded[99][EPS_V] > base[99][EPS_V] + 0.003);
    let peak = peak_step(&base);
    assert!(bonded[80][RATIO] < base[80][RATIO] && peak < onset_step);
    // At 0.5 MPa the same bonds destructure a share 0.16 only: a band fraction 0.16, and
    // much less than the stress-independent band of 0.4.
    let (base5, bonded5) = at(0.5e6, "debonding", &[80.0, onset_pct]);
    let (_, band5) = at(0.5e6, "localisation", &[0.16, onset_pct]);
    let (_, band5_04) = at(0.5e6, "localisation", &[0.4, onset_pct]);
    for (a, b) in bonded5.iter().zip(&band5) {
        assert!((a[RATIO] - b[RATIO]).abs() < 1e-12 && (a[EPS_V] - b[EPS_V]).abs() < 1e-12);
    }
    let flattening = |h: &[Vec<f64>]| h[99][EPS_V] - base5[99][EPS_V];
    assert!(flattening(&bonded5) > 0.0 && flattening(&bonded5) < 0.5 * flattening(&band5_04));
    // The share is capped.
    assert_eq!(
        debonding::destructured_share(160.0, 0.1e6),
        debonding::MAX_SHARE
    );
}
