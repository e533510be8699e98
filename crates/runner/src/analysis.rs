//! Scores of repeats and the statistics of the pages: what a repeat scored (per team where
//! teams compete), normalisation against a random policy and the best return observed, and
//! rliable-style aggregates with stratified bootstrap intervals from `makrl-eval`.

use std::collections::BTreeMap;

use makrl_core::SeedTree;
use makrl_eval::{Bootstrap, Interval, Scores};

use crate::{LearnerKind, RepeatResult};

/// The team an agent belongs to where teams compete; one team `all` otherwise.
pub(crate) fn teams(r: &RepeatResult) -> Vec<(&'static str, Vec<usize>)> {
    let n = r.train.first().or(r.test.first()).map_or(r.memory_bytes.len(), |e| e.returns.len());
    if r.adversary.iter().any(|a| *a) && r.adversary.iter().any(|a| !*a) {
        let (adv, good): (Vec<usize>, Vec<usize>) = (0..n).partition(|i| r.adversary.get(*i).copied().unwrap_or(false));
        vec![("agents", good), ("adversaries", adv)]
    } else {
        vec![("all", (0..n).collect())]
    }
}

/// The mean of some numbers, `None` for none.
pub(crate) fn mean(xs: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (s, n) = xs.into_iter().fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Per agent: the mean return of the repeat's test (greedy) episodes, or of its last
/// evaluation point when it has no test episodes.
pub(crate) fn final_returns(r: &RepeatResult) -> Option<Vec<f64>> {
    if let Some(first) = r.test.first() {
        let n = first.returns.len();
        return Some((0..n).map(|i| mean(r.test.iter().map(|e| e.returns[i])).unwrap_or(f64::NAN)).collect());
    }
    r.evaluations.last().map(|p| p.returns.clone())
}

/// The mean over a team's agents of per-agent values.
pub(crate) fn team_value(values: &[f64], members: &[usize]) -> Option<f64> {
    mean(members.iter().filter_map(|i| values.get(*i).copied()))
}

/// A stratum of the statistics: a task, or one team of a task where teams compete.
pub(crate) fn stratum_name(task: &str, team: &str) -> String {
    if team == "all" { task.to_string() } else { format!("{task} ({team})") }
}

/// Per stratum, per algorithm: the repeats' final scores (mean test return of the team).
pub(crate) type StratumScores = BTreeMap<String, BTreeMap<String, Vec<f64>>>;

/// The final scores of every algorithm on every stratum of `tasks`.
pub(crate) fn final_scores(tasks: &[(String, Vec<RepeatResult>)]) -> StratumScores {
    let mut out: StratumScores = BTreeMap::new();
    for (task, results) in tasks {
        for r in results {
            let Some(returns) = final_returns(r) else { continue };
            for (team, members) in teams(r) {
                if let Some(v) = team_value(&returns, &members).filter(|v| v.is_finite()) {
                    out.entry(stratum_name(task, team)).or_default().entry(r.algorithm.clone()).or_default().push(v);
                }
            }
        }
    }
    out
}

/// How a stratum's raw returns become normalised scores: 0 = the random reference policy's
/// mean return, 1 = the best repeat's return observed in the run on that stratum (by any
/// algorithm); `None` when the run has no random reference or the two coincide.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Normaliser {
    pub random: f64,
    pub best: f64,
}

impl Normaliser {
    pub(crate) fn apply(self, x: f64) -> f64 {
        makrl_eval::score_normalise(x, self.random, self.best)
    }
}

/// The algorithm names that run a random reference policy.
pub(crate) fn random_references(kinds: &BTreeMap<String, (LearnerKind, crate::PresetName)>) -> Vec<String> {
    kinds
        .iter()
        .filter(|(_, (k, p))| {
            *k == LearnerKind::Reference && *p == crate::PresetName::Reference(crate::ReferencePolicy::Random)
        })
        .map(|(n, _)| n.clone())
        .collect()
}

/// The normaliser of every stratum that has a random reference.
pub(crate) fn normalisers(scores: &StratumScores, random_names: &[String]) -> BTreeMap<String, Normaliser> {
    let mut out = BTreeMap::new();
    for (stratum, per_algorithm) in scores {
        let random = random_names.iter().find_map(|n| per_algorithm.get(n)).and_then(|xs| mean(xs.iter().copied()));
        let best = per_algorithm.values().flatten().copied().fold(f64::NEG_INFINITY, f64::max);
        if let Some(random) = random.filter(|r| best > *r + 1e-12) {
            out.insert(stratum.clone(), Normaliser { random, best });
        }
    }
    out
}

/// The seed of one bootstrap: fixed by what it estimates, so every page is reproducible.
pub(crate) fn bootstrap_seed(labels: &[&str]) -> u64 {
    labels.iter().fold(SeedTree::new(0).child("bootstrap"), |t, l| t.child(l)).seed_u64()
}

/// IQM with its stratified-bootstrap 95 % interval (rliable's 50,000 resamples).
pub(crate) fn iqm_interval(scores: &Scores, labels: &[&str]) -> Option<Interval> {
    Bootstrap::aggregates(bootstrap_seed(labels)).interval(scores, makrl_eval::aggregate_iqm).ok()
}

/// `point [lower, upper]`, or `–`.
pub(crate) fn fmt_interval(i: Option<Interval>, digits: usize) -> String {
    match i {
        Some(i) => format!("{:.d$} [{:.d$}, {:.d$}]", i.point, i.lower, i.upper, d = digits),
        None => "–".into(),
    }
}

/// A number or `–`.
pub(crate) fn fmt_opt(x: Option<f64>, digits: usize) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.digits$}"),
        _ => "–".into(),
    }
}
