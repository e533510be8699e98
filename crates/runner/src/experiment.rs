//! Monte-Carlo repeats on rayon, atomic per-repeat results, resume, and the summary table.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use crate::{RepeatResult, RunnerError, Scenario, run_repeat};

/// How to run an experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct RunOptions {
    /// Results go to `<out>/<scenario>/<algorithm>/repeat_<r>.json`.
    pub out: PathBuf,
    /// Worker threads (≥ 1); results do not depend on it.
    pub jobs: usize,
}

fn result_path(opts: &RunOptions, scenario: &Scenario, algorithm: &str, repeat: usize) -> PathBuf {
    opts.out.join(&scenario.name).join(algorithm).join(format!("repeat_{repeat:03}.json"))
}

/// Write `bytes` to `path` atomically: a temporary file in the same folder, then a rename.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunnerError> {
    let io = |source| RunnerError::Io { path: path.to_path_buf(), source };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// A finished result whose config hash matches, if there is one.
fn load_finished(path: &Path, hash: &str) -> Option<RepeatResult> {
    let text = std::fs::read_to_string(path).ok()?;
    let r: RepeatResult = serde_json::from_str(&text).ok()?;
    (r.config_hash == hash).then_some(r)
}

/// Run every (algorithm, repeat) of `scenario` that has no finished result with a matching
/// config hash, `opts.jobs` at a time. Returns all results in (algorithm, repeat) order and how
/// many were computed (the rest were resumed).
pub fn run_experiment(scenario: &Scenario, opts: &RunOptions) -> Result<(Vec<RepeatResult>, usize), RunnerError> {
    let work: Vec<(String, usize)> = scenario
        .file
        .algorithms
        .keys()
        .flat_map(|a| (0..scenario.file.protocol.repeats).map(move |r| (a.clone(), r)))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()
        .map_err(|e| RunnerError::Io { path: opts.out.clone(), source: std::io::Error::other(e.to_string()) })?;
    let outcomes: Vec<Result<(RepeatResult, bool), RunnerError>> = pool.install(|| {
        work.par_iter()
            .map(|(algorithm, repeat)| {
                let path = result_path(opts, scenario, algorithm, *repeat);
                let hash = scenario.config_hash(algorithm);
                if let Some(done) = load_finished(&path, &hash) {
                    return Ok((done, false));
                }
                let result = run_repeat(scenario, algorithm, *repeat)?;
                let json = serde_json::to_vec_pretty(&result).map_err(|e| RunnerError::Io {
                    path: path.clone(),
                    source: std::io::Error::other(e.to_string()),
                })?;
                write_atomic(&path, &json)?;
                Ok((result, true))
            })
            .collect()
    });
    let mut results = Vec::with_capacity(outcomes.len());
    let mut computed = 0;
    for o in outcomes {
        let (r, fresh) = o?;
        computed += usize::from(fresh);
        results.push(r);
    }
    Ok((results, computed))
}

/// mean ± 95 % confidence half-width of a sample (Student t).
fn mean_ci(xs: &[f64]) -> (f64, f64) {
    let n = xs.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, f64::NAN);
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    const T975: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    let t = T975.get(n - 2).copied().unwrap_or(1.96);
    (mean, t * (var / n as f64).sqrt())
}

/// Test-phase numbers of one algorithm over its repeats, each `(mean, 95 % half-width)`; a
/// repeat's value is the mean over its test episodes and agents.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// The algorithm's name.
    pub algorithm: String,
    /// Repeats.
    pub repeats: usize,
    /// Training-phase loss (the learner's own loss is only defined while learning).
    pub train_loss: (f64, f64),
    /// Per-step average reward (Table 2).
    pub reward: (f64, f64),
    /// Steps per episode (Table 3).
    pub steps: (f64, f64),
    /// Collisions per episode.
    pub collisions: (f64, f64),
}

fn per_repeat(results: &[&RepeatResult], f: impl Fn(&RepeatResult) -> Option<f64>) -> (f64, f64) {
    let xs: Vec<f64> = results.iter().filter_map(|r| f(r)).collect();
    mean_ci(&xs)
}

fn avg(xs: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Summaries of every algorithm in `results`, in name order.
pub fn summarise(results: &[RepeatResult]) -> Vec<Summary> {
    let mut names: Vec<&str> = results.iter().map(|r| r.algorithm.as_str()).collect();
    names.dedup();
    names
        .into_iter()
        .map(|name| {
            let rs: Vec<&RepeatResult> = results.iter().filter(|r| r.algorithm == name).collect();
            Summary {
                algorithm: name.to_string(),
                repeats: rs.len(),
                train_loss: per_repeat(&rs, |r| avg(r.train.iter().flat_map(|e| e.loss.iter().flatten().copied()))),
                reward: per_repeat(&rs, |r| avg(r.test.iter().flat_map(|e| e.reward_per_step.iter().copied()))),
                steps: per_repeat(&rs, |r| avg(r.test.iter().map(|e| e.steps as f64))),
                collisions: per_repeat(&rs, |r| {
                    avg(r.test.iter().flat_map(|e| e.collisions.iter().map(|c| *c as f64)))
                }),
            }
        })
        .collect()
}

fn cell((m, h): (f64, f64)) -> String {
    if m.is_nan() {
        "–".into()
    } else if h.is_nan() {
        format!("{m:.4}")
    } else {
        format!("{m:.4} ± {h:.4}")
    }
}

/// A markdown table of the summaries of `results` (mean ± 95 % CI over repeats).
pub fn summary_markdown(scenario: &str, results: &[RepeatResult]) -> String {
    let mut s = format!(
        "## {scenario}\n\n| algorithm | repeats | training loss | test reward per step | test steps | test collisions |\n|---|---|---|---|---|---|\n"
    );
    for x in summarise(results) {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            x.algorithm,
            x.repeats,
            cell(x.train_loss),
            cell(x.reward),
            cell(x.steps),
            cell(x.collisions)
        ));
    }
    s
}

/// The paper's Tables 1–3 (`configs/paper_values.toml`): table → environment → algorithm → value.
pub type PaperValues =
    std::collections::BTreeMap<String, std::collections::BTreeMap<String, std::collections::BTreeMap<String, f64>>>;

/// Which summary field a table shows.
type Pick = fn(&Summary) -> (f64, f64);

/// Tables 1–3 and a collisions table in the paper's layout (rows = environments, columns =
/// algorithms), each cell `mean ± 95 % CI` over repeats with the paper's value beside it.
pub fn paper_tables(envs: &[(String, Vec<RepeatResult>)], paper: &PaperValues) -> (String, String) {
    let mut algorithms: Vec<String> =
        envs.iter().flat_map(|(_, r)| summarise(r).into_iter().map(|s| s.algorithm)).collect();
    algorithms.sort();
    algorithms.dedup();
    let mut md = String::from("# Tables 1–3: ours (mean ± 95 % CI over repeats) and the paper's (in brackets)\n\n");
    let mut csv = String::from("table,environment,algorithm,mean,ci95,paper\n");
    let tables: [(&str, &str, Pick); 4] = [
        ("loss", "Table 1: loss (training; MAK-*: reward-prediction MSE, DNNs: TD / critic MSE)", |s| s.train_loss),
        ("reward", "Table 2: reward per step (test, including the −50 exit penalty)", |s| s.reward),
        ("steps", "Table 3: steps per episode (test)", |s| s.steps),
        ("collisions", "Collisions per episode (test)", |s| s.collisions),
    ];
    for (key, title, pick) in tables {
        md.push_str(&format!(
            "## {title}\n\n| environment | {} |\n|---|{}\n",
            algorithms.join(" | "),
            "---|".repeat(algorithms.len())
        ));
        for (env, results) in envs {
            let sums = summarise(results);
            md.push_str(&format!("| {env} |"));
            for a in &algorithms {
                let ours = sums.iter().find(|s| &s.algorithm == a).map(pick);
                let theirs = paper.get(key).and_then(|t| t.get(env)).and_then(|t| t.get(a)).copied();
                let cell = match ours {
                    Some(v) => cell(v),
                    None => "–".into(),
                };
                let paper_cell = theirs.map(|p| format!(" [{p}]")).unwrap_or_default();
                md.push_str(&format!(" {cell}{paper_cell} |"));
                if let Some((m, h)) = ours {
                    csv.push_str(&format!(
                        "{key},{env},{a},{m},{h},{}\n",
                        theirs.map(|p| p.to_string()).unwrap_or_default()
                    ));
                }
            }
            md.push('\n');
        }
        md.push('\n');
    }
    (md, csv)
}
