//! MAK-SR policy evaluation on the task of makrl-td's evaluation test (V(s) = 20 (s + 1)), the
//! structured SR filter against the dense one inside the learner, and parameter checks.

use makrl_core::{ActContext, Action, ActionRule, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use makrl_kalman::InstrumentalRls;
use makrl_rbf::{BlockFeatures, RbfConfig, RgdMode, RgdParams, WidthInit};
use makrl_sr::{MakSr, MakSrParams, SrBackend, SrEstimator, SrTarget};
use rand::{RngExt, SeedableRng};

/// One action, s' = s, r = s + 1; a new start state every 10 steps on average (episode end).
fn run(learner: &mut MakSr, steps: usize, seed: u64) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut s = vec![rng.random_range(-1.0..1.0)];
    let mut diag = StepDiagnostics::default();
    for _ in 0..steps {
        let a = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
        assert_eq!(a, Action::Discrete(0));
        let restart = rng.random::<f64>() < 0.1;
        let t = AgentTransition {
            agent: 0,
            observation: &s,
            action: a,
            reward: s[0] + 1.0,
            next_observation: &s,
            terminal: false,
            episode_end: restart,
        };
        learner.learn(&t, &mut diag).unwrap();
        assert!(diag.named.get(makrl_sr::SR_FEATURE_SQ_ERROR).is_none_or(f64::is_finite));
        if restart {
            learner.begin_episode(Mode::Train);
            s = vec![rng.random_range(-1.0..1.0)];
        }
    }
}

fn rms_error(learner: &MakSr) -> f64 {
    let grid: Vec<f64> = (0..=20).map(|i| -1.0 + 0.1 * i as f64).collect();
    (grid.iter().map(|x| (learner.value(&[*x]).unwrap() - 20.0 * (x + 1.0)).powi(2)).sum::<f64>() / grid.len() as f64)
        .sqrt()
}

/// A principled preset with fixed features (λ = 0 isolates the filters; RGD is tested in
/// makrl-rbf), no exploration (one action) and slow process noise for a stationary task.
fn eval_params(preset: makrl_sr::MakSrBuilder) -> makrl_sr::MakSrBuilder {
    preset
        .q_theta(1e-6)
        .q_m(1e-6)
        .rgd(RgdParams { mode: RgdMode::Principled { max_halvings: 4, min_variance: 0.05 }, lr_mu: 0.0, lr_sigma: 0.0 })
        .rbf(RbfConfig { n_rbf: 9, width: WidthInit::Fixed(0.5), ..RbfConfig::default() })
        .action_rule(ActionRule::EpsilonGreedy { epsilon: 0.0, min_epsilon: 0.0, decay: 1.0 })
}

/// Both SR estimators: the Kalman filter (the `principled_kalman` preset) and the instrumental
/// one (the `principled` preset, with r = 0.1 so that the prior's pull is gone by 2·10⁴ steps,
/// as in makrl-td's evaluation test).
#[test]
fn mak_sr_converges_to_the_true_value_function() {
    let presets = [
        ("kalman", eval_params(MakSrParams::principled_kalman())),
        ("instrumental", eval_params(MakSrParams::principled()).estimator(SrEstimator::Instrumental { r: 0.1 })),
    ];
    for (name, preset) in presets {
        for target in [SrTarget::Greedy, SrTarget::NextActionTaken] {
            for seed in [1, 2, 3] {
                let params = preset.clone().sr_target(target).check().unwrap();
                let mut learner = MakSr::new(params, 1, 1, SeedTree::new(seed)).unwrap();
                run(&mut learner, 20_000, seed);
                let rms = rms_error(&learner);
                eprintln!("{name}, {target:?}, seed {seed}: RMS value error {rms:.4}");
                // tolerance: 0.5 on values spanning 0..40
                assert!(rms < 0.5, "{name}, {target:?}, seed {seed}: RMS value error {rms}");
            }
        }
    }
}

/// Inside the learner, the instrumental estimator's Q is recursive LSTD on the fitted rewards:
/// replaying the same (φ(s,a), φ(s′,a′)) stream into a plain [`InstrumentalRls`] with targets
/// φᵀθ̂ (θ̂ the learner's final reward weights) and the same forgetting gives the learner's
/// values, to round-off (M̂₀ = 0; the algebra is unit-tested in makrl-kalman).
#[test]
fn instrumental_mak_sr_is_lstd_on_its_fitted_rewards() {
    let (r, q_m, p_m0, gamma) = (0.5, 1e-4, 10.0, 0.9);
    let params = eval_params(MakSrParams::principled())
        .estimator(SrEstimator::Instrumental { r })
        .q_m(q_m)
        .p_m0(p_m0)
        .gamma(gamma)
        .check()
        .unwrap();
    assert_eq!(params.m0, makrl_sr::M0::Zero);
    let mut learner = MakSr::new(params, 1, 1, SeedTree::new(4)).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
    let mut diag = StepDiagnostics::default();
    let l = learner.features().len();
    let mut stream = Vec::new();
    let mut s = vec![rng.random_range(-1.0..1.0)];
    for _ in 0..3_000 {
        let a = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
        let next = vec![(0.8 * s[0] + rng.random_range(-0.3..0.3)).clamp(-1.0, 1.0)];
        let t = AgentTransition {
            agent: 0,
            observation: &s,
            action: a,
            reward: s[0] + 1.0,
            next_observation: &next,
            terminal: false,
            episode_end: false,
        };
        learner.learn(&t, &mut diag).unwrap();
        let (mut phi, mut phi_next) = (vec![0.0; l], vec![0.0; l]);
        learner.features().dense_into(&s, 0, &mut phi).unwrap();
        learner.features().dense_into(&next, 0, &mut phi_next).unwrap();
        stream.push((phi, phi_next));
        s = next;
    }
    let theta = learner.theta().mean().to_vec();
    let mut lstd = InstrumentalRls::isotropic(l, p_m0);
    for (phi, phi_next) in &stream {
        let g: Vec<f64> = phi.iter().zip(phi_next).map(|(x, y)| x - gamma * y).collect();
        let fitted: f64 = phi.iter().zip(&theta).map(|(x, t)| x * t).sum();
        lstd.predict_identity(q_m).unwrap();
        lstd.update(phi, &g, fitted, r).unwrap();
    }
    let mut worst = 0.0f64;
    for i in 0..=20 {
        let x = [-1.0 + 0.1 * i as f64];
        let mut phi = vec![0.0; l];
        learner.features().dense_into(&x, 0, &mut phi).unwrap();
        let want: f64 = phi.iter().zip(lstd.mean()).map(|(a, b)| a * b).sum();
        let got = learner.q_value(&x, 0).unwrap();
        worst = worst.max((got - want).abs() / (1.0 + want.abs()));
    }
    assert!(worst < 1e-9, "learner Q and LSTD on fitted rewards differ by {worst:e} (relative)");
}

/// Structured SR = dense SR inside the learner (L = 2 × 3 = 6, so vec(M) has 36 entries).
#[test]
fn structured_sr_equals_dense_sr_inside_the_learner() {
    let params = MakSrParams::principled_kalman()
        .sr_bank(None)
        .rbf(RbfConfig { n_rbf: 2, ..RbfConfig::default() })
        .action_rule(ActionRule::EpsilonGreedy { epsilon: 0.3, min_epsilon: 0.3, decay: 1.0 })
        .check()
        .unwrap();
    let mut structured = MakSr::with_backend(params.clone(), 2, 2, SeedTree::new(5), SrBackend::Structured).unwrap();
    let mut dense = MakSr::with_backend(params, 2, 2, SeedTree::new(5), SrBackend::Dense).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let mut s = vec![rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
    let (mut da, mut db) = (StepDiagnostics::default(), StepDiagnostics::default());
    let mut worst = 0.0f64;
    for step in 0..60 {
        let a = structured.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
        let b = dense.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
        assert_eq!(a, b, "step {step}: the two learners chose different actions");
        let Action::Discrete(ai) = a else { unreachable!() };
        let next = vec![(s[0] + 0.2 * (ai as f64 - 0.5)).clamp(-1.0, 1.0), s[1]];
        let t = AgentTransition {
            agent: 0,
            observation: &s,
            action: a,
            reward: -next[0].abs(),
            next_observation: &next,
            terminal: false,
            episode_end: false,
        };
        structured.learn(&t, &mut da).unwrap();
        dense.learn(&t, &mut db).unwrap();
        let (ms, md) = (structured.sr_mean(), dense.sr_mean());
        for j in 0..ms.ncols() {
            for i in 0..ms.nrows() {
                worst = worst.max((ms[(i, j)] - md[(i, j)]).abs());
            }
        }
        assert!(
            (da.named.get(makrl_sr::SR_FEATURE_SQ_ERROR).unwrap()
                - db.named.get(makrl_sr::SR_FEATURE_SQ_ERROR).unwrap())
            .abs()
                < 1e-9
        );
        s = next;
    }
    assert!(worst < 1e-9, "structured and dense M differ by {worst:e}");
}

#[test]
fn presets_validate_and_bad_parameters_are_named() {
    assert!(MakSrParams::faithful().check().is_ok());
    assert!(MakSrParams::principled().check().is_ok());
    assert!(MakSrParams::principled_kalman().check().is_ok());
    let err = MakSrParams::principled().sr_bank(Some(vec![1.0])).check().unwrap_err();
    assert!(err.to_string().contains("`sr_bank`"), "{err}");
    let err = MakSrParams::principled().estimator(SrEstimator::Instrumental { r: 0.0 }).check().unwrap_err();
    assert!(err.to_string().contains("`estimator`"), "{err}");
    // the instrumental point estimate has no covariance for M; the posterior estimator has one
    for rule in [ActionRule::Ucb { beta: 1.0, half_life: 10.0 }, ActionRule::InfoGain] {
        let err = MakSrParams::principled_lstd().action_rule(rule).check().unwrap_err();
        assert!(err.to_string().contains("`action_rule`"), "{err}");
        assert!(MakSrParams::principled().action_rule(rule).check().is_ok());
    }
    assert!(MakSrParams::principled_lstd().action_rule(ActionRule::Thompson).check().is_ok());
    let err = MakSrParams::principled().estimator(makrl_sr::SrEstimator::Posterior {
        r: 1.0,
        forgetting: 0.0,
        noise: makrl_sr::PosteriorNoise::Bank,
    });
    let err = err.check().unwrap_err();
    assert!(err.to_string().contains("`estimator.forgetting`"), "{err}");
    // w's sandwich is exact only for the greedy target and sr_transition = 1
    let err = MakSrParams::principled().sr_target(makrl_sr::SrTarget::NextActionTaken).check().unwrap_err();
    assert!(err.to_string().contains("`sr_target`"), "{err}");
    let err = MakSrParams::principled().sr_transition(0.9).check().unwrap_err();
    assert!(err.to_string().contains("`sr_transition`"), "{err}");
    assert!(MakSrParams::principled_lstd().sr_transition(0.9).check().is_ok());
    let iv = MakSrParams::principled_lstd().check().unwrap();
    let err = MakSr::with_backend(iv, 2, 2, SeedTree::new(1), SrBackend::Dense).unwrap_err();
    assert!(err.to_string().contains("`estimator`"), "{err}");
    let err = MakSrParams::principled().r_m(-1.0).check().unwrap_err();
    assert!(err.to_string().contains("`r_m`"), "{err}");
    let err = MakSrParams::principled().sr_bank(Some(vec![])).check().unwrap_err();
    assert!(err.to_string().contains("`sr_bank`"), "{err}");
    let err = MakSrParams::principled().gamma(1.5).check().unwrap_err();
    assert!(err.to_string().contains("`gamma`"), "{err}");
}
