//! Replay every trajectory recorded from mpe2 1.1.1 by `tools/golden/record_mpe2.py`
//! (tests/golden/mpe2, schema in tools/golden/README.md): all twelve scenarios, discrete
//! and continuous actions, two episodes per file (a seeded reset, then an unseeded one that
//! continues the reset stream). Initial states come from `reset(seed)` itself (seed parity),
//! not from the file.
//!
//! What must hold: states (positions, velocities, utterances) and f32 observations equal to
//! the bit; rewards within 2 ulp of their magnitude, `2⁻⁵¹·max(1, |r|)` (measured: 54 of
//! 21 000 rewards differ, by one or two ulp), because numpy evaluates `exp` and `arctan2` with its own
//! SIMD kernels, which differ from the platform libm in the last bit on some inputs (the
//! boundary penalties of tag-like scenarios and simple_formation's angles); termination and
//! truncation flags equal.

use std::path::Path;

use makrl_mpe::{BenchmarkData, BoxAction, Env, EnvConfig, MpeAction, RewardVariant, Scenario, WorldState};
use serde_json::Value;

mod common;

use common::{f, golden_files};

fn kw_usize(kw: &Value, key: &str, default: usize) -> usize {
    kw.get(key).and_then(Value::as_u64).map_or(default, |x| x as usize)
}

fn kw_opt_usize(kw: &Value, key: &str) -> Option<usize> {
    kw.get(key).and_then(Value::as_u64).map(|x| x as usize)
}

fn kw_bool(kw: &Value, key: &str) -> bool {
    kw.get(key).and_then(Value::as_bool).unwrap_or(false)
}

fn kw_f64(kw: &Value, key: &str, default: f64) -> f64 {
    kw.get(key).and_then(Value::as_f64).unwrap_or(default)
}

/// The scenario a golden file was recorded with.
fn scenario_of(g: &Value) -> Scenario {
    let kw = &g["env_kwargs"];
    match g["env"].as_str().expect("env") {
        "simple_v3" => Scenario::Simple {},
        "simple_spread_v3" => Scenario::SimpleSpread {
            n: kw_usize(kw, "N", 3),
            local_ratio: kw_f64(kw, "local_ratio", 0.5),
            reward: RewardVariant::Modern,
            terminate_on_success: kw_bool(kw, "terminate_on_success"),
            curriculum: kw_bool(kw, "curriculum"),
            num_agent_neighbors: kw_opt_usize(kw, "num_agent_neighbors"),
            num_landmark_neighbors: kw_opt_usize(kw, "num_landmark_neighbors"),
        },
        "simple_adversary_v3" => Scenario::SimpleAdversary {
            n: kw_usize(kw, "N", 2),
            reward: RewardVariant::Modern,
            num_agent_neighbors: kw_opt_usize(kw, "num_agent_neighbors"),
            num_landmark_neighbors: kw_opt_usize(kw, "num_landmark_neighbors"),
        },
        "simple_push_v3" => Scenario::SimplePush {},
        "simple_tag_v3" => Scenario::SimpleTag {
            num_good: kw_usize(kw, "num_good", 1),
            num_adversaries: kw_usize(kw, "num_adversaries", 3),
            num_obstacles: kw_usize(kw, "num_obstacles", 2),
            terminate_on_success: kw_bool(kw, "terminate_on_success"),
            curriculum: kw_bool(kw, "curriculum"),
            num_agent_neighbors: kw_opt_usize(kw, "num_agent_neighbors"),
            num_landmark_neighbors: kw_opt_usize(kw, "num_landmark_neighbors"),
        },
        "simple_reference_v3" => Scenario::SimpleReference { local_ratio: kw_f64(kw, "local_ratio", 0.5) },
        "simple_speaker_listener_v4" => Scenario::SimpleSpeakerListener {},
        "simple_crypto_v3" => Scenario::SimpleCrypto {},
        "simple_world_comm_v3" => Scenario::SimpleWorldComm {
            num_good: kw_usize(kw, "num_good", 2),
            num_adversaries: kw_usize(kw, "num_adversaries", 4),
            num_obstacles: kw_usize(kw, "num_obstacles", 1),
            num_food: kw_usize(kw, "num_food", 2),
            num_forests: kw_usize(kw, "num_forests", 2),
        },
        "collect_treasure_v1" => Scenario::CollectTreasure {
            num_collectors: kw_usize(kw, "num_collectors", 6),
            num_deposits: kw_usize(kw, "num_deposits", 2),
            num_treasures: kw_usize(kw, "num_treasures", 6),
        },
        "simple_formation_v1" => Scenario::SimpleFormation {
            n: kw_usize(kw, "N", 4),
            terminate_on_success: kw_bool(kw, "terminate_on_success"),
        },
        "simple_line_v1" => {
            Scenario::SimpleLine { n: kw_usize(kw, "N", 4), terminate_on_success: kw_bool(kw, "terminate_on_success") }
        }
        other => panic!("unknown env {other}"),
    }
}

/// Worst differences and counts over everything replayed.
#[derive(Default, Debug)]
struct Tally {
    state_mismatches: usize,
    obs_mismatches: usize,
    /// The largest reward difference relative to `max(1, |reward|)`.
    reward_max_diff: f64,
    rewards_not_bitwise: usize,
    steps: usize,
    terminated_episodes: usize,
    benchmark_mismatches: usize,
    benchmark_values: usize,
    nonzero_contacts: usize,
    stage_checks: usize,
}

/// A recorded benchmark value with the Python type tags dropped: `{"float": x, "type": t}` is
/// `x`, `{"array": xs, "dtype": d}` is `xs`.
fn plain(v: &Value) -> Value {
    match v {
        Value::Object(m) if m.contains_key("float") => m["float"].clone(),
        Value::Object(m) if m.contains_key("array") => m["array"].clone(),
        Value::Array(xs) => Value::Array(xs.iter().map(plain).collect()),
        other => other.clone(),
    }
}

/// makrl's benchmark data in the same plain JSON.
fn benchmark_json(b: &BenchmarkData) -> Value {
    use serde_json::json;
    match b {
        BenchmarkData::None => json!({}),
        BenchmarkData::Spread { reward, collisions, min_dists, occupied_landmarks } => {
            json!([reward, collisions, min_dists, occupied_landmarks])
        }
        BenchmarkData::Collisions(c) => json!(c),
        BenchmarkData::SquaredDistance(d) | BenchmarkData::Reward(d) => json!(d),
        BenchmarkData::SquaredDistances(ds) => json!(ds),
        BenchmarkData::Crypto { comm, goal } => json!([comm, goal]),
        BenchmarkData::TreasureCollector { holding, alive } => json!([holding, alive]),
        BenchmarkData::TreasureDeposit { carrying, alive } => json!([carrying, alive]),
        other => panic!("unexpected benchmark data {other:?}"),
    }
}

/// Apply the recorded curriculum calls due before step `t` (0: before the reset); mpe2 clamps
/// a negative stage to 0.
fn apply_stages(env: &mut Env, ep: &Value, t: u64) {
    for call in ep["stages"].as_array().into_iter().flatten() {
        if call[0].as_u64() == Some(t) {
            env.set_curriculum_stage(call[1].as_i64().expect("stage").max(0) as usize);
        }
    }
}

fn compare_state(t: &mut Tally, got: &WorldState, want: &Value, ctx: &str) {
    let agents = want["agents"].as_array().expect("agents");
    let landmarks = want["landmarks"].as_array().expect("landmarks");
    assert_eq!(got.agents.len(), agents.len(), "{ctx}: agent count");
    assert_eq!(got.landmarks.len(), landmarks.len(), "{ctx}: landmark count");
    let dim_c = if agents.is_empty() { 0 } else { agents[0]["c"].as_array().map_or(0, Vec::len) };
    for (i, a) in agents.iter().enumerate() {
        let g = got.agents[i];
        let same = (0..2).all(|k| g.p_pos[k] == f(&a["p_pos"][k]) && g.p_vel[k] == f(&a["p_vel"][k]));
        let comm_same = (0..dim_c).all(|k| got.comm[i * dim_c + k] == f(&a["c"][k]));
        if !(same && comm_same) {
            t.state_mismatches += 1;
            eprintln!("{ctx}: agent {i}: got {g:?} c {:?}, want {a}", &got.comm[i * dim_c..(i + 1) * dim_c]);
        }
    }
    for (j, l) in landmarks.iter().enumerate() {
        let g = got.landmarks[j];
        if !(0..2).all(|k| g.p_pos[k] == f(&l["p_pos"][k]) && g.p_vel[k] == f(&l["p_vel"][k])) {
            t.state_mismatches += 1;
            eprintln!("{ctx}: landmark {j}: got {g:?}, want {l}");
        }
    }
}

fn compare_obs(t: &mut Tally, env: &Env, want: &Value, names: &[String], ctx: &str) {
    for (i, name) in names.iter().enumerate() {
        let w = want[name].as_array().unwrap_or_else(|| panic!("{ctx}: obs of {name}"));
        let mut got = vec![0f32; env.observations()[i].len()];
        env.observation_f32(i, &mut got);
        assert_eq!(got.len(), w.len(), "{ctx}: observation length of {name}");
        for (k, (g, e)) in got.iter().zip(w).enumerate() {
            if g.to_bits() != (f(e) as f32).to_bits() {
                t.obs_mismatches += 1;
                eprintln!("{ctx}: {name}[{k}] = {g:e}, want {:e}", f(e));
            }
        }
    }
}

fn action_of(v: &Value) -> MpeAction {
    match v {
        Value::Number(n) => MpeAction::Discrete(n.as_u64().expect("discrete action") as usize),
        Value::Array(xs) => {
            let vals: Vec<f32> = xs.iter().map(|x| f(x) as f32).collect();
            MpeAction::Box(BoxAction::new(&vals).expect("action length"))
        }
        other => panic!("unexpected action {other}"),
    }
}

fn replay(path: &Path, t: &mut Tally) {
    let g: Value = serde_json::from_str(&std::fs::read_to_string(path).expect("read")).expect("json");
    let file = path.file_name().expect("name").to_string_lossy().to_string();
    let mut config = EnvConfig::mpe2(scenario_of(&g));
    config.max_cycles = Some(kw_usize(&g["env_kwargs"], "max_cycles", 25));
    let mut env = Env::new(config).unwrap_or_else(|e| panic!("{file}: {e}"));
    let names: Vec<String> =
        g["agents"].as_array().expect("agents").iter().map(|a| a.as_str().expect("name").into()).collect();
    assert_eq!(env.agent_names().collect::<Vec<_>>(), names, "{file}: agent names");
    for (i, name) in names.iter().enumerate() {
        let space = &g["action_spaces"][name];
        let expected = space["n"].as_u64().or_else(|| space["dim"].as_u64()).expect("space") as usize;
        let got = if space["kind"] == "discrete" { env.action_count(i) } else { env.action_spaces()[i].continuous() };
        assert_eq!(got, expected, "{file}: action space of {name}");
        assert_eq!(env.obs_dims()[i], g["obs_dims"][name].as_u64().expect("dim") as usize, "{file}: obs dim of {name}");
    }
    // the files with curriculum calls are exactly those recorded with mpe2's stage property
    // repaired (unrepaired, mpe2 ignores the calls)
    let calls = g["episodes"].as_array().expect("episodes").iter().any(|ep| ep.get("stages").is_some());
    assert_eq!(calls, g.get("mpe2_patch").is_some(), "{file}: stage calls and mpe2_patch go together");
    let seed = g["seed"].as_u64().expect("seed");
    for (e, ep) in g["episodes"].as_array().expect("episodes").iter().enumerate() {
        let ctx = format!("{file} episode {e}");
        apply_stages(&mut env, ep, 0);
        env.reset(if ep["seeded"].as_bool().expect("seeded") { Some(seed) } else { None });
        compare_state(t, env.state(), &ep["initial_state"], &format!("{ctx} reset"));
        compare_obs(t, &env, &ep["initial_obs"], &names, &format!("{ctx} reset"));
        let steps = ep["steps"].as_array().expect("steps");
        for (s, st) in steps.iter().enumerate() {
            let ctx = format!("{ctx} t={}", s + 1);
            apply_stages(&mut env, ep, s as u64 + 1);
            let actions: Vec<MpeAction> = names.iter().map(|n| action_of(&st["actions"][n])).collect();
            let out = env.step(&actions).unwrap_or_else(|err| panic!("{ctx}: {err}"));
            let over = out.episode_over;
            for (i, name) in names.iter().enumerate() {
                let want = f(&st["rewards"][name]);
                let got = out.rewards[i];
                // in units of the reward's magnitude (at least 1)
                t.reward_max_diff = t.reward_max_diff.max((got - want).abs() / want.abs().max(1.0));
                if got.to_bits() != want.to_bits() {
                    t.rewards_not_bitwise += 1;
                }
                assert_eq!(
                    out.terminations[i],
                    st["terminations"][name].as_bool().expect("bool"),
                    "{ctx}: termination of {name}"
                );
                assert_eq!(
                    out.truncations[i],
                    st["truncations"][name].as_bool().expect("bool"),
                    "{ctx}: truncation of {name}"
                );
            }
            if s + 1 == steps.len() {
                assert!(over, "{ctx}: the last recorded step must end the episode");
                if out.terminations[0] {
                    t.terminated_episodes += 1;
                }
            } else {
                assert!(!over, "{ctx}: the episode ended early");
            }
            compare_state(t, env.state(), &st["state"], &ctx);
            compare_obs(t, &env, &st["obs"], &names, &ctx);
            if let Some(infos) = st.get("infos") {
                for (i, name) in names.iter().enumerate() {
                    let want = plain(&infos[name]);
                    let got = benchmark_json(&env.benchmark_data(i));
                    t.benchmark_values += 1;
                    if got != want {
                        t.benchmark_mismatches += 1;
                        eprintln!("{ctx}: benchmark data of {name}: got {got}, want {want}");
                    }
                    if matches!(env.benchmark_data(i), BenchmarkData::Collisions(c) if c > 0) {
                        t.nonzero_contacts += 1;
                    }
                }
            }
            if let Some(stage) = st.get("curriculum_stage") {
                assert_eq!(env.curriculum_stage() as u64, stage.as_u64().expect("stage"), "{ctx}: curriculum stage");
                t.stage_checks += 1;
            }
            t.steps += 1;
        }
    }
}

#[test]
fn every_mpe2_scenario_replays_its_goldens() {
    let files = golden_files("mpe2");
    assert!(files.len() >= 108, "expected the recorded goldens, found {}", files.len());
    let po = files.iter().filter(|p| p.to_string_lossy().contains("_po")).count();
    assert_eq!(po, 20, "the partial-observability goldens");
    let mut covered = std::collections::BTreeSet::new();
    let mut tally = Tally::default();
    for path in &files {
        let g: Value = serde_json::from_str(&std::fs::read_to_string(path).expect("read")).expect("json");
        covered.insert((g["env"].as_str().expect("env").to_string(), g["continuous_actions"].as_bool().expect("bool")));
        replay(path, &mut tally);
    }
    eprintln!("{} files, {tally:?}", files.len());
    // all twelve mpe2 scenarios, with both action kinds
    assert_eq!(covered.len(), 24, "covered: {covered:?}");
    assert_eq!(tally.state_mismatches, 0, "states must equal mpe2's to the bit");
    assert_eq!(tally.obs_mismatches, 0, "f32 observations must equal mpe2's to the bit");
    assert!(tally.reward_max_diff <= 2f64.powi(-51), "rewards differ by {:e} (relative)", tally.reward_max_diff);
    assert!(tally.terminated_episodes >= 6, "the terminate_on_success goldens end by termination");
    assert_eq!(tally.benchmark_mismatches, 0, "benchmark data must equal mpe2's");
    assert!(tally.benchmark_values >= 1000, "every scenario's benchmark data is recorded");
    assert!(tally.nonzero_contacts > 0, "the greedy tag golden has contacts");
    assert!(tally.stage_checks >= 300, "the curriculum goldens record their stages");
}
