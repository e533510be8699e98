//! DQN learns a small discrete task: move a point on [−1, 1] to the origin
//! (actions left / stay / right by 0.1, reward −|x|, 30-step episodes from a random start).

use makrl_baselines::{Dqn, DqnParams};
use makrl_core::{ActContext, Action, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use rand::{RngExt, SeedableRng};

fn episode(
    policy: &mut dyn FnMut(&[f64]) -> usize,
    learn: &mut dyn FnMut(&AgentTransition<'_>),
    rng: &mut rand_pcg::Pcg64,
) -> f64 {
    let mut x: f64 = rng.random_range(-1.0..1.0);
    let mut ret = 0.0;
    for k in 0..30 {
        let s = [x];
        let a = policy(&s);
        x = (x + 0.1 * (a as f64 - 1.0)).clamp(-1.0, 1.0);
        let r = -x.abs();
        ret += r;
        learn(&AgentTransition {
            agent: 0,
            observation: &s,
            action: Action::Discrete(a),
            reward: r,
            next_observation: &[x],
            terminal: false,
            episode_end: k == 29,
        });
    }
    ret
}

#[test]
fn dqn_learns_the_chain_task() {
    let mut test_rng = rand_pcg::Pcg64::seed_from_u64(77);
    let mut coin = rand_pcg::Pcg64::seed_from_u64(78);
    let random: f64 =
        (0..100).map(|_| episode(&mut |_| coin.random_range(0..3), &mut |_| {}, &mut test_rng)).sum::<f64>() / 100.0;
    for seed in [1u64, 2, 3] {
        let params = DqnParams { learning_starts: 256, batch_size: 32, ..DqnParams::paper_lineage() };
        let agent = std::cell::RefCell::new(Dqn::new(params, 3, 1, SeedTree::new(seed)).unwrap());
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let mut diag = StepDiagnostics::default();
        for _ in 0..150 {
            episode(
                &mut |s| {
                    agent
                        .borrow_mut()
                        .act(s, Mode::Train, ActContext { agent: 0, lookahead: None })
                        .unwrap()
                        .discrete()
                        .unwrap()
                },
                &mut |t| agent.borrow_mut().learn(t, &mut diag).unwrap(),
                &mut rng,
            );
        }
        let mut test_rng = rand_pcg::Pcg64::seed_from_u64(77);
        let test: f64 = (0..100)
            .map(|_| {
                episode(
                    &mut |s| {
                        agent
                            .borrow_mut()
                            .act(s, Mode::Test, ActContext { agent: 0, lookahead: None })
                            .unwrap()
                            .discrete()
                            .unwrap()
                    },
                    &mut |_| {},
                    &mut test_rng,
                )
            })
            .sum::<f64>()
            / 100.0;
        eprintln!("DQN seed {seed}: greedy test return {test:.2} vs uniform random {random:.2}");
        // margin: at least 75 % of the gap between random (−15.1) and 0 closed (measured −2.1)
        assert!(test > 0.25 * random, "seed {seed}: {test} vs random {random}");
    }
}

#[test]
fn bad_parameters_and_actions_are_errors() {
    assert!(DqnParams { gamma: 1.0, ..DqnParams::paper_lineage() }.check().is_err());
    assert!(DqnParams { batch_size: 0, ..DqnParams::paper_lineage() }.check().is_err());
    let mut d = Dqn::new(DqnParams::paper_lineage(), 3, 1, SeedTree::new(0)).unwrap();
    let mut diag = StepDiagnostics::default();
    let t = AgentTransition {
        agent: 0,
        observation: &[0.0],
        action: Action::Discrete(7),
        reward: 0.0,
        next_observation: &[0.0],
        terminal: false,
        episode_end: false,
    };
    assert!(d.learn(&t, &mut diag).is_err());
    // 10⁴ transitions of 2 × 10⁶ observation values: 80 GB, refused before anything is allocated
    let huge = Dqn::new(DqnParams::paper_lineage(), 3, 1_000_000, SeedTree::new(0)).err().unwrap();
    assert!(huge.to_string().contains("replay memory of 10000 transitions"), "{huge}");
    let t = AgentTransition { reward: f64::NAN, action: Action::Discrete(0), ..t };
    assert!(d.learn(&t, &mut diag).is_err());
    // 2×50 network (1→50→50→3: 2,753 parameters), its target and Adam's two moments, all f32,
    // plus a 10⁴-entry replay of 1-d observations (s, s', a, r as f32, the terminal flag as a byte)
    let params = 50 + 50 + 50 * 50 + 50 + 50 * 3 + 3;
    assert_eq!(d.memory_bytes(), 4 * params * 4 + 10_000 * 4 * 4 + 10_000);
}

/// Values that are finite in f64 but not in the f32 the replay memory keeps are refused before
/// they are stored, and a refused transition leaves the agent exactly as it was.
#[test]
fn values_beyond_f32_are_refused_and_change_nothing() {
    let params = DqnParams { learning_starts: 32, batch_size: 32, ..DqnParams::paper_lineage() };
    fn transition(k: usize, reward: f64, x: &[f64]) -> AgentTransition<'_> {
        AgentTransition {
            agent: 0,
            observation: &[0.0],
            action: Action::Discrete(k % 3),
            reward,
            next_observation: x,
            terminal: false,
            episode_end: false,
        }
    }
    let mut clean = Dqn::new(params.clone(), 3, 1, SeedTree::new(5)).unwrap();
    let mut fed = Dqn::new(params, 3, 1, SeedTree::new(5)).unwrap();
    let mut diag = StepDiagnostics::default();
    for k in 0..80 {
        let x = 0.01 * k as f64;
        clean.learn(&transition(k, -x, &[x]), &mut diag).unwrap();
        assert!(fed.learn(&transition(k, 1e39, &[x]), &mut diag).is_err(), "a reward of 1e39 is stored as inf");
        assert!(fed.learn(&transition(k, -x, &[-1e39]), &mut diag).is_err(), "an observation of -1e39");
        fed.learn(&transition(k, -x, &[x]), &mut diag).unwrap();
    }
    assert_eq!(clean.q_values(&[0.3]), fed.q_values(&[0.3]));
    let ctx = || ActContext { agent: 0, lookahead: None };
    assert!(fed.act(&[f64::NAN], Mode::Test, ctx()).is_err(), "a NaN observation would give action 0");
    assert!(fed.act(&[0.0, 0.0], Mode::Test, ctx()).is_err(), "an observation of the wrong length");
}

/// A batch whose loss overflows (rewards near f32::MAX) is reported, and the update it would
/// have made is not applied: the network is still finite afterwards.
#[test]
fn a_diverged_batch_is_reported_and_not_applied() {
    let params = DqnParams { learning_starts: 32, batch_size: 32, ..DqnParams::paper_lineage() };
    let mut d = Dqn::new(params, 3, 1, SeedTree::new(9)).unwrap();
    let mut diag = StepDiagnostics::default();
    let before = d.q_values(&[0.5]);
    let mut refused = 0;
    for k in 0..64 {
        let t = AgentTransition {
            agent: 0,
            observation: &[0.5],
            action: Action::Discrete(k % 3),
            reward: 3e38,
            next_observation: &[0.5],
            terminal: false,
            episode_end: false,
        };
        if d.learn(&t, &mut diag).is_err() {
            refused += 1;
        }
    }
    assert!(refused > 0, "a sum of 32 losses near f32::MAX overflows");
    assert_eq!(d.q_values(&[0.5]), before, "no overflowing update reached the weights");
}
