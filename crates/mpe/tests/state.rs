//! `Env::save_state` / `Env::from_state`: a restored environment continues bit-identically to
//! the original, mid-episode and across resets, for every scenario on both cores (through
//! serde's JSON form, so the serialised state is the whole state); states that do not fit
//! their scenario are refused, naming the field.

use makrl_mpe::{
    Env, EnvConfig, EnvState, MpeAction, MpeError, Scenario, VecActions, VecEnv, VecEnvError, VecEnvState,
};

/// Every scenario by its TOML name (the defaults of mpe2's keyword arguments), and the paper's
/// guided tag in its three variants.
fn scenarios() -> Vec<Scenario> {
    let names = [
        r#"{"name": "simple"}"#,
        r#"{"name": "simple_spread"}"#,
        r#"{"name": "simple_adversary"}"#,
        r#"{"name": "simple_push"}"#,
        r#"{"name": "simple_tag"}"#,
        r#"{"name": "simple_reference"}"#,
        r#"{"name": "simple_speaker_listener"}"#,
        r#"{"name": "simple_crypto"}"#,
        r#"{"name": "simple_world_comm"}"#,
        r#"{"name": "collect_treasure"}"#,
        r#"{"name": "simple_formation"}"#,
        r#"{"name": "simple_line"}"#,
        r#"{"name": "guided_tag", "variant": "1v1"}"#,
        r#"{"name": "guided_tag", "variant": "1v2"}"#,
        r#"{"name": "guided_tag", "variant": "2v1"}"#,
        r#"{"name": "simple_spread", "n": 4, "num_agent_neighbors": 2, "num_landmark_neighbors": 5}"#,
        r#"{"name": "simple_tag", "num_agent_neighbors": 2, "num_landmark_neighbors": 1, "curriculum": true}"#,
        r#"{"name": "simple_adversary", "num_agent_neighbors": 1}"#,
    ];
    names.iter().map(|n| serde_json::from_str(n).unwrap()).collect()
}

/// A joint action drawn from `x` (an LCG), one per agent within its discrete space.
fn actions(env: &Env, x: &mut u64) -> Vec<MpeAction> {
    (0..env.num_agents())
        .map(|i| {
            *x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            MpeAction::Discrete((*x >> 33) as usize % env.action_count(i))
        })
        .collect()
}

/// Everything a step shows, bit for bit.
fn snapshot(env: &Env) -> Vec<u64> {
    let mut out: Vec<u64> = env.observations().iter().flatten().map(|v| v.to_bits()).collect();
    out.extend(env.save_state().config().max_cycles.map(|c| c as u64));
    out.extend(serde_json::to_string(&env.save_state()).unwrap().bytes().map(u64::from));
    out
}

/// `k` steps of `env` and of a copy restored from its JSON state after `at` of them, with the
/// same actions, resetting both (the next seed) when the episode ends: the same bits throughout.
fn continues_identically(config: EnvConfig, label: &str) {
    let mut env = Env::new(config).unwrap();
    env.reset(Some(7));
    let mut x = 1u64;
    for _ in 0..13 {
        let a = actions(&env, &mut x);
        if matches!(env.step(&a), Err(MpeError::EpisodeOver)) {
            env.reset(Some(8));
        }
    }
    env.set_curriculum_stage(1);
    let json = serde_json::to_string(&env.save_state()).unwrap();
    let mut copy = Env::from_state(serde_json::from_str::<EnvState>(&json).unwrap()).unwrap();
    assert_eq!(snapshot(&copy), snapshot(&env), "{label}: restored state");
    for step in 0..60 {
        let a = actions(&env, &mut x);
        match (env.step(&a), copy.step(&a)) {
            (Ok(ra), Ok(rb)) => {
                let bits = |r: &[f64]| r.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(ra.rewards), bits(rb.rewards), "{label}: rewards at step {step}");
                assert_eq!(ra.terminations, rb.terminations, "{label}: terminations at step {step}");
                assert_eq!(ra.truncations, rb.truncations, "{label}: truncations at step {step}");
            }
            (Err(MpeError::EpisodeOver), Err(MpeError::EpisodeOver)) => {
                env.reset(Some(9 + step));
                copy.reset(Some(9 + step));
            }
            (a, b) => panic!("{label}: step {step}: {:?} against {:?}", a.map(|_| ()), b.map(|_| ())),
        }
        assert_eq!(snapshot(&copy), snapshot(&env), "{label}: state after step {step}");
    }
    assert!(env.steps() > 0);
}

#[test]
fn a_restored_environment_continues_bit_identically_on_every_scenario_and_core() {
    for scenario in scenarios() {
        let legacy = matches!(scenario, Scenario::GuidedTag { .. });
        let mut modern = EnvConfig::mpe2(scenario.clone());
        modern.max_cycles = Some(25);
        continues_identically(modern, &format!("{scenario:?} modern"));
        if legacy {
            let mut config = EnvConfig::legacy(scenario.clone());
            config.max_cycles = Some(30);
            config.done_penalty = -50.0;
            continues_identically(config, &format!("{scenario:?} legacy"));
        }
    }
}

/// A never-reset environment restores too, and its copy's first reset is the original's.
#[test]
fn a_fresh_environment_restores_and_resets_alike() {
    for scenario in scenarios() {
        let env = Env::new(EnvConfig::mpe2(scenario)).unwrap();
        let mut copy = Env::from_state(env.save_state()).unwrap();
        let mut env = env;
        assert!(matches!(copy.step(&actions(&env, &mut 3)), Err(MpeError::NotReset)));
        let (a, b) = (env.reset(Some(4)).to_vec(), copy.reset(Some(4)).to_vec());
        assert_eq!(a, b);
        assert_eq!(snapshot(&copy), snapshot(&env));
    }
}

/// The JSON state of simple_adversary on the original core (its reset stream is MT19937's
/// words, which JSON values hold; numpy's PCG64 state is two u128) one step into an episode.
fn adversary_state() -> String {
    let scenario: Scenario = serde_json::from_str(r#"{"name": "simple_adversary"}"#).unwrap();
    let mut env = Env::new(EnvConfig::legacy(scenario)).unwrap();
    env.reset(Some(1));
    env.step(&actions(&env, &mut 5)).unwrap();
    serde_json::to_string(&env.save_state()).unwrap()
}

/// Edit one field of [`adversary_state`] and restore it.
fn restore_edited(edit: impl Fn(&mut serde_json::Value)) -> Result<Env, MpeError> {
    let mut value: serde_json::Value = serde_json::from_str(&adversary_state()).unwrap();
    edit(&mut value);
    let state: EnvState = serde_json::from_value(value).unwrap();
    Env::from_state(state)
}

/// The JSON object that follows `"key":` in `json` (balanced braces).
fn object_after<'a>(json: &'a str, key: &str) -> &'a str {
    let start = json.find(&format!("\"{key}\":")).unwrap() + key.len() + 3;
    let mut depth = 0;
    for (k, c) in json[start..].char_indices() {
        depth += match c {
            '{' => 1,
            '}' => -1,
            _ => 0,
        };
        if depth == 0 {
            return &json[start..start + k + 1];
        }
    }
    panic!("no object after {key}")
}

/// An edit of a JSON state.
type Edit = Box<dyn Fn(&mut serde_json::Value)>;

#[test]
fn states_that_do_not_fit_their_scenario_are_refused_by_field() {
    assert!(restore_edited(|_| {}).is_ok(), "the unedited state restores");
    let cases: Vec<(&str, Edit)> = vec![
        ("obs[0]", Box::new(|v| v["obs"][0].as_array_mut().unwrap().truncate(3))),
        ("obs", Box::new(|v| v["obs"].as_array_mut().unwrap().pop().map(drop).unwrap())),
        ("rewards", Box::new(|v| v["rewards"].as_array_mut().unwrap().push(0.0.into()))),
        ("world.agents", Box::new(|v| v["world"]["agents"].as_array_mut().unwrap().truncate(1))),
        ("world.comm", Box::new(|v| v["world"]["comm"] = vec![0.0; 7].into())),
        ("draws.goal", Box::new(|v| v["draws"]["goal"] = 9.into())),
        ("agents[0]", Box::new(|v| v["agents"][0]["name"] = "someone".into())),
        ("agents[1]", Box::new(|v| v["agents"][1]["mass"] = 0.0.into())),
        ("landmarks", Box::new(|v| v["landmarks"].as_array_mut().unwrap().truncate(1))),
        (
            "over",
            Box::new(|v| {
                v["started"] = false.into();
                v["over"] = true.into();
            }),
        ),
    ];
    for (field, edit) in cases {
        match restore_edited(edit) {
            Err(MpeError::InvalidState(why)) => assert!(why.starts_with(field), "{field}: {why}"),
            other => panic!("{field}: {other:?}"),
        }
    }
    // the other core's reset stream (numpy's PCG64 in a state of the original core)
    let modern: Scenario = serde_json::from_str(r#"{"name": "simple_adversary"}"#).unwrap();
    let numpy = serde_json::to_string(&Env::new(EnvConfig::mpe2(modern)).unwrap().save_state()).unwrap();
    let legacy = adversary_state();
    let spliced = legacy.replacen(object_after(&legacy, "rng"), object_after(&numpy, "rng"), 1);
    match Env::from_state(serde_json::from_str(&spliced).unwrap()) {
        Err(MpeError::InvalidState(why)) => assert!(why.starts_with("rng"), "{why}"),
        other => panic!("rng: {other:?}"),
    }
    // a Mersenne Twister state of the wrong size does not even deserialise
    let scenario: Scenario = serde_json::from_str(r#"{"name": "guided_tag", "variant": "2v1"}"#).unwrap();
    let mut value = serde_json::to_value(Env::new(EnvConfig::legacy(scenario)).unwrap().save_state()).unwrap();
    value["rng"]["Legacy"]["mt"].as_array_mut().unwrap().truncate(100);
    let err = serde_json::from_value::<EnvState>(value).unwrap_err().to_string();
    assert!(err.contains("624"), "{err}");
}

/// A batch restored from its JSON state, on another number of threads, continues
/// bit-identically (observations, final observations, rewards, flags, auto-resets); a state
/// whose sub-environments disagree is refused.
#[test]
fn a_restored_vec_env_continues_bit_identically() {
    let scenario: Scenario = serde_json::from_str(r#"{"name": "simple_tag", "curriculum": true}"#).unwrap();
    let mut config = EnvConfig::mpe2(scenario);
    config.max_cycles = Some(9);
    let mut vec = VecEnv::with_threads(config, 37, 2).unwrap();
    vec.reset(Some(3));
    let n = vec.num_agents();
    let mut x = 5u64;
    let mut draw = |vec: &VecEnv| -> Vec<Vec<u32>> {
        (0..n)
            .map(|a| {
                (0..vec.num_envs())
                    .map(|_| {
                        x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                        ((x >> 33) % vec.action_spaces()[a].discrete() as u64) as u32
                    })
                    .collect()
            })
            .collect()
    };
    for _ in 0..13 {
        let a = draw(&vec);
        let refs: Vec<&[u32]> = a.iter().map(Vec::as_slice).collect();
        vec.step(VecActions::Discrete(&refs)).unwrap();
    }
    vec.set_curriculum_stage(2);
    let json = serde_json::to_string(&vec.save_state()).unwrap();
    let mut copy = VecEnv::from_state(serde_json::from_str::<VecEnvState>(&json).unwrap(), Some(1)).unwrap();
    assert_eq!(copy.threads(), 1);
    assert_eq!(copy.curriculum_stage(), 2);
    let bits32 = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let bits64 = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for step in 0..20 {
        let a = draw(&vec);
        let refs: Vec<&[u32]> = a.iter().map(Vec::as_slice).collect();
        vec.step(VecActions::Discrete(&refs)).unwrap();
        copy.step(VecActions::Discrete(&refs)).unwrap();
        assert_eq!(vec.ended(), copy.ended(), "ended at step {step}");
        for ag in 0..n {
            assert_eq!(bits32(vec.observations(ag)), bits32(copy.observations(ag)), "obs at step {step}");
            assert_eq!(bits32(vec.final_observations(ag)), bits32(copy.final_observations(ag)));
            assert_eq!(bits64(vec.rewards(ag)), bits64(copy.rewards(ag)), "rewards at step {step}");
            assert_eq!(vec.terminations(ag), copy.terminations(ag));
            assert_eq!(vec.truncations(ag), copy.truncations(ag));
        }
    }
    // a sub-environment of another scenario (its JSON put in place of envs[3]'s)
    let other = Env::new(EnvConfig::mpe2(serde_json::from_str(r#"{"name": "simple"}"#).unwrap())).unwrap();
    let third = serde_json::to_string(&vec.save_state()).unwrap();
    let env3 = serde_json::to_string(&vec.env(3).save_state()).unwrap();
    assert!(third.contains(&env3));
    let mixed = third.replacen(&env3, &serde_json::to_string(&other.save_state()).unwrap(), 1);
    let err = VecEnv::from_state(serde_json::from_str(&mixed).unwrap(), None).unwrap_err();
    assert!(matches!(&err, VecEnvError::InvalidState(m) if m.contains("envs[3]")), "{err}");
}
