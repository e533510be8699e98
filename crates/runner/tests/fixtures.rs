//! Recorded snapshots (tests/fixtures/): agents files of principled MAK-TD, principled MAK-SR
//! and paper-lineage DQN after 200 training steps on simple_spread, and a Python agent's
//! snapshot (principled MAK-TD, 200 steps on simple). Each decodes and encodes again to the
//! very bytes of its file, so a change to any stored encoding (a field renamed, added,
//! reordered or written otherwise) fails here, even one that round-trips within one build.
//!
//! The files are written by an ignored test, to be run only when an encoding is meant to change
//! (and its schema, `AGENTS_SCHEMA` or makrl-py's `AGENT_SCHEMA`, raised with it):
//!
//! ```text
//! cargo test -p makrl-runner --test fixtures -- --ignored record
//! ```

use std::path::{Path, PathBuf};

use makrl_core::{ActContext, Action, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use makrl_mpe::{Env, EnvConfig, MpeAction};
use makrl_runner::{AgentsFile, Scenario, build_learner, run_episode};
use makrl_td::{BlockFeatures, MakTd, MakTdParams};

/// simple_spread as the suite runs it (the modern core, 25-step episodes), with two agents and
/// landmarks: 8 training episodes are 200 steps. The files are kept small (1.2 MB together
/// rather than 54 MB) by sizes the presets' overrides allow, the stored fields being the same
/// at any size: two agents (observations of 12), a 2 × 2 grid on each 2-D vector
/// instead of the presets' 4 × 4 (L = 5 · 25 features rather than 5 · 145 at three agents),
/// DQN's hidden layers 12 and 8 instead of 50 and 50. DQN starts learning after 8 transitions
/// with minibatches of 8, so that its networks, targets, Adam moments and step counters have
/// moved by the save.
const SCENARIO: &str = r#"
[environment]
scenario = { name = "simple_spread", n = 2, local_ratio = 0.5 }
core = "modern"
max_cycles = 25

[protocol]
train_episodes = 8
test_episodes = 1
repeats = 1
base_seed = 0

[algorithms.mak-td-principled]
learner = "mak-td"
preset = "principled"
overrides = { rbf_grid = { per_axis = 2, range = 1.5 } }

[algorithms.mak-sr-principled]
learner = "mak-sr"
preset = "principled"
overrides = { rbf_grid = { per_axis = 2, range = 1.5 } }

[algorithms.dqn-paper-lineage]
learner = "dqn"
preset = "paper-lineage"
overrides = { hidden = [12, 8], learning_starts = 8, batch_size = 8 }
"#;

/// Training steps behind every recorded learner.
const STEPS: usize = 200;

/// The Python agent's file.
const PY_AGENT: &str = "py_agent_mak_td_principled.makrl";

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn scenario() -> Scenario {
    Scenario::parse(Path::new("simple_spread.toml"), SCENARIO).unwrap()
}

fn environment(s: &Scenario) -> Env {
    Env::new(s.file.environment.clone()).unwrap()
}

fn agents_file(algorithm: &str) -> String {
    format!("simple_spread_{}.agents", algorithm.replace('-', "_"))
}

/// The snapshot of a Python agent as the extension module writes it (crates/py/src/lib.rs:
/// `Learner`, `AgentMeta`, `AGENT_KIND`, `AGENT_SCHEMA`), mirrored here because that crate
/// builds no Rust test binary; python/tests/test_fixtures.py checks that the module itself
/// reads the recorded file and writes it back byte for byte, which also holds this mirror to it.
mod py_agent {
    use makrl_baselines::Dqn;
    use makrl_sr::MakSr;
    use makrl_td::MakTd;

    pub const KIND: &str = "makrl-py/agent";
    pub const SCHEMA: u32 = 2;

    #[derive(serde::Serialize, serde::Deserialize)]
    #[serde(tag = "family", content = "state", rename_all = "kebab-case")]
    pub enum Learner {
        MakTd(Box<MakTd>),
        MakSr(Box<MakSr>),
        Dqn(Box<Dqn>),
    }

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Meta {
        pub family: String,
        pub preset: String,
        pub obs_dim: usize,
        pub n_actions: usize,
        pub seed: u64,
        pub episode_start: bool,
        pub makrl_version: String,
    }
}

/// Write every fixture anew from today's code.
#[test]
#[ignore = "records the fixtures; run only when an encoding is meant to change"]
fn record() {
    let dir = fixtures();
    std::fs::create_dir_all(&dir).unwrap();
    let s = scenario();
    for algorithm in s.file.algorithms.keys() {
        let mut env = environment(&s);
        env.reset(Some(3));
        let mut learners =
            build_learner(&s.file.algorithms[algorithm], &env, SeedTree::new(9).child(algorithm)).unwrap();
        let mut steps = 0;
        let mut episodes = 0;
        while steps < STEPS {
            steps +=
                run_episode(&mut env, &mut learners, Mode::Train, None).map_err(|e| format!("{e:?}")).unwrap().steps;
            episodes += 1;
        }
        assert_eq!(steps, STEPS, "{algorithm}: whole episodes of 25 steps");
        let mut meta = AgentsFile::describe(&env, &learners);
        meta.scenario = "simple_spread".into();
        meta.algorithm = algorithm.clone();
        meta.train_episodes = episodes;
        meta.env_steps = steps as u64;
        std::fs::write(dir.join(agents_file(algorithm)), meta.encode(&learners).unwrap()).unwrap();
    }
    std::fs::write(dir.join(PY_AGENT), python_agent()).unwrap();
}

/// A Python agent's bytes: principled MAK-TD (a preset without overrides, as the Python
/// agents have them) built as `makrl.agents.MakTd(4, 5, seed=7)` builds it, on mpe2's `simple`
/// (one agent, one landmark: observations of 4, so L = 5 · 33), acting and learning as
/// `Agent.act` and `Agent.learn` drive it, for 200 steps.
fn python_agent() -> Vec<u8> {
    let (obs_dim, n_actions, seed) = (4, 5, 7);
    let params = MakTdParams::principled().check().unwrap();
    let mut learner = MakTd::new(params, n_actions, obs_dim, SeedTree::new(seed)).unwrap();
    let mut env = Env::new(EnvConfig::mpe2(makrl_mpe::Scenario::Simple {})).unwrap();
    assert_eq!((env.obs_dims(), env.action_count(0)), (vec![obs_dim], n_actions));
    let mut observation = env.reset(Some(4))[0].clone();
    let mut episode_start = true;
    for _ in 0..STEPS {
        if episode_start {
            learner.begin_episode(Mode::Train);
        }
        let action = match learner.act(&observation, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap() {
            Action::Discrete(k) => k,
            Action::Continuous(_) => unreachable!("MAK-TD acts discretely"),
        };
        let out = env.step(&[MpeAction::Discrete(action)]).unwrap();
        let next = out.observations[0].clone();
        let (terminated, truncated) = (out.terminations[0], out.truncations[0]);
        let transition = AgentTransition {
            agent: 0,
            observation: &observation,
            action: Action::Discrete(action),
            reward: out.rewards[0],
            next_observation: &next,
            terminal: terminated,
            episode_end: terminated || truncated,
        };
        learner.learn(&transition, &mut StepDiagnostics::default()).unwrap();
        episode_start = terminated || truncated;
        observation = if out.episode_over { env.reset(None)[0].clone() } else { next };
    }
    let meta = py_agent::Meta {
        family: "mak-td".into(),
        preset: "principled".into(),
        obs_dim,
        n_actions,
        seed,
        episode_start,
        makrl_version: env!("CARGO_PKG_VERSION").into(),
    };
    makrl_snapshot::write(py_agent::KIND, py_agent::SCHEMA, &meta, &py_agent::Learner::MakTd(Box::new(learner)))
        .unwrap()
}

fn read(name: &str) -> Vec<u8> {
    let path = fixtures().join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e} (record with `--ignored record`)", path.display()))
}

#[test]
fn every_agents_file_encodes_again_to_its_bytes() {
    let s = scenario();
    let env = environment(&s);
    let mut families = Vec::new();
    for algorithm in s.file.algorithms.keys() {
        let name = agents_file(algorithm);
        let bytes = read(&name);
        let (meta, learners) = AgentsFile::decode(&bytes, Path::new(&name), &env).unwrap();
        assert_eq!((meta.algorithm.as_str(), meta.env_steps), (algorithm.as_str(), STEPS as u64), "{name}");
        assert!(meta.encode(&learners).unwrap() == bytes, "{name}: the decoded agents encode to other bytes");
        families.push(learners.family());
    }
    assert_eq!(families, ["dqn", "mak-sr", "mak-td"]);
}

#[test]
fn the_python_agent_encodes_again_to_its_bytes() {
    let bytes = read(PY_AGENT);
    let (meta, learner): (py_agent::Meta, py_agent::Learner) =
        makrl_snapshot::read(&bytes, py_agent::KIND, py_agent::SCHEMA).unwrap();
    let py_agent::Learner::MakTd(td) = &learner else { panic!("{PY_AGENT}: not a MAK-TD agent") };
    assert_eq!((meta.obs_dim, meta.n_actions), (td.features().obs_dim(), td.features().n_actions()));
    assert!(
        makrl_snapshot::write(py_agent::KIND, py_agent::SCHEMA, &meta, &learner).unwrap() == bytes,
        "{PY_AGENT}: the decoded agent encodes to other bytes"
    );
}

/// The fixtures decode to learners that still act: a decoded file is usable, not only bytes.
#[test]
fn the_recorded_agents_act() {
    let s = scenario();
    let mut env = environment(&s);
    env.reset(Some(11));
    for algorithm in s.file.algorithms.keys() {
        let name = agents_file(algorithm);
        let (_, mut learners) = AgentsFile::decode(&read(&name), Path::new(&name), &env).unwrap();
        let record = run_episode(&mut env.clone(), &mut learners, Mode::Test, None).unwrap();
        assert_eq!(record.steps, 25, "{name}");
    }
}
