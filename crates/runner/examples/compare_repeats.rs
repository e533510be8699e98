//! Compare algorithms across result folders with the evaluation tools: per scenario, each
//! algorithm's interquartile mean over repeats of the per-repeat test score (the mean over test
//! episodes and agents of the per-step reward: Table 2's number) with its 95 % stratified
//! bootstrap interval, and the probability that each algorithm named by `--focus` improves on
//! each DNN baseline (dqn, ddpg, maddpg).
//!
//! `cargo run --release -p makrl-runner --example compare_repeats -- --focus A,B <folder>…`
//!
//! Every folder holds `<scenario>/<algorithm>/repeat_NNN.json`; the first folder holding a
//! (scenario, algorithm) pair supplies it. Files are read as results without verifying their
//! checksums, so that folders written by older builds can be compared. Prints markdown.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use makrl_eval::{Bootstrap, Scores, aggregate_iqm};
use makrl_runner::RepeatResult;

const BASELINES: [&str; 3] = ["dqn", "ddpg", "maddpg"];

/// Table 2's number of one repeat: the mean over test episodes of the mean over agents of the
/// per-step reward.
fn score(r: &RepeatResult) -> f64 {
    let per_episode: Vec<f64> =
        r.test.iter().map(|e| e.reward_per_step.iter().sum::<f64>() / e.reward_per_step.len() as f64).collect();
    per_episode.iter().sum::<f64>() / per_episode.len() as f64
}

type Table = BTreeMap<String, BTreeMap<String, Vec<f64>>>;

fn read_folder(dir: &Path, into: &mut Table) -> Result<(), String> {
    let io = |p: &Path, e: std::io::Error| format!("{}: {e}", p.display());
    for s in std::fs::read_dir(dir).map_err(|e| io(dir, e))?.flatten().filter(|e| e.path().is_dir()) {
        let scenario = s.file_name().to_string_lossy().into_owned();
        for a in std::fs::read_dir(s.path()).map_err(|e| io(&s.path(), e))?.flatten().filter(|e| e.path().is_dir()) {
            let algorithm = a.file_name().to_string_lossy().into_owned();
            let slot = into.entry(scenario.clone()).or_default();
            if slot.contains_key(&algorithm) {
                continue;
            }
            let mut files: Vec<PathBuf> = std::fs::read_dir(a.path())
                .map_err(|e| io(&a.path(), e))?
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "json"))
                .collect();
            files.sort();
            let mut scores = Vec::new();
            for f in files {
                let bytes = std::fs::read(&f).map_err(|e| io(&f, e))?;
                let r: RepeatResult = serde_json::from_slice(&bytes).map_err(|e| format!("{}: {e}", f.display()))?;
                scores.push(score(&r));
            }
            if !scores.is_empty() {
                slot.insert(algorithm, scores);
            }
        }
    }
    Ok(())
}

fn main() -> Result<(), String> {
    let (mut focus, mut dirs) = (Vec::<String>::new(), Vec::new());
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--focus" {
            focus = args.next().ok_or("--focus needs a comma-separated list")?.split(',').map(str::to_string).collect();
        } else {
            dirs.push(PathBuf::from(a));
        }
    }
    let mut all = Table::new();
    for d in &dirs {
        read_folder(d, &mut all)?;
    }
    let err = |e: makrl_eval::EvalError| e.to_string();
    for (scenario, algorithms) in &all {
        println!("## {scenario}\n\n| algorithm | repeats | IQM of the test reward per step [95 % CI] |\n|---|---|---|");
        let mut iqms = BTreeMap::new();
        for (name, xs) in algorithms {
            let s = Scores::single_task(xs.clone()).map_err(err)?;
            let iv = Bootstrap::aggregates(0).interval(&s, aggregate_iqm).map_err(err)?;
            println!("| {name} | {} | {:.4} [{:.4}, {:.4}] |", xs.len(), iv.point, iv.lower, iv.upper);
            iqms.insert(name.as_str(), iv.point);
        }
        println!();
        let best = BASELINES.iter().filter_map(|b| iqms.get(b).map(|v| (*b, *v))).max_by(|a, b| a.1.total_cmp(&b.1));
        for f in &focus {
            let Some(x) = algorithms.get(f) else { continue };
            let xs = Scores::single_task(x.clone()).map_err(err)?;
            for b in BASELINES {
                let Some(y) = algorithms.get(b) else { continue };
                let ys = Scores::single_task(y.clone()).map_err(err)?;
                let poi = Bootstrap::comparisons(0).probability_of_improvement(&xs, &ys).map_err(err)?;
                println!("- P({f} > {b}) = {:.3} [{:.3}, {:.3}]", poi.point, poi.lower, poi.upper);
            }
            if let Some((b, v)) = best {
                let mine = iqms[f.as_str()];
                let verdict = if mine >= v { "at least as good" } else { "below" };
                println!("- {f}: IQM {mine:.4} against the best DNN's ({b}) {v:.4}: {verdict}");
            }
        }
        println!();
    }
    Ok(())
}
