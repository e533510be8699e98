//! Environment throughput: random discrete actions, resets included (anchors.md, Python MPE
//! 3.5–3.8 k steps/s for spread N=3 and 4.5–5.0 k steps/s for tag 1 adversary / 2 good).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use makrl_mpe::{Env, EnvConfig, MpeAction, Scenario, VecActions, VecEnv};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

const STEPS: u64 = 10_000;

/// Step `env` `steps` times with uniform random actions, resetting when the episode ends.
fn run(env: &mut Env, rng: &mut rand_pcg::Pcg64Mcg, actions: &mut [MpeAction], steps: u64) -> f64 {
    let mut acc = 0.0;
    for _ in 0..steps {
        for a in actions.iter_mut() {
            // 5 actions from the top bits: (x · 5) >> 64
            *a = MpeAction::Discrete(((u128::from(rng.next_u64()) * 5) >> 64) as usize);
        }
        let out = env.step(actions).expect("step");
        acc += out.rewards[0];
        if out.episode_over {
            env.reset(None);
        }
    }
    acc
}

fn cases() -> Vec<(&'static str, Scenario)> {
    vec![("simple_spread_N3", Scenario::simple_spread(3)), ("simple_tag_1adv_2good", Scenario::simple_tag(2, 1, 0))]
}

fn single_thread(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_steps_single_thread");
    group.throughput(Throughput::Elements(STEPS));
    for (name, scenario) in cases() {
        let mut env = Env::new(EnvConfig::mpe2(scenario)).expect("env");
        env.reset(Some(0));
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);
        let mut actions = vec![MpeAction::Discrete(0); env.num_agents()];
        group.bench_function(name, |b| b.iter(|| black_box(run(&mut env, &mut rng, &mut actions, STEPS))));
    }
    group.finish();
}

fn batch_rayon(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_steps_batch_rayon");
    let envs_per_batch = 64u64;
    group.throughput(Throughput::Elements(STEPS * envs_per_batch / 8));
    for (name, scenario) in cases() {
        let mut batch: Vec<(Env, rand_pcg::Pcg64Mcg, Vec<MpeAction>)> = (0..envs_per_batch)
            .map(|i| {
                let mut env = Env::new(EnvConfig::mpe2(scenario.clone())).expect("env");
                env.reset(Some(i));
                let n = env.num_agents();
                (env, rand_pcg::Pcg64Mcg::seed_from_u64(i), vec![MpeAction::Discrete(0); n])
            })
            .collect();
        group.bench_function(name, |b| {
            b.iter(|| batch.par_iter_mut().map(|(env, rng, actions)| run(env, rng, actions, STEPS / 8)).sum::<f64>())
        });
    }
    group.finish();
}

/// `VecEnv::step` for simple_spread N = 3 (issue target: ≥ 8 M env-steps/s at 1024
/// environments on 2 cores), auto-reset included; the actions cycle through 16 pre-drawn
/// random batches, so drawing them is not timed.
fn vec_env(c: &mut Criterion) {
    let mut group = c.benchmark_group("vec_env_step");
    let scenario = Scenario::simple_spread(3);
    for num_envs in [64usize, 256, 1024, 4096] {
        group.throughput(Throughput::Elements(num_envs as u64));
        let mut vec = VecEnv::new(EnvConfig::mpe2(scenario.clone()), num_envs).expect("vec env");
        vec.reset(Some(0));
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let batches: Vec<Vec<Vec<u32>>> = (0..16)
            .map(|_| {
                (0..3)
                    .map(|_| (0..num_envs).map(|_| ((u128::from(rng.next_u64()) * 5) >> 64) as u32).collect())
                    .collect()
            })
            .collect();
        let refs: Vec<Vec<&[u32]>> = batches.iter().map(|b| b.iter().map(Vec::as_slice).collect()).collect();
        let mut t = 0;
        group.bench_function(format!("simple_spread_N3/{num_envs}"), |b| {
            b.iter(|| {
                t = (t + 1) % refs.len();
                vec.step(VecActions::Discrete(&refs[t])).expect("step");
                black_box(vec.rewards(0)[0])
            })
        });
    }
    group.finish();
}

criterion_group!(benches, single_thread, batch_rayon, vec_env);
criterion_main!(benches);
