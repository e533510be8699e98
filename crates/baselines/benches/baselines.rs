//! Criterion benchmarks: one DQN update at the paper-lineage size, an MLP forward pass at
//! batch 1, and a forward+backward+Adam step at the openai-maddpg size (2×64, batch 1024).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use faer::Mat;
use makrl_baselines::mlp::{Activation, Adam, Cache, Grads, Mlp, mse};
use makrl_baselines::{Dqn, DqnParams};
use makrl_core::{ActContext, Action, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use rand::{RngExt, SeedableRng};

fn dqn_step(c: &mut Criterion) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let obs: Vec<Vec<f64>> = (0..256).map(|_| (0..12).map(|_| rng.random_range(-1.0..1.0)).collect()).collect();
    let mut dqn = Dqn::new(DqnParams::paper_lineage(), 5, 12, SeedTree::new(1)).expect("dqn");
    let mut diag = StepDiagnostics::default();
    // fill past learning_starts so every step trains on a batch of 128
    for i in 0..2000 {
        let t = AgentTransition {
            agent: 0,
            observation: &obs[i % 255],
            action: Action::Discrete(i % 5),
            reward: -0.1,
            next_observation: &obs[i % 255 + 1],
            terminal: false,
            episode_end: false,
        };
        dqn.learn(&t, &mut diag).expect("learn");
    }
    let mut i = 0;
    c.bench_function("dqn_act_learn_paper_lineage_batch128", |b| {
        b.iter(|| {
            i = (i + 1) % 255;
            let a = dqn.act(&obs[i], Mode::Train, ActContext { agent: 0, lookahead: None }).expect("act");
            let t = AgentTransition {
                agent: 0,
                observation: &obs[i],
                action: a,
                reward: -0.1,
                next_observation: &obs[i + 1],
                terminal: false,
                episode_end: false,
            };
            dqn.learn(&t, &mut diag).expect("learn");
            black_box(diag.loss)
        })
    });
}

fn mlp(c: &mut Criterion) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
    let net = Mlp::new(&[18, 64, 64, 5], Activation::Relu, Activation::Tanh, &mut rng);
    let x1 = Mat::from_fn(18, 1, |_, _| rng.random_range(-1.0..1.0));
    let mut cache = Cache::default();
    c.bench_function("mlp_forward_18_64_64_5_batch1", |b| {
        b.iter(|| {
            net.forward(black_box(&x1), &mut cache);
            black_box(cache.output()[(0, 0)])
        })
    });
    let mut critic = Mlp::new(&[69, 64, 64, 1], Activation::Relu, Activation::Identity, &mut rng);
    let x = Mat::from_fn(69, 1024, |_, _| rng.random_range(-1.0..1.0));
    let y = Mat::from_fn(1, 1024, |_, _| rng.random_range(-1.0..1.0));
    let mut adam = Adam::new(&critic, 1e-2);
    let mut g = Grads::zeros_like(&critic);
    c.bench_function("mlp_update_69_64_64_1_batch1024", |b| {
        b.iter(|| {
            critic.forward(&x, &mut cache);
            let (loss, d) = mse(cache.output(), &y);
            critic.backward(&cache, &d, &mut g);
            g.clip_norm(0.5);
            adam.step(&mut critic, &g);
            black_box(loss)
        })
    });
}

criterion_group!(benches, dqn_step, mlp);
criterion_main!(benches);
