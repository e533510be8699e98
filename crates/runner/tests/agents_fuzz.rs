//! Structure-aware fuzzing of agents files: real snapshots of every learner family are decoded
//! into their generic CBOR tree, one field per trial is damaged (cut, extended, emptied, set to
//! NaN, ±∞, a huge, negative or zero value, or a value of another type), re-encoded with a
//! valid checksum and loaded; an accepted file then trains, acts greedily and is saved and
//! loaded again.
//!
//! Asserted, per family: no trial panics, and every file that loads and runs without an
//! error leaves agents whose saved state loads again: it still passes every check of
//! `Learners::validate_for`, so no NaN or infinity entered a field that forbids one.
//!
//! `cargo test -p makrl-runner --test agents_fuzz` runs 10⁴ mutations per family;
//! `MAKRL_FUZZ_TRIALS=<n>` sets another count, and the ignored `longer_run` test runs 10⁵.

mod common;

use std::path::Path;

use common::{fuzz_trials, panics};

use makrl_core::{Mode, SeedTree};
use makrl_mpe::Env;
use makrl_runner::{AgentsFile, Learners, Scenario, build_learner, run_episode};
use makrl_snapshot::Value;
use rand::{Rng, RngExt};

/// Small learners of every preset on the one-agent `simple` task (and MADDPG also on a
/// two-agent task), sized so that a trial costs about a millisecond.
const SCENARIO: &str = r#"
[environment]
scenario = { name = "simple" }
max_cycles = 4

[protocol]
train_episodes = 1
test_episodes = 1
repeats = 1
base_seed = 5

[algorithms.mak-td]
learner = "mak-td"
preset = "faithful"
overrides = { n_rbf = 3 }

[algorithms.mak-td-principled]
learner = "mak-td"
preset = "principled"
overrides = { rbf_grid = { per_axis = 2, range = 1.0, width = 1.0, group = 2 } }

[algorithms.mak-td-lstd]
learner = "mak-td"
preset = "principled-lstd"
overrides = { n_rbf = 3 }

[algorithms.mak-td-kalman]
learner = "mak-td"
preset = "principled-kalman"
overrides = { n_rbf = 3 }

[algorithms.mak-sr]
learner = "mak-sr"
preset = "faithful"
overrides = { n_rbf = 3 }

[algorithms.mak-sr-principled]
learner = "mak-sr"
preset = "principled"
overrides = { rbf_grid = { per_axis = 2, range = 1.0, width = 1.0, group = 2 } }

[algorithms.mak-sr-lstd]
learner = "mak-sr"
preset = "principled-lstd"
overrides = { n_rbf = 3 }

[algorithms.mak-sr-kalman]
learner = "mak-sr"
preset = "principled-kalman"
overrides = { n_rbf = 3 }

[algorithms.mak-td-fourier]
learner = "mak-td"
preset = "principled-fourier"
overrides = { fourier = { order = 1 } }

[algorithms.mak-td-torso]
learner = "mak-td"
preset = "principled-torso"
overrides = { torso = { hidden = [4, 3], learning_starts = 4, batch_size = 4, replay_capacity = 16, refit_every = 4 } }

[algorithms.mak-sr-fourier]
learner = "mak-sr"
preset = "principled-fourier"
overrides = { fourier = { order = 1 } }

[algorithms.dqn]
learner = "dqn"
preset = "paper-lineage"
overrides = { learning_starts = 4, batch_size = 4, replay_capacity = 16, hidden = [6] }

[algorithms.ddpg]
learner = "ddpg"
preset = "paper-lineage"
overrides = { learning_starts = 4, batch_size = 4, replay_capacity = 16, hidden = [6] }

[algorithms.maddpg]
learner = "maddpg"
preset = "paper-lineage"
overrides = { learning_starts = 4, batch_size = 4, replay_capacity = 16, hidden = [6] }

[algorithms.maddpg-openai]
learner = "maddpg"
preset = "openai-maddpg"
overrides = { learning_starts = 4, batch_size = 4, replay_capacity = 16, hidden = [6], update_every = 2 }

[algorithms.random]
learner = "reference"
preset = "random"

[algorithms.greedy]
learner = "reference"
preset = "greedy"
"#;

/// The default number of mutations per family.
const TRIALS_PER_FAMILY: usize = 10_000;

/// How one trial ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Outcome {
    /// Refused when loading: a typed `RunnerError::Agents` (decoding or validation).
    Refused,
    /// Loaded; a training or test episode then returned a typed error.
    RunError,
    /// Loaded, ran, and its saved state loads again.
    Accepted,
    /// Loaded and ran without an error, but its saved state no longer validates.
    Degraded,
    /// Panicked somewhere.
    Panicked,
}

/// A place in a CBOR tree: child indices from the root (map entries by position, their value).
type Site = Vec<usize>;

fn children(v: &Value) -> Vec<&Value> {
    match v {
        Value::Array(a) => a.iter().collect(),
        Value::Map(m) => m.iter().map(|(_, v)| v).collect(),
        Value::Tag(_, inner) => vec![inner],
        _ => Vec::new(),
    }
}

fn child_mut(v: &mut Value, k: usize) -> Option<&mut Value> {
    match v {
        Value::Array(a) => a.get_mut(k),
        Value::Map(m) => m.get_mut(k).map(|(_, v)| v),
        Value::Tag(_, inner) if k == 0 => Some(inner),
        _ => None,
    }
}

fn collect_sites(v: &Value, here: &mut Site, out: &mut Vec<Site>) {
    out.push(here.clone());
    for (k, c) in children(v).into_iter().enumerate() {
        here.push(k);
        collect_sites(c, here, out);
        here.pop();
    }
}

fn node_mut<'a>(root: &'a mut Value, site: &[usize]) -> &'a mut Value {
    site.iter().fold(root, |v, &k| child_mut(v, k).expect("a collected site"))
}

/// One damaged version of `v`, chosen by `rng`.
fn mutate(v: &Value, rng: &mut impl Rng) -> Value {
    let float = |rng: &mut dyn FnMut() -> u32, x: f64| -> f64 {
        match rng() % 11 {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => f64::NEG_INFINITY,
            3 => 1e300,
            4 => -1e300,
            5 => -x,
            6 => 0.0,
            7 => 1e-300,
            8 => x * 1e6,
            9 => x + 1.0,
            _ => -1.0,
        }
    };
    let mut pick = || rng.random::<u32>();
    // a value of another type, sometimes whatever the node is
    if pick() % 8 == 0 {
        return match pick() % 5 {
            0 => Value::Null,
            1 => Value::Text("x".into()),
            2 => Value::Array(Vec::new()),
            3 => Value::Bool(true),
            _ => Value::Float(f64::NAN),
        };
    }
    match v {
        Value::Float(x) => Value::Float(float(&mut pick, *x)),
        Value::Integer(i) => {
            let i = i128::from(*i);
            let n: i128 = match pick() % 9 {
                0 => 0,
                1 => -1,
                2 => i + 1,
                3 => i - 1,
                4 => i * 2 + 1,
                5 => i / 2,
                6 => (1 << 53) + 1,
                7 => i128::from(u64::MAX),
                _ => 1 << 40,
            };
            u64::try_from(n)
                .map(|u| Value::Integer(u.into()))
                .or_else(|_| i64::try_from(n).map(|s| Value::Integer(s.into())))
                .unwrap_or(Value::Integer(0.into()))
        }
        Value::Array(a) => {
            let mut a = a.clone();
            match pick() % 6 {
                0 => a.truncate(a.len() / 2),
                1 => a.clear(),
                2 => {
                    if let Some(last) = a.last().cloned() {
                        a.push(last);
                    } else {
                        a.push(Value::Float(0.0));
                    }
                }
                3 => {
                    let n = a.len();
                    a.extend((0..n.max(1)).map(|_| Value::Float(1.0)));
                }
                4 => {
                    if !a.is_empty() {
                        let k = pick() as usize % a.len();
                        a.remove(k);
                    }
                }
                _ => {
                    if !a.is_empty() {
                        let k = pick() as usize % a.len();
                        a[k] = Value::Text("x".into());
                    }
                }
            }
            Value::Array(a)
        }
        Value::Map(m) => {
            let mut m = m.clone();
            if !m.is_empty() {
                let k = pick() as usize % m.len();
                if pick() % 2 == 0 {
                    m.remove(k);
                } else {
                    m[k].0 = Value::Text("unknown_field".into());
                }
            }
            Value::Map(m)
        }
        Value::Bool(b) => Value::Bool(!b),
        Value::Text(t) => Value::Text(if pick() % 2 == 0 { format!("{t}x") } else { "Kalman".into() }),
        other => Value::Text(format!("{other:?}")),
    }
}

/// Train one episode and test one with the loaded agents, then save them and load the save;
/// with what went wrong, if anything did.
fn exercise(bytes: &[u8], env: &Env) -> (Outcome, String) {
    let path = Path::new("fuzzed.agents");
    let (meta, mut agents) = match AgentsFile::decode(bytes, path, env) {
        Ok(loaded) => loaded,
        Err(e) => return (Outcome::Refused, e.to_string()),
    };
    let mut env = env.clone();
    for mode in [Mode::Train, Mode::Test] {
        if let Err(e) = run_episode(&mut env, &mut agents, mode, None) {
            return (Outcome::RunError, format!("{e:?}"));
        }
    }
    match meta.encode(&agents).map(|b| AgentsFile::decode(&b, path, &env).map(|_| ())) {
        Ok(Ok(())) => (Outcome::Accepted, String::new()),
        Ok(Err(e)) => (Outcome::Degraded, e.to_string()),
        Err(e) => (Outcome::Degraded, e.to_string()),
    }
}

/// The site as field names and indices.
fn site_name(root: &Value, site: &[usize]) -> String {
    let mut out = String::new();
    let mut v = root;
    for &k in site {
        match v {
            Value::Map(m) => {
                out.push_str(&format!(".{}", m[k].0.as_text().unwrap_or("?")));
                v = &m[k].1;
            }
            Value::Array(a) => {
                out.push_str(&format!("[{k}]"));
                v = &a[k];
            }
            Value::Tag(_, inner) => v = inner,
            _ => break,
        }
    }
    out
}

/// The agents of `algorithm`, trained two episodes, as an agents file.
fn saved(s: &Scenario, algorithm: &str, env: &mut Env) -> Vec<u8> {
    let mut l: Learners = build_learner(&s.file.algorithms[algorithm], env, SeedTree::new(3).child(algorithm))
        .unwrap_or_else(|e| panic!("{algorithm}: {e}"));
    for _ in 0..2 {
        run_episode(env, &mut l, Mode::Train, None).unwrap_or_else(|e| panic!("{algorithm}: {e:?}"));
    }
    let mut meta = AgentsFile::describe(env, &l);
    meta.algorithm = algorithm.into();
    meta.encode(&l).unwrap()
}

/// `trials` seeded mutations spread over the entries `algorithms` of one family; the counts
/// of every outcome, and the first messages of what went wrong.
fn fuzz_family(algorithms: &[&str], environment: Option<&str>, trials: usize, seed: u64) -> Vec<(Outcome, usize)> {
    let caught = panics();
    let mut text = SCENARIO.to_string();
    if let Some(env) = environment {
        text = text.replace("scenario = { name = \"simple\" }", env);
    }
    let s = Scenario::parse(Path::new("fuzz.toml"), &text).unwrap();
    let mut counts = std::collections::BTreeMap::<Outcome, usize>::new();
    let mut problems = Vec::new();
    for (k, algorithm) in algorithms.iter().enumerate() {
        let mut env = Env::new(s.file.environment.clone()).unwrap();
        env.reset(Some(1));
        let bytes = saved(&s, algorithm, &mut env);
        assert_eq!(exercise(&bytes, &env).0, Outcome::Accepted, "{algorithm}: the undamaged file");
        let (header, mut tree) = makrl_snapshot::read_value(&bytes).unwrap();
        let mut sites = Vec::new();
        collect_sites(&tree, &mut Vec::new(), &mut sites);
        let mut rng = SeedTree::new(seed).labelled(algorithm, k as u64).rng();
        let share = trials / algorithms.len() + usize::from(k < trials % algorithms.len());
        for trial in 0..share {
            let site = &sites[rng.random_range(0..sites.len())];
            let node = node_mut(&mut tree, site);
            let damaged = mutate(node, &mut rng);
            let original = std::mem::replace(node, damaged);
            let file = makrl_snapshot::write(&header.kind, header.schema, &header.meta, &tree).unwrap();
            *node_mut(&mut tree, site) = original;
            let before = caught.lock().map(|v| v.len()).unwrap_or(0);
            let (outcome, why) = std::panic::catch_unwind(|| exercise(&file, &env)).unwrap_or_else(|_| {
                let message =
                    caught.lock().ok().and_then(|v| v.get(before..).map(|m| m.join(" | "))).unwrap_or_default();
                (Outcome::Panicked, message)
            });
            *counts.entry(outcome).or_default() += 1;
            if matches!(outcome, Outcome::Panicked | Outcome::Degraded) && problems.len() < 12 {
                problems.push(format!("{algorithm} trial {trial} at {}: {outcome:?}: {why}", site_name(&tree, site)));
            }
        }
    }
    let counts: Vec<(Outcome, usize)> = counts.into_iter().collect();
    println!("{algorithms:?}: {counts:?}");
    for p in &problems {
        println!("  {p}");
    }
    let bad: usize =
        counts.iter().filter(|(o, _)| matches!(o, Outcome::Panicked | Outcome::Degraded)).map(|c| c.1).sum();
    assert_eq!(bad, 0, "{algorithms:?}: {counts:?}\n{}", problems.join("\n"));
    assert_eq!(counts.iter().map(|c| c.1).sum::<usize>(), trials);
    counts
}

fn trials() -> usize {
    fuzz_trials(TRIALS_PER_FAMILY)
}

const TWO_AGENTS: &str = "scenario = { name = \"simple_push\" }";

#[test]
fn mak_td_files_never_panic() {
    fuzz_family(&["mak-td", "mak-td-principled", "mak-td-lstd", "mak-td-kalman"], None, trials(), 1);
}

#[test]
fn mak_sr_files_never_panic() {
    fuzz_family(&["mak-sr", "mak-sr-principled", "mak-sr-lstd", "mak-sr-kalman"], None, trials(), 2);
}

#[test]
fn mak_fourier_and_torso_files_never_panic() {
    fuzz_family(&["mak-td-fourier", "mak-td-torso", "mak-sr-fourier"], None, trials(), 7);
}

#[test]
fn dqn_files_never_panic() {
    fuzz_family(&["dqn"], None, trials(), 3);
}

#[test]
fn ddpg_files_never_panic() {
    fuzz_family(&["ddpg"], None, trials(), 4);
}

#[test]
fn maddpg_files_never_panic() {
    fuzz_family(&["maddpg", "maddpg-openai"], Some(TWO_AGENTS), trials(), 5);
}

#[test]
fn reference_files_never_panic() {
    fuzz_family(&["random", "greedy"], Some(TWO_AGENTS), trials(), 6);
}

/// Ten times the default count per family, from other seeds.
#[test]
#[ignore = "about ten minutes; run with --ignored"]
fn longer_run() {
    let n = 10 * trials();
    fuzz_family(&["mak-td", "mak-td-principled", "mak-td-lstd", "mak-td-kalman"], None, n, 11);
    fuzz_family(&["mak-sr", "mak-sr-principled", "mak-sr-lstd", "mak-sr-kalman"], None, n, 12);
    fuzz_family(&["mak-td-fourier", "mak-td-torso", "mak-sr-fourier"], None, n, 17);
    fuzz_family(&["dqn"], None, n, 13);
    fuzz_family(&["ddpg"], None, n, 14);
    fuzz_family(&["maddpg", "maddpg-openai"], Some(TWO_AGENTS), n, 15);
    fuzz_family(&["random", "greedy"], Some(TWO_AGENTS), n, 16);
}
