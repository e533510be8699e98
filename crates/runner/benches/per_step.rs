//! The cost of one agent step (act + learn, averaged over training episodes, refits and torso
//! steps included) of the suite's rows on simple_spread (three agents, 18-component
//! observations, five actions), all in one sitting so that the ratios to the tuned DQN are
//! measured together (issue 39's cost target: ≤ 2× the tuned DQN).
//!
//! Each row is built from configs/suite/simple_spread.toml (the torso rows from their presets),
//! trained for a warm-up of 120 episodes (3000 steps an agent: past every warm-up, one torso
//! refit), then criterion times one training episode of 25 steps; the throughput is per agent
//! step (75 an episode).

use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use makrl_core::{Mode, SeedTree};
use makrl_mpe::Env;
use makrl_runner::{AlgorithmConfig, Scenario, build_learner, run_episode};

const WARM_UP_EPISODES: usize = 120;

fn rows(s: &Scenario) -> Vec<(String, AlgorithmConfig)> {
    let mut out: Vec<(String, AlgorithmConfig)> =
        ["dqn-tuned", "mak-td-tuned", "mak-sr-tuned", "mak-td-fourier-tuned", "mak-sr-fourier-tuned"]
            .iter()
            .map(|name| (name.to_string(), s.file.algorithms[*name].clone()))
            .collect();
    for learner in ["mak-td", "mak-sr"] {
        let torso: AlgorithmConfig =
            toml::from_str(&format!("learner = '{learner}'\npreset = 'principled-torso'")).expect("the torso entry");
        out.push((format!("{learner}-torso"), torso));
    }
    out
}

fn per_step(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/suite/simple_spread.toml");
    let s = Scenario::load(&path).expect("the suite's simple_spread file");
    let mut group = c.benchmark_group("per_agent_step_simple_spread");
    group.sample_size(10);
    group.measurement_time(std::time::Duration::from_secs(20));
    group.throughput(Throughput::Elements(75));
    for (name, cfg) in rows(&s) {
        let mut env = Env::new(s.file.environment.clone()).expect("env");
        env.reset(Some(1));
        let mut learners = build_learner(&cfg, &env, SeedTree::new(7)).expect("learners");
        for _ in 0..WARM_UP_EPISODES {
            run_episode(&mut env, &mut learners, Mode::Train, None).expect("warm-up");
        }
        group.bench_function(&name, |b| {
            b.iter(|| run_episode(&mut env, &mut learners, Mode::Train, None).expect("episode"))
        });
    }
    group.finish();
}

criterion_group!(benches, per_step);
criterion_main!(benches);
