//! MAK-SR learns to act in MPE: single-agent go-to-landmark (`simple`) and guided tag 2v1.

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

const SEEDS: [u64; 16] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16];

/// Every seed beats random and the mean beats it by ≥ 40 %.
fn assert_goes_to_the_landmark(params: MakSrParams) {
    let random = random_returns(&EnvConfig::mpe2(Scenario::Simple {}), 100, TEST_SEED0)[0];
    let tests = simple_test_returns(&SEEDS, 400, |env, seed| learners(env, params.clone(), seed));
    let mean = tests.iter().sum::<f64>() / tests.len() as f64;
    eprintln!("simple: greedy test returns {tests:.1?}, mean {mean:.2} vs uniform random {random:.2}");
    assert!(tests.iter().all(|t| *t > random), "a seed does not beat random {random}: {tests:?}");
    assert!(mean > random + 0.4 * random.abs(), "mean {mean} does not beat random {random} by 40 %");
}

/// The principled preset (the posterior at the TD fixed point, posterior sampling). Measured over
/// these 16 seeds (400 training episodes): every seed beats a uniform random policy, the worst
/// only just (−41.1 against −41.6), mean −23.02 (45 % better; standing still scores −35.3, a
/// hand-written controller −8.3, DQN −8.4). The previous preset (`principled_lstd`) had worst
/// −25.9, mean −19.61.
#[test]
fn principled_mak_sr_goes_to_the_landmark() {
    assert_goes_to_the_landmark(MakSrParams::principled().check().unwrap());
}

/// The previous principled preset (Kalman SR filter, UCB, 25 random RBFs) learns this task too:
/// every seed beats random (worst −29.7), mean −16.2.
#[test]
fn principled_kalman_mak_sr_goes_to_the_landmark() {
    assert_goes_to_the_landmark(MakSrParams::principled_kalman().check().unwrap());
}

/// The principled preset on guided tag 2v1: both teams learn together for 300 episodes, then
/// each team's greedy policy plays 100 test episodes against uniform random opponents and is
/// compared with a uniform random policy in its place (all else equal). Measured over these 16
/// seeds with the principled (posterior) preset: the predator gains +52.7 per episode on average
/// (15 of 16 seeds positive; a random predator scores +3.8), the prey +8.06 each (15 of 16; a
/// random prey scores −27.8). The previous preset (`principled_lstd`): +53.3 (16 of 16), +6.62
/// (14 of 16).
#[test]
fn principled_mak_sr_beats_random_on_guided_tag_2v1() {
    let gains = guided_2v1_gains(
        &SEEDS,
        300,
        |env, seed| learners(env, MakSrParams::principled().check().unwrap(), seed),
        |l| l.agents().iter().for_each(|a| assert!(a.validate().is_ok())),
    );
    let (predator, pred_pos, prey, prey_pos) = gain_summary(&gains);
    assert!(predator > 30.0 && pred_pos >= 14, "predator gain {predator}, {pred_pos} seeds positive");
    assert!(prey > 3.0 && prey_pos >= 12, "prey gain {prey}, {prey_pos} seeds positive");
}

/// The previous principled preset (Kalman SR filter, MMAE bank on θ, UCB, 25 random RBFs) on the
/// same protocol: its predator does worse than a random one. Asserted: 300 training episodes
/// leave every filter valid. Reported (measured over 16 seeds): predator −16.1, prey +1.6.
#[test]
fn principled_kalman_mak_sr_on_guided_tag_2v1_stays_sound() {
    let gains = guided_2v1_gains(
        &SEEDS[..4],
        300,
        |env, seed| learners(env, MakSrParams::principled_kalman().check().unwrap(), seed),
        |l| l.agents().iter().for_each(|a| assert!(a.validate().is_ok())),
    );
    for (seed, (predator, prey)) in SEEDS.iter().zip(&gains) {
        eprintln!("guided 2v1, seed {seed}: gain over random: predator {predator:.1}, prey {prey:.1}");
        assert!(predator.is_finite() && prey.is_finite());
    }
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
        assert!(agent.validate().is_ok());
        let (d, t) = agent.tie_count();
        decisions += d;
        ties += t;
    }
    let rate = ties as f64 / decisions as f64;
    eprintln!("faithful MAK-SR on guided 2v1: {decisions} decisions, tie rate {rate:.3}");
    assert!(decisions > 0);
    assert!(rate > 0.3, "tie rate {rate}");
}
