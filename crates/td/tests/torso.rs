//! MAK-TD on learnt features: the torso's refit against the recursion (a frozen torso's refit
//! changes nothing), refits on a learning torso, and snapshots across a refit.

#[path = "../../../tests/common/torso_stream.rs"]
mod torso_stream;
use torso_stream::{col, rel};

use makrl_core::SeedTree;
use makrl_td::{
    BlockFeatures, Estimator, FeatureKind, HEAD_REFIT_DIAGNOSTIC, MakTd, MakTdParams, PosteriorNoise, RefitTarget,
    TORSO_TD_LOSS_DIAGNOSTIC, ThetaEstimate, TorsoConfig,
};
use rand::SeedableRng;

fn params(torso: TorsoConfig, beta: f64) -> MakTdParams {
    MakTdParams::principled_torso()
        .gamma(0.9)
        .estimator(Estimator::Posterior { r: 1000.0, forgetting: beta, noise: PosteriorNoise::Bank })
        .r_candidates(vec![4.0])
        .features(FeatureKind::Torso(torso))
        .check()
        .unwrap()
}

const NAMES: [&str; 3] = [HEAD_REFIT_DIAGNOSTIC, TORSO_TD_LOSS_DIAGNOSTIC, makrl_kalman::SKIPPED_STEP_DIAGNOSTIC];

fn drive(learner: &mut MakTd, rng: &mut rand_pcg::Pcg64, steps: usize) -> Vec<(usize, &'static str)> {
    torso_stream::drive(learner, rng, steps, &NAMES)
}

fn posterior(l: &MakTd) -> &makrl_kalman::LstdPosterior {
    match l.theta() {
        ThetaEstimate::Posterior(p) => p,
        _ => unreachable!(),
    }
}

#[test]
fn a_frozen_torsos_refit_reproduces_the_recursion() {
    // the torso never trains (its warm-up is longer than the run), so the refit's features
    // are those the recursion saw; with the recorded bootstrap actions and a constant noise
    // level the batch posterior is the recursion's (test R2)
    for beta in [1.0, 0.99] {
        let frozen =
            TorsoConfig { learning_starts: 100_000, refit_target: RefitTarget::Recorded, ..TorsoConfig::default() };
        let mut learner = MakTd::new(params(frozen, beta), 2, 4, SeedTree::new(11)).unwrap();
        assert_eq!(learner.features().len(), 2 * 33);
        let seen = drive(&mut learner, &mut rand_pcg::Pcg64::seed_from_u64(5), 300);
        assert!(seen.is_empty(), "no torso step, refit or skipped step: {seen:?}");
        let mut refitted = learner.clone();
        assert!(refitted.refit_from_replay().unwrap());
        let (a, b) = (posterior(&learner), posterior(&refitted));
        for (what, e) in [
            ("θ̂", rel(&col(b.mean()), &col(a.mean()))),
            ("P", rel(b.gain_matrix(), a.gain_matrix())),
            ("C", rel(&b.meat().meat(), &a.meat().meat())),
            ("Σ", rel(&b.covariance(), &a.covariance())),
        ] {
            assert!(e < 1e-9, "β = {beta}: {what} differs by {e:e} of its largest entry");
        }
    }
}

#[test]
fn a_learning_torso_is_refitted_at_episode_ends() {
    let cfg = TorsoConfig { learning_starts: 64, refit_every: 200, replay_capacity: 1000, ..TorsoConfig::default() };
    let mut learner = MakTd::new(params(cfg, 1.0), 3, 4, SeedTree::new(2)).unwrap();
    let head_before = learner.features().torso().unwrap().net().clone();
    let seen = drive(&mut learner, &mut rand_pcg::Pcg64::seed_from_u64(8), 1000);
    let refits: Vec<usize> = seen.iter().filter(|(_, n)| *n == HEAD_REFIT_DIAGNOSTIC).map(|(k, _)| *k).collect();
    // at the first episode end ≥ 200 transitions after the start or the last refit
    assert_eq!(refits, [221, 443, 665, 887], "{seen:?}");
    assert!(seen.iter().any(|(k, n)| *n == TORSO_TD_LOSS_DIAGNOSTIC && *k == 63));
    assert!(!seen.iter().any(|(k, n)| *n == TORSO_TD_LOSS_DIAGNOSTIC && *k < 63));
    assert_ne!(learner.features().torso().unwrap().net(), &head_before);
    makrl_core::validate_state(&learner).unwrap();
    // the refitted head is the batch posterior of its replay on the torso it now reads: a
    // second refit at once changes nothing but the torso's training since (none here)
    let mut again = learner.clone();
    again.refit_from_replay().unwrap();
    let (a, b) = (posterior(&learner), posterior(&again));
    // the online torso trained after the last refit (at 887), so the features differ now
    assert!(rel(&col(b.mean()), &col(a.mean())) > 0.0);
}

#[test]
fn a_saved_torso_learner_continues_identically_across_a_refit() {
    let cfg = TorsoConfig { learning_starts: 64, refit_every: 150, replay_capacity: 500, ..TorsoConfig::default() };
    let mut a = MakTd::new(params(cfg, 1.0), 3, 4, SeedTree::new(4)).unwrap();
    drive(&mut a, &mut rand_pcg::Pcg64::seed_from_u64(1), 120);
    let bytes = makrl_snapshot::write("test", 1, &(), &a).unwrap();
    let (_, mut b): ((), MakTd) = makrl_snapshot::read(&bytes, "test", 1).unwrap();
    makrl_core::validate_state(&b).unwrap();
    let (sa, sb) = (
        drive(&mut a, &mut rand_pcg::Pcg64::seed_from_u64(3), 300),
        drive(&mut b, &mut rand_pcg::Pcg64::seed_from_u64(3), 300),
    );
    assert_eq!(sa, sb);
    assert!(sa.iter().any(|(_, n)| *n == HEAD_REFIT_DIAGNOSTIC));
    assert_eq!(a.theta().mean(), b.theta().mean());
    assert_eq!(makrl_snapshot::write("test", 1, &(), &a).unwrap(), makrl_snapshot::write("test", 1, &(), &b).unwrap());
}

#[test]
fn torso_settings_the_refit_cannot_serve_are_refused() {
    let kalman = MakTdParams::principled_torso().estimator(Estimator::Kalman).check().unwrap_err();
    assert!(kalman.to_string().contains("estimator"), "{kalman}");
    let random = MakTdParams::principled_torso().theta0(makrl_core::Theta0::SampleFromPrior).check().unwrap_err();
    assert!(random.to_string().contains("theta0"), "{random}");
    let lstd = MakTdParams::principled_torso()
        .estimator(Estimator::Instrumental { r: 100.0 })
        .action_rule(makrl_core::ActionRule::constant_epsilon(0.1))
        .q_theta(1e-4)
        .check()
        .unwrap_err();
    assert!(lstd.to_string().contains("q_theta"), "{lstd}");
    let wide = TorsoConfig { hidden: vec![64, 512], ..TorsoConfig::default() };
    assert!(MakTdParams::principled_torso().features(FeatureKind::Torso(wide)).check().is_err());
}
