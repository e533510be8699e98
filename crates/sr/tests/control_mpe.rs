//! MAK-SR in MPE: single-agent go-to-landmark (`simple`) and the faithful preset on guided tag 2v1.

#[path = "../../../tests/common/mpe_loop.rs"]
mod mpe_loop;

use makrl_core::{Independent, Mode, SeedTree};
use makrl_mpe::{Env, EnvConfig, Scenario};
use makrl_sr::{MakSr, MakSrParams};
use mpe_loop::*;

fn learners(env: &Env, params: MakSrParams, seed: u64) -> Independent<MakSr> {
    let dims = env.obs_dims();
    Independent::new(
        (0..env.num_agents())
            .map(|i| MakSr::new(params.clone(), 5, dims[i], SeedTree::new(seed).labelled("agent", i as u64)).unwrap())
            .collect(),
    )
}

#[test]
fn principled_mak_sr_goes_to_the_landmark() {
    let config = EnvConfig::mpe2(Scenario::Simple);
    let random = random_returns(&config, 100, TEST_SEED0)[0];
    let mut tests = Vec::new();
    for seed in [1u64, 2, 3, 4] {
        let mut env = Env::new(config.clone()).unwrap();
        let mut learner = learners(&env, MakSrParams::principled().check().unwrap(), seed);
        run_episodes(&mut env, &mut learner, Mode::Train, 400, seed * 10_000, false);
        let test = mean_per_agent(&run_episodes(&mut env, &mut learner, Mode::Test, 100, TEST_SEED0, false))[0];
        eprintln!("simple, seed {seed}: greedy test return {test:.2} vs uniform random {random:.2}");
        tests.push(test);
    }
    let mean = tests.iter().sum::<f64>() / tests.len() as f64;
    eprintln!("simple: mean greedy test return {mean:.2} vs uniform random {random:.2}");
    // measured: mean −34.1 vs −41.6 (the seeds range from −20.5 to −45.1)
    assert!(mean > random + 0.1 * random.abs(), "mean {mean} does not beat random {random} by 10 %");
}

#[test]
fn faithful_mak_sr_runs_the_paper_protocol() {
    let mut config = guided_2v1();
    config.max_cycles = Some(500);
    let mut env = Env::new(config).unwrap();
    let mut learner = learners(&env, MakSrParams::faithful().check().unwrap(), 7);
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
    eprintln!("faithful MAK-SR on guided 2v1: {decisions} decisions, tie rate {rate:.3}");
    assert!(decisions > 0);
    assert!(rate > 0.3, "tie rate {rate}");
}
