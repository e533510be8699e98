//! Saved agents: every learner family saves and loads its whole state, so that a loaded set
//! acts and continues learning bit-identically; damaged and mismatched files are typed errors.

use std::path::Path;

use makrl_core::{Mode, SeedTree};
use makrl_mpe::Env;
use makrl_runner::{AgentsFile, EpisodeRecord, Learners, RunnerError, Scenario, build_learner, run_episode};

/// Every family and preset, on the paper's predator-prey task (two learners of different roles)
/// and on speaker-listener (agents of different observation lengths and action counts). The
/// replay learners start learning after 8 transitions, so that the saved networks, targets,
/// optimiser moments and replay memories have all moved.
const ALL: &str = r#"
[environment]
scenario = { name = "guided_tag", variant = "2v1" }
core = "legacy"
max_cycles = 25
done_penalty = -50.0
adversary_action_scale = 0.9

[protocol]
train_episodes = 4
test_episodes = 1
repeats = 1
base_seed = 5

[algorithms.mak-td]
learner = "mak-td"
preset = "faithful"

[algorithms.mak-td-principled]
learner = "mak-td"
preset = "principled"

[algorithms.mak-td-lstd]
learner = "mak-td"
preset = "principled-lstd"

[algorithms.mak-sr]
learner = "mak-sr"
preset = "faithful"

[algorithms.mak-sr-principled]
learner = "mak-sr"
preset = "principled"

[algorithms.mak-sr-lstd]
learner = "mak-sr"
preset = "principled-lstd"

[algorithms.mak-sr-kalman]
learner = "mak-sr"
preset = "principled-kalman"

[algorithms.dqn]
learner = "dqn"
preset = "paper-lineage"
overrides = { learning_starts = 8, batch_size = 8 }

[algorithms.ddpg]
learner = "ddpg"
preset = "paper-lineage"
overrides = { learning_starts = 8, batch_size = 8 }

[algorithms.maddpg]
learner = "maddpg"
preset = "paper-lineage"
overrides = { learning_starts = 8, batch_size = 8 }

[algorithms.maddpg-openai]
learner = "maddpg"
preset = "openai-maddpg"
overrides = { learning_starts = 8, batch_size = 8, update_every = 4 }

[algorithms.random]
learner = "reference"
preset = "random"
"#;

fn scenario(text: &str) -> Scenario {
    Scenario::parse(Path::new("all.toml"), text).unwrap()
}

fn learners(s: &Scenario, algorithm: &str, env: &Env) -> Learners {
    build_learner(&s.file.algorithms[algorithm], env, SeedTree::new(9).child(algorithm)).unwrap()
}

fn train(env: &mut Env, l: &mut Learners, episodes: usize) -> Vec<EpisodeRecord> {
    (0..episodes).map(|_| run_episode(env, l, Mode::Train, None).map_err(|e| format!("{e:?}")).unwrap()).collect()
}

fn encode(env: &Env, l: &Learners) -> Vec<u8> {
    let mut meta = AgentsFile::describe(env, l);
    meta.algorithm = "x".into();
    meta.encode(l).unwrap()
}

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("makrl-saved-agents-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Train four episodes, save, load; then the saved and the loaded learners each run two more
/// training episodes and a test episode on clones of one environment: every record (actions
/// enter through the rewards and states) and the final state bytes are identical.
fn check_round_trip(text: &str, label: &str) -> usize {
    let s = scenario(text);
    let dir = scratch(label);
    let mut checked = 0;
    for algorithm in s.file.algorithms.keys() {
        let mut env = Env::new(s.file.environment.clone()).unwrap();
        env.reset(Some(3));
        let mut original = learners(&s, algorithm, &env);
        let first = train(&mut env, &mut original, 4);
        assert!(first.iter().all(|r| r.steps > 0));
        let bytes = encode(&env, &original);
        let path = dir.join(format!("{algorithm}.agents"));
        std::fs::write(&path, &bytes).unwrap();
        let (meta, mut loaded) = AgentsFile::load(&path, &env).unwrap();
        assert_eq!(meta.family, original.family(), "{algorithm}");
        // the loaded state encodes to the same bytes
        assert_eq!(encode(&env, &loaded), bytes, "{algorithm}: re-encoding differs");
        let mut env_a = env.clone();
        let mut env_b = env.clone();
        let a = train(&mut env_a, &mut original, 2);
        let b = train(&mut env_b, &mut loaded, 2);
        assert_eq!(a, b, "{algorithm}: learning after load differs");
        let ta = run_episode(&mut env_a, &mut original, Mode::Test, None).unwrap();
        let tb = run_episode(&mut env_b, &mut loaded, Mode::Test, None).unwrap();
        assert_eq!(ta, tb, "{algorithm}: greedy acting after load differs");
        assert_eq!(env_a.state(), env_b.state(), "{algorithm}");
        assert_eq!(encode(&env_a, &original), encode(&env_b, &loaded), "{algorithm}: final states differ");
        // the replay learners learned in these episodes (their loss is reported)
        if ["dqn", "ddpg", "maddpg", "maddpg-openai"].contains(&algorithm.as_str()) {
            let steps: Vec<usize> = first.iter().chain(&a).map(|r| r.steps).collect();
            assert!(
                a.iter().any(|r| r.loss.iter().all(Option::is_some)),
                "{algorithm}: no update happened ({steps:?} steps, {:?})",
                a.iter().map(|r| r.loss.clone()).collect::<Vec<_>>()
            );
        }
        checked += 1;
    }
    let _ = std::fs::remove_dir_all(dir);
    checked
}

#[test]
fn every_learner_acts_and_learns_identically_after_save_and_load() {
    assert_eq!(check_round_trip(ALL, "all"), 12);
}

/// Agents whose observation lengths and action counts differ (the speaker cannot move and has
/// three words; the listener moves and does not speak).
#[test]
fn heterogeneous_agents_round_trip() {
    let text = ALL
        .replace(
            "scenario = { name = \"guided_tag\", variant = \"2v1\" }\ncore = \"legacy\"\nmax_cycles = 25\ndone_penalty = -50.0\nadversary_action_scale = 0.9",
            "scenario = { name = \"simple_speaker_listener\" }\nmax_cycles = 25",
        );
    // DDPG and MADDPG output moves only, which a speaker cannot make
    let text: String = text
        .split("\n[algorithms.")
        .filter(|b| !b.starts_with("ddpg") && !b.starts_with("maddpg"))
        .collect::<Vec<_>>()
        .join("\n[algorithms.");
    assert_eq!(check_round_trip(&text, "hetero"), 9);
}

#[test]
fn damaged_and_mismatched_files_are_typed_errors() {
    let s = scenario(ALL);
    let dir = scratch("damaged");
    let mut env = Env::new(s.file.environment.clone()).unwrap();
    env.reset(Some(1));
    let mut l = learners(&s, "mak-sr-principled", &env);
    train(&mut env, &mut l, 1);
    let bytes = encode(&env, &l);
    let path = dir.join("a.agents");
    let load = |b: &[u8], env: &Env| {
        std::fs::write(&path, b).unwrap();
        AgentsFile::load(&path, env).map(|_| ())
    };
    let message = |r: Result<(), RunnerError>| match r {
        Err(RunnerError::Agents { path: p, message }) => {
            assert_eq!(p, path);
            message
        }
        other => panic!("expected an agents error, got {other:?}"),
    };
    assert!(message(load(&bytes[..bytes.len() / 2], &env)).contains("truncated"));
    let mut flipped = bytes.clone();
    let k = bytes.len() - 100;
    flipped[k] ^= 4;
    assert!(message(load(&flipped, &env)).contains("checksum"));
    assert!(message(load(b"{\"not\": \"agents\"}", &env)).contains("not a makrl snapshot"));
    let other_version = String::from_utf8_lossy(&bytes).replacen("makrl-snapshot 1", "makrl-snapshot 2", 1);
    assert!(message(load(other_version.as_bytes(), &env)).contains("version 2"));
    // another environment: simple_tag has other observation lengths
    let tag = Env::new(scenario(&ALL.replace("variant = \"2v1\"", "variant = \"1v2\"")).file.environment).unwrap();
    let m = message(load(&bytes, &tag));
    assert!(m.contains("observation lengths"), "{m}");
    // a missing file is an I/O error naming it
    let missing = dir.join("missing.agents");
    assert!(matches!(AgentsFile::load(&missing, &env), Err(RunnerError::Io { path, .. }) if path == missing));
    let _ = std::fs::remove_dir_all(dir);
}
