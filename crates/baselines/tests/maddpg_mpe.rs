//! MADDPG on a two-agent cooperative MPE task (mpe2 simple_spread, N = 2): the return improves
//! over the first episodes. The openai-maddpg preset with a shorter warm-up and more frequent
//! updates so the test fits CI (batch 256, learning after 2560 samples, an update every 25 steps).

#[path = "../../../tests/common/mpe_loop.rs"]
mod mpe_loop;

use makrl_baselines::{Maddpg, MaddpgParams};
use makrl_core::{Mode, SeedTree};
use makrl_mpe::{Env, EnvConfig, Scenario};
use mpe_loop::*;

#[test]
fn maddpg_improves_on_cooperative_spread() {
    let config = EnvConfig::mpe2(Scenario::simple_spread(2));
    let params =
        MaddpgParams { batch_size: 256, learning_starts: 2560, update_every: 25, ..MaddpgParams::openai_maddpg() };
    for seed in [1u64, 2] {
        let mut env = Env::new(config.clone()).unwrap();
        let dims = env.obs_dims();
        let mut learner = Maddpg::new(params.clone(), &dims, 5, &[1.0, 1.0], SeedTree::new(seed)).unwrap();
        let returns = run_episodes(&mut env, &mut learner, Mode::Train, 600, seed * 10_000, false);
        let team =
            |r: &[Vec<f64>]| r.iter().map(|e| e.iter().sum::<f64>() / e.len() as f64).sum::<f64>() / r.len() as f64;
        let (first, last) = (team(&returns[..100]), team(&returns[500..]));
        eprintln!("MADDPG spread N=2, seed {seed}: mean return, episodes 1–100 {first:.2}, 501–600 {last:.2}");
        assert!(last > first + 0.15 * first.abs(), "seed {seed}: {first} → {last}");
    }
}
