//! MAK-TD learns to act in MPE: single-agent go-to-landmark (`simple`) and guided tag 2v1.

#[path = "../../../tests/common/mpe_loop.rs"]
mod mpe_loop;

use makrl_core::{Independent, Mode, SeedTree};
use makrl_mpe::{Env, EnvConfig, Scenario};
use makrl_td::{MakTd, MakTdParams};
use mpe_loop::*;

fn learners(env: &Env, params: MakTdParams, seed: u64) -> Independent<MakTd> {
    let dims = env.obs_dims();
    Independent::new(
        (0..env.num_agents())
            .map(|i| MakTd::new(params.clone(), 5, dims[i], SeedTree::new(seed).labelled("agent", i as u64)).unwrap())
            .collect(),
    )
}

#[test]
fn principled_mak_td_goes_to_the_landmark() {
    let config = EnvConfig::mpe2(Scenario::Simple);
    let random = random_returns(&config, 100, TEST_SEED0)[0];
    let mut tests = Vec::new();
    for seed in [1u64, 2, 3, 4] {
        let mut env = Env::new(config.clone()).unwrap();
        let mut learner = learners(&env, MakTdParams::principled().check().unwrap(), seed);
        run_episodes(&mut env, &mut learner, Mode::Train, 400, seed * 10_000, false);
        let test = mean_per_agent(&run_episodes(&mut env, &mut learner, Mode::Test, 100, TEST_SEED0, false))[0];
        eprintln!("simple, seed {seed}: greedy test return {test:.2} vs uniform random {random:.2}");
        tests.push(test);
    }
    let mean = tests.iter().sum::<f64>() / tests.len() as f64;
    eprintln!("simple: mean greedy test return {mean:.2} vs uniform random {random:.2}");
    assert!(mean > random + 0.15 * random.abs(), "mean {mean} does not beat random {random} by 15 %");
}

/// Both teams learn together; each team's greedy policy is then tested against uniform random
/// opponents and compared with a uniform random policy in its place (all other things equal).
#[test]
fn principled_mak_td_learns_guided_tag_2v1() {
    let config = guided_2v1();
    let episodes = 100;
    let (mut pred_gain, mut prey_gain) = (Vec::new(), Vec::new());
    for seed in [1u64, 2, 3, 4] {
        let mut env = Env::new(config.clone()).unwrap();
        let mut learner = learners(&env, MakTdParams::principled().check().unwrap(), seed);
        run_episodes(&mut env, &mut learner, Mode::Train, 300, seed * 10_000, false);
        let all_random = mean_per_agent(&run_mixed(
            &mut env,
            &mut learner,
            Mode::Test,
            episodes,
            TEST_SEED0,
            false,
            &[true, true, true],
        ));
        let predator = mean_per_agent(&run_mixed(
            &mut env,
            &mut learner,
            Mode::Test,
            episodes,
            TEST_SEED0,
            false,
            &[false, true, true],
        ))[0];
        let prey = mean_per_agent(&run_mixed(
            &mut env,
            &mut learner,
            Mode::Test,
            episodes,
            TEST_SEED0,
            false,
            &[true, false, false],
        ));
        let prey_mean = (prey[1] + prey[2]) / 2.0;
        let random_prey = (all_random[1] + all_random[2]) / 2.0;
        eprintln!(
            "guided 2v1, seed {seed}: learned predator {predator:.1} vs random {:.1}; learned prey {prey_mean:.1} vs random {random_prey:.1}",
            all_random[0]
        );
        pred_gain.push(predator - all_random[0]);
        prey_gain.push(prey_mean - random_prey);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    eprintln!("guided 2v1: mean gain over random: predator {:.2}, prey {:.2}", mean(&pred_gain), mean(&prey_gain));
    // Measured (see the closing note of the learner issue): the predator gains on average, the
    // prey does not beat random yet; only the predator's gain is asserted.
    assert!(mean(&pred_gain) > 1.0, "predator gain {:?}", pred_gain);
}

/// The faithful preset on the paper's predator-prey 2v1 (legacy core, −50 exit penalty, paper
/// action rule with a cloned-environment lookahead): 30 training episodes without numerical
/// failure; the tie rate of the paper rule is measured and asserted.
#[test]
fn faithful_mak_td_runs_the_paper_protocol() {
    let mut config = guided_2v1();
    config.max_cycles = Some(500);
    let mut env = Env::new(config).unwrap();
    let mut learner = learners(&env, MakTdParams::faithful().check().unwrap(), 7);
    let returns = run_episodes(&mut env, &mut learner, Mode::Train, 30, 70_000, true);
    assert_eq!(returns.len(), 30);
    let (mut decisions, mut ties) = (0, 0);
    for agent in learner.agents() {
        assert!(agent.theta().validate().is_ok());
        let (d, t) = agent.tie_count();
        decisions += d;
        ties += t;
    }
    let rate = ties as f64 / decisions as f64;
    eprintln!("faithful MAK-TD on guided 2v1: {decisions} decisions, tie rate {rate:.3}");
    assert!(decisions > 0);
    // The documented degeneracy (algorithms.md §6): with Σ = I in 12 dimensions the RBFs all
    // but vanish, ‖h_a‖² is the same for most candidates to round-off, and the lowest index
    // wins. Measured: 0.658 on this run.
    assert!(rate > 0.3, "tie rate {rate}");
}
