//! Checks of the files an earlier run wrote and a later one reads back: result files
//! (`repeat_<r>.json`), metrics lines (`repeat_<r>.metrics.jsonl`) and cross-play files
//! (`crossplay.json`).
//!
//! A result file's checksum catches accidental damage only: anyone can edit a file and seal it
//! again. So a decoded result is also checked against everything its scenario implies (its
//! identity, the protocol's episode counts, the environment's agents, the learning curve's
//! schedule) and against itself (finite numbers, per-agent lengths, per-step rewards that are
//! the returns over the steps). Every failure names the field's path in the file,
//! `train[3].returns: length 2, expected 3`; the callers add the file. What a failure leads
//! to is each caller's choice: see docs/agents.md, "Result, metrics and resume files".

use std::path::Path;

use makrl_core::SeedTree;

use crate::{CrossPlay, EpisodeRecord, EvalPoint, MetricsLine, RepeatResult, RunnerError, Scenario};

/// What a scenario says one repeat's result must hold.
struct Expected {
    /// Agents of the environment.
    agents: usize,
    /// Per agent, whether it is an adversary.
    adversary: Vec<bool>,
    /// The environment's step cap, if any.
    max_cycles: Option<usize>,
}

impl Expected {
    fn of(scenario: &Scenario) -> Result<Self, String> {
        let env = makrl_mpe::Env::new(scenario.file.environment.clone())
            .map_err(|e| format!("its scenario's environment cannot be built: {e}"))?;
        let agents = env.num_agents();
        Ok(Self {
            agents,
            adversary: (0..agents).map(|i| env.is_adversary(i)).collect(),
            max_cycles: scenario.file.environment.max_cycles,
        })
    }
}

/// `field: problem` when `ok` is false.
fn need(ok: bool, field: &str, problem: impl FnOnce() -> String) -> Result<(), String> {
    if ok { Ok(()) } else { Err(format!("{field}: {}", problem())) }
}

fn length<T>(xs: &[T], field: &str, expected: usize) -> Result<(), String> {
    need(xs.len() == expected, field, || format!("length {}, expected {expected}", xs.len()))
}

/// A per-agent list that older files may leave out: empty or one entry per agent.
fn length_or_empty<T>(xs: &[T], field: &str, expected: usize) -> Result<(), String> {
    need(xs.is_empty() || xs.len() == expected, field, || format!("length {}, expected {expected} (or none)", xs.len()))
}

fn finite(xs: &[f64], field: &str) -> Result<(), String> {
    match xs.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(format!("{field}[{i}]: {} is not a finite number", xs[i])),
        None => Ok(()),
    }
}

/// Optional per-agent values: each present one finite (and, with `non_negative`, ≥ 0: a mean
/// of squares).
fn finite_options(xs: &[Option<f64>], field: &str, non_negative: bool) -> Result<(), String> {
    for (i, x) in xs.iter().enumerate() {
        if let Some(x) = x {
            need(x.is_finite(), &format!("{field}[{i}]"), || format!("{x} is not a finite number"))?;
            need(!non_negative || *x >= 0.0, &format!("{field}[{i}]"), || {
                format!("{x} is negative (a mean of squares)")
            })?;
        }
    }
    Ok(())
}

/// `a ≈ b` to the rounding of a division and a JSON round trip.
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

/// One episode's record: per-agent lengths, finite numbers, steps within the cap, the per-step
/// rewards equal to the returns over the steps, MMAE weights a probability vector.
fn check_record(rec: &EpisodeRecord, at: &str, x: &Expected, training: bool) -> Result<(), String> {
    let n = x.agents;
    let f = |name: &str| format!("{at}.{name}");
    need(rec.steps >= 1, &f("steps"), || "0: every episode takes at least one step".into())?;
    if let Some(cap) = x.max_cycles {
        need(rec.steps <= cap, &f("steps"), || format!("{}, more than the environment's cap {cap}", rec.steps))?;
    }
    length(&rec.returns, &f("returns"), n)?;
    length(&rec.reward_per_step, &f("reward_per_step"), n)?;
    length(&rec.loss, &f("loss"), n)?;
    length(&rec.td_sq_error, &f("td_sq_error"), n)?;
    length(&rec.sr_feature_sq_error, &f("sr_feature_sq_error"), n)?;
    length(&rec.collisions, &f("collisions"), n)?;
    length(&rec.ties, &f("ties"), n)?;
    length_or_empty(&rec.reward_prediction_sq_error, &f("reward_prediction_sq_error"), n)?;
    length_or_empty(&rec.features_alive, &f("features_alive"), n)?;
    length_or_empty(&rec.skipped_steps, &f("skipped_steps"), n)?;
    length_or_empty(&rec.mmae_weights, &f("mmae_weights"), n)?;
    finite(&rec.returns, &f("returns"))?;
    finite(&rec.reward_per_step, &f("reward_per_step"))?;
    for (i, (r, per)) in rec.returns.iter().zip(&rec.reward_per_step).enumerate() {
        let expected = r / rec.steps as f64;
        need(close(*per, expected), &format!("{at}.reward_per_step[{i}]"), || {
            format!("{per}, but returns[{i}] / steps = {expected}")
        })?;
    }
    // the learners' own loss may be negative (an actor's −Q); the others are means of squares
    finite_options(&rec.loss, &f("loss"), false)?;
    finite_options(&rec.td_sq_error, &f("td_sq_error"), true)?;
    finite_options(&rec.sr_feature_sq_error, &f("sr_feature_sq_error"), true)?;
    finite_options(&rec.reward_prediction_sq_error, &f("reward_prediction_sq_error"), true)?;
    let steps = rec.steps as u64;
    for (name, counts) in [("ties", &rec.ties), ("skipped_steps", &rec.skipped_steps)] {
        if let Some(i) = counts.iter().position(|c| *c > steps) {
            return Err(format!("{at}.{name}[{i}]: {}, more than the episode's {steps} steps", counts[i]));
        }
    }
    for (i, u) in rec.features_alive.iter().enumerate() {
        if let Some([alive, total]) = u {
            need(alive <= total, &format!("{at}.features_alive[{i}]"), || format!("{alive} alive of {total}"))?;
        }
    }
    need(training || rec.mmae_weights.is_empty(), &f("mmae_weights"), || "present in a test episode".into())?;
    for (i, w) in rec.mmae_weights.iter().enumerate() {
        let Some(w) = w else { continue };
        let field = format!("{at}.mmae_weights[{i}]");
        need(!w.is_empty(), &field, || "no weights".into())?;
        if let Some(k) = w.iter().position(|v| !(v.is_finite() && (0.0..=1.0).contains(v))) {
            return Err(format!("{field}[{k}]: {} is not a probability", w[k]));
        }
        let sum: f64 = w.iter().sum();
        need((sum - 1.0).abs() <= 1e-6, &field, || format!("the weights sum to {sum}, not 1"))?;
    }
    Ok(())
}

/// One point of the learning curve, per agent and finite.
fn check_point(p: &EvalPoint, at: &str, x: &Expected) -> Result<(), String> {
    length(&p.returns, &format!("{at}.returns"), x.agents)?;
    length(&p.reward_per_step, &format!("{at}.reward_per_step"), x.agents)?;
    finite(&p.returns, &format!("{at}.returns"))?;
    finite(&p.reward_per_step, &format!("{at}.reward_per_step"))?;
    let cap = x.max_cycles.map_or(f64::INFINITY, |m| m as f64);
    need(p.steps.is_finite() && p.steps >= 1.0 && p.steps <= cap, &format!("{at}.steps"), || {
        format!("{} is not a mean episode length (between 1 and the cap)", p.steps)
    })
}

/// The training episodes after which the learning curve has a point (before training too).
fn evaluation_schedule(scenario: &Scenario) -> Vec<usize> {
    let p = &scenario.file.protocol;
    match p.eval_every {
        Some(k) if k > 0 => (0..=p.train_episodes).filter(|d| d % k == 0 || *d == p.train_episodes).collect(),
        _ => Vec::new(),
    }
}

/// Check a decoded result of (`scenario`, `algorithm`, `repeat`) whose place, config hash and
/// checksum already match ([`RepeatResult::mismatch`]): its seed and smoke-run flag, the
/// protocol's episode counts, the environment's agents, every record and the learning curve.
/// The error names the field: `test[0].returns: length 1, expected 3`.
pub(crate) fn check_result(
    r: &RepeatResult,
    scenario: &Scenario,
    algorithm: &str,
    repeat: usize,
) -> Result<(), String> {
    let p = &scenario.file.protocol;
    let seed = SeedTree::new(p.base_seed).child(&scenario.name).child(algorithm).index(repeat as u64).seed_u64();
    need(r.seed == seed, "seed", || format!("{}, but this repeat's seed is {seed}", r.seed))?;
    need(r.quick == scenario.quick, "quick", || {
        format!("{}, but the run is {}a --quick smoke run", r.quick, if scenario.quick { "" } else { "not " })
    })?;
    let x = Expected::of(scenario)?;
    length(&r.train, "train", p.train_episodes)?;
    length(&r.test, "test", p.test_episodes)?;
    length(&r.memory_bytes, "memory_bytes", x.agents)?;
    length_or_empty(&r.adversary, "adversary", x.agents)?;
    if let Some(i) = (0..r.adversary.len()).find(|i| r.adversary[*i] != x.adversary[*i]) {
        return Err(format!(
            "adversary[{i}]: {}, but the environment's agent {i} is {}an adversary",
            r.adversary[i],
            { if x.adversary[i] { "" } else { "not " } }
        ));
    }
    for (k, rec) in r.train.iter().enumerate() {
        check_record(rec, &format!("train[{k}]"), &x, true)?;
    }
    for (k, rec) in r.test.iter().enumerate() {
        check_record(rec, &format!("test[{k}]"), &x, false)?;
    }
    // the learning curve: one point per scheduled evaluation, at the training steps so far
    let schedule = evaluation_schedule(scenario);
    length(&r.evaluations, "evaluations", schedule.len())?;
    let mut env_steps = vec![0u64];
    for rec in &r.train {
        let last = env_steps.last().copied().unwrap_or(0);
        env_steps.push(last.saturating_add(rec.steps as u64));
    }
    for (k, (point, done)) in r.evaluations.iter().zip(&schedule).enumerate() {
        let at = format!("evaluations[{k}]");
        need(point.train_episodes == *done, &format!("{at}.train_episodes"), || {
            format!("{}, but the protocol evaluates after {done}", point.train_episodes)
        })?;
        let steps = env_steps.get(*done).copied().unwrap_or(0);
        need(point.env_steps == steps, &format!("{at}.env_steps"), || {
            format!("{}, but the training episodes before it took {steps} steps", point.env_steps)
        })?;
        check_point(point, &at, &x)?;
    }
    Ok(())
}

/// The metrics lines a finished, verified result implies, in the order the run writes them:
/// the learning curve's first point, each training episode followed by its point (if due),
/// then the test episodes.
fn expected_metrics(r: &RepeatResult) -> Vec<MetricsLine> {
    let mut lines = Vec::new();
    let mut points = r.evaluations.iter().peekable();
    let mut env_steps = 0u64;
    if let Some(p) = points.next_if(|p| p.train_episodes == 0) {
        lines.push(MetricsLine::Evaluation(p.clone()));
    }
    for (k, rec) in r.train.iter().enumerate() {
        env_steps = env_steps.saturating_add(rec.steps as u64);
        let mmae_entropy = crate::episode::mmae_entropy(rec);
        lines.push(MetricsLine::Train { episode: k, env_steps, mmae_entropy, record: rec.clone() });
        if let Some(p) = points.next_if(|p| p.train_episodes == k + 1) {
            lines.push(MetricsLine::Evaluation(p.clone()));
        }
    }
    for (k, rec) in r.test.iter().enumerate() {
        lines.push(MetricsLine::Test { episode: k, record: rec.clone() });
    }
    lines
}

/// The first place where two JSON values differ, as a field path (`returns[1]`), or `None`.
fn first_difference(found: &serde_json::Value, expected: &serde_json::Value, at: &str) -> Option<String> {
    use serde_json::Value;
    let join = |key: &str| if at.is_empty() { key.to_string() } else { format!("{at}.{key}") };
    match (found, expected) {
        (Value::Object(a), Value::Object(b)) => {
            let keys = a.keys().chain(b.keys().filter(|k| !a.contains_key(*k)));
            for k in keys {
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => {
                        if let Some(d) = first_difference(x, y, &join(k)) {
                            return Some(d);
                        }
                    }
                    (Some(_), None) => return Some(format!("{}: not a field of this line", join(k))),
                    (None, _) => return Some(format!("{}: missing", join(k))),
                }
            }
            None
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            a.iter().zip(b).enumerate().find_map(|(i, (x, y))| first_difference(x, y, &format!("{at}[{i}]")))
        }
        (Value::Array(a), Value::Array(b)) => {
            Some(format!("{}: length {}, expected {}", if at.is_empty() { "(line)" } else { at }, a.len(), b.len()))
        }
        _ if found == expected => None,
        _ => Some(format!("{}: {found}, but the result records {expected}", if at.is_empty() { "(line)" } else { at })),
    }
}

/// Check the metrics file `path` beside the verified result `r`: every line must decode and
/// say exactly what the result says, in the run's order (the file is the run's log of the
/// same records; a line written differently, keys reordered or unknown keys added, that
/// decodes to the same record is accepted). An error names the file, the line and the field.
pub(crate) fn check_metrics(path: &Path, r: &RepeatResult) -> Result<(), RunnerError> {
    let bytes = std::fs::read(path).map_err(|source| RunnerError::Io { path: path.to_path_buf(), source })?;
    let refuse = |line: usize, why: String| RunnerError::Incomplete {
        message: format!(
            "{}: line {line}: {why}; the metrics file does not match its result (remove it, or the result, to recompute the repeat)",
            path.display()
        ),
    };
    let text = std::str::from_utf8(&bytes)
        .map_err(|e| refuse(1 + count_lines(&bytes[..e.valid_up_to()]), format!("not UTF-8: {e}")))?;
    let expected = expected_metrics(r);
    let found: Vec<&str> = text.lines().collect();
    for (i, want) in expected.iter().enumerate() {
        let Some(line) = found.get(i) else {
            let why =
                format!("missing: the file ends after {} lines, the result implies {}", found.len(), expected.len());
            return Err(refuse(i + 1, why));
        };
        let decoded: MetricsLine =
            serde_json::from_str(line).map_err(|e| refuse(i + 1, format!("not a metrics line: {e}")))?;
        if decoded == *want {
            continue;
        }
        let found_value = serde_json::to_value(&decoded).unwrap_or_default();
        let wanted_value = serde_json::to_value(want).unwrap_or_default();
        let why = first_difference(&found_value, &wanted_value, "")
            .unwrap_or_else(|| "does not say what the result says".into());
        return Err(refuse(i + 1, why));
    }
    if found.len() > expected.len() || (!text.is_empty() && !text.ends_with('\n')) {
        return Err(refuse(expected.len() + 1, "more than the result implies (or an unfinished last line)".into()));
    }
    Ok(())
}

fn count_lines(bytes: &[u8]) -> usize {
    bytes.iter().filter(|b| **b == b'\n').count()
}

/// Check a decoded cross-play file of `scenario` whose rows, config hashes and seed count
/// match the scenario: its task, its episode count, every pairing of the panel at every seed
/// index in the order `makrl crossplay` plays them, and finite returns.
pub(crate) fn check_crossplay(c: &CrossPlay, scenario: &Scenario) -> Result<(), String> {
    need(c.task == scenario.name, "task", || format!("{:?}, not {:?}", c.task, scenario.name))?;
    need((1..=crate::MAX_CROSSPLAY_EPISODES).contains(&c.episodes), "episodes", || {
        format!("{}: between 1 and {}", c.episodes, crate::MAX_CROSSPLAY_EPISODES)
    })?;
    let mut pairs = Vec::new();
    for a in &c.rows {
        for g in &c.rows {
            pairs.push((a, g));
        }
    }
    pairs.sort();
    let expected = c.repeats.saturating_mul(pairs.len());
    length(&c.cells, "cells", expected)?;
    for (k, cell) in c.cells.iter().enumerate() {
        let (repeat, (a, g)) = (k / pairs.len().max(1), pairs[k % pairs.len().max(1)]);
        let at = format!("cells[{k}]");
        need(cell.repeat == repeat, &format!("{at}.repeat"), || format!("{}, expected {repeat}", cell.repeat))?;
        need(&cell.adversaries == a && &cell.agents == g, &at, || {
            format!("pairs {} against {}, expected {a} against {g}", cell.adversaries, cell.agents)
        })?;
        for (name, v) in [("adversaries_return", cell.adversaries_return), ("agents_return", cell.agents_return)] {
            need(v.is_finite(), &format!("{at}.{name}"), || format!("{v} is not a finite number"))?;
        }
    }
    Ok(())
}
