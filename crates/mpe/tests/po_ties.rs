//! mpe2's partial observability in states full of exact distance ties
//! (`crates/mpe/tests/data/mpe2_po_ties.json`, recorded by `tools/golden/record_ties.py`):
//! every entity on a lattice of step 0.25, so that many of the distances each agent ranks
//! are equal, and mpe2's `np.argsort` (not stable) decides which tied entities an agent sees
//! and in which order. The float32 observations must equal mpe2's to the bit, and a stable
//! tie order would not give them.

use makrl_mpe::{EntityState, Env, EnvConfig, Scenario, WorldState};
use serde_json::Value;

fn scenario_of(env: &str, kw: &Value) -> Scenario {
    let mut v = kw.clone();
    let name = env.trim_end_matches("_v3");
    v["name"] = Value::from(name);
    if let Some(n) = v.as_object_mut().and_then(|m| m.remove("N")) {
        v["n"] = n;
    }
    serde_json::from_value(v).expect("scenario")
}

fn pair(v: &Value, at: usize) -> [f64; 2] {
    [v[at].as_f64().expect("x"), v[at + 1].as_f64().expect("y")]
}

#[test]
fn tied_neighbours_are_chosen_as_mpe2_chooses_them() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/mpe2_po_ties.json");
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(path).expect("read")).expect("json");
    let (mut states, mut values, mut differs_from_stable) = (0, 0, 0);
    for case in doc["cases"].as_array().expect("cases") {
        let scenario = scenario_of(case["env"].as_str().expect("env"), &case["kwargs"]);
        let mut env = Env::new(EnvConfig::mpe2(scenario.clone())).expect("env");
        env.reset(Some(0));
        let names: Vec<String> = env.agent_names().map(str::to_string).collect();
        for st in case["states"].as_array().expect("states") {
            let world = WorldState {
                agents: st["agents"]
                    .as_array()
                    .expect("agents")
                    .iter()
                    .map(|a| EntityState { p_pos: pair(a, 0), p_vel: pair(a, 2) })
                    .collect(),
                landmarks: st["landmarks"]
                    .as_array()
                    .expect("landmarks")
                    .iter()
                    .map(|l| EntityState { p_pos: pair(l, 0), p_vel: [0.0, 0.0] })
                    .collect(),
                comm: Vec::new(),
            };
            let goal = st["goal"].as_u64().map(|g| g as usize);
            env.set_state(&world, goal).expect("state");
            for (i, name) in names.iter().enumerate() {
                let want: Vec<f32> =
                    st["obs"][name].as_array().expect("obs").iter().map(|x| x.as_f64().expect("x") as f32).collect();
                let mut got = vec![0f32; want.len()];
                env.observation_f32(i, &mut got);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want), "{scenario:?}, state {states}, {name}");
                values += want.len();
            }
            differs_from_stable += usize::from(stable_order_differs(&world, &scenario));
            states += 1;
        }
    }
    assert_eq!(states, 160);
    assert!(values > 10_000, "{values}");
    // the lattice makes ties matter: in many states a stable sort would pick other entities or
    // another order
    assert!(differs_from_stable >= 40, "only {differs_from_stable} states tell the orders apart");
}

/// Whether some agent's nearest-first ranking under a stable sort differs from a ranking in
/// which tied entities come in reverse index order (i.e. the state has a tie that the
/// observation can show: a tie within the kept neighbours or across the cut).
fn stable_order_differs(world: &WorldState, scenario: &Scenario) -> bool {
    let (agents_seen, landmarks_seen) = match *scenario {
        Scenario::SimpleSpread { num_agent_neighbors, num_landmark_neighbors, .. }
        | Scenario::SimpleTag { num_agent_neighbors, num_landmark_neighbors, .. }
        | Scenario::SimpleAdversary { num_agent_neighbors, num_landmark_neighbors, .. } => {
            (num_agent_neighbors, num_landmark_neighbors)
        }
        _ => (None, None),
    };
    let rank = |me: [f64; 2], others: &[[f64; 2]], keep: usize, reverse_ties: bool| {
        let mut idx: Vec<(f64, usize)> =
            others.iter().enumerate().map(|(k, p)| ((p[0] - me[0]).hypot(p[1] - me[1]), k)).collect();
        idx.sort_by(|a, b| a.0.total_cmp(&b.0).then(if reverse_ties { b.1.cmp(&a.1) } else { a.1.cmp(&b.1) }));
        idx.iter().take(keep).map(|p| others[p.1]).collect::<Vec<_>>()
    };
    world.agents.iter().enumerate().any(|(i, me)| {
        let others: Vec<[f64; 2]> =
            world.agents.iter().enumerate().filter(|(k, _)| *k != i).map(|(_, a)| a.p_pos).collect();
        let landmarks: Vec<[f64; 2]> = world.landmarks.iter().map(|l| l.p_pos).collect();
        let a = agents_seen.unwrap_or(others.len());
        let l = landmarks_seen.unwrap_or(landmarks.len());
        rank(me.p_pos, &others, a, false) != rank(me.p_pos, &others, a, true)
            || rank(me.p_pos, &landmarks, l, false) != rank(me.p_pos, &landmarks, l, true)
    })
}
