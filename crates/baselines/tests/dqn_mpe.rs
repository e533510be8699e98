//! DQN (paper-lineage preset) on MPE's single-agent go-to-landmark task, for comparison with
//! the Kalman learners' control tests (same episode loop, seeds and budget).

#[path = "../../../tests/common/mpe_loop.rs"]
mod mpe_loop;

use makrl_baselines::{Dqn, DqnParams};
use makrl_core::{Independent, Mode, SeedTree};
use makrl_mpe::{Env, EnvConfig, Scenario};
use mpe_loop::*;

#[test]
fn dqn_goes_to_the_landmark() {
    let config = EnvConfig::mpe2(Scenario::Simple {});
    let random = random_returns(&config, 100, TEST_SEED0)[0];
    let mut tests = Vec::new();
    for seed in [1u64, 2, 3, 4] {
        let mut env = Env::new(config.clone()).unwrap();
        let mut learner =
            Independent::new(vec![Dqn::new(DqnParams::paper_lineage(), 5, 4, SeedTree::new(seed)).unwrap()]);
        run_episodes(&mut env, &mut learner, Mode::Train, 400, seed * 10_000, false);
        let test = mean_per_agent(&run_episodes(&mut env, &mut learner, Mode::Test, 100, TEST_SEED0, false))[0];
        eprintln!("DQN simple, seed {seed}: greedy test return {test:.2} vs uniform random {random:.2}");
        tests.push(test);
    }
    let mean = tests.iter().sum::<f64>() / tests.len() as f64;
    eprintln!("DQN simple: mean {mean:.2} vs random {random:.2}");
    // measured: −8.3 … −8.6 per seed against −41.6 for random
    assert!(mean > 0.25 * random, "mean {mean} vs random {random}");
}
