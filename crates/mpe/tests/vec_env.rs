//! `VecEnv` equals N independent `Env`s step for step (auto-reset included), whatever the
//! number of threads, and refuses bad action buffers without stepping anything.

use std::time::Duration;

use makrl_mpe::{BoxAction, DEFAULT_KEEP_AWAKE, Env, EnvConfig, MpeAction, Scenario, VecActions, VecEnv, VecEnvError};
use rand::{RngExt, SeedableRng};

fn scenarios() -> Vec<(Scenario, bool)> {
    vec![
        (Scenario::simple_spread(3), false),
        (
            Scenario::SimpleWorldComm {
                num_good: 2,
                num_adversaries: 4,
                num_obstacles: 1,
                num_food: 2,
                num_forests: 2,
            },
            true,
        ),
        (Scenario::CollectTreasure { num_collectors: 3, num_deposits: 2, num_treasures: 3 }, false),
        (Scenario::SimpleReference { local_ratio: 0.5 }, true),
        (Scenario::SimpleSpeakerListener {}, false),
    ]
}

/// Random actions for every agent of every environment, in the VecEnv layout.
fn draw_actions(rng: &mut rand_pcg::Pcg64Mcg, vec: &VecEnv, continuous: bool) -> (Vec<Vec<u32>>, Vec<Vec<f32>>) {
    let m = vec.num_envs();
    let discrete = vec
        .action_spaces()
        .iter()
        .map(|s| (0..m).map(|_| rng.random_range(0..s.discrete() as u32)).collect())
        .collect();
    let boxes = if continuous {
        vec.action_spaces().iter().map(|s| (0..m * s.continuous()).map(|_| rng.random::<f32>()).collect()).collect()
    } else {
        Vec::new()
    };
    (discrete, boxes)
}

/// Run `vec` and independent environments side by side; return a digest of every buffer.
fn run_side_by_side(
    scenario: &Scenario,
    continuous: bool,
    num_envs: usize,
    steps: usize,
    threads: usize,
    keep_awake: Duration,
) -> Vec<f64> {
    let mut config = EnvConfig::mpe2(scenario.clone());
    config.max_cycles = Some(13);
    let mut vec = VecEnv::with_threads(config.clone(), num_envs, threads).expect("vec env");
    assert_eq!(vec.threads(), threads);
    vec.set_keep_awake(keep_awake);
    let mut singles: Vec<Env> = (0..num_envs).map(|_| Env::new(config.clone()).expect("env")).collect();
    vec.reset(Some(100));
    for (k, e) in singles.iter_mut().enumerate() {
        e.reset(Some(100 + k as u64));
    }
    let n = vec.num_agents();
    let dims = vec.obs_dims().to_vec();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
    let mut digest = Vec::new();
    let mut row = vec![0f32; 64];
    let mut ends = 0;
    for t in 0..steps {
        let (discrete, boxes) = draw_actions(&mut rng, &vec, continuous);
        let d_refs: Vec<&[u32]> = discrete.iter().map(Vec::as_slice).collect();
        let b_refs: Vec<&[f32]> = boxes.iter().map(Vec::as_slice).collect();
        vec.step(if continuous { VecActions::Continuous(&b_refs) } else { VecActions::Discrete(&d_refs) })
            .expect("step");
        for (k, env) in singles.iter_mut().enumerate() {
            let actions: Vec<MpeAction> = (0..n)
                .map(|a| {
                    if continuous {
                        let d = vec.action_spaces()[a].continuous();
                        MpeAction::Box(BoxAction::new(&boxes[a][k * d..(k + 1) * d]).expect("box"))
                    } else {
                        MpeAction::Discrete(discrete[a][k] as usize)
                    }
                })
                .collect();
            let out = env.step(&actions).expect("single step");
            let (rewards, terms, truncs, over) =
                (out.rewards.to_vec(), out.terminations.to_vec(), out.truncations.to_vec(), out.episode_over);
            for a in 0..n {
                assert_eq!(vec.rewards(a)[k].to_bits(), rewards[a].to_bits(), "t={t} env {k} agent {a}: reward");
                assert_eq!(vec.terminations(a)[k], terms[a], "t={t} env {k} agent {a}: termination");
                assert_eq!(vec.truncations(a)[k], truncs[a], "t={t} env {k} agent {a}: truncation");
            }
            assert_eq!(vec.ended()[k], over, "t={t} env {k}: ended");
            if over {
                ends += 1;
                assert_eq!(vec.ended_length(k), env.steps());
                for (a, &d) in dims.iter().enumerate() {
                    env.observation_f32(a, &mut row[..d]);
                    assert_eq!(&vec.final_observations(a)[k * d..(k + 1) * d], &row[..d], "t={t} env {k}: final obs");
                }
                env.reset(None);
            }
            for (a, &d) in dims.iter().enumerate() {
                env.observation_f32(a, &mut row[..d]);
                assert_eq!(&vec.observations(a)[k * d..(k + 1) * d], &row[..d], "t={t} env {k} agent {a}: obs");
            }
            assert_eq!(vec.env(k).state(), env.state(), "t={t} env {k}: state");
        }
        for a in 0..n {
            digest.extend(vec.observations(a).iter().map(|v| f64::from(*v)));
            digest.extend_from_slice(vec.rewards(a));
        }
    }
    assert!(ends >= num_envs * (steps / 13), "auto-reset happened {ends} times");
    digest
}

#[test]
fn vec_env_equals_independent_envs_for_any_thread_count() {
    for (scenario, continuous) in scenarios() {
        // 150 environments on 3 threads: shards of 64, 64 and 22
        let one = run_side_by_side(&scenario, continuous, 150, 30, 1, DEFAULT_KEEP_AWAKE);
        let three = run_side_by_side(&scenario, continuous, 150, 30, 3, DEFAULT_KEEP_AWAKE);
        // workers that park after every batch must give the same results
        let parking = run_side_by_side(&scenario, continuous, 150, 30, 2, Duration::ZERO);
        for other in [&three, &parking] {
            assert_eq!(one.len(), other.len());
            let same = one.iter().zip(other).all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "{scenario:?}: threads changed results");
        }
    }
}

#[test]
fn bad_action_buffers_are_refused_before_anything_steps() {
    let config = EnvConfig::mpe2(Scenario::SimpleSpeakerListener {});
    let mut vec = VecEnv::new(config, 4).expect("vec env");
    assert_eq!(vec.step(VecActions::Discrete(&[&[0; 4], &[0; 4]])).unwrap_err(), VecEnvError::NotReset);
    vec.reset(Some(0));
    let before: Vec<_> = (0..4).map(|k| vec.env(k).state().clone()).collect();
    // the speaker has 3 words, the listener 5 moves: 3 is out of range for the speaker
    let err = vec.step(VecActions::Discrete(&[&[0, 1, 2, 3], &[0; 4]])).unwrap_err();
    assert!(matches!(err, VecEnvError::Action { env: 3, .. }), "{err}");
    let err = vec.step(VecActions::Discrete(&[&[0; 3], &[0; 4]])).unwrap_err();
    assert!(matches!(err, VecEnvError::ActionBuffer { agent: 0, expected: 4, got: 3, .. }), "{err}");
    let err = vec.step(VecActions::Continuous(&[&[0.5; 12], &[0.5; 19]])).unwrap_err();
    assert!(matches!(err, VecEnvError::ActionBuffer { agent: 1, expected: 20, got: 19, .. }), "{err}");
    let err = vec.step(VecActions::Continuous(&[&[0.5; 12], &[f32::NAN; 20]])).unwrap_err();
    assert!(matches!(err, VecEnvError::Action { env: 0, .. }), "{err}");
    for (k, b) in before.iter().enumerate() {
        assert_eq!(vec.env(k).state(), b, "env {k} must not have stepped");
        assert_eq!(vec.env(k).steps(), 0);
    }
    assert_eq!(VecEnv::new(EnvConfig::mpe2(Scenario::Simple {}), 0).unwrap_err(), VecEnvError::NoEnvironments);
    // a few zeros too many are refused before anything is cloned or spawned
    let too_many = VecEnv::new(EnvConfig::mpe2(Scenario::Simple {}), 100_000_000).unwrap_err();
    assert_eq!(too_many, VecEnvError::TooMany { what: "num_envs", got: 100_000_000, max: makrl_mpe::MAX_ENVS });
    let threads = VecEnv::with_threads(EnvConfig::mpe2(Scenario::Simple {}), 4, 1_000_000).unwrap_err();
    assert!(threads.to_string().contains("threads = 1000000"), "{threads}");
}
