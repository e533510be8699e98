//! Run one random episode of guided tag 2v1 (the paper's predator-prey 2v1), print each agent's
//! return and write the episode as SVG frames.
//!
//! `cargo run --release -p makrl-mpe --example random_episode -- [OUT_DIR]`

use makrl_mpe::render::{RenderOptions, render_episode};
use makrl_mpe::{Env, EnvConfig, GuidedVariant, MpeAction, Scenario};
use rand::{Rng, SeedableRng};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out_dir = std::env::args().nth(1).unwrap_or_else(|| "target/mpe-frames".into());
    let mut config = EnvConfig::legacy(Scenario::GuidedTag { variant: GuidedVariant::TwoVsOne });
    config.done_penalty = -50.0;
    config.max_cycles = Some(100);
    let mut env = Env::new(config)?;
    env.reset(Some(0));
    let names: Vec<String> = env.agent_names().map(String::from).collect();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(0);
    let mut returns = vec![0.0; env.num_agents()];
    let mut states = vec![env.state().clone()];
    loop {
        let actions: Vec<MpeAction> =
            (0..env.num_agents()).map(|_| MpeAction::Discrete((rng.next_u32() % 5) as usize)).collect();
        let out = env.step(&actions)?;
        for (r, x) in returns.iter_mut().zip(out.rewards) {
            *r += x;
        }
        let over = out.episode_over;
        states.push(env.state().clone());
        if over {
            break;
        }
    }
    println!("episode of {} steps", env.steps());
    for (name, r) in names.iter().zip(&returns) {
        println!("  {name:8} return {r:9.3}");
    }
    std::fs::create_dir_all(&out_dir)?;
    for (k, svg) in render_episode(env.world(), &states, RenderOptions::default()).iter().enumerate() {
        std::fs::write(format!("{out_dir}/frame_{k:03}.svg"), svg)?;
    }
    println!("wrote {} SVG frames to {out_dir}/", states.len());
    Ok(())
}
