//! Throughput of makrl-mpe for the side-by-side comparison in tools/bench/mpe_side_by_side.py:
//! simple_spread N = 3 with uniform random discrete actions drawn every step (as the Python
//! peers do), a single `Env` on one thread and `VecEnv` at several batch sizes. Prints one
//! JSON object per measurement.
//!
//! `cargo run --release -p makrl-mpe --example speed -- [seconds per measurement] [threads]`

use std::time::{Duration, Instant};

use makrl_mpe::{Env, EnvConfig, MpeAction, PARALLEL_MIN_ENVS, Scenario, VecActions, VecEnv};
use rand::{Rng, SeedableRng};

fn scenario() -> Scenario {
    Scenario::simple_spread(3)
}

/// An action in 0..5 from the top bits of a 64-bit draw.
fn draw(rng: &mut rand_pcg::Pcg64Mcg) -> u32 {
    ((u128::from(rng.next_u64()) * 5) >> 64) as u32
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seconds: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2.0);
    // without a thread count, VecEnv::new's own choice
    let threads: Option<usize> = args.get(2).and_then(|s| s.parse().ok());
    let budget = Duration::from_secs_f64(seconds);
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);

    let mut env = Env::new(EnvConfig::mpe2(scenario())).expect("env");
    env.reset(Some(0));
    let mut actions = [MpeAction::Discrete(0); 3];
    let (mut steps, start) = (0u64, Instant::now());
    while start.elapsed() < budget {
        for _ in 0..1000 {
            for a in &mut actions {
                *a = MpeAction::Discrete(draw(&mut rng) as usize);
            }
            if env.step(&actions).expect("step").episode_over {
                env.reset(None);
            }
        }
        steps += 1000;
    }
    let rate = steps as f64 / start.elapsed().as_secs_f64();
    println!(r#"{{"what": "single", "num_envs": 1, "threads": 1, "steps_per_s": {rate:.1}}}"#);

    for num_envs in [64usize, 128, 256, 512, 1024, 4096] {
        let config = EnvConfig::mpe2(scenario());
        let mut vec = match threads {
            Some(t) => VecEnv::with_threads(config, num_envs, t),
            None => VecEnv::new(config, num_envs),
        }
        .expect("vec env");
        let used = threads.unwrap_or(if num_envs < PARALLEL_MIN_ENVS { 1 } else { rayon::current_num_threads() });
        vec.reset(Some(0));
        let mut buffers = vec![vec![0u32; num_envs]; 3];
        let (mut calls, start) = (0u64, Instant::now());
        while start.elapsed() < budget {
            for b in &mut buffers {
                for x in b.iter_mut() {
                    *x = draw(&mut rng);
                }
            }
            let refs: Vec<&[u32]> = buffers.iter().map(Vec::as_slice).collect();
            vec.step(VecActions::Discrete(&refs)).expect("step");
            calls += 1;
        }
        let rate = (calls * num_envs as u64) as f64 / start.elapsed().as_secs_f64();
        println!(r#"{{"what": "vec_env", "num_envs": {num_envs}, "threads": {used}, "steps_per_s": {rate:.1}}}"#);
    }
}
