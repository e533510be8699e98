//! MAK-SR on the fixed Fourier basis: on a cycle of fewer states than features the basis
//! represents every function of the state, so the SR's TD fixed point and the reward model
//! give the exact value; and a saved learner continues identically.

use makrl_core::{ActContext, Action, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use makrl_sr::{BlockFeatures, FeatureKind, MakSr, MakSrParams, PosteriorNoise, SrEstimator};

const STATES: usize = 6;
const GAMMA: f64 = 0.9;

fn chain(k: usize) -> [f64; 2] {
    let k = k % STATES;
    [-1.5 + 0.55 * k as f64, 0.8 * (k as f64 * 1.3).sin()]
}

fn reward(k: usize) -> f64 {
    [1.0, -0.5, 2.0, 0.0, 0.7, -1.2][k % STATES]
}

/// V on the cycle: V_k = Σ_t γ^t r_{k+t} = (Σ_{t<n} γ^t r_{k+t}) / (1 − γⁿ).
fn value(k: usize) -> f64 {
    (0..STATES).map(|t| GAMMA.powi(t as i32) * reward(k + t)).sum::<f64>() / (1.0 - GAMMA.powi(STATES as i32))
}

fn step(learner: &mut MakSr, k: usize, diag: &mut StepDiagnostics) {
    let (s, s_next) = (chain(k), chain(k + 1));
    let a = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
    assert_eq!(a, Action::Discrete(0));
    let t = AgentTransition {
        agent: 0,
        observation: &s,
        action: a,
        reward: reward(k),
        next_observation: &s_next,
        terminal: false,
        episode_end: false,
    };
    learner.learn(&t, diag).unwrap();
}

fn params() -> MakSrParams {
    MakSrParams::principled_fourier()
        .gamma(GAMMA)
        .estimator(SrEstimator::Posterior { r: 1e-4, forgetting: 1.0, noise: PosteriorNoise::Robust })
        .q_theta(0.0)
        // the reward model's noise: small, so that its prior N(0, 10 I) is negligible
        .r_candidates(vec![1e-4])
        .check()
        .unwrap()
}

#[test]
fn the_value_on_a_small_cycle_is_exact() {
    let p = params();
    assert!(matches!(p.features, FeatureKind::Fourier(_)));
    let mut learner = MakSr::new(p, 1, 2, SeedTree::new(3)).unwrap();
    assert_eq!(learner.features().len(), 9);
    let mut diag = StepDiagnostics::default();
    for k in 0..6000 {
        step(&mut learner, k, &mut diag);
    }
    let worst = (0..STATES).map(|k| (learner.value(&chain(k)).unwrap() - value(k)).abs()).fold(0.0, f64::max);
    let scale = (0..STATES).map(|k| value(k).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-6 * scale, "worst error {worst:e} against values up to {scale}");
}

#[test]
fn a_saved_fourier_learner_continues_identically() {
    let mut a = MakSr::new(MakSrParams::principled_fourier().check().unwrap(), 1, 2, SeedTree::new(4)).unwrap();
    let mut diag = StepDiagnostics::default();
    for k in 0..100 {
        step(&mut a, k, &mut diag);
    }
    let bytes = makrl_snapshot::write("test", 1, &(), &a).unwrap();
    let (_, mut b): ((), MakSr) = makrl_snapshot::read(&bytes, "test", 1).unwrap();
    makrl_core::validate_state(&b).unwrap();
    for k in 100..160 {
        step(&mut a, k, &mut diag);
        step(&mut b, k, &mut diag);
    }
    assert_eq!(a.theta().mean(), b.theta().mean());
    for k in 0..STATES {
        assert_eq!(a.value(&chain(k)).unwrap(), b.value(&chain(k)).unwrap());
    }
}
