//! Policy evaluation on a task with a known value function.
//!
//! One action; the state never changes (s' = s) and the reward is r = s + 1, so
//! V(s) = (s + 1)/(1 − γ) = 20 (s + 1) for γ = 0.95. Every 10 steps on average a new start state
//! is drawn uniformly from [−1, 1] (an episode boundary that is not a terminal).
//!
//! The transitions are deterministic on purpose: Kalman TD regresses r on h = φ(s) − γφ(s'),
//! which is unbiased only when s' is a deterministic function of (s, a); with stochastic
//! transitions it converges to the Bellman-residual solution instead (measured here with
//! s' redrawn uniformly: a slope of about 1/(1 + γ²) instead of 1).

use makrl_core::{ActContext, Action, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use makrl_rbf::{RbfConfig, WidthInit};
use makrl_td::{Estimator, MakTd, MakTdParams};
use rand::{RngExt, SeedableRng};

fn run(params: MakTdParams, steps: usize, seed: u64) -> (f64, MakTd) {
    let mut learner = MakTd::new(params, 1, 1, SeedTree::new(seed)).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut s = vec![rng.random_range(-1.0..1.0)];
    let mut diag = StepDiagnostics::default();
    for _ in 0..steps {
        let a = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
        assert_eq!(a, Action::Discrete(0));
        let t = AgentTransition {
            agent: 0,
            observation: &s,
            action: a,
            reward: s[0] + 1.0,
            next_observation: &s,
            terminal: false,
            episode_end: false,
        };
        learner.learn(&t, &mut diag).unwrap();
        if rng.random::<f64>() < 0.1 {
            s = vec![rng.random_range(-1.0..1.0)];
        }
    }
    let grid: Vec<f64> = (0..=20).map(|i| -1.0 + 0.1 * i as f64).collect();
    let rms = (grid.iter().map(|x| (learner.value(&[*x]).unwrap() - 20.0 * (x + 1.0)).powi(2)).sum::<f64>()
        / grid.len() as f64)
        .sqrt();
    (rms, learner)
}

/// The principled preset with fixed features (λ = 0: the test isolates the value filter; RGD is
/// tested in makrl-rbf) and a slow process noise, since the task is stationary.
fn eval_params() -> makrl_td::MakTdBuilder {
    MakTdParams::principled()
        .q_theta(1e-6)
        .rgd(makrl_rbf::RgdParams {
            mode: makrl_rbf::RgdMode::Principled { max_halvings: 4, min_variance: 0.05 },
            lr_mu: 0.0,
            lr_sigma: 0.0,
        })
        .rbf(RbfConfig { n_rbf: 9, width: WidthInit::Fixed(0.5), ..RbfConfig::default() })
        .action_rule(makrl_core::ActionRule::EpsilonGreedy { epsilon: 0.0, min_epsilon: 0.0, decay: 1.0 })
}

/// Both estimators: the Kalman one (Bellman residual, exact here since s' is deterministic) and
/// the instrumental one (the TD fixed point; here, with s' = s, the least-squares fit of V as
/// well), the latter with r = 0.1 for rewards of about 1 (the preset's r = 100 is sized for
/// MPE's ±100; with r = 1 the prior P₀ still pulls after 2·10⁴ steps: RMS 0.67 on seed 3).
/// Measured: Kalman 0.29–0.43, instrumental 0.29–0.41.
#[test]
fn mak_td_converges_to_the_true_value_function() {
    for (name, estimator) in [("kalman", Estimator::Kalman), ("instrumental", Estimator::Instrumental { r: 0.1 })] {
        for seed in [1, 2, 3] {
            let (rms, learner) = run(eval_params().estimator(estimator).check().unwrap(), 20_000, seed);
            // tolerance: 0.5 on values spanning 0..40
            eprintln!("{name}, seed {seed}: RMS value error {rms:.4}");
            assert!(rms < 0.5, "{name}, seed {seed}: RMS value error {rms}");
            assert!(learner.theta().validate().is_ok());
        }
    }
}

#[test]
fn faithful_preset_also_runs_the_evaluation_without_numerical_failure() {
    let params = MakTdParams::faithful()
        .action_rule(makrl_core::ActionRule::EpsilonGreedy { epsilon: 0.0, min_epsilon: 0.0, decay: 1.0 })
        .check()
        .unwrap();
    let (rms, learner) = run(params, 5_000, 4);
    assert!(rms.is_finite());
    assert!(learner.theta().validate().is_ok());
}

#[test]
fn presets_validate_and_bad_parameters_are_named() {
    assert!(MakTdParams::faithful().check().is_ok());
    assert!(MakTdParams::principled().check().is_ok());
    let err = MakTdParams::principled().gamma(1.0).check().unwrap_err();
    assert!(err.to_string().contains("`gamma`"), "{err}");
    let err = MakTdParams::principled().r_candidates(vec![]).check().unwrap_err();
    assert!(err.to_string().contains("empty"), "{err}");
    let err = MakTdParams::principled().rbf(RbfConfig { n_rbf: 0, ..RbfConfig::default() }).check().unwrap_err();
    assert!(err.to_string().contains("n_rbf"), "{err}");
    // the bounds a saved learner is loaded with hold when it is built, so every learner a run
    // saves loads again
    let err = MakTdParams::principled().q_theta(2.0 * makrl_td::MAX_PROCESS_NOISE).check().unwrap_err();
    assert!(err.to_string().contains("`q_theta`") && err.to_string().contains("limit"), "{err}");
    assert!(MakTdParams::principled().q_theta(makrl_td::MAX_PROCESS_NOISE).check().is_ok());
    let fast = makrl_rbf::RgdParams { lr_mu: 2.0 * makrl_rbf::MAX_RGD_RATE, ..makrl_rbf::RgdParams::principled(0.1) };
    let err = MakTdParams::principled().rgd(fast).check().unwrap_err();
    assert!(err.to_string().contains("rgd.lr_mu"), "{err}");
}
