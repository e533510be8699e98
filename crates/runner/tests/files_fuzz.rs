//! Structure-aware fuzzing of the files makrl reads back besides agents files: result files
//! (`repeat_<r>.json`), metrics lines (`repeat_<r>.metrics.jsonl`), cross-play files
//! (`crossplay.json`) and tuning files.
//!
//! Real files are made by running a tiny competitive experiment (two rows, two seeds, a
//! learning curve) and its cross-play. Each trial damages one file: a JSON field is cut,
//! extended, emptied, dropped, added, set to a huge, negative or zero number, to `null`, to
//! `"NaN"` or to a value of another type, or nudged; or the raw bytes are cut, flipped or
//! replaced; or a metrics line is dropped, repeated or swapped. A damaged result is sealed
//! again with a valid checksum in most trials, so that the checks behind the checksum are
//! reached. Then every reader runs on it: the resume of the run (`run_experiments`), the merge
//! check (`check_results`, which also reads the metrics lines), the tables, the report and the
//! suite page, the stored cross-play, and `Tuning::load`.
//!
//! Asserted, per file kind: no trial panics; a damaged result is never resumed as it is
//! (a run either refuses it or, for another config hash, computes the repeat again).
//!
//! `cargo test -p makrl-runner --test files_fuzz` runs 10⁴ mutations per file kind;
//! `MAKRL_FUZZ_TRIALS=<n>` sets another count, and the ignored `longer_run` test runs 10⁵.

mod common;

use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use common::panics;
use makrl_runner::{RunOptions, RunnerError, Scenario, Tuning};
use serde_json::Value;

/// A two-team task small enough that a resume costs about a millisecond: MAK-TD (MMAE
/// weights, losses) and the random reference, two seeds, a learning curve after every
/// training episode.
const SCENARIO: &str = r#"
[environment]
scenario = { name = "simple_tag", num_good = 1, num_adversaries = 1, num_obstacles = 0 }
core = "modern"
max_cycles = 4

[protocol]
train_episodes = 2
test_episodes = 2
repeats = 2
base_seed = 17
eval_every = 1
eval_episodes = 1

[algorithms.mak-td]
learner = "mak-td"
preset = "faithful"
overrides = { n_rbf = 3 }

[algorithms.random]
learner = "reference"
preset = "random"
"#;

/// A tuning file over the task above.
const TUNING: &str = r#"
[tuning]
tasks = ["fz.toml"]
trials = 2
sampler_seed = 5
base_seed = 38001
repeats = 1
test_episodes = 1
crossplay_episodes = 1
rungs = [{ train_episodes = 2, trials = 2 }, { train_episodes = 3, trials = 1 }]

[families.dqn]
learner = "dqn"
preset = "paper-lineage"
overrides = { learning_starts = 16, batch_size = 4 }

[families.dqn.space]
lr = { log-uniform = [1e-4, 1e-2] }
epsilon_end = { choice = [0.05, 0.1] }
batch_size = { int-log-uniform = [2, 8] }

[families.mak-td]
learner = "mak-td"
preset = "principled"
overrides = { estimator = { kind = "posterior", r = 100.0 }, rbf_grid = { per_axis = 2, range = 1.5 } }

[families.mak-td.space]
"estimator.r" = { log-uniform = [10.0, 1000.0] }
grid = { one-of = [{}, { stopping_points = 0.4 }] }
"#;

/// The default number of mutations per file kind.
const TRIALS_PER_KIND: usize = 10_000;

/// Full pages (bootstrap intervals: tens of milliseconds each) are written from the first
/// this many accepted mutations of a kind; the cheap tables from every one.
const FULL_PAGES: usize = 40;

fn trials() -> usize {
    common::fuzz_trials(TRIALS_PER_KIND)
}

/// splitmix64: a seeded stream, no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in 0..n (n ≥ 1).
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// A place in a JSON tree: child indices from the root (object entries by position).
type Site = Vec<usize>;

fn sites(v: &Value, here: &mut Site, out: &mut Vec<Site>) {
    out.push(here.clone());
    let kids: Vec<&Value> = match v {
        Value::Array(a) => a.iter().collect(),
        Value::Object(o) => o.values().collect(),
        _ => Vec::new(),
    };
    for (i, k) in kids.into_iter().enumerate() {
        here.push(i);
        sites(k, here, out);
        here.pop();
    }
}

fn node_mut<'a>(v: &'a mut Value, site: &[usize]) -> Option<&'a mut Value> {
    let Some((first, rest)) = site.split_first() else { return Some(v) };
    let child = match v {
        Value::Array(a) => a.get_mut(*first)?,
        Value::Object(o) => o.values_mut().nth(*first)?,
        _ => return None,
    };
    node_mut(child, rest)
}

/// Damage one node of `v`, chosen uniformly among all its nodes.
fn mutate_value(v: &mut Value, rng: &mut Rng) {
    let mut all = Vec::new();
    sites(v, &mut Vec::new(), &mut all);
    let site = all[rng.below(all.len())].clone();
    let op = rng.below(14);
    // operations on the parent: drop the node's key or element
    if op == 13 && !site.is_empty() {
        let (last, parent) = site.split_last().map(|(l, p)| (*l, p.to_vec())).unwrap_or_default();
        match node_mut(v, &parent) {
            Some(Value::Array(a)) if last < a.len() => {
                a.remove(last);
            }
            Some(Value::Object(o)) => {
                if let Some(k) = o.keys().nth(last).cloned() {
                    o.remove(&k);
                }
            }
            _ => {}
        }
        return;
    }
    let Some(node) = node_mut(v, &site) else { return };
    let huge = [
        Value::from(1e308),
        Value::from(-1e308),
        Value::from(u64::MAX),
        Value::from(i64::MIN),
        Value::from(4e-320),
        Value::from(1u64 << 53),
    ];
    match op {
        0 => match node {
            Value::Array(a) if !a.is_empty() => {
                let keep = rng.below(a.len());
                a.truncate(keep);
            }
            Value::String(s) => s.truncate(s.len() / 2),
            _ => *node = Value::Array(Vec::new()),
        },
        1 => match node {
            Value::Array(a) => {
                let extra = a.last().cloned().unwrap_or(Value::from(0));
                for _ in 0..=rng.below(3) {
                    a.push(extra.clone());
                }
            }
            Value::Object(o) => {
                o.insert("extra".into(), Value::from(1));
            }
            _ => *node = Value::Array(vec![node.clone(), node.clone()]),
        },
        2 => *node = huge[rng.below(huge.len())].clone(),
        3 => {
            *node = match node.as_f64() {
                Some(x) if x != 0.0 => Value::from(-x),
                _ => Value::from(-1),
            }
        }
        4 => *node = Value::from(0),
        5 => *node = Value::from(["NaN", "inf", "-inf", "1e999", ""][rng.below(5)]),
        6 => *node = Value::Null,
        7 => {
            *node = match node {
                Value::String(_) => Value::from(7),
                Value::Number(_) => Value::from("7"),
                Value::Array(_) => Value::Object(Default::default()),
                Value::Object(_) => Value::Array(Vec::new()),
                Value::Bool(b) => Value::from(u8::from(!*b)),
                Value::Null => Value::Bool(true),
            }
        }
        8 => match node {
            Value::Array(a) => a.clear(),
            Value::Object(o) => o.clear(),
            Value::String(s) => s.clear(),
            _ => *node = Value::from(0.0),
        },
        9 => match node {
            Value::Array(a) if a.len() >= 2 => {
                let (i, j) = (rng.below(a.len()), rng.below(a.len()));
                a.swap(i, j);
            }
            Value::Bool(b) => *b = !*b,
            Value::String(s) => s.push('x'),
            _ => *node = Value::from(1),
        },
        // nudges that keep the type: the checks behind the decoder
        10 | 11 => {
            if let Some(u) = node.as_u64() {
                *node = Value::from(if op == 10 { u.wrapping_add(1) } else { u.saturating_sub(1) });
            } else if let Some(x) = node.as_f64() {
                *node = Value::from(if op == 10 { x * (1.0 + 1e-6) + 1e-300 } else { x + 1.0 });
            } else if let Value::String(s) = node {
                s.insert(0, 'a');
            }
        }
        _ => {
            if let Value::Object(o) = node {
                o.insert(format!("unknown_{}", rng.below(3)), Value::from(rng.below(5)));
            } else {
                *node = Value::from(rng.below(100));
            }
        }
    }
}

/// Damage raw bytes: cut, flip a few bytes, or replace by random bytes.
fn mutate_bytes(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = bytes.to_vec();
    match rng.below(3) {
        0 => b.truncate(rng.below(b.len().max(1))),
        1 => {
            for _ in 0..=rng.below(4) {
                if !b.is_empty() {
                    let i = rng.below(b.len());
                    b[i] ^= 1 << rng.below(8);
                }
            }
        }
        _ => b = (0..rng.below(200)).map(|_| rng.next() as u8).collect(),
    }
    b
}

/// A damaged result file: most often its tree damaged and sealed again (the checksum then
/// matches and only the deeper checks can refuse it); else damaged without a new seal, or its
/// bytes damaged.
fn mutate_result(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    let Ok(mut v) = serde_json::from_slice::<Value>(bytes) else { return mutate_bytes(bytes, rng) };
    match rng.below(10) {
        0..=6 => {
            mutate_value(&mut v, rng);
            match serde_json::from_value::<makrl_runner::RepeatResult>(v.clone()) {
                Ok(r) => serde_json::to_vec_pretty(&r.sealed()).unwrap(),
                Err(_) => serde_json::to_vec(&v).unwrap(),
            }
        }
        7 | 8 => {
            mutate_value(&mut v, rng);
            serde_json::to_vec(&v).unwrap()
        }
        _ => mutate_bytes(bytes, rng),
    }
}

/// A damaged metrics file: one line's tree damaged, a line dropped, repeated or swapped, or
/// the bytes damaged.
fn mutate_metrics(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    let text = String::from_utf8_lossy(bytes);
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if lines.is_empty() {
        return mutate_bytes(bytes, rng);
    }
    let i = rng.below(lines.len());
    match rng.below(8) {
        0..=4 => {
            if let Ok(mut v) = serde_json::from_str::<Value>(&lines[i]) {
                mutate_value(&mut v, rng);
                lines[i] = serde_json::to_string(&v).unwrap();
            }
        }
        5 => {
            lines.remove(i);
        }
        6 => {
            let j = rng.below(lines.len());
            if i == j {
                let l = lines[i].clone();
                lines.insert(i, l);
            } else {
                lines.swap(i, j);
            }
        }
        _ => return mutate_bytes(bytes, rng),
    }
    let mut out = lines.join("\n");
    out.push('\n');
    out.into_bytes()
}

/// A damaged JSON file (the cross-play): its tree or its bytes.
fn mutate_json(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    match serde_json::from_slice::<Value>(bytes) {
        Ok(mut v) if rng.below(5) > 0 => {
            mutate_value(&mut v, rng);
            serde_json::to_vec_pretty(&v).unwrap()
        }
        _ => mutate_bytes(bytes, rng),
    }
}

/// A damaged tuning file: its TOML tree (through its JSON form; a `null`, which TOML cannot
/// hold, is written as an empty table) or its bytes.
fn mutate_toml(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    let text = String::from_utf8_lossy(bytes);
    let Ok(t) = toml::from_str::<toml::Table>(&text) else { return mutate_bytes(bytes, rng) };
    if rng.below(6) == 0 {
        return mutate_bytes(bytes, rng);
    }
    let mut v = serde_json::to_value(&t).unwrap();
    mutate_value(&mut v, rng);
    fn no_nulls(v: &mut Value) {
        match v {
            Value::Null => *v = Value::Object(Default::default()),
            Value::Array(a) => a.iter_mut().for_each(no_nulls),
            Value::Object(o) => o.values_mut().for_each(no_nulls),
            _ => {}
        }
    }
    no_nulls(&mut v);
    match toml::Value::try_from(&v).ok().and_then(|t| toml::to_string(&t).ok()) {
        Some(s) => s.into_bytes(),
        None => mutate_bytes(bytes, rng),
    }
}

/// How one trial ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Outcome {
    /// A reader refused the file with a typed error.
    Refused,
    /// A run found the result to belong to another config and computed the repeat again.
    Recomputed,
    /// Every reader accepted it (the damage did not reach a checked field, or was harmless).
    Accepted,
    /// Panicked somewhere.
    Panicked,
}

/// The experiment every kind starts from: its scenario and a folder holding its results,
/// metrics, saved agents and cross-play, made once per kind (each test has its own).
struct Made {
    dir: PathBuf,
    scenario: Scenario,
}

fn make(name: &str) -> Made {
    let dir = common::scratch(&format!("files-fuzz-{name}"));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("fz.toml");
    std::fs::write(&path, SCENARIO).unwrap();
    let scenario = Scenario::load(&path).unwrap();
    let results = dir.join("results");
    let mut opts = RunOptions::new(&results, 1);
    opts.save_agents = true;
    makrl_runner::run_experiment(&scenario, &opts).unwrap();
    let cp = makrl_runner::crossplay(&scenario, &results, 1, 1).unwrap().unwrap();
    std::fs::write(makrl_runner::crossplay_path(&results, "fz"), serde_json::to_vec_pretty(&cp).unwrap()).unwrap();
    std::fs::write(dir.join("tuning.toml"), TUNING).unwrap();
    Made { dir, scenario }
}

impl Made {
    fn results(&self) -> PathBuf {
        self.dir.join("results")
    }

    fn result(&self, algorithm: &str, repeat: usize) -> PathBuf {
        self.results().join("fz").join(algorithm).join(format!("repeat_{repeat:03}.json"))
    }
}

/// Every reader of results: the resume of the run, the merge check with the metrics lines,
/// and the tables; the report and the suite page with figures from the first accepted ones.
fn read_results(m: &Made, full_pages: bool) -> Result<Outcome, RunnerError> {
    let results = m.results();
    let (rs, computed) = makrl_runner::run_experiment(&m.scenario, &RunOptions::new(&results, 1))?;
    makrl_runner::check_results(&m.scenario, std::slice::from_ref(&results))?;
    let envs = vec![("fz".to_string(), rs)];
    let _ = makrl_runner::summary_markdown("fz", &envs[0].1);
    let _ = makrl_runner::paper_tables(&envs, &Default::default());
    if full_pages {
        let scenarios = std::slice::from_ref(&m.scenario);
        let cp: Vec<_> = makrl_runner::stored_crossplay(&m.scenario, &results)?.into_iter().collect();
        let _ = makrl_runner::paper_report(&envs, scenarios, &Default::default());
        let _ = makrl_runner::suite_page_with(&envs, scenarios, &cp)?;
        let figures = m.dir.join("figures");
        makrl_runner::write_figures(&envs, &figures)?;
        makrl_runner::write_learning_curves(&envs, &figures)?;
        makrl_runner::write_suite_figures_with(&envs, scenarios, &cp, &figures)?;
    }
    Ok(if computed > 0 { Outcome::Recomputed } else { Outcome::Accepted })
}

/// The stored cross-play and what the suite page computes from it.
fn read_crossplay(m: &Made, full_pages: bool) -> Result<Outcome, RunnerError> {
    let Some(cp) = makrl_runner::stored_crossplay(&m.scenario, &m.results())? else { return Ok(Outcome::Refused) };
    let _ = cp.team_scores();
    let _ = cp.matrix("adversaries");
    let _ = cp.matrix("agents");
    if full_pages {
        let (rs, _) = makrl_runner::run_experiment(&m.scenario, &RunOptions::new(m.results(), 1))?;
        let envs = vec![("fz".to_string(), rs)];
        let _ = makrl_runner::suite_page_with(&envs, std::slice::from_ref(&m.scenario), &[cp])?;
    }
    Ok(Outcome::Accepted)
}

/// A tuning file: loaded, its quick form, and every rung's scenarios built.
fn read_tuning(m: &Made) -> Result<Outcome, RunnerError> {
    let t = Tuning::load(&m.dir.join("tuning.toml"))?;
    for t in [t.clone(), t.quick()] {
        for k in 0..t.file.tuning.rungs.len() {
            t.rung_scenarios(k, &t.trial_names())?;
        }
    }
    Ok(Outcome::Accepted)
}

/// Run `n` trials on the file at `target` of `m`: each writes a damaged copy, runs `read`
/// (its second argument: whether to write the full pages), and puts the original back.
/// Returns the outcome counts; asserts that nothing panicked.
fn fuzz(
    m: &Made,
    kind: &str,
    targets: &[PathBuf],
    n: usize,
    seed: u64,
    mutate: fn(&[u8], &mut Rng) -> Vec<u8>,
    read: &dyn Fn(&Made, bool) -> Result<Outcome, RunnerError>,
) -> BTreeMap<Outcome, usize> {
    let caught = panics();
    let originals: Vec<(PathBuf, Vec<u8>)> = common::files(&m.results())
        .into_iter()
        .map(|(p, b)| (m.results().join(p), b))
        .chain(targets.iter().filter(|t| !t.starts_with(m.results())).map(|t| (t.clone(), std::fs::read(t).unwrap())))
        .collect();
    // the files as made pass every reader
    assert_eq!(read(m, true).unwrap(), Outcome::Accepted, "{kind}: the files as made");
    let mut rng = Rng(seed);
    let mut counts: BTreeMap<Outcome, usize> = BTreeMap::new();
    let mut problems = Vec::new();
    let started = std::time::Instant::now();
    for trial in 0..n {
        let target = &targets[trial % targets.len()];
        let original = originals.iter().find(|(p, _)| p == target).map(|(_, b)| b.clone()).unwrap();
        let damaged = mutate(&original, &mut rng);
        std::fs::write(target, &damaged).unwrap();
        let before = caught.lock().map(|v| v.len()).unwrap_or(0);
        let full = counts.get(&Outcome::Accepted).copied().unwrap_or(0) < FULL_PAGES;
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read(m, full)))
            .map(|r| r.unwrap_or(Outcome::Refused))
            .unwrap_or_else(|_| {
                let message =
                    caught.lock().ok().and_then(|v| v.get(before..).map(|m| m.join(" | "))).unwrap_or_default();
                if problems.len() < 12 {
                    problems.push(format!("trial {trial}: {message}\n  file: {}", String::from_utf8_lossy(&damaged)));
                }
                Outcome::Panicked
            });
        *counts.entry(outcome).or_default() += 1;
        // a recomputed repeat wrote its result and metrics again: every file back as made
        let rewritten = outcome == Outcome::Recomputed || outcome == Outcome::Panicked;
        for (p, b) in &originals {
            if p == target || rewritten {
                std::fs::write(p, b).unwrap();
            }
        }
    }
    eprintln!("{kind}: {n} mutations in {:.1} s: {counts:?}", started.elapsed().as_secs_f64());
    assert!(problems.is_empty(), "{kind}: {} panics:\n{}", counts.get(&Outcome::Panicked).unwrap_or(&0), {
        problems.join("\n")
    });
    counts
}

fn fuzz_results(n: usize, seed: u64) {
    let m = make(&format!("results-{seed}"));
    let targets = [m.result("mak-td", 0), m.result("random", 1), m.result("mak-td", 1)];
    let counts = fuzz(&m, "result files", &targets, n, seed, mutate_result, &read_results);
    // most damage is refused; a result sealed again with another config hash is computed
    // again, never resumed
    assert!(counts.get(&Outcome::Refused).copied().unwrap_or(0) > n / 2, "{counts:?}");
}

fn fuzz_metrics(n: usize, seed: u64) {
    let m = make(&format!("metrics-{seed}"));
    let metrics = |a: &str, r: usize| m.results().join("fz").join(a).join(format!("repeat_{r:03}.metrics.jsonl"));
    let targets = [metrics("mak-td", 0), metrics("random", 1)];
    let read = |m: &Made, _: bool| {
        makrl_runner::check_results(&m.scenario, std::slice::from_ref(&m.results())).map(|()| Outcome::Accepted)
    };
    let counts = fuzz(&m, "metrics lines", &targets, n, seed, mutate_metrics, &read);
    assert!(counts.get(&Outcome::Refused).copied().unwrap_or(0) > n * 9 / 10, "{counts:?}");
}

fn fuzz_crossplay(n: usize, seed: u64) {
    let m = make(&format!("crossplay-{seed}"));
    let targets = [makrl_runner::crossplay_path(&m.results(), "fz")];
    fuzz(&m, "cross-play files", &targets, n, seed, mutate_json, &read_crossplay);
}

fn fuzz_tuning(n: usize, seed: u64) {
    let m = make(&format!("tuning-{seed}"));
    let targets = [m.dir.join("tuning.toml")];
    fuzz(&m, "tuning files", &targets, n, seed, mutate_toml, &|m, _| read_tuning(m));
}

#[test]
fn result_files_never_panic() {
    fuzz_results(trials(), 1);
}

#[test]
fn metrics_lines_never_panic() {
    fuzz_metrics(trials(), 2);
}

#[test]
fn crossplay_files_never_panic() {
    fuzz_crossplay(trials(), 3);
}

#[test]
fn tuning_files_never_panic() {
    fuzz_tuning(trials(), 4);
}

/// 10× the default count per kind, on other seeds (`cargo test --test files_fuzz -- --ignored`).
#[test]
#[ignore]
fn longer_run() {
    let n = 10 * trials();
    fuzz_results(n, 11);
    fuzz_metrics(n, 12);
    fuzz_crossplay(n, 13);
    fuzz_tuning(n, 14);
}

/// The `makrl` binary refuses damaged files with exit code 2 and no panic: a result on
/// resume and on a merge, a metrics line on a merge, a cross-play file on the suite page.
#[test]
fn the_cli_refuses_damaged_files_with_exit_code_2() {
    let m = make("cli");
    let scenario = m.dir.join("fz.toml");
    let results = m.results();
    let tables = m.dir.join("tables");
    let os = |p: &Path| p.as_os_str().to_owned();
    let put_back = |p: &Path, b: &[u8]| std::fs::write(p, b).unwrap();
    // a result sealed again with a test episode's returns cut: refused on resume and on a merge
    let path = m.result("mak-td", 0);
    let good = std::fs::read(&path).unwrap();
    let mut r: makrl_runner::RepeatResult = serde_json::from_slice(&good).unwrap();
    r.test[1].returns.pop();
    std::fs::write(&path, serde_json::to_vec(&r.sealed()).unwrap()).unwrap();
    let stderr =
        common::makrl_refuses(&[OsStr::new("run"), scenario.as_os_str(), OsStr::new("--out"), results.as_os_str()]);
    assert!(stderr.contains("repeat_000.json") && stderr.contains("test[1].returns"), "{stderr}");
    let merged = m.dir.join("merged");
    let aggregate = [
        os(Path::new("aggregate")),
        os(&results),
        os(Path::new("--scenario")),
        os(&scenario),
        os(Path::new("--out")),
        os(&merged),
        os(Path::new("--tables")),
        os(&tables),
        os(Path::new("--no-figures")),
        os(Path::new("--suite")),
    ];
    let args: Vec<&OsStr> = aggregate.iter().map(|s| s.as_os_str()).collect();
    let stderr = common::makrl_refuses(&args);
    assert!(stderr.contains("test[1].returns"), "{stderr}");
    assert!(!tables.join("suite.md").exists(), "a page was written from a damaged result");
    put_back(&path, &good);
    // a metrics line whose return was edited: refused on a merge
    let metrics = path.with_file_name("repeat_000.metrics.jsonl");
    let good_metrics = std::fs::read(&metrics).unwrap();
    let text = String::from_utf8(good_metrics.clone()).unwrap();
    let mut lines: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    lines[1]["returns"][0] = Value::from(12345.0);
    let edited: String = lines.iter().map(|l| format!("{l}\n")).collect();
    std::fs::write(&metrics, edited).unwrap();
    let stderr = common::makrl_refuses(&args);
    assert!(
        stderr.contains("repeat_000.metrics.jsonl") && stderr.contains("line 2") && stderr.contains("returns[0]"),
        "{stderr}"
    );
    put_back(&metrics, &good_metrics);
    // a cross-play file with a pairing at a seed it does not have: refused when the suite page
    // is written
    // (a merge writes the page from the merged folder: the cross-play is read there)
    let good_cp = std::fs::read(makrl_runner::crossplay_path(&results, "fz")).unwrap();
    let cp = makrl_runner::crossplay_path(&merged, "fz");
    std::fs::create_dir_all(cp.parent().unwrap()).unwrap();
    let mut v: Value = serde_json::from_slice(&good_cp).unwrap();
    v["cells"][0]["agents_return"] = Value::from(1e308);
    v["cells"][1]["repeat"] = Value::from(7);
    std::fs::write(&cp, serde_json::to_vec(&v).unwrap()).unwrap();
    let stderr = common::makrl_refuses(&args);
    assert!(stderr.contains("crossplay.json") && stderr.contains("cells[1].repeat"), "{stderr}");
    assert!(!tables.join("suite.md").exists(), "a page was written from a damaged cross-play");
    put_back(&cp, &good_cp);
    // and the files as made merge and make the page
    common::makrl_ok(&args);
    assert!(tables.join("suite.md").exists());
    // a tuning file cut in the middle: a scenario-file error, exit code 2
    let tuning = m.dir.join("tuning.toml");
    std::fs::write(&tuning, &TUNING.as_bytes()[..TUNING.len() / 2]).unwrap();
    let stderr = common::makrl_refuses(&[
        OsStr::new("tune"),
        tuning.as_os_str(),
        OsStr::new("--quick"),
        OsStr::new("--tables"),
        tables.as_os_str(),
    ]);
    assert!(stderr.contains("tuning.toml"), "{stderr}");
    let _ = std::fs::remove_dir_all(&m.dir);
}
