//! Saved agents: every learner family saves and loads its whole state, so that a loaded set
//! acts and continues learning bit-identically; damaged and mismatched files are typed errors.

mod common;
use common::{files, makrl_ok, makrl_refuses, scratch};

use std::path::Path;

use makrl_core::{Mode, SeedTree};
use makrl_mpe::Env;
use makrl_runner::{AgentsFile, EpisodeRecord, Learners, RunnerError, Scenario, build_learner, run_episode};

/// Every family and preset, on the paper's predator-prey task (two learners of different roles)
/// and on speaker-listener (agents of different observation lengths and action counts). The
/// replay learners start learning after 8 transitions, so that the saved networks, targets,
/// optimiser moments and replay memories have all moved; the torso's head is refitted after 30
/// (at the next episode end), before the save and again after it.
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

[algorithms.mak-td-fourier]
learner = "mak-td"
preset = "principled-fourier"

[algorithms.mak-td-torso]
learner = "mak-td"
preset = "principled-torso"
overrides = { torso = { learning_starts = 8, refit_every = 30 } }

[algorithms.mak-sr-fourier]
learner = "mak-sr"
preset = "principled-fourier"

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

/// Train four episodes, save, load; then the saved and the loaded learners each run two more
/// training episodes and a test episode on clones of one environment: every record (actions
/// enter through the rewards and states) and the final state bytes are identical.
fn check_round_trip(text: &str, label: &str) -> usize {
    let s = scenario(text);
    let dir = scratch(label);
    std::fs::create_dir_all(&dir).unwrap();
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
    assert_eq!(check_round_trip(ALL, "all"), 15);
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
    assert_eq!(check_round_trip(&text, "hetero"), 12);
}

#[test]
fn damaged_and_mismatched_files_are_typed_errors() {
    let s = scenario(ALL);
    let dir = scratch("damaged");
    std::fs::create_dir_all(&dir).unwrap();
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
    // the same scenario on the other core: same shapes, but its action indices move the other way
    let modern = Env::new(scenario(&ALL.replace("core = \"legacy\"\n", "")).file.environment).unwrap();
    assert_eq!((modern.obs_dims(), modern.config().core), (env.obs_dims(), makrl_mpe::Core::Modern));
    let m = message(load(&bytes, &modern));
    assert!(m.contains("`environment.core`"), "{m}");
    // a missing file is an I/O error naming it
    let missing = dir.join("missing.agents");
    assert!(matches!(AgentsFile::load(&missing, &env), Err(RunnerError::Io { path, .. }) if path == missing));
    let _ = std::fs::remove_dir_all(dir);
}

/// A small run with a learning curve, three families.
const RUN: &str = r#"
[environment]
scenario = { name = "guided_tag", variant = "2v1" }
core = "legacy"
max_cycles = 30
done_penalty = -50.0
adversary_action_scale = 0.9

[protocol]
train_episodes = 6
test_episodes = 2
repeats = 2
base_seed = 21
eval_every = 3
eval_episodes = 2

[algorithms.mak-sr]
learner = "mak-sr"
preset = "principled"

[algorithms.dqn]
learner = "dqn"
preset = "paper-lineage"
overrides = { learning_starts = 16, batch_size = 8 }

[algorithms.maddpg]
learner = "maddpg"
preset = "paper-lineage"
overrides = { learning_starts = 16, batch_size = 8 }
"#;

/// `run --save-agents --save-every --tensorboard` writes the agents, metrics and event files
/// and the same results as a plain run, byte for byte; `evaluate` on a saved agent reproduces
/// the repeat's last learning-curve point; `render --agents --gif` draws its greedy episode;
/// the metrics lines and the TensorBoard scalars read back as the results say.
#[test]
fn a_real_run_saves_agents_logs_metrics_and_evaluates_them() {
    use makrl_runner::{MetricsLine, RepeatResult};
    let dir = scratch("real-run");
    std::fs::create_dir_all(&dir).unwrap();
    let toml = dir.join("tiny.toml");
    std::fs::write(&toml, RUN).unwrap();
    let (plain, full, tb) = (dir.join("plain"), dir.join("full"), dir.join("tb"));
    let o = |p: &Path| p.as_os_str().to_owned();
    makrl_ok(&["run".as_ref(), toml.as_os_str(), "--out".as_ref(), &o(&plain), "--jobs".as_ref(), "1".as_ref()]);
    makrl_ok(&[
        "run".as_ref(),
        toml.as_os_str(),
        "--out".as_ref(),
        &o(&full),
        "--jobs".as_ref(),
        "2".as_ref(),
        "--save-agents".as_ref(),
        "--save-every".as_ref(),
        "4".as_ref(),
        "--tensorboard".as_ref(),
        &o(&tb),
    ]);
    // results and metrics are the same with every option on as with none (any jobs)
    let (a, b) = (files(&plain), files(&full));
    let results_and_metrics = |v: &[(std::path::PathBuf, Vec<u8>)]| {
        v.iter()
            .filter(|(p, _)| p.to_string_lossy().ends_with(".json") || p.to_string_lossy().ends_with(".jsonl"))
            .cloned()
            .collect::<Vec<_>>()
    };
    assert_eq!(results_and_metrics(&a).len(), 2 * 3 * 2, "a result and a metrics file per repeat");
    assert_eq!(results_and_metrics(&a), results_and_metrics(&b));
    let saved: Vec<String> =
        b.iter().map(|(p, _)| p.to_string_lossy().into_owned()).filter(|p| p.ends_with(".agents")).collect();
    assert_eq!(saved.len(), 3 * 2 * 2, "final agents and one checkpoint per repeat: {saved:?}");
    assert!(saved.iter().any(|p| p.ends_with("dqn/repeat_001.episode_00004.agents")), "{saved:?}");
    for algorithm in ["mak-sr", "dqn", "maddpg"] {
        let folder = full.join("tiny").join(algorithm);
        let result: RepeatResult =
            serde_json::from_slice(&std::fs::read(folder.join("repeat_001.json")).unwrap()).unwrap();
        // the metrics lines: every training episode, learning-curve point and test episode
        let text = std::fs::read_to_string(folder.join("repeat_001.metrics.jsonl")).unwrap();
        let lines: Vec<MetricsLine> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(lines.len(), 6 + 3 + 2, "{algorithm}");
        let train: Vec<_> = lines
            .iter()
            .filter_map(|l| {
                if let MetricsLine::Train { record, env_steps, .. } = l { Some((record, *env_steps)) } else { None }
            })
            .collect();
        assert_eq!(train.iter().map(|t| t.0.clone()).collect::<Vec<_>>(), result.train, "{algorithm}");
        let points: Vec<_> = lines
            .iter()
            .filter_map(|l| if let MetricsLine::Evaluation(p) = l { Some(p.clone()) } else { None })
            .collect();
        assert_eq!(points, result.evaluations, "{algorithm}");
        if algorithm == "mak-sr" {
            assert!(lines.iter().any(|l| matches!(l, MetricsLine::Train { mmae_entropy, .. } if mmae_entropy.iter().all(|h| h.is_some_and(|h| h >= 0.0)) && !mmae_entropy.is_empty())));
        }
        // the TensorBoard scalars
        let run_dir = tb.join("tiny").join(algorithm).join("repeat_001");
        let events: Vec<_> = std::fs::read_dir(&run_dir).unwrap().map(|e| e.unwrap().path()).collect();
        assert_eq!(events.len(), 1, "{events:?}");
        let scalars = makrl_runner::tensorboard::read_scalars(&events[0]).unwrap();
        for (record, env_steps) in &train {
            for (i, r) in record.returns.iter().enumerate() {
                let tag = format!("train/return/agent_{i}");
                let got: Vec<f32> =
                    scalars.iter().filter(|s| s.tag == tag && s.step == *env_steps as i64).map(|s| s.value).collect();
                assert_eq!(got, [*r as f32], "{algorithm} {tag} at {env_steps}");
            }
            if let Some(loss) = record.loss[0] {
                assert!(
                    scalars.iter().any(|s| s.tag == "train/loss/agent_0"
                        && s.step == *env_steps as i64
                        && s.value == loss as f32)
                );
            }
        }
        let last = result.evaluations.last().unwrap();
        let eval_tags = scalars.iter().filter(|s| s.tag == "eval/return/agent_0").count();
        assert_eq!(eval_tags, 3, "{algorithm}");
        assert!(scalars.iter().any(|s| s.tag == "eval/return/agent_0"
            && s.step == last.env_steps as i64
            && s.value == last.returns[0] as f32));
        // `evaluate` with the file's evaluation seed reproduces the last learning-curve point
        let agents = folder.join("repeat_001.agents");
        let head = std::fs::read(&agents).unwrap();
        let header: String =
            String::from_utf8_lossy(&head[..head.iter().skip(17).position(|b| *b == b'\n').unwrap() + 17]).into_owned();
        let seed = header.split("\"evaluation_seed\":").nth(1).unwrap().split(',').next().unwrap().to_string();
        let out = makrl_ok(&[
            "evaluate".as_ref(),
            toml.as_os_str(),
            "--agents".as_ref(),
            agents.as_os_str(),
            "--episodes".as_ref(),
            "2".as_ref(),
            "--seed".as_ref(),
            seed.as_ref(),
            "--json".as_ref(),
        ]);
        let evaluation: makrl_runner::AgentsEvaluation = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(evaluation.agents.train_episodes, 6);
        assert!(evaluation.same_environment);
        for i in 0..last.returns.len() {
            let mean: f64 = evaluation.episodes.iter().map(|e| e.returns[i] / 2.0).sum();
            assert_eq!(mean, last.returns[i], "{algorithm} agent {i}: evaluate differs from the curve's last point");
        }
        // the table form names the agents
        let table = makrl_ok(&["evaluate".as_ref(), toml.as_os_str(), "--agents".as_ref(), agents.as_os_str()]);
        let table = String::from_utf8_lossy(&table.stdout);
        assert!(table.contains(&format!("tiny · {algorithm} repeat 1 after 6 training episodes")), "{table}");
        assert_eq!(
            table
                .lines()
                .filter(|l| l.starts_with("| 0 |") || l.starts_with("| 1 |") || l.starts_with("| 2 |"))
                .count(),
            3
        );
        // `render --agents --gif`: one frame per state of the greedy episode
        let frames = dir.join(format!("frames-{algorithm}"));
        makrl_ok(&[
            "render".as_ref(),
            toml.as_os_str(),
            "--agents".as_ref(),
            agents.as_os_str(),
            "--seed".as_ref(),
            seed.as_ref(),
            "--gif".as_ref(),
            "--size".as_ref(),
            "64".as_ref(),
            "--out".as_ref(),
            frames.as_os_str(),
        ]);
        let gif = std::fs::File::open(frames.join("episode_0.gif")).unwrap();
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::RGBA);
        let mut decoder = options.read_info(gif).unwrap();
        let mut n = 0;
        while decoder.read_next_frame().unwrap().is_some() {
            n += 1;
        }
        assert_eq!(n, evaluation.episodes[0].steps + 1, "{algorithm}: one frame per state");
    }
    // a damaged agents file is bad input: exit code 2, the file named, no panic
    let damaged = dir.join("damaged.agents");
    let bytes = std::fs::read(full.join("tiny/dqn/repeat_001.agents")).unwrap();
    std::fs::write(&damaged, &bytes[..bytes.len() - 10]).unwrap();
    let stderr = makrl_refuses(&["evaluate".as_ref(), toml.as_os_str(), "--agents".as_ref(), damaged.as_os_str()]);
    assert!(stderr.contains("damaged.agents") && stderr.contains("truncated"), "{stderr}");
    // a checkpoint loads and says how far training had gone
    let env = Env::new(scenario(RUN).file.environment).unwrap();
    let (meta, _) = AgentsFile::load(&full.join("tiny/dqn/repeat_001.episode_00004.agents"), &env).unwrap();
    assert_eq!((meta.train_episodes, meta.repeat, meta.algorithm.as_str()), (4, 1, "dqn"));
    // a repeat computed again replaces its result: the agents of the replaced run go
    std::fs::remove_file(full.join("tiny/dqn/repeat_000.json")).unwrap();
    makrl_ok(&["run".as_ref(), toml.as_os_str(), "--out".as_ref(), &o(&full)]);
    assert!(!full.join("tiny/dqn/repeat_000.agents").exists());
    assert!(!full.join("tiny/dqn/repeat_000.episode_00004.agents").exists());
    assert!(full.join("tiny/dqn/repeat_001.agents").exists(), "another repeat's agents stay");
    // a smoke run with the same TensorBoard folder writes under its quick/ and leaves the full
    // run's event files as they were
    let full_events = files(&tb);
    let quick = dir.join("quick");
    makrl_ok(&[
        "run".as_ref(),
        toml.as_os_str(),
        "--quick".as_ref(),
        "--out".as_ref(),
        &o(&quick),
        "--tensorboard".as_ref(),
        &o(&tb),
    ]);
    let after: Vec<_> =
        files(&tb).into_iter().filter(|(p, _)| !p.starts_with(makrl_runner::QUICK_TENSORBOARD)).collect();
    assert_eq!(after, full_events, "the full run's event files are untouched");
    assert!(tb.join("quick/tiny/dqn/repeat_001").read_dir().unwrap().count() == 1, "the smoke run's events");
    let _ = std::fs::remove_dir_all(dir);
}
