//! Equal-budget tuning: every family of learners searched with the same number of trials, the
//! same sampler, the same schedule and the same score, on seeds no claim uses.
//!
//! A tuning file (`configs/tuning/suite.toml`) names the suite's task files (only their
//! environments are read), the protocol of the trials and, per family, a base entry
//! (`learner`, `preset`, fixed `overrides`) with a search `space`: override keys (dotted for
//! nested ones, `estimator.r`) and their distributions, `{ log-uniform = [lo, hi] }`,
//! `{ uniform = [lo, hi] }`, `{ int-log-uniform = [lo, hi] }`, `{ choice = [...] }`, or a
//! labelled `{ one-of = [{...}, {...}] }` whose drawn table is merged into the overrides. Every
//! drawn trial is an ordinary algorithm entry, so every knob a space names is a scenario-file
//! key, and an impossible one is refused when the file is read.
//!
//! **Sampler.** Random search (Bergstra & Bengio 2012): trial k of family f draws every key of
//! its space, in key order, from the stream `(sampler_seed, "tuning", f, k)`; continuous draws
//! are rounded to three significant digits, so that a chosen row reads as a config. Random
//! search is the one rule that is exactly the same for every family, needs no model of a
//! space with conditional keys, and stays reproducible under sharding.
//!
//! **Schedule.** Successive halving (Jamieson & Talwalkar 2016) over `rungs`: rung 0 trains
//! all `trials` of every family with `train_episodes` of the first rung; each later rung
//! trains again, from scratch with the same seeds, the best `trials` of the previous rung of
//! each family. The chosen trial of a family is the best of its last rung.
//!
//! **Score.** The suite's: per stratum (a task, or each team of a competitive task), 0 = the
//! random reference's mean return and 1 = the best run's return in the rung (any family);
//! a trial's score is the IQM of its normalised scores over strata and seeds. A competitive
//! team is scored by cross-play against the fixed references (`random`, `greedy`), each
//! weighted equally, never in self-play.
//!
//! **Seeds.** The trials run on `base_seed` (38000 in the committed file), which must differ
//! from every task file's and from the seeds earlier selections used ([`USED_SELECTION_SEEDS`]);
//! a repeat's streams also derive from the trial's name, so no trial shares a stream with a
//! suite row.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use makrl_core::SeedTree;
use rand::RngExt;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::analysis::{StratumScores, normalisers, stratum_name};
use crate::config::{Protocol, ScenarioFile};
use crate::{AlgorithmConfig, ReferencePolicy, RunOptions, RunnerError, Scenario};

/// Base seeds earlier sessions chose settings on (docs/algorithms.md, docs/results/
/// paper-posterior.md): a tuning run may not reuse them.
pub const USED_SELECTION_SEEDS: [u64; 3] = [1000, 2000, 7000];

/// A distribution of one search-space key.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Distribution {
    /// exp(U(ln lo, ln hi)), three significant digits.
    LogUniform([f64; 2]),
    /// U(lo, hi), three significant digits.
    Uniform([f64; 2]),
    /// round(exp(U(ln lo, ln hi))), an integer in [lo, hi].
    IntLogUniform([u64; 2]),
    /// One of the values, each equally likely.
    Choice(Vec<toml::Value>),
    /// One of the tables, each equally likely, merged into the overrides (the key is a label).
    OneOf(Vec<toml::Table>),
}

/// One rung of the schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rung {
    /// Training episodes of every trial at this rung.
    pub train_episodes: usize,
    /// Trials of each family that run at this rung (the first rung: all of them).
    pub trials: usize,
}

/// The `[tuning]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningProtocol {
    /// The tasks' scenario files, relative to the tuning file (their environments are used).
    pub tasks: Vec<PathBuf>,
    /// Trials per family, K.
    pub trials: usize,
    /// The sampler's seed.
    pub sampler_seed: u64,
    /// The trials' base seed (disjoint from the suite's and from earlier selections').
    pub base_seed: u64,
    /// Seeds per (trial, task).
    pub repeats: usize,
    /// Greedy test episodes after training (the score of a cooperative task).
    pub test_episodes: usize,
    /// Episodes per cross-play pairing (the score of a competitive team).
    pub crossplay_episodes: usize,
    /// The successive-halving schedule.
    pub rungs: Vec<Rung>,
}

/// One family's base entry and search space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FamilySpace {
    /// The keys of an algorithm entry (`learner`, `preset`, fixed `overrides`).
    #[serde(flatten)]
    pub entry: toml::Table,
    /// The search space: override key → distribution.
    #[serde(default)]
    pub space: BTreeMap<String, Distribution>,
}

/// A whole tuning file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningFile {
    /// The protocol.
    pub tuning: TuningProtocol,
    /// The families, by name (a trial of family `f` is `f-tNN`, its chosen row `f-tuned`).
    pub families: BTreeMap<String, FamilySpace>,
}

/// One drawn trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Its family.
    pub family: String,
    /// Its index within the family (the order of the draws).
    pub index: usize,
    /// Its row name, `<family>-t<NN>`.
    pub name: String,
    /// The drawn values (key → value), for the page.
    pub drawn: toml::Table,
    /// The algorithm entry it runs.
    pub entry: toml::Table,
}

/// A loaded tuning file with its drawn trials and tasks.
#[derive(Clone, Debug)]
pub struct Tuning {
    /// The file.
    pub path: PathBuf,
    /// Its content.
    pub file: TuningFile,
    /// Every trial of every family, family by family.
    pub trials: Vec<Trial>,
    /// The tasks' scenarios as their files say (only environment and names are used).
    pub tasks: Vec<Scenario>,
    /// A `--quick` smoke form.
    pub quick: bool,
}

fn config_error(path: &Path, key: impl Into<String>, message: impl Into<String>) -> RunnerError {
    RunnerError::Config { path: path.to_path_buf(), line: None, key: Some(key.into()), message: message.into() }
}

/// Three significant digits.
fn round3(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(2 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

/// Set `value` at the dotted `key` of `table`, creating tables on the way.
fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().ok_or("empty key")?;
    let mut t = table;
    for p in parts {
        let entry = t.entry(p.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry.as_table_mut().ok_or_else(|| format!("`{p}` of `{key}` is not a table"))?;
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// Merge `from` into `into`, tables recursively, other values replaced.
fn merge(into: &mut toml::Table, from: &toml::Table) {
    for (k, v) in from {
        match (into.get_mut(k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            _ => {
                into.insert(k.clone(), v.clone());
            }
        }
    }
}

impl Distribution {
    fn check(&self) -> Result<(), String> {
        match self {
            Self::LogUniform([lo, hi]) if !(*lo > 0.0 && lo <= hi && hi.is_finite()) => {
                Err(format!("log-uniform needs 0 < lo ≤ hi, got [{lo}, {hi}]"))
            }
            Self::Uniform([lo, hi]) if !(lo.is_finite() && hi.is_finite() && lo <= hi) => {
                Err(format!("uniform needs lo ≤ hi, got [{lo}, {hi}]"))
            }
            Self::IntLogUniform([lo, hi]) if !(*lo >= 1 && lo <= hi) => {
                Err(format!("int-log-uniform needs 1 ≤ lo ≤ hi, got [{lo}, {hi}]"))
            }
            Self::Choice(v) if v.is_empty() => Err("choice needs at least one value".into()),
            Self::OneOf(v) if v.is_empty() => Err("one-of needs at least one table".into()),
            _ => Ok(()),
        }
    }

    /// Draw a value (a [`Distribution::OneOf`] draws a table).
    fn draw(&self, rng: &mut makrl_core::MakrlRng) -> toml::Value {
        let u: f64 = rng.random();
        let pick = |n: usize| ((u * n as f64) as usize).min(n - 1);
        match self {
            Self::LogUniform([lo, hi]) => {
                toml::Value::Float(round3((lo.ln() + u * (hi.ln() - lo.ln())).exp()).clamp(*lo, *hi))
            }
            Self::Uniform([lo, hi]) => toml::Value::Float(round3(lo + u * (hi - lo)).clamp(*lo, *hi)),
            Self::IntLogUniform([lo, hi]) => {
                let (l, h) = (*lo as f64, *hi as f64);
                let x = (l.ln() + u * (h.ln() - l.ln())).exp().round().clamp(l, h);
                toml::Value::Integer(x as i64)
            }
            Self::Choice(v) => v[pick(v.len())].clone(),
            Self::OneOf(v) => toml::Value::Table(v[pick(v.len())].clone()),
        }
    }
}

/// Draw the trials of every family.
fn draw_trials(path: &Path, file: &TuningFile) -> Result<Vec<Trial>, RunnerError> {
    let mut out = Vec::new();
    for (family, space) in &file.families {
        for (key, d) in &space.space {
            d.check().map_err(|m| config_error(path, format!("families.{family}.space.{key}"), m))?;
        }
        for index in 0..file.tuning.trials {
            let mut rng =
                SeedTree::new(file.tuning.sampler_seed).child("tuning").child(family).index(index as u64).rng();
            let mut entry = space.entry.clone();
            let mut overrides = match entry.remove("overrides") {
                Some(toml::Value::Table(t)) => t,
                None => toml::Table::new(),
                Some(_) => return Err(config_error(path, format!("families.{family}.overrides"), "must be a table")),
            };
            let mut drawn = toml::Table::new();
            for (key, d) in &space.space {
                let v = d.draw(&mut rng);
                match (d, &v) {
                    (Distribution::OneOf(_), toml::Value::Table(t)) => merge(&mut overrides, t),
                    _ => set_dotted(&mut overrides, key, v.clone())
                        .map_err(|m| config_error(path, format!("families.{family}.space.{key}"), m))?,
                }
                drawn.insert(key.clone(), v);
            }
            if !overrides.is_empty() {
                entry.insert("overrides".into(), toml::Value::Table(overrides));
            }
            let name = format!("{family}-t{index:02}");
            AlgorithmConfig::deserialize(toml::Value::Table(entry.clone()))
                .map_err(|e| config_error(path, format!("families.{family}"), format!("trial {name}: {e}")))?
                .resolve()
                .map_err(|(key, m)| {
                    config_error(path, format!("families.{family}.{key}"), format!("trial {name}: {m}"))
                })?;
            out.push(Trial { family: family.clone(), index, name, drawn, entry });
        }
    }
    Ok(out)
}

impl Tuning {
    /// Read and check a tuning file, its tasks, and draw its trials.
    pub fn load(path: &Path) -> Result<Self, RunnerError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| config_error(path, "tuning", format!("cannot read the tuning file: {e}")))?;
        let file: TuningFile = toml::from_str(&text).map_err(|e| RunnerError::Config {
            path: path.to_path_buf(),
            // counted on the bytes: a span that is not on a character boundary never panics
            line: e
                .span()
                .map(|s| text.as_bytes()[..s.start.min(text.len())].iter().filter(|b| **b == b'\n').count() + 1),
            key: None,
            message: e.message().to_string(),
        })?;
        let t = &file.tuning;
        let check =
            |ok: bool, key: &str, message: &str| if ok { Ok(()) } else { Err(config_error(path, key, message)) };
        check(t.trials >= 1, "tuning.trials", "must be at least 1")?;
        check(t.repeats >= 1, "tuning.repeats", "must be at least 1")?;
        check(t.test_episodes >= 1, "tuning.test_episodes", "must be at least 1")?;
        check(
            (1..=crate::MAX_CROSSPLAY_EPISODES).contains(&t.crossplay_episodes),
            "tuning.crossplay_episodes",
            "must be at least 1",
        )?;
        check(!t.rungs.is_empty(), "tuning.rungs", "name at least one rung")?;
        check(
            t.rungs[0].trials == t.trials,
            "tuning.rungs",
            "the first rung runs every trial (its `trials` = tuning.trials)",
        )?;
        for (k, w) in t.rungs.windows(2).enumerate() {
            check(
                w[1].trials >= 1 && w[1].trials <= w[0].trials,
                &format!("tuning.rungs[{}].trials", k + 1),
                "must be between 1 and the previous rung's",
            )?;
        }
        check(t.rungs.iter().all(|r| r.train_episodes >= 1), "tuning.rungs", "every rung trains at least one episode")?;
        check(!file.families.is_empty(), "families", "name at least one family")?;
        check(
            !USED_SELECTION_SEEDS.contains(&t.base_seed),
            "tuning.base_seed",
            "earlier selections chose settings on this base seed; take another",
        )?;
        for f in file.families.keys() {
            if let Some(why) = crate::config::name_problem(&format!("{f}-tuned")) {
                return Err(config_error(path, format!("families.{f}"), format!("the family name {f:?}: {why}")));
            }
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut tasks = Vec::new();
        for task in &t.tasks {
            let s = Scenario::load(&dir.join(task))?;
            if s.file.protocol.base_seed == t.base_seed {
                return Err(config_error(
                    path,
                    "tuning.base_seed",
                    format!(
                        "{} runs on this base seed too; tuning seeds must be disjoint from the suite's",
                        s.path.display()
                    ),
                ));
            }
            tasks.push(s);
        }
        check(!tasks.is_empty(), "tuning.tasks", "name at least one task file")?;
        let trials = draw_trials(path, &file)?;
        Ok(Self { path: path.to_path_buf(), file, trials, tasks, quick: false })
    }

    /// The smoke form: two trials a family, rungs of at most 3 episodes (the later ones
    /// keeping one trial a family), 2 seeds, 2 test and cross-play episodes, a 50-step cap.
    pub fn quick(mut self) -> Self {
        self.quick = true;
        let t = &mut self.file.tuning;
        t.trials = t.trials.min(2);
        t.repeats = t.repeats.min(2);
        t.test_episodes = t.test_episodes.min(2);
        t.crossplay_episodes = t.crossplay_episodes.min(2);
        for (k, r) in t.rungs.iter_mut().enumerate() {
            r.train_episodes = r.train_episodes.min(3);
            r.trials = if k == 0 { t.trials } else { 1 };
        }
        self.trials.retain(|tr| tr.index < 2);
        self
    }

    /// The scenarios of rung `k` with the trials `names`: one per task, each with the trials,
    /// the random reference and, where it has a script, the greedy one.
    pub fn rung_scenarios(&self, k: usize, names: &[String]) -> Result<Vec<Scenario>, RunnerError> {
        let t = &self.file.tuning;
        let rung = &t.rungs[k];
        let mut out = Vec::new();
        for task in &self.tasks {
            let mut algorithms = BTreeMap::new();
            for trial in self.trials.iter().filter(|tr| names.contains(&tr.name)) {
                let cfg = AlgorithmConfig::deserialize(toml::Value::Table(trial.entry.clone()))
                    .map_err(|e| config_error(&self.path, format!("families.{}", trial.family), e.to_string()))?;
                algorithms.insert(trial.name.clone(), cfg);
            }
            algorithms.insert("random".to_string(), AlgorithmConfig::Reference { preset: ReferencePolicy::Random });
            if crate::reference::has_script(&task.file.environment.scenario) {
                algorithms.insert("greedy".to_string(), AlgorithmConfig::Reference { preset: ReferencePolicy::Greedy });
            }
            let file = ScenarioFile {
                environment: task.file.environment.clone(),
                protocol: Protocol {
                    train_episodes: rung.train_episodes,
                    test_episodes: t.test_episodes,
                    repeats: t.repeats,
                    base_seed: t.base_seed,
                    eval_every: None,
                    eval_episodes: crate::config::DEFAULT_EVAL_EPISODES,
                },
                algorithms,
            };
            file.validate().map_err(|(key, m)| config_error(&task.path, key, m))?;
            let s = Scenario { path: task.path.clone(), name: task.name.clone(), file, quick: false };
            out.push(if self.quick { s.quick() } else { s });
        }
        Ok(out)
    }

    /// Every trial's name, family by family.
    pub fn trial_names(&self) -> Vec<String> {
        self.trials.iter().map(|t| t.name.clone()).collect()
    }
}

/// One trial's score at one rung.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialScore {
    /// The trial.
    pub trial: String,
    /// Its family.
    pub family: String,
    /// IQM of its normalised scores over strata and seeds (`None` without a normaliser).
    pub score: Option<f64>,
    /// Per stratum, its raw scores per seed.
    pub strata: BTreeMap<String, Vec<f64>>,
}

/// One rung's outcome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RungOutcome {
    /// Training episodes of the rung.
    pub train_episodes: usize,
    /// Every trial's score.
    pub scores: Vec<TrialScore>,
    /// The normaliser of each stratum: (random, best).
    pub normalisers: BTreeMap<String, [f64; 2]>,
}

/// What a tuning run found: `<out>/tuning.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TuningOutcome {
    /// Every trial as drawn.
    pub trials: Vec<Trial>,
    /// Each rung's scores.
    pub rungs: Vec<RungOutcome>,
    /// Per family, the chosen trial.
    pub chosen: BTreeMap<String, String>,
    /// Whether this was a smoke run.
    pub quick: bool,
}

/// Scores of one rung: cooperative strata from the test episodes, competitive teams by
/// cross-play against the references.
fn score_rung(
    scenarios: &[Scenario],
    results: &[(Vec<crate::RepeatResult>, usize)],
    dir: &Path,
    trials: &[String],
    crossplay_episodes: usize,
    jobs: usize,
) -> Result<(StratumScores, BTreeMap<String, crate::analysis::Normaliser>), RunnerError> {
    let mut scores: StratumScores = BTreeMap::new();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| RunnerError::Argument { argument: "jobs".into(), message: e.to_string() })?;
    for (s, (rs, _)) in scenarios.iter().zip(results) {
        let env = makrl_mpe::Env::new(s.file.environment.clone()).map_err(|source| RunnerError::Env {
            algorithm: "tuning".into(),
            repeat: 0,
            source,
        })?;
        if crate::crossplay::is_competitive(&env) {
            let panel: Vec<String> = ["random", "greedy"]
                .iter()
                .map(|x| x.to_string())
                .filter(|r| s.file.algorithms.contains_key(r))
                .collect();
            let rows: Vec<String> = trials.iter().chain(&panel).cloned().collect();
            let per_seed: Vec<Result<Vec<crate::CrossPlayCell>, RunnerError>> = pool.install(|| {
                (0..s.file.protocol.repeats)
                    .into_par_iter()
                    .map(|r| crate::crossplay::play_seed(s, dir, &rows, &panel, r, crossplay_episodes))
                    .collect()
            });
            let mut cells = Vec::new();
            for c in per_seed {
                cells.extend(c?);
            }
            let cp = crate::CrossPlay {
                task: s.name.clone(),
                episodes: crossplay_episodes,
                rows: rows.clone(),
                config_hashes: BTreeMap::new(),
                repeats: s.file.protocol.repeats,
                cells,
            };
            for (team, per_row) in cp.team_scores_against(&panel) {
                let stratum = stratum_name(&s.name, team);
                scores.entry(stratum).or_default().extend(per_row);
            }
        } else {
            let task = [(s.name.clone(), rs.clone())];
            for (stratum, per) in crate::analysis::final_scores(&task) {
                scores.entry(stratum).or_default().extend(per);
            }
        }
    }
    let norm = normalisers(&scores, &["random".to_string()]);
    Ok((scores, norm))
}

/// Run (or resume) every rung of `tuning` into `out` (`out/rung_<k>/`), scoring each and
/// keeping the best of each family for the next; returns the outcome, also written to
/// `out/tuning.json`. With `opts.shard`, runs only that shard's part of the first rung that is
/// not complete and returns `None` (merge the shards' folders, then run again).
pub fn run_tuning(tuning: &Tuning, opts: &RunOptions) -> Result<Option<TuningOutcome>, RunnerError> {
    let t = &tuning.file.tuning;
    let mut names = tuning.trial_names();
    let mut rungs = Vec::new();
    let families: Vec<&String> = tuning.file.families.keys().collect();
    for (k, rung) in t.rungs.iter().enumerate() {
        let scenarios = tuning.rung_scenarios(k, &names)?;
        let dir = opts.out.join(format!("rung_{k}"));
        let rung_opts = RunOptions {
            out: dir.clone(),
            jobs: opts.jobs,
            shard: opts.shard,
            progress: opts.progress,
            save_agents: true,
            save_every: None,
            tensorboard: None,
        };
        if opts.shard.is_some() {
            let complete = scenarios.iter().all(|s| crate::check_results(s, std::slice::from_ref(&dir)).is_ok());
            if complete {
                continue;
            }
            crate::run_experiments(&scenarios, &rung_opts)?;
            return Ok(None);
        }
        let results = crate::run_experiments(&scenarios, &rung_opts)?;
        let (scores, norm) = score_rung(&scenarios, &results, &dir, &names, t.crossplay_episodes, opts.jobs)?;
        let all: Vec<&String> = norm.keys().collect();
        let mut outcome = RungOutcome {
            train_episodes: rung.train_episodes,
            scores: Vec::new(),
            normalisers: norm.iter().map(|(s, z)| (s.clone(), [z.random, z.best])).collect(),
        };
        for name in &names {
            let family =
                tuning.trials.iter().find(|tr| &tr.name == name).map(|tr| tr.family.clone()).unwrap_or_default();
            let score = crate::pages::normalised_on(&scores, &norm, &all, name).map(|s| makrl_eval::aggregate_iqm(&s));
            let strata =
                scores.iter().filter_map(|(st, per)| per.get(name).map(|xs| (st.clone(), xs.clone()))).collect();
            outcome.scores.push(TrialScore { trial: name.clone(), family, score, strata });
        }
        // the best `next` trials of each family go on (ties: the earlier draw)
        if let Some(next) = t.rungs.get(k + 1) {
            let mut kept = Vec::new();
            for f in &families {
                kept.extend(ranked(&outcome, f).into_iter().take(next.trials));
            }
            names = kept;
        }
        rungs.push(outcome);
    }
    let last = rungs.last().ok_or_else(|| config_error(&tuning.path, "tuning.rungs", "no rung"))?;
    let chosen =
        families.iter().filter_map(|f| ranked(last, f).into_iter().next().map(|name| ((*f).clone(), name))).collect();
    let outcome = TuningOutcome { trials: tuning.trials.clone(), rungs, chosen, quick: tuning.quick };
    let json = serde_json::to_vec_pretty(&outcome).map_err(|e| RunnerError::Argument {
        argument: "out".into(),
        message: format!("cannot write tuning.json: {e}"),
    })?;
    crate::write_atomic(&opts.out.join("tuning.json"), &json)?;
    Ok(Some(outcome))
}

/// The trials of `family` at a rung, best first (a trial without a score last; ties: the
/// earlier draw).
fn ranked(rung: &RungOutcome, family: &str) -> Vec<String> {
    let mut xs: Vec<(&TrialScore, usize)> = rung.scores.iter().filter(|s| s.family == family).zip(0..).collect();
    xs.sort_by(|(a, i), (b, j)| {
        let (a, b) = (a.score.unwrap_or(f64::NEG_INFINITY), b.score.unwrap_or(f64::NEG_INFINITY));
        b.total_cmp(&a).then(i.cmp(j))
    });
    xs.into_iter().map(|(s, _)| s.trial.clone()).collect()
}

/// The chosen rows as scenario-file tables, `[algorithms.<family>-tuned]`.
pub fn tuned_rows_toml(tuning: &Tuning, outcome: &TuningOutcome) -> String {
    let mut out = String::from(
        "# The `<family>-tuned` rows: each family's chosen trial of `makrl tune configs/tuning/suite.toml`\n\
         # (docs/results/tuning.md). Regenerated by the tuning command; the suite's files carry the same rows.\n",
    );
    for (family, trial) in &outcome.chosen {
        let Some(tr) = tuning.trials.iter().find(|t| &t.name == trial) else { continue };
        let mut doc = toml::Table::new();
        let mut algs = toml::Table::new();
        algs.insert(format!("{family}-tuned"), toml::Value::Table(tr.entry.clone()));
        doc.insert("algorithms".into(), toml::Value::Table(algs));
        let _ = write!(out, "\n# {trial}\n{}", toml::to_string(&doc).unwrap_or_default());
    }
    out
}

/// The tuning page: every trial, its draws and its score at each rung, and the chosen rows.
pub fn tuning_page(tuning: &Tuning, outcome: &TuningOutcome) -> String {
    let t = &tuning.file.tuning;
    let mut md = String::from("# Equal-budget tuning\n\n");
    let schedule: Vec<String> = t
        .rungs
        .iter()
        .map(|r| format!("{} trials a family × {} training episodes", r.trials, r.train_episodes))
        .collect();
    let _ = writeln!(
        md,
        "Regenerated by `cargo xtask tune` (`makrl tune {}`). Every family: K = {} trials drawn by seeded random \
         search (sampler seed {}), the same successive-halving schedule ({}), {} seeds a trial on every task \
         (`base_seed = {}`, disjoint from the suite's and from earlier selections'), {} greedy test episodes, \
         competitive teams scored by cross-play against the `random` and `greedy` references ({} episodes a \
         pairing). Score: the IQM over strata and seeds of the suite's normalised score (0 = random, 1 = the \
         best run of the rung, any family). The chosen trial of each family is the best of the last rung; it \
         is the suite's `<family>-tuned` row.\n",
        tuning.path.display(),
        t.trials,
        t.sampler_seed,
        schedule.join(", then "),
        t.repeats,
        t.base_seed,
        t.test_episodes,
        t.crossplay_episodes
    );
    md.push_str("## Chosen rows\n\n| family | trial | score (last rung) |\n|---|---|---|\n");
    let score_of =
        |rung: &RungOutcome, trial: &str| rung.scores.iter().find(|s| s.trial == trial).and_then(|s| s.score);
    for (family, trial) in &outcome.chosen {
        let s = outcome.rungs.last().and_then(|r| score_of(r, trial));
        let _ = writeln!(md, "| {family} | {trial} | {} |", crate::analysis::fmt_opt(s, 3));
    }
    for family in tuning.file.families.keys() {
        let _ = write!(md, "\n## {family}\n\n| trial | drawn |");
        for (k, r) in outcome.rungs.iter().enumerate() {
            let _ = write!(md, " rung {k} ({} episodes) |", r.train_episodes);
        }
        md.push_str("\n|---|---|");
        md.push_str(&"---|".repeat(outcome.rungs.len()));
        md.push('\n');
        for tr in tuning.trials.iter().filter(|tr| &tr.family == family) {
            let drawn: Vec<String> = tr.drawn.iter().map(|(k, v)| format!("`{k} = {}`", inline(v))).collect();
            let _ = write!(md, "| {} | {} |", tr.name, drawn.join(", "));
            for r in &outcome.rungs {
                let cell = r.scores.iter().find(|s| s.trial == tr.name).map(|s| crate::analysis::fmt_opt(s.score, 3));
                let _ = write!(md, " {} |", cell.unwrap_or_else(|| "–".into()));
            }
            md.push('\n');
        }
    }
    let _ = write!(
        md,
        "\n## The rows, as the suite's files carry them\n\n```toml\n{}```\n",
        tuned_rows_toml(tuning, outcome)
    );
    md
}

/// A TOML value on one line.
fn inline(v: &toml::Value) -> String {
    match v {
        toml::Value::Table(t) if t.is_empty() => "{}".into(),
        toml::Value::Table(t) => {
            let parts: Vec<String> = t.iter().map(|(k, v)| format!("{k} = {}", inline(v))).collect();
            format!("{{ {} }}", parts.join(", "))
        }
        other => other.to_string(),
    }
}

/// `<dir>/tuning_best_so_far.{svg,png}`: per family, the best rung-0 score among its first n
/// trials against n (the trials in the order they were drawn).
pub fn write_tuning_figure(outcome: &TuningOutcome, dir: &Path) -> Result<Vec<PathBuf>, RunnerError> {
    crate::figures::register_font();
    let Some(first) = outcome.rungs.first() else { return Ok(Vec::new()) };
    let mut families: Vec<&String> = first.scores.iter().map(|s| &s.family).collect();
    families.dedup();
    let curves: Vec<(String, crate::figures::Curve)> = families
        .iter()
        .map(|f| {
            let mut best = f64::NEG_INFINITY;
            let curve = first
                .scores
                .iter()
                .filter(|s| &s.family == *f)
                .enumerate()
                .filter_map(|(k, s)| {
                    best = best.max(s.score.unwrap_or(f64::NEG_INFINITY));
                    best.is_finite().then_some(((k + 1) as f64, best, best, best))
                })
                .collect();
            ((*f).clone(), curve)
        })
        .collect();
    let spec = crate::figures::Chart {
        title: "Best normalised IQM so far (rung 0)",
        x_desc: "trials drawn",
        y_desc: "normalised IQM",
        boundary: None,
    };
    Ok(crate::figures::write_chart(dir, "tuning_best_so_far", &spec, &curves)?.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_significant_digits() {
        assert_eq!(round3(0.000123456), 0.000123);
        assert_eq!(round3(877.49), 877.0);
        assert_eq!(round3(-0.0456789), -0.0457);
        assert_eq!(round3(0.0), 0.0);
    }

    #[test]
    fn draws_follow_their_distributions() {
        let mut rng = SeedTree::new(1).rng();
        let log = Distribution::LogUniform([1e-4, 1e-2]);
        let n = 4000;
        let xs: Vec<f64> = (0..n).map(|_| log.draw(&mut rng).as_float().unwrap()).collect();
        assert!(xs.iter().all(|x| (1e-4..=1e-2).contains(x)));
        // half of a log-uniform's mass lies below the geometric mean of its bounds
        let below = xs.iter().filter(|x| **x < 1e-3).count() as f64 / n as f64;
        assert!((below - 0.5).abs() < 0.03, "{below}");
        let int = Distribution::IntLogUniform([2, 2000]);
        let ks: Vec<i64> = (0..n).map(|_| int.draw(&mut rng).as_integer().unwrap()).collect();
        assert!(ks.iter().all(|k| (2..=2000).contains(k)));
        let below = ks.iter().filter(|k| **k < 63).count() as f64 / n as f64;
        assert!((below - 0.5).abs() < 0.04, "{below}");
        let choice = Distribution::Choice(vec![1.into(), 2.into(), 3.into()]);
        let mut counts = [0usize; 3];
        for _ in 0..n {
            counts[choice.draw(&mut rng).as_integer().unwrap() as usize - 1] += 1;
        }
        assert!(counts.iter().all(|c| (*c as f64 / n as f64 - 1.0 / 3.0).abs() < 0.03), "{counts:?}");
        for bad in [
            Distribution::LogUniform([0.0, 1.0]),
            Distribution::Uniform([2.0, 1.0]),
            Distribution::IntLogUniform([0, 3]),
            Distribution::Choice(vec![]),
            Distribution::OneOf(vec![]),
        ] {
            assert!(bad.check().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn dotted_keys_and_merges_build_nested_overrides() {
        let mut t: toml::Table = toml::from_str("estimator = { kind = 'posterior', r = 100.0 }").unwrap();
        set_dotted(&mut t, "estimator.r", toml::Value::Float(5.0)).unwrap();
        set_dotted(&mut t, "rbf_grid.range", toml::Value::Float(2.0)).unwrap();
        merge(&mut t, &toml::from_str("rbf_grid = { per_axis = 3 }\nstopping_points = 0.4").unwrap());
        let expected: toml::Table = toml::from_str(
            "estimator = { kind = 'posterior', r = 5.0 }\nrbf_grid = { range = 2.0, per_axis = 3 }\nstopping_points = 0.4",
        )
        .unwrap();
        assert_eq!(t, expected);
        assert!(set_dotted(&mut t, "stopping_points.x", toml::Value::Float(1.0)).is_err());
    }

    fn score(trial: &str, family: &str, score: Option<f64>) -> TrialScore {
        TrialScore { trial: trial.into(), family: family.into(), score, strata: BTreeMap::new() }
    }

    #[test]
    fn a_rung_ranks_its_trials_best_first_ties_by_draw_order() {
        let rung = RungOutcome {
            train_episodes: 1,
            scores: vec![
                score("a-t00", "a", Some(0.1)),
                score("a-t01", "a", None),
                score("a-t02", "a", Some(0.5)),
                score("a-t03", "a", Some(0.1)),
                score("b-t00", "b", Some(0.9)),
            ],
            normalisers: BTreeMap::new(),
        };
        assert_eq!(ranked(&rung, "a"), ["a-t02", "a-t00", "a-t03", "a-t01"]);
        assert_eq!(ranked(&rung, "b"), ["b-t00"]);
    }
}
