//! MAK-TD on the fixed Fourier basis: a value function that is one of the basis's terms is
//! recovered exactly at the TD fixed point, and the learner saves and loads as on RBFs.

use makrl_core::{ActContext, Action, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use makrl_td::{BlockFeatures, Estimator, FeatureKind, MakTd, MakTdParams, PosteriorNoise};
use rand::SeedableRng;

/// A deterministic cycle through ten 2-D states whose value is V(s) = 3 cos(π x̃₀), x̃₀ =
/// (s₀ + 2)/4 (the first slice is read as a velocity, bounds ±2): the reward of s → s' is
/// V(s) − γ V(s'), so the Bellman equation holds exactly and V lies in the basis's span.
fn chain(k: usize) -> [f64; 2] {
    let k = k % 10;
    [-1.8 + 0.4 * k as f64, 0.5 * (k as f64 * 1.3).sin()]
}

fn value(s: &[f64]) -> f64 {
    3.0 * (std::f64::consts::PI * (s[0] + 2.0) / 4.0).cos()
}

fn train(params: MakTdParams, steps: usize) -> MakTd {
    let gamma = params.gamma;
    let mut learner = MakTd::new(params, 1, 2, SeedTree::new(7)).unwrap();
    let mut diag = StepDiagnostics::default();
    for k in 0..steps {
        let (s, s_next) = (chain(k), chain(k + 1));
        let a = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
        assert_eq!(a, Action::Discrete(0));
        let t = AgentTransition {
            agent: 0,
            observation: &s,
            action: a,
            reward: value(&s) - gamma * value(&s_next),
            next_observation: &s_next,
            terminal: false,
            episode_end: k % 50 == 49,
        };
        learner.learn(&t, &mut diag).unwrap();
    }
    learner
}

#[test]
fn a_value_in_the_basis_is_recovered_at_the_td_fixed_point() {
    for estimator in [
        Estimator::Instrumental { r: 1e-4 },
        Estimator::Posterior { r: 1e-4, forgetting: 1.0, noise: PosteriorNoise::Robust },
    ] {
        let params = MakTdParams::principled_fourier()
            .estimator(estimator)
            .q_theta(0.0)
            .action_rule(makrl_core::ActionRule::constant_epsilon(0.0))
            .check()
            .unwrap();
        assert!(matches!(params.features, FeatureKind::Fourier(_)));
        let learner = train(params, 3000);
        // one slice of two components: 8 terms and the bias
        assert_eq!(learner.features().len(), 9);
        let worst = (0..10).map(|k| (learner.value(&chain(k)).unwrap() - value(&chain(k))).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-6, "{estimator:?}: worst error {worst:e}");
        // the weight of the term cos(π x̃₀) is V's amplitude (to the conditioning of ten states
        // in nine features: the values above are tighter than the weights)
        let theta = learner.theta().mean();
        let term = learner
            .features()
            .fourier()
            .unwrap()
            .terms()
            .iter()
            .position(|t| t.nnz == 1 && t.idx[0] == 0 && t.c[0] == 1);
        let term = 1 + term.unwrap();
        assert!((theta[term] - 3.0).abs() < 1e-4, "{}", theta[term]);
    }
}

#[test]
fn an_rbf_map_is_refused_by_fourier_parameters_and_rgd_must_be_off() {
    let fourier = MakTdParams::principled_fourier().check().unwrap();
    let rbf = makrl_rbf::RbfConfig::additive_grid(4, 1.5).build(2, 4, &mut rand_pcg::Pcg64::seed_from_u64(1));
    let err = MakTd::with_features(fourier, rbf.unwrap(), SeedTree::new(1)).unwrap_err().to_string();
    assert!(err.contains("ask for fourier features, the map given is rbf"), "{err}");
    let err = MakTdParams::principled_fourier().rgd(makrl_rbf::RgdParams::principled(1e-5)).check().unwrap_err();
    assert!(err.to_string().contains("rgd.lr_mu"), "{err}");
}

#[test]
fn a_saved_fourier_learner_continues_identically() {
    let params = MakTdParams::principled_fourier().check().unwrap();
    let mut a = train(params.clone(), 200);
    let bytes = makrl_snapshot::write("test", 1, &(), &a).unwrap();
    let (_, mut b): ((), MakTd) = makrl_snapshot::read(&bytes, "test", 1).unwrap();
    makrl_core::validate_state(&b).unwrap();
    let mut diag = StepDiagnostics::default();
    for k in 200..260 {
        let (s, s_next) = (chain(k), chain(k + 1));
        let ctx = || ActContext { agent: 0, lookahead: None };
        let (x, y) = (a.act(&s, Mode::Train, ctx()).unwrap(), b.act(&s, Mode::Train, ctx()).unwrap());
        assert_eq!(x, y);
        let t = AgentTransition {
            agent: 0,
            observation: &s,
            action: x,
            reward: value(&s),
            next_observation: &s_next,
            terminal: false,
            episode_end: false,
        };
        a.learn(&t, &mut diag).unwrap();
        b.learn(&t, &mut diag).unwrap();
    }
    assert_eq!(a.theta().mean(), b.theta().mean());
}
