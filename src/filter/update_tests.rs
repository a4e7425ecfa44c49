//! Unit tests of the weight update against hand-computed cases.

use super::*;

fn var1() -> Covariance {
    Covariance::Diagonal(vec![1.0])
}

#[test]
fn hand_computed_three_particle_step() {
    // y = 0, predictions 0, 1, 2, variance 1, equal prior weights 1/3:
    // L_i = (2 pi)^-1/2 exp(-d_i^2 / 2), d = 0, 1, 2.
    // z = 1 + e^-0.5 + e^-2 = 1.741865943
    // increment = ln(z / 3) - 0.5 ln(2 pi) = -0.543654880 - 0.918938533 = -1.462593902
    // w = (1, e^-0.5, e^-2) / z = (0.574096993, 0.348207428, 0.077695579)
    // ESS = 1 / sum w^2 = 2.188795074
    let mut s = FilterState::new(3);
    let preds = vec![Some(vec![0.0]), Some(vec![1.0]), Some(vec![2.0])];
    let r = s.assimilate(&preds, &[0.0], &var1()).unwrap();
    let z: f64 = 1.0 + (-0.5f64).exp() + (-2.0f64).exp();
    assert!((z - 1.741_865_943).abs() < 1e-9);
    let inc = (z / 3.0).ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
    assert!((r.log_evidence_increment - inc).abs() < 1e-14);
    assert!((r.log_evidence_increment - (-1.462_593_902)).abs() < 1e-9);
    let w = s.weights();
    for (a, b) in w.iter().zip([0.574_096_993, 0.348_207_428, 0.077_695_579]) {
        assert!((a - b).abs() < 1e-9, "{w:?}");
    }
    assert!((r.ess - 1.0 / w.iter().map(|x| x * x).sum::<f64>()).abs() < 1e-12);
    assert!((r.ess - 2.188_795_074).abs() < 1e-9, "{}", r.ess);
    assert_eq!(r.step, 1);
    assert_eq!(s.step, 1);
    // second step: evidence adds, weights multiply
    let preds2 = vec![Some(vec![1.0]), Some(vec![1.0]), Some(vec![1.0])];
    let r2 = s.assimilate(&preds2, &[1.0], &var1()).unwrap();
    assert!((r2.log_evidence_increment + 0.5 * (2.0 * std::f64::consts::PI).ln()).abs() < 1e-14);
    assert!((r2.log_evidence - (inc + r2.log_evidence_increment)).abs() < 1e-14);
    assert!(s
        .weights()
        .iter()
        .zip(&w)
        .all(|(a, b)| (a - b).abs() < 1e-15));
}

#[test]
fn ess_of_uniform_and_degenerate_weights() {
    let s = FilterState::new(8);
    assert!((s.ess() - 8.0).abs() < 1e-12);
    let s = FilterState::from_log_weights(vec![0.0, f64::NEG_INFINITY, f64::NEG_INFINITY]).unwrap();
    assert!((s.ess() - 1.0).abs() < 1e-15);
    // two equal weights of four: ESS 2
    let s = FilterState::from_log_weights(vec![3.0, 3.0, f64::NEG_INFINITY, f64::NEG_INFINITY])
        .unwrap();
    assert!((s.ess() - 2.0).abs() < 1e-12);
}

#[test]
fn failed_particles_get_zero_weight_and_stay_dead() {
    let mut s = FilterState::new(4);
    let preds = vec![Some(vec![0.0]), None, Some(vec![f64::NAN]), Some(vec![0.5])];
    let r = s.assimilate(&preds, &[0.0], &var1()).unwrap();
    assert_eq!(r.newly_failed, vec![1, 2]);
    assert_eq!(r.n_failed, 2);
    let w = s.weights();
    assert_eq!((w[1], w[2]), (0.0, 0.0));
    assert!((w[0] + w[3] - 1.0).abs() < 1e-15);
    // evidence counts the failed particles' prior mass as zero likelihood
    let ln_n = (2.0 * std::f64::consts::PI).ln() * 0.5;
    let expect = ((1.0 + (-0.125f64).exp()) / 4.0).ln() - ln_n;
    assert!((r.log_evidence_increment - expect).abs() < 1e-14);
    // a dead particle that returns a prediction later stays dead
    let preds = vec![
        Some(vec![0.0]),
        Some(vec![0.0]),
        Some(vec![0.0]),
        Some(vec![0.0]),
    ];
    let r = s.assimilate(&preds, &[0.0], &var1()).unwrap();
    assert!(r.newly_failed.is_empty());
    assert_eq!(s.weights()[1], 0.0);
    assert_eq!(s.failed_at, vec![None, Some(1), Some(1), None]);
    // serde keeps -inf
    let json = serde_json::to_string(&s).unwrap();
    let back: FilterState = serde_json::from_str(&json).unwrap();
    assert_eq!(back, s);
}

#[test]
fn all_failed_is_an_error_and_leaves_the_state() {
    let mut s = FilterState::new(3);
    let before = s.clone();
    let e = s.assimilate(&[None, None, Some(vec![f64::INFINITY])], &[0.0], &var1());
    assert!(matches!(
        e,
        Err(FilterError::AllParticlesFailed {
            step: 1,
            n_particles: 3,
            ..
        })
    ));
    assert_eq!(s, before);
    // one dead earlier, the other two now
    s.assimilate(&[None, Some(vec![0.0]), Some(vec![0.0])], &[0.0], &var1())
        .unwrap();
    let e = s.assimilate(&[Some(vec![0.0]), None, None], &[0.0], &var1());
    assert!(
        matches!(e, Err(FilterError::AllParticlesFailed { step: 2, .. })),
        "{e:?}"
    );
}

#[test]
fn collapse_is_flagged_and_never_nan() {
    let mut s = FilterState::new(3);
    let preds = vec![Some(vec![0.0]), Some(vec![40.0]), Some(vec![-40.0])];
    let r = s.assimilate(&preds, &[0.0], &var1()).unwrap();
    assert!(r.ess_collapsed);
    assert!(r.ess >= 1.0 && r.ess < 1.0 + 1e-12);
    assert!(s.log_weights.iter().all(|l| !l.is_nan()));
    assert!(r.log_evidence.is_finite());
}

#[test]
fn no_underflow_over_a_hundred_far_off_steps() {
    // Every likelihood is ~exp(-5000): linear weights would be 0/0 after the first step.
    let mut s = FilterState::new(3);
    let cov = Covariance::Diagonal(vec![1e-2]);
    for _ in 0..100 {
        let preds = vec![Some(vec![10.0]), Some(vec![10.001]), Some(vec![9.9995])];
        let r = s.assimilate(&preds, &[0.0], &cov).unwrap();
        assert!(r.log_evidence.is_finite() && r.ess.is_finite());
    }
    assert!(s.log_evidence < -400_000.0);
    let w = s.weights();
    assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    // particle 2 (|r| = 9.9995) is the best: d2 differences accumulate over 100 steps
    assert!(w[2] > 0.99, "{w:?}");
}

#[test]
fn masked_steps_change_nothing_but_the_step() {
    let mut s = FilterState::new(2);
    s.assimilate(&[Some(vec![0.0]), Some(vec![1.0])], &[0.0], &var1())
        .unwrap();
    let before = s.clone();
    let r = s.skip_masked();
    assert!(r.masked && r.step == 2 && r.log_evidence_increment == 0.0);
    assert_eq!(s.log_weights, before.log_weights);
    assert_eq!(s.log_evidence, before.log_evidence);
}

#[test]
fn ess_target_scale_hits_the_target_and_is_flagged() {
    let n = 50;
    let preds: Vec<Option<Vec<f64>>> = (0..n).map(|i| Some(vec![i as f64 * 0.1])).collect();
    let mut s = FilterState::new(n);
    let target = EssTarget::new(0.3);
    let r = s
        .assimilate_with(
            &preds,
            &[2.0],
            &Covariance::Diagonal(vec![1e-4]),
            Some(&target),
        )
        .unwrap();
    assert!(r.ess_targeted && r.ess_target_met && s.cov_scaled);
    assert!((r.ess_fraction - 0.3).abs() < 1e-9, "{}", r.ess_fraction);
    assert!(r.cov_scale > 1.0);
    // the same step with the found scale applied by hand gives the same weights
    let mut t = FilterState::new(n);
    t.assimilate(
        &preds,
        &[2.0],
        &Covariance::Diagonal(vec![1e-4 * r.cov_scale]),
    )
    .unwrap();
    for (a, b) in s.log_weights.iter().zip(&t.log_weights) {
        assert!((a - b).abs() < 1e-12);
    }
    // an unreachable target is reported as not met
    let mut u = FilterState::new(n);
    let tight = EssTarget {
        fraction: 0.3,
        min_scale: 1e-6,
        max_scale: 1e-3,
    };
    let r = u
        .assimilate_with(
            &preds,
            &[2.0],
            &Covariance::Diagonal(vec![1e-4]),
            Some(&tight),
        )
        .unwrap();
    assert!(r.ess_targeted && !r.ess_target_met && r.cov_scale == 1e-3);
}

#[test]
fn bad_inputs_are_errors() {
    let mut s = FilterState::new(2);
    assert!(s.assimilate(&[Some(vec![0.0])], &[0.0], &var1()).is_err());
    assert!(s
        .assimilate(&[Some(vec![0.0]), Some(vec![0.0, 1.0])], &[0.0], &var1())
        .is_err());
    assert!(s
        .assimilate(&[Some(vec![0.0]), None], &[f64::NAN], &var1())
        .is_err());
    assert!(s
        .assimilate(
            &[Some(vec![0.0]), None],
            &[0.0],
            &Covariance::Diagonal(vec![0.0])
        )
        .is_err());
    assert!(s
        .assimilate(
            &[Some(vec![0.0]), None],
            &[0.0],
            &Covariance::Diagonal(vec![1.0, 1.0])
        )
        .is_err());
    assert_eq!(s, FilterState::new(2));
    assert!(FilterState::from_log_weights(vec![f64::NEG_INFINITY]).is_err());
    assert!(FilterState::from_log_weights(vec![f64::NAN]).is_err());
}

#[test]
fn validate_accepts_real_states_and_rejects_broken_ones() {
    let mut s = FilterState::new(3);
    s.assimilate(&[Some(vec![0.0]), None, Some(vec![1.0])], &[0.0], &var1())
        .unwrap();
    assert!(s.validate().is_ok());
    let mut b = s.clone();
    b.log_weights[0] += 1.0;
    assert!(b.validate().unwrap_err().to_string().contains("normalised"));
    let mut b = s.clone();
    b.log_weights[1] = -1.0;
    assert!(b.validate().is_err());
    let mut b = s.clone();
    b.failed_at.pop();
    assert!(b.validate().is_err());
    let mut b = s;
    b.log_weights[2] = f64::NAN;
    assert!(b.validate().is_err());
}

#[test]
fn mark_failed_renormalises_and_rejects_total_loss() {
    let mut s = FilterState::new(4);
    s.mark_failed(&[0, 3], 1).unwrap();
    assert_eq!(s.failed_at, vec![Some(1), None, None, Some(1)]);
    assert_eq!(s.n_failed(), 2);
    assert!((s.weights()[1] - 0.5).abs() < 1e-15);
    assert!((s.log_evidence - 0.5f64.ln()).abs() < 1e-15);
    assert!(s.clone().mark_failed(&[1, 2], 1).is_err());
    assert!(s.mark_failed(&[9], 1).is_err());
    // charged now or through zero likelihoods later: the same evidence
    let preds = vec![
        Some(vec![0.0]),
        Some(vec![0.3]),
        Some(vec![-0.2]),
        Some(vec![0.1]),
    ];
    let mut direct = FilterState::new(4);
    let dead = vec![None, preds[1].clone(), preds[2].clone(), None];
    direct.assimilate(&dead, &[0.0], &var1()).unwrap();
    s.assimilate(&preds, &[0.0], &var1()).unwrap();
    assert!((s.log_evidence - direct.log_evidence).abs() < 1e-14);
    assert!(s
        .log_weights
        .iter()
        .zip(&direct.log_weights)
        .all(|(a, b)| a == b || (a - b).abs() < 1e-14));
}
