//! The step benchmark shared by makrl-td and makrl-sr (included with `#[path]`): one act + learn
//! at L = 50, M = 8, d = 12 on guided-tag 2v1 observations, for three action rules.

use std::hint::black_box;

use criterion::Criterion;
use makrl_core::{
    ActContext, Action, ActionRule, AgentLearner, AgentTransition, Lookahead, LookaheadError, Mode, Peek,
    StepDiagnostics,
};
use makrl_mpe::{Env, EnvConfig, GuidedVariant, MpeAction, Scenario};

/// Five-candidate lookahead on a cloned guided-tag 2v1 environment (the faithful rule's cost).
struct CloneLookahead {
    env: Env,
}

impl Lookahead for CloneLookahead {
    fn peek(&mut self, agent: usize, a: &Action, next: &mut [f64]) -> Result<Peek, LookaheadError> {
        let mut sim = self.env.clone();
        let mut joint = [MpeAction::Discrete(0); 3];
        joint[agent] = MpeAction::Discrete(a.discrete().unwrap_or(0));
        let out = sim.step(&joint).map_err(|e| LookaheadError::Step(e.to_string()))?;
        next.copy_from_slice(&out.observations[agent]);
        Ok(Peek { reward: out.rewards[agent], done: out.terminations[agent] })
    }
}

fn observations() -> (Env, Vec<Vec<f64>>) {
    let mut env = Env::new(EnvConfig::legacy(Scenario::GuidedTag { variant: GuidedVariant::TwoVsOne })).expect("env");
    env.reset(Some(0));
    let mut obs = vec![env.observations()[0].clone()];
    for k in 0..64usize {
        let out =
            env.step(&[MpeAction::Discrete(k % 5), MpeAction::Discrete(0), MpeAction::Discrete(0)]).expect("step");
        obs.push(out.observations[0].clone());
        if out.episode_over {
            env.reset(None);
        }
    }
    env.reset(Some(0));
    (env, obs)
}

/// The three rules benchmarked: UCB, ε-greedy and the paper rule (with 5 env clones).
pub const ALL_RULES: [(&str, ActionRule); 3] = [
    ("ucb", ActionRule::Ucb { beta: 2.0, half_life: 5000.0 }),
    ("epsilon_greedy", ActionRule::EpsilonGreedy { epsilon: 0.1, min_epsilon: 0.1, decay: 1.0 }),
    ("paper_rule_with_5_env_clones", ActionRule::Paper),
];

/// The rules on a posterior: episode-level posterior sampling, per-step Thompson and UCB.
pub const POSTERIOR_RULES: [(&str, ActionRule); 3] = [
    ("posterior_sampling", ActionRule::PosteriorSampling { scale: 1.0 }),
    ("thompson", ActionRule::Thompson),
    ("ucb", ActionRule::Ucb { beta: 2.0, half_life: 5000.0 }),
];

/// Steps per episode in the benchmark (mpe2's max_cycles): posterior sampling draws once per
/// episode, so its cost per step includes 1/25 of a draw.
const EPISODE_STEPS: usize = 25;

/// Benchmark `group/<rule>` for each of `rules`, with learners built by `make(rule)` (12-d
/// observations, 5 actions), in episodes of 25 steps.
pub fn bench_step<L: AgentLearner>(
    c: &mut Criterion,
    group: &str,
    label: &str,
    rules: &[(&str, ActionRule)],
    make: impl Fn(ActionRule) -> L,
) {
    let (env, obs) = observations();
    let mut g = c.benchmark_group(group);
    for &(name, rule) in rules {
        let mut learner = make(rule);
        let mut la = CloneLookahead { env: env.clone() };
        let mut diag = StepDiagnostics::default();
        let (mut i, mut t) = (0, 0);
        eprintln!("{label} state: {} bytes", learner.memory_bytes());
        g.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % (obs.len() - 1);
                t += 1;
                if t % EPISODE_STEPS == 0 {
                    learner.begin_episode(Mode::Train);
                }
                let lookahead: Option<&mut dyn Lookahead> =
                    if rule == ActionRule::Paper { Some(&mut la) } else { None };
                let a = learner.act(&obs[i], Mode::Train, ActContext { agent: 0, lookahead }).expect("act");
                let t = AgentTransition {
                    agent: 0,
                    observation: &obs[i],
                    action: a,
                    reward: -0.1,
                    next_observation: &obs[i + 1],
                    terminal: false,
                    episode_end: false,
                };
                learner.learn(&t, &mut diag).expect("learn");
                black_box(diag.loss)
            })
        });
    }
    g.finish();
}
