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
    for (name, params) in [
        ("dqn_act_learn_paper_lineage_batch128", DqnParams::paper_lineage()),
        (
            "dqn_update_openai_batch1024",
            DqnParams { learning_starts: 1024, update_every: 1, ..DqnParams::openai_maddpg() },
        ),
    ] {
        let mut dqn = Dqn::new(params, 5, 12, SeedTree::new(1)).expect("dqn");
        let mut diag = StepDiagnostics::default();
        // fill past learning_starts so every step trains on a batch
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
        c.bench_function(name, |b| {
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

fn maddpg_update(c: &mut Criterion) {
    use makrl_baselines::{Maddpg, MaddpgParams};
    use makrl_core::{JointTransition, MultiAgentLearner};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let dims = [12usize, 10, 10];
    let obs: Vec<Vec<Vec<f64>>> = (0..64)
        .map(|_| dims.iter().map(|d| (0..*d).map(|_| rng.random_range(-1.0..1.0)).collect()).collect())
        .collect();
    for (name, params) in [
        ("maddpg_update_paper_lineage_3_agents", MaddpgParams::paper_lineage()),
        (
            "maddpg_update_openai_3_agents_batch1024",
            MaddpgParams { learning_starts: 1024, update_every: 1, ..MaddpgParams::openai_maddpg() },
        ),
    ] {
        let mut m = Maddpg::new(params, &dims, 5, &[0.8, 1.0, 1.0], SeedTree::new(1)).expect("maddpg");
        let mut actions = vec![Action::Discrete(0); 3];
        let mut diag = vec![StepDiagnostics::default(); 3];
        let step = |i: usize, m: &mut Maddpg, actions: &mut Vec<Action>, diag: &mut Vec<StepDiagnostics>| {
            m.act(&obs[i], Mode::Train, None, actions).expect("act");
            let t = JointTransition {
                observations: &obs[i],
                actions,
                rewards: &[-0.1, 0.1, 0.1],
                next_observations: &obs[i + 1],
                terminals: &[false; 3],
                episode_end: false,
            };
            m.learn(&t, diag).expect("learn");
        };
        for i in 0..1100 {
            step(i % 63, &mut m, &mut actions, &mut diag);
        }
        let mut i = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % 63;
                step(i, &mut m, &mut actions, &mut diag);
                black_box(diag[0].loss)
            })
        });
    }
}

fn ddpg_update(c: &mut Criterion) {
    use makrl_baselines::{Ddpg, DdpgParams};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
    let obs: Vec<Vec<f64>> = (0..256).map(|_| (0..12).map(|_| rng.random_range(-1.0..1.0)).collect()).collect();
    for (name, params) in [
        ("ddpg_act_learn_paper_lineage_batch32", DdpgParams::paper_lineage()),
        (
            "ddpg_update_openai_batch1024",
            DdpgParams { learning_starts: 1024, update_every: 1, ..DdpgParams::openai_maddpg() },
        ),
    ] {
        let mut agent = Ddpg::new(params, 12, 5, 1.0, SeedTree::new(1)).expect("ddpg");
        let mut diag = StepDiagnostics::default();
        let mut step = |i: usize, agent: &mut Ddpg| {
            let a = agent.act(&obs[i], Mode::Train, ActContext { agent: 0, lookahead: None }).expect("act");
            let t = AgentTransition {
                agent: 0,
                observation: &obs[i],
                action: a,
                reward: -0.1,
                next_observation: &obs[i + 1],
                terminal: false,
                episode_end: false,
            };
            agent.learn(&t, &mut diag).expect("learn");
            diag.loss
        };
        for i in 0..1100 {
            step(i % 255, &mut agent);
        }
        let mut i = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % 255;
                black_box(step(i, &mut agent))
            })
        });
    }
}

criterion_group!(benches, dqn_step, mlp, maddpg_update, ddpg_update);
criterion_main!(benches);
