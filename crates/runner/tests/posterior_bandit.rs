//! Posterior sampling on a bandit: the regret of MAK-TD and MAK-SR with the posterior
//! estimator grows sub-linearly, ε-greedy's linearly.
//!
//! Five arms with mean rewards 0, 0.25, 0.5, 0.75, 1 and unit Gaussian noise; every pull is
//! an episode of one step (γ = 0, terminal), so episode-level posterior sampling is Thompson
//! sampling. One RBF per action block on a constant observation (plus the block's bias), RGD
//! off. The mean regret over 8 seeds is fitted as log R(t) ≈ c + k log t over t from 1000 to
//! 10,000: the posterior samplers must have k ≤ 0.7 (sub-linear) and a regret per pull below
//! 0.01 over the second half; constant ε = 0.1, which pulls a wrong arm 8 % of the time for
//! ever (0.05 regret per pull), must stay above 0.03 there, so that the test can tell them
//! apart. The posterior's noise level is the MMAE bank's (`PosteriorNoise::Bank`); the robust
//! sandwich (`Robust`) is measured beside it and must do worse.

use makrl_core::{ActContext, Action, ActionRule, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use makrl_mmae::PosteriorNoise;
use makrl_rbf::{RbfConfig, RgdMode, RgdParams, WidthInit};

const MEANS: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];
const STEPS: usize = 10_000;
const SEEDS: u64 = 8;

fn features() -> RbfConfig {
    RbfConfig { n_rbf: 1, width: WidthInit::Fixed(1.0), ..RbfConfig::default() }
}

fn no_rgd() -> RgdParams {
    RgdParams { mode: RgdMode::Principled { max_halvings: 4, min_variance: 0.05 }, lr_mu: 0.0, lr_sigma: 0.0 }
}

fn td(rule: ActionRule, noise: PosteriorNoise, seed: u64) -> Box<dyn AgentLearner> {
    let params = makrl_td::MakTdParams::principled()
        .gamma(0.0)
        .p0(10.0)
        .estimator(makrl_td::Estimator::Posterior { r: 1.0, forgetting: 1.0, noise })
        .rgd(no_rgd())
        .rbf(features())
        .action_rule(rule)
        .check()
        .unwrap();
    Box::new(makrl_td::MakTd::new(params, MEANS.len(), 1, SeedTree::new(seed)).unwrap())
}

fn sr(rule: ActionRule, noise: PosteriorNoise, seed: u64) -> Box<dyn AgentLearner> {
    let params = makrl_sr::MakSrParams::principled()
        .gamma(0.0)
        .estimator(makrl_sr::SrEstimator::Posterior { r: 1.0, forgetting: 1.0, noise })
        .rgd(no_rgd())
        .rbf(features())
        .action_rule(rule)
        .check()
        .unwrap();
    Box::new(makrl_sr::MakSr::new(params, MEANS.len(), 1, SeedTree::new(seed)).unwrap())
}

/// Mean cumulative regret after each step, over the seeds.
fn regret_curve(make: impl Fn(u64) -> Box<dyn AgentLearner>) -> Vec<f64> {
    let best = MEANS.iter().copied().fold(f64::MIN, f64::max);
    let mut curve = vec![0.0; STEPS];
    let obs = [0.0];
    let mut diag = StepDiagnostics::default();
    for seed in 0..SEEDS {
        let mut learner = make(seed);
        let mut rng = SeedTree::new(100 + seed).rng();
        let mut regret = 0.0;
        for point in curve.iter_mut() {
            learner.begin_episode(Mode::Train);
            let action = learner.act(&obs, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
            let Action::Discrete(a) = action else { panic!("discrete") };
            let noise = makrl_core::standard_normal(&mut rng);
            let t = AgentTransition {
                agent: 0,
                observation: &obs,
                action,
                reward: MEANS[a] + noise,
                next_observation: &obs,
                terminal: true,
                episode_end: true,
            };
            learner.learn(&t, &mut diag).unwrap();
            regret += best - MEANS[a];
            *point += regret / SEEDS as f64;
        }
    }
    curve
}

/// The least-squares slope of log R(t) on log t over log-spaced t in [1000, STEPS].
fn log_log_slope(curve: &[f64]) -> f64 {
    let points: Vec<(f64, f64)> = (0..=20)
        .map(|i| {
            let t = (1000.0 * (STEPS as f64 / 1000.0).powf(i as f64 / 20.0)).round() as usize;
            ((t as f64).ln(), curve[t - 1].max(1e-9).ln())
        })
        .collect();
    let n = points.len() as f64;
    let (mx, my) = (points.iter().map(|p| p.0).sum::<f64>() / n, points.iter().map(|p| p.1).sum::<f64>() / n);
    let sxy: f64 = points.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = points.iter().map(|(x, _)| (x - mx).powi(2)).sum();
    sxy / sxx
}

type Make = fn(ActionRule, PosteriorNoise, u64) -> Box<dyn AgentLearner>;

/// (final regret, log-log slope, regret per pull over the second half), printed.
fn measure(learner: &str, make: Make, rule: (&str, ActionRule), noise: PosteriorNoise) -> (f64, f64, f64) {
    let curve = regret_curve(|seed| make(rule.1, noise, seed));
    let slope = log_log_slope(&curve);
    let late_rate = (curve[STEPS - 1] - curve[STEPS / 2 - 1]) / (STEPS / 2) as f64;
    eprintln!(
        "{learner} {noise:?} {}: regret {:.1} after {STEPS} pulls, log-log slope {slope:.3}, late regret per pull \
         {late_rate:.4}",
        rule.0,
        curve[STEPS - 1]
    );
    (curve[STEPS - 1], slope, late_rate)
}

#[test]
fn posterior_sampling_regret_is_sub_linear_and_epsilon_greedy_is_not() {
    for (learner, make) in [("MAK-TD", td as Make), ("MAK-SR", sr as Make)] {
        for rule in
            [("posterior-sampling", ActionRule::PosteriorSampling { scale: 1.0 }), ("thompson", ActionRule::Thompson)]
        {
            let (regret, slope, late_rate) = measure(learner, make, rule, PosteriorNoise::Bank);
            assert!(slope <= 0.7, "{learner} {}: slope {slope}", rule.0);
            assert!(late_rate < 0.01, "{learner} {}: late rate {late_rate}", rule.0);
            // the robust noise model is narrow after few pulls: an arm whose first rewards
            // were low is shut out for long, so its regret is larger (why `bank` is the default)
            let (robust_regret, ..) = measure(learner, make, rule, PosteriorNoise::Robust);
            assert!(robust_regret > regret, "{learner} {}: robust {robust_regret} vs bank {regret}", rule.0);
        }
        // 8 % wrong pulls with a mean gap of 0.625: 0.05 per pull, for ever
        let epsilon = ("epsilon-greedy", ActionRule::constant_epsilon(0.1));
        let (_, _, late_rate) = measure(learner, make, epsilon, PosteriorNoise::Bank);
        assert!(late_rate > 0.03, "{learner} epsilon-greedy: late rate {late_rate}");
    }
}
