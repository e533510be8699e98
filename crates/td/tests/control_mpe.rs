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

const SEEDS: [u64; 16] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16];

/// The principled preset (the posterior at the TD fixed point, posterior sampling). Measured over
/// these 16 seeds (400 training episodes): every seed beats a uniform random policy (worst −33.4
/// against −41.6), mean −22.93 (45 % better; standing still scores −35.3, a hand-written
/// controller −8.3). The `principled_lstd` preset had worst −25.9, mean −19.75; the Kalman
/// estimator with UCB and 9 random RBFs averaged −31.8; the grid with full covariances −20.26.
#[test]
fn principled_mak_td_goes_to_the_landmark() {
    let random = random_returns(&EnvConfig::mpe2(Scenario::Simple {}), 100, TEST_SEED0)[0];
    let tests =
        simple_test_returns(&SEEDS, 400, |env, seed| learners(env, MakTdParams::principled().check().unwrap(), seed));
    let mean = tests.iter().sum::<f64>() / tests.len() as f64;
    eprintln!("simple: greedy test returns {tests:.1?}, mean {mean:.2} vs uniform random {random:.2}");
    assert!(tests.iter().all(|t| *t > random), "a seed does not beat random {random}: {tests:?}");
    assert!(mean > random + 0.4 * random.abs(), "mean {mean} does not beat random {random} by 40 %");
}

/// The principled preset on guided tag 2v1: both teams learn together for 300 episodes, then
/// each team's greedy policy plays 100 test episodes against uniform random opponents and is
/// compared with a uniform random policy in its place (all else equal). Measured over these 16
/// seeds with the principled (posterior) preset: the predator gains +34.6 per episode on average
/// (14 of 16 seeds positive; a random predator scores +3.8), the prey +5.12 each (14 of 16; a
/// random prey scores −27.8): both just above the asserted bounds. The `principled_lstd` preset:
/// +49.4 (16 of 16) and +8.47 (14 of 16); with full-covariance grid RBFs +37.5 and +8.98.
#[test]
fn principled_mak_td_beats_random_on_guided_tag_2v1() {
    let gains = guided_2v1_gains(
        &SEEDS,
        300,
        |env, seed| learners(env, MakTdParams::principled().check().unwrap(), seed),
        |l| l.agents().iter().for_each(|a| assert!(a.theta().validate().is_ok())),
    );
    let (predator, pred_pos, prey, prey_pos) = gain_summary(&gains);
    assert!(predator > 30.0 && pred_pos >= 14, "predator gain {predator}, {pred_pos} seeds positive");
    assert!(prey > 5.0 && prey_pos >= 12, "prey gain {prey}, {prey_pos} seeds positive");
}

/// The previous principled preset — the Kalman estimator (Bellman residual) with UCB on 9
/// random RBFs — on the same protocol shows no gain; what is asserted is that 300 training
/// episodes leave every filter valid, and the gains are printed (measured over 16 seeds:
/// predator −3.4 on average, prey −1.5).
#[test]
fn kalman_mak_td_on_guided_tag_2v1_stays_sound_with_random_rbfs() {
    let kalman = || MakTdParams::principled_kalman().check().unwrap();
    let gains = guided_2v1_gains(
        &SEEDS[..4],
        300,
        |env, seed| learners(env, kalman(), seed),
        |l| l.agents().iter().for_each(|a| assert!(a.theta().gaussian().is_some_and(|g| g.validate().is_ok()))),
    );
    for (seed, (predator, prey)) in SEEDS.iter().zip(&gains) {
        eprintln!("guided 2v1, seed {seed}: gain over random: predator {predator:.1}, prey {prey:.1}");
        assert!(predator.is_finite() && prey.is_finite());
    }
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
