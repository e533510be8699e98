//! The episode loop shared by the learners' MPE tests (included with `#[path]`): every agent
//! acts on its local observation, one environment step per joint action, optional one-step
//! lookahead on a cloned environment, optional uniform-random stand-ins for chosen agents.
#![allow(dead_code)]

use makrl_core::{Action, Lookahead, LookaheadError, Mode, MultiAgentLearner, Peek, StepDiagnostics};
use makrl_mpe::{Env, EnvConfig, GuidedVariant, MpeAction, Scenario};
use rand::{Rng, SeedableRng};

pub fn to_mpe(a: &Action) -> MpeAction {
    match a {
        Action::Discrete(i) => MpeAction::Discrete(*i),
        Action::Continuous(v) => {
            let mut out = [0.0; 5];
            out.copy_from_slice(&v.as_slice()[..5]);
            MpeAction::Vector(out)
        }
    }
}

/// One-step lookahead on a clone; the other agents hold their previous actions (item 1 F).
pub struct CloneLookahead<'a> {
    pub env: &'a Env,
    pub previous: &'a [MpeAction],
}

impl Lookahead for CloneLookahead<'_> {
    fn peek(&mut self, agent: usize, action: &Action, next: &mut [f64]) -> Result<Peek, LookaheadError> {
        let mut sim = self.env.clone();
        let mut joint = self.previous.to_vec();
        joint[agent] = to_mpe(action);
        let out = sim.step(&joint).map_err(|e| LookaheadError::Step(e.to_string()))?;
        next.copy_from_slice(&out.observations[agent]);
        Ok(Peek { reward: out.rewards[agent], done: out.terminations[agent] })
    }
}

/// Run `episodes` episodes; returns the mean per-agent return of each episode.
pub fn run_episodes(
    env: &mut Env,
    learner: &mut dyn MultiAgentLearner,
    mode: Mode,
    episodes: usize,
    seed0: u64,
    lookahead: bool,
) -> Vec<Vec<f64>> {
    run_mixed(env, learner, mode, episodes, seed0, lookahead, &[])
}

/// As `run_episodes`, with the agents flagged in `random` replaced by uniform random actions.
pub fn run_mixed(
    env: &mut Env,
    learner: &mut dyn MultiAgentLearner,
    mode: Mode,
    episodes: usize,
    seed0: u64,
    lookahead: bool,
    random: &[bool],
) -> Vec<Vec<f64>> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed0 ^ 0x5eed);
    let n = env.num_agents();
    let mut returns = Vec::new();
    let mut actions = vec![Action::Discrete(0); n];
    let mut diag = vec![StepDiagnostics::default(); n];
    for ep in 0..episodes {
        let mut obs = env.reset(Some(seed0 + ep as u64)).to_vec();
        let mut previous = vec![MpeAction::Discrete(0); n];
        let mut ret = vec![0.0; n];
        learner.begin_episode(mode);
        loop {
            if lookahead {
                let mut la = CloneLookahead { env, previous: &previous };
                learner.act(&obs, mode, Some(&mut la), &mut actions).unwrap();
            } else {
                learner.act(&obs, mode, None, &mut actions).unwrap();
            }
            for (i, a) in actions.iter_mut().enumerate() {
                if random.get(i).copied().unwrap_or(false) {
                    *a = Action::Discrete((rng.next_u32() % 5) as usize);
                }
            }
            let joint: Vec<MpeAction> = actions.iter().map(to_mpe).collect();
            let out = env.step(&joint).unwrap();
            let next = out.observations.to_vec();
            let rewards = out.rewards.to_vec();
            let terminals = out.terminations.to_vec();
            let over = out.episode_over;
            for (r, x) in ret.iter_mut().zip(&rewards) {
                *r += x;
            }
            if mode == Mode::Train {
                let t = makrl_core::JointTransition {
                    observations: &obs,
                    actions: &actions,
                    rewards: &rewards,
                    next_observations: &next,
                    terminals: &terminals,
                    episode_end: over,
                };
                learner.learn(&t, &mut diag).unwrap();
            }
            previous = joint;
            obs = next;
            if over {
                break;
            }
        }
        returns.push(ret);
    }
    returns
}

/// The uniform random policy's mean return per agent over the same test seeds.
pub fn random_returns(config: &EnvConfig, episodes: usize, seed0: u64) -> Vec<f64> {
    let mut env = Env::new(config.clone()).unwrap();
    let n = env.num_agents();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(99);
    let mut total = vec![0.0; n];
    for ep in 0..episodes {
        env.reset(Some(seed0 + ep as u64));
        loop {
            let joint: Vec<MpeAction> = (0..n).map(|_| MpeAction::Discrete((rng.next_u32() % 5) as usize)).collect();
            let out = env.step(&joint).unwrap();
            for (t, r) in total.iter_mut().zip(out.rewards) {
                *t += r;
            }
            if out.episode_over {
                break;
            }
        }
    }
    total.iter().map(|t| t / episodes as f64).collect()
}

pub fn mean_per_agent(returns: &[Vec<f64>]) -> Vec<f64> {
    let n = returns[0].len();
    (0..n).map(|i| returns.iter().map(|r| r[i]).sum::<f64>() / returns.len() as f64).collect()
}

pub const TEST_SEED0: u64 = 1_000_000;

pub fn guided_2v1() -> EnvConfig {
    let mut c = EnvConfig::legacy(Scenario::GuidedTag { variant: GuidedVariant::TwoVsOne });
    c.done_penalty = -50.0;
    c.max_cycles = Some(100);
    c
}

/// `run(seed)` for every seed, spread over the machine's threads; results in seed order and
/// independent of the thread count (each seed's run is self-contained).
pub fn per_seed<T: Send>(seeds: &[u64], run: impl Fn(u64) -> T + Sync) -> Vec<T> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(seeds.len().max(1));
    let mut out: Vec<Option<T>> = (0..seeds.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let run = &run;
                scope.spawn(move || {
                    seeds.iter().enumerate().skip(t).step_by(threads).map(|(i, &s)| (i, run(s))).collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            for (i, v) in h.join().expect("a seed's run panicked") {
                out[i] = Some(v);
            }
        }
    });
    out.into_iter().map(|v| v.expect("every seed ran")).collect()
}

/// Greedy test returns on `simple` (100 test episodes) after `train` training episodes, one per
/// seed, for learners built by `make(env, seed)`.
pub fn simple_test_returns<L: MultiAgentLearner>(
    seeds: &[u64],
    train: usize,
    make: impl Fn(&Env, u64) -> L + Sync,
) -> Vec<f64> {
    let config = EnvConfig::mpe2(Scenario::Simple {});
    per_seed(seeds, |seed| {
        let mut env = Env::new(config.clone()).unwrap();
        let mut learner = make(&env, seed);
        run_episodes(&mut env, &mut learner, Mode::Train, train, seed * 10_000, false);
        mean_per_agent(&run_episodes(&mut env, &mut learner, Mode::Test, 100, TEST_SEED0, false))[0]
    })
}

/// Guided tag 2v1 with both teams learning for `train` episodes; then each team's greedy policy
/// against uniform random opponents, minus a uniform random policy in its place (100 test
/// episodes, all else equal). Returns per seed (predator gain, mean prey gain), and calls
/// `check(learner)` after training.
pub fn guided_2v1_gains<L: MultiAgentLearner>(
    seeds: &[u64],
    train: usize,
    make: impl Fn(&Env, u64) -> L + Sync,
    check: impl Fn(&L) + Sync,
) -> Vec<(f64, f64)> {
    let config = guided_2v1();
    per_seed(seeds, |seed| {
        let mut env = Env::new(config.clone()).unwrap();
        let mut l = make(&env, seed);
        run_episodes(&mut env, &mut l, Mode::Train, train, seed * 10_000, false);
        check(&l);
        let mut test = |random: [bool; 3]| {
            mean_per_agent(&run_mixed(&mut env, &mut l, Mode::Test, 100, TEST_SEED0, false, &random))
        };
        let all_random = test([true, true, true]);
        let predator = test([false, true, true])[0];
        let prey = test([true, false, false]);
        (predator - all_random[0], (prey[1] + prey[2] - all_random[1] - all_random[2]) / 2.0)
    })
}

/// Per-seed 2v1 gains summarised and printed: (predator mean, seeds with a positive predator
/// gain, prey mean, seeds with a positive prey gain).
pub fn gain_summary(gains: &[(f64, f64)]) -> (f64, usize, f64, usize) {
    let n = gains.len() as f64;
    let predator = gains.iter().map(|g| g.0).sum::<f64>() / n;
    let prey = gains.iter().map(|g| g.1).sum::<f64>() / n;
    let pred_pos = gains.iter().filter(|g| g.0 > 0.0).count();
    let prey_pos = gains.iter().filter(|g| g.1 > 0.0).count();
    eprintln!(
        "guided 2v1: gain over random: predator {predator:.2} ({pred_pos}/{} seeds positive), prey {prey:.2} \
         ({prey_pos}/{}); per seed {gains:.1?}",
        gains.len(),
        gains.len()
    );
    (predator, pred_pos, prey, prey_pos)
}
