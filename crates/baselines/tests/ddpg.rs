//! DDPG learns a 1-D continuous target-reaching task: x′ = clip(x + 0.1·clip(a, −1, 1)),
//! reward −|x − 0.5|, 30-step episodes from x ~ U(−1, 1).

use makrl_baselines::{Ddpg, DdpgParams};
use makrl_core::{
    ActContext, Action, AgentLearner, AgentTransition, ContinuousAction, Mode, SeedTree, StepDiagnostics,
};
use rand::{RngExt, SeedableRng};

const TARGET: f64 = 0.5;

fn episode(
    policy: &mut dyn FnMut(&[f64]) -> Action,
    learn: &mut dyn FnMut(&AgentTransition<'_>),
    rng: &mut rand_pcg::Pcg64,
) -> f64 {
    let mut x: f64 = rng.random_range(-1.0..1.0);
    let mut ret = 0.0;
    for k in 0..30 {
        let s = [x];
        let a = policy(&s);
        let Action::Continuous(v) = a else { panic!("continuous action expected") };
        x = (x + 0.1 * v.as_slice()[0].clamp(-1.0, 1.0)).clamp(-1.0, 1.0);
        let r = -(x - TARGET).abs();
        ret += r;
        learn(&AgentTransition {
            agent: 0,
            observation: &s,
            action: a,
            reward: r,
            next_observation: &[x],
            terminal: false,
            episode_end: k == 29,
        });
    }
    ret
}

#[test]
fn ddpg_reaches_the_target() {
    let mut coin = rand_pcg::Pcg64::seed_from_u64(78);
    let mut test_rng = rand_pcg::Pcg64::seed_from_u64(77);
    let random = (0..100)
        .map(|_| {
            episode(
                &mut |_| Action::Continuous(ContinuousAction::new(&[coin.random_range(-1.0..1.0)]).unwrap()),
                &mut |_| {},
                &mut test_rng,
            )
        })
        .sum::<f64>()
        / 100.0;
    for seed in [1u64, 2, 3] {
        let agent =
            std::cell::RefCell::new(Ddpg::new(DdpgParams::paper_lineage(), 1, 1, 1.0, SeedTree::new(seed)).unwrap());
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let mut diag = StepDiagnostics::default();
        for _ in 0..100 {
            agent.borrow_mut().begin_episode(Mode::Train);
            episode(
                &mut |s| agent.borrow_mut().act(s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap(),
                &mut |t| agent.borrow_mut().learn(t, &mut diag).unwrap(),
                &mut rng,
            );
        }
        let mut test_rng = rand_pcg::Pcg64::seed_from_u64(77);
        let test = (0..100)
            .map(|_| {
                episode(
                    &mut |s| agent.borrow_mut().act(s, Mode::Test, ActContext { agent: 0, lookahead: None }).unwrap(),
                    &mut |_| {},
                    &mut test_rng,
                )
            })
            .sum::<f64>()
            / 100.0;
        eprintln!("DDPG seed {seed}: deterministic test return {test:.2} vs uniform random {random:.2}");
        // margin: at least 75 % of the gap between random (−20.0) and 0 closed (measured −3.0 … −3.2)
        assert!(test > 0.25 * random, "seed {seed}: {test} vs random {random}");
        assert!(diag.named.get(makrl_baselines::ACTOR_LOSS).is_some_and(f64::is_finite));
    }
}
