//! MAK-SR on learnt features: a frozen torso's refit reproduces the recursions, a learning
//! torso is refitted at episode ends with the reward loss in its training, and snapshots
//! continue across refits.

#[path = "../../../tests/common/torso_stream.rs"]
mod torso_stream;
use torso_stream::{col, rel};

use makrl_core::{SeedTree, ValueModel};
use makrl_kalman::faer::Mat;
use makrl_sr::{
    FeatureKind, HEAD_REFIT_DIAGNOSTIC, MakSr, MakSrParams, PosteriorNoise, RefitTarget, SrEstimator,
    TORSO_TD_LOSS_DIAGNOSTIC, TorsoConfig,
};
use rand::SeedableRng;

const NAMES: [&str; 3] = [HEAD_REFIT_DIAGNOSTIC, TORSO_TD_LOSS_DIAGNOSTIC, makrl_kalman::SKIPPED_STEP_DIAGNOSTIC];

fn params(torso: TorsoConfig, beta: f64) -> MakSrParams {
    MakSrParams::principled_torso()
        .gamma(0.9)
        .estimator(SrEstimator::Posterior { r: 1000.0, forgetting: beta, noise: PosteriorNoise::Bank })
        .features(FeatureKind::Torso(torso))
        .check()
        .unwrap()
}

/// Q̂ and Var(Q) at a few states, every action.
fn values(l: &MakSr) -> (Mat<f64>, Mat<f64>) {
    let mut model = l.q_function().clone();
    let (mut q, mut v) = (Mat::zeros(3, 6), Mat::zeros(3, 6));
    for j in 0..6 {
        let s: Vec<f64> = (0..4).map(|i| ((j * 4 + i) as f64 * 0.77).sin() * 1.8).collect();
        let (mut qs, mut vs) = ([0.0; 3], [0.0; 3]);
        model.q_values_and_variances(&s, &mut qs, &mut vs).unwrap();
        for a in 0..3 {
            (q[(a, j)], v[(a, j)]) = (qs[a], vs[a]);
        }
    }
    (q, v)
}

#[test]
fn a_frozen_torsos_refit_reproduces_the_recursions() {
    for beta in [1.0, 0.99] {
        let frozen = TorsoConfig {
            learning_starts: 100_000,
            refit_target: RefitTarget::Recorded,
            reward_loss: 1.0,
            ..TorsoConfig::default()
        };
        let mut learner = MakSr::new(params(frozen, beta), 3, 4, SeedTree::new(11)).unwrap();
        let seen = torso_stream::drive(&mut learner, &mut rand_pcg::Pcg64::seed_from_u64(5), 300, &NAMES);
        assert!(seen.is_empty(), "no torso step, refit or skipped step: {seen:?}");
        let mut refitted = learner.clone();
        assert!(refitted.refit_from_replay().unwrap());
        let ((qa, va), (qb, vb)) = (values(&learner), values(&refitted));
        for (what, e) in [
            ("θ̂", rel(&col(refitted.theta().mean()), &col(learner.theta().mean()))),
            ("P_θ", rel(refitted.theta().cov(), learner.theta().cov())),
            ("M̂", rel(&refitted.sr_mean(), &learner.sr_mean())),
            ("Q", rel(&qb, &qa)),
            ("Var Q", rel(&vb, &va)),
        ] {
            assert!(e < 1e-9, "β = {beta}: {what} differs by {e:e} of its largest entry");
        }
    }
}

#[test]
fn a_learning_torso_is_refitted_and_a_saved_learner_continues_identically() {
    let cfg = TorsoConfig {
        learning_starts: 64,
        refit_every: 200,
        replay_capacity: 1000,
        reward_loss: 1.0,
        ..TorsoConfig::default()
    };
    let mut a = MakSr::new(params(cfg, 1.0), 3, 4, SeedTree::new(2)).unwrap();
    let head_before = a.features().torso().unwrap().net().clone();
    let seen = torso_stream::drive(&mut a, &mut rand_pcg::Pcg64::seed_from_u64(8), 500, &NAMES);
    let refits: Vec<usize> = seen.iter().filter(|(_, n)| *n == HEAD_REFIT_DIAGNOSTIC).map(|(k, _)| *k).collect();
    assert_eq!(refits, [221, 443], "{seen:?}");
    assert!(seen.iter().any(|(k, n)| *n == TORSO_TD_LOSS_DIAGNOSTIC && *k == 63));
    assert_ne!(a.features().torso().unwrap().net(), &head_before);
    makrl_core::validate_state(&a).unwrap();
    let bytes = makrl_snapshot::write("test", 1, &(), &a).unwrap();
    let (_, mut b): ((), MakSr) = makrl_snapshot::read(&bytes, "test", 1).unwrap();
    makrl_core::validate_state(&b).unwrap();
    let sa = torso_stream::drive(&mut a, &mut rand_pcg::Pcg64::seed_from_u64(3), 300, &NAMES);
    let sb = torso_stream::drive(&mut b, &mut rand_pcg::Pcg64::seed_from_u64(3), 300, &NAMES);
    assert_eq!(sa, sb);
    assert!(sa.iter().any(|(_, n)| *n == HEAD_REFIT_DIAGNOSTIC));
    assert_eq!(makrl_snapshot::write("test", 1, &(), &a).unwrap(), makrl_snapshot::write("test", 1, &(), &b).unwrap());
}

#[test]
fn torso_settings_the_refit_cannot_serve_are_refused() {
    for (builder, field) in [
        (MakSrParams::principled_torso().estimator(SrEstimator::Kalman), "estimator"),
        (MakSrParams::principled_torso().sr_target(makrl_sr::SrTarget::NextActionTaken), "sr_target"),
        (MakSrParams::principled_torso().m0(makrl_sr::M0::Identity), "theta0"),
        (MakSrParams::principled_torso().q_theta(1e-4), "q_theta"),
    ] {
        let err = builder.check().unwrap_err().to_string();
        assert!(err.contains(field), "{field}: {err}");
    }
}
