//! Replay every golden trajectory recorded from the reference Python packages
//! (tests/golden/mpe: mpe2 1.1.1; tests/golden/mpe-legacy: the original core and the fork).

use std::path::Path;

use makrl_mpe::{
    Core, EntityState, Env, EnvConfig, GuidedVariant, MpeAction, MpeError, RewardVariant, Scenario, WorldState,
};
use serde_json::Value;

mod common;

use common::{f, golden_files as files};

fn pair(v: &Value) -> [f64; 2] {
    [f(&v[0]), f(&v[1])]
}

fn state_of(v: &Value) -> WorldState {
    let ent = |e: &Value| EntityState { p_pos: pair(&e["p_pos"]), p_vel: pair(&e["p_vel"]) };
    WorldState {
        agents: v["agents"].as_array().expect("agents").iter().map(ent).collect(),
        landmarks: v["landmarks"].as_array().expect("landmarks").iter().map(ent).collect(),
        comm: Vec::new(),
    }
}

fn usize_of(v: &Value, key: &str) -> usize {
    v[key].as_u64().unwrap_or_else(|| panic!("{key}")) as usize
}

/// Worst absolute differences seen over a file.
#[derive(Default, Debug)]
struct Worst {
    state: f64,
    obs: f64,
    reward: f64,
    f32_mismatches: usize,
    compared: usize,
}

fn cmp_state(w: &mut Worst, got: &WorldState, want: &WorldState, ctx: &str) {
    assert_eq!(got.agents.len(), want.agents.len(), "{ctx}");
    for (g, e) in got.agents.iter().zip(&want.agents).chain(got.landmarks.iter().zip(&want.landmarks)) {
        for k in 0..2 {
            w.state = w.state.max((g.p_pos[k] - e.p_pos[k]).abs()).max((g.p_vel[k] - e.p_vel[k]).abs());
        }
    }
    assert!(w.state <= 1e-12, "{ctx}: state differs by {:e}", w.state);
}

fn cmp_obs(w: &mut Worst, env: &Env, obs64: &Value, obs32: &Value, names: &[String], ctx: &str) {
    for (i, name) in names.iter().enumerate() {
        let want64: Vec<f64> = obs64[name].as_array().expect("obs").iter().map(f).collect();
        let got = &env.observations()[i];
        assert_eq!(got.len(), want64.len(), "{ctx}: obs length of {name}");
        for (g, e) in got.iter().zip(&want64) {
            w.obs = w.obs.max((g - e).abs());
        }
        let mut g32 = vec![0f32; got.len()];
        env.observation_f32(i, &mut g32);
        for (g, e) in g32.iter().zip(obs32[name].as_array().expect("obs")) {
            if *g != f(e) as f32 {
                w.f32_mismatches += 1;
            }
        }
        w.compared += got.len();
    }
    assert!(w.obs <= 1e-12, "{ctx}: f64 observation differs by {:e}", w.obs);
    assert_eq!(w.f32_mismatches, 0, "{ctx}: f32 observations differ");
}

fn modern_scenario(g: &Value) -> Scenario {
    let kw = &g["env_kwargs"];
    match g["env"].as_str().expect("env") {
        "simple_v3" => Scenario::Simple {},
        "simple_spread_v3" => Scenario::SimpleSpread {
            n: usize_of(kw, "N"),
            local_ratio: f(&kw["local_ratio"]),
            reward: RewardVariant::Modern,
            terminate_on_success: false,
            curriculum: false,
            num_agent_neighbors: None,
            num_landmark_neighbors: None,
        },
        "simple_adversary_v3" => Scenario::SimpleAdversary {
            n: usize_of(kw, "N"),
            reward: RewardVariant::Modern,
            num_agent_neighbors: None,
            num_landmark_neighbors: None,
        },
        "simple_push_v3" => Scenario::SimplePush {},
        "simple_tag_v3" => Scenario::SimpleTag {
            num_good: usize_of(kw, "num_good"),
            num_adversaries: usize_of(kw, "num_adversaries"),
            num_obstacles: usize_of(kw, "num_obstacles"),
            terminate_on_success: false,
            curriculum: false,
            num_agent_neighbors: None,
            num_landmark_neighbors: None,
        },
        other => panic!("unknown env {other}"),
    }
}

fn legacy_scenario(g: &Value) -> Scenario {
    match g["env"].as_str().expect("env") {
        "simple_tag_guided" => Scenario::GuidedTag { variant: GuidedVariant::OneVsOne },
        "simple_tag_guided_1v2" => Scenario::GuidedTag { variant: GuidedVariant::OneVsTwo },
        "simple_tag_guided_2v1" => Scenario::GuidedTag { variant: GuidedVariant::TwoVsOne },
        "simple_tag" => Scenario::simple_tag(1, 3, 2),
        "simple_spread" => Scenario::SimpleSpread {
            n: 3,
            local_ratio: 0.5,
            reward: RewardVariant::Original,
            terminate_on_success: false,
            curriculum: false,
            num_agent_neighbors: None,
            num_landmark_neighbors: None,
        },
        "simple_adversary" => Scenario::SimpleAdversary {
            n: 2,
            reward: RewardVariant::Original,
            num_agent_neighbors: None,
            num_landmark_neighbors: None,
        },
        "simple_push" => Scenario::SimplePush {},
        other => panic!("unknown env {other}"),
    }
}

fn names_of(g: &Value) -> Vec<String> {
    g["agents"].as_array().expect("agents").iter().map(|a| a["name"].as_str().expect("name").to_string()).collect()
}

fn check_bodies(env: &Env, g: &Value, ctx: &str) {
    for (body, want) in env.world().agents.iter().zip(g["agents"].as_array().expect("agents")) {
        assert_eq!(body.name, want["name"].as_str().expect("name"), "{ctx}");
        assert_eq!(body.size, f(&want["size"]), "{ctx}: size of {}", body.name);
        assert_eq!(body.accel, want["accel"].as_f64(), "{ctx}: accel of {}", body.name);
        assert_eq!(body.max_speed, want["max_speed"].as_f64(), "{ctx}: max_speed of {}", body.name);
        assert_eq!(body.collide, want["collide"].as_bool().expect("collide"), "{ctx}");
        assert_eq!(body.adversary, want["adversary"].as_bool().expect("adversary"), "{ctx}");
    }
    assert_eq!(env.world().landmarks.len(), g["landmarks"].as_array().expect("landmarks").len(), "{ctx}");
    for (body, want) in env.world().landmarks.iter().zip(g["landmarks"].as_array().expect("landmarks")) {
        assert_eq!(body.size, f(&want["size"]), "{ctx}");
        assert_eq!(body.collide, want["collide"].as_bool().expect("collide"), "{ctx}");
    }
    let dims = env.obs_dims();
    for (i, n) in names_of(g).iter().enumerate() {
        assert_eq!(dims[i], usize_of(&g["obs_dims"], n), "{ctx}: obs dim of {n}");
    }
}

fn replay(path: &Path, legacy: bool) -> Worst {
    let ctx = path.file_name().expect("name").to_string_lossy().to_string();
    let g: Value = serde_json::from_str(&std::fs::read_to_string(path).expect("read")).expect("json");
    let mut config = if legacy {
        let mut c = EnvConfig::legacy(legacy_scenario(&g));
        c.end_on_done = false; // the files keep stepping after done
        c.done_penalty = -50.0; // dqn_tag.py's adjustment, recorded as loop_rewards
        c
    } else {
        let mut c = EnvConfig::mpe2(modern_scenario(&g));
        c.max_cycles = Some(usize_of(&g["env_kwargs"], "max_cycles"));
        c
    };
    if legacy {
        assert_eq!(config.core, Core::Legacy);
        config.adversary_action_scale = f(&g["action_encoding"]["adversary_value"]);
    }
    let mut env = Env::new(config).expect("env");
    check_bodies(&env, &g, &ctx);
    let names = names_of(&g);
    let goal = g["goal_landmark_index"].as_u64().map(|x| x as usize);
    let initial = state_of(&g["initial_state"]);
    let mut w = Worst::default();

    // seed parity: the reference reset from the recorded seed, bit for bit
    env.reset(Some(g["seed"].as_u64().expect("seed")));
    assert_eq!(env.state().agents, initial.agents, "{ctx}: initial agents from the seed differ");
    assert_eq!(env.state().landmarks, initial.landmarks, "{ctx}: initial landmarks from the seed differ");
    assert!(env.state().comm.iter().all(|c| *c == 0.0), "{ctx}: every agent is silent");
    assert_eq!(env.goal(), goal, "{ctx}: goal from the seed differs");

    env.set_state(&initial, goal).expect("set_state");
    cmp_obs(&mut w, &env, &g["initial_obs_f64"], &g["initial_obs"], &names, &ctx);
    let steps = g["steps"].as_array().expect("steps");
    for step in steps {
        let t = step["t"].as_u64().expect("t");
        let sctx = format!("{ctx} t={t}");
        let actions: Vec<MpeAction> =
            names.iter().map(|n| MpeAction::Discrete(step["actions"][n].as_u64().expect("action") as usize)).collect();
        let out = env.step(&actions).expect("step");
        let (rewards, terms, truncs, over) =
            (out.rewards.to_vec(), out.terminations.to_vec(), out.truncations.to_vec(), out.episode_over);
        for (i, n) in names.iter().enumerate() {
            assert_eq!(env.action_forces()[i], pair(&step["action_force"][n]), "{sctx}: action force of {n}");
            let raw = if legacy { env.raw_rewards()[i] } else { rewards[i] };
            w.reward = w.reward.max((raw - f(&step["rewards"][n])).abs());
            assert_eq!(terms[i], step["terminations"][n].as_bool().expect("term"), "{sctx}: termination of {n}");
            assert_eq!(truncs[i], step["truncations"][n].as_bool().expect("trunc"), "{sctx}: truncation of {n}");
            if legacy {
                w.reward = w.reward.max((rewards[i] - f(&step["loop_rewards"][n])).abs());
                assert_eq!(terms[i], step["dones"][n].as_bool().expect("done"), "{sctx}");
                if let Some(c) = step["collisions"].get(n).and_then(Value::as_u64) {
                    assert_eq!(u64::from(env.collisions()[i]), c, "{sctx}: collisions of {n}");
                }
            }
        }
        assert!(w.reward <= 1e-12, "{sctx}: reward differs by {:e}", w.reward);
        if legacy {
            assert_eq!(terms.iter().any(|d| *d), step["any_done"].as_bool().expect("any_done"), "{sctx}");
        }
        cmp_state(&mut w, env.state(), &state_of(&step["state"]), &sctx);
        cmp_obs(&mut w, &env, &step["obs_f64"], &step["obs"], &names, &sctx);
        if !legacy {
            assert_eq!(over, t as usize == steps.len(), "{sctx}: episode end");
        }
    }
    if !legacy {
        // PettingZoo removes every agent after the truncating step
        assert_eq!(g["agents_after_last_step"].as_array().map(Vec::len), Some(0));
        assert_eq!(env.step(&vec![MpeAction::Discrete(0); names.len()]).err(), Some(MpeError::EpisodeOver));
    }
    w
}

fn run_all(sub: &str, legacy: bool, expected_files: usize) {
    let paths = files(sub);
    assert_eq!(paths.len(), expected_files, "golden files in {sub}");
    let mut total = Worst::default();
    for p in &paths {
        let w = replay(p, legacy);
        total.state = total.state.max(w.state);
        total.obs = total.obs.max(w.obs);
        total.reward = total.reward.max(w.reward);
        total.compared += w.compared;
    }
    eprintln!(
        "{sub}: {} files, max |Δstate| {:e}, max |Δobs| {:e}, max |Δreward| {:e}, {} f32 values exact",
        paths.len(),
        total.state,
        total.obs,
        total.reward,
        total.compared
    );
}

#[test]
fn modern_goldens_replay_exactly() {
    run_all("mpe", false, 26);
}

#[test]
fn legacy_goldens_replay_exactly() {
    run_all("mpe-legacy", true, 42);
}
