//! Cross-play: the teams of competitive tasks scored against a fixed panel of opponents
//! instead of their own row's.
//!
//! In self-play a team's return says as much about its opponents as about itself: strong
//! predators and weak prey give the same numbers. Cross-play pairs the adversary team saved by
//! one row with the good team saved by another, for every pair of rows of a suite file under
//! the same seed index (self-play on the diagonal), on paired starting states: every pairing
//! at seed index r plays the same `episodes` episodes from one seeded reset. A team's
//! cross-play score is its mean return over the panel, each opponent weighted equally; it is
//! normalised per stratum as the self-play scores are (0 = the random reference's team,
//! 1 = the best run's).
//!
//! The panel is every row of the file, learners and reference policies alike (`random`,
//! `greedy`): the references are opponents that do not depend on the suite's rows. Reference
//! rows are rebuilt for every pairing from a seed of the pairing, so that their random streams
//! do not depend on the order of play; learners are loaded once per (row, seed) from their saved
//! agents and only act greedily, which does not change them (a test checks it per family).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use makrl_core::{
    Action, JointTransition, LearnerError, Lookahead, Mode, MultiAgentLearner, SeedTree, StepDiagnostics,
};
use makrl_mpe::Env;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{AgentsFile, LearnerKind, Learners, RunnerError, Scenario};

/// Two sides in one environment: the adversaries act as `adversaries` would, the good agents as
/// `good` would. Only acts (greedy, in [`Mode::Test`]); it never learns.
pub(crate) struct Matchup<'a> {
    adversaries: &'a mut dyn MultiAgentLearner,
    good: &'a mut dyn MultiAgentLearner,
    adversary: Vec<bool>,
    scratch: Vec<Action>,
}

impl<'a> Matchup<'a> {
    pub(crate) fn new(
        adversaries: &'a mut dyn MultiAgentLearner,
        good: &'a mut dyn MultiAgentLearner,
        adversary: Vec<bool>,
    ) -> Self {
        let n = adversary.len();
        Self { adversaries, good, adversary, scratch: vec![Action::Discrete(0); n] }
    }
}

impl MultiAgentLearner for Matchup<'_> {
    fn num_agents(&self) -> usize {
        self.adversary.len()
    }

    fn act(
        &mut self,
        observations: &[Vec<f64>],
        mode: Mode,
        lookahead: Option<&mut dyn Lookahead>,
        actions: &mut [Action],
    ) -> Result<(), LearnerError> {
        match lookahead {
            Some(l) => {
                self.adversaries.act(observations, mode, Some(&mut *l), actions)?;
                self.good.act(observations, mode, Some(l), &mut self.scratch)?;
            }
            None => {
                self.adversaries.act(observations, mode, None, actions)?;
                self.good.act(observations, mode, None, &mut self.scratch)?;
            }
        }
        for ((a, s), adv) in actions.iter_mut().zip(&self.scratch).zip(&self.adversary) {
            if !adv {
                *a = *s;
            }
        }
        Ok(())
    }

    fn learn(&mut self, _t: &JointTransition<'_>, _d: &mut [StepDiagnostics]) -> Result<(), LearnerError> {
        Err(LearnerError::Unsupported("a cross-play matchup only acts".into()))
    }

    fn begin_episode(&mut self, mode: Mode) {
        self.adversaries.begin_episode(mode);
        self.good.begin_episode(mode);
    }

    fn memory_bytes(&self, _agent: usize) -> usize {
        0
    }
}

/// Whether an environment has two teams (adversaries and good agents).
pub(crate) fn is_competitive(env: &Env) -> bool {
    let n = env.num_agents();
    (0..n).any(|i| env.is_adversary(i)) && (0..n).any(|i| !env.is_adversary(i))
}

/// One pairing at one seed index: the adversary team of one row against the good team of
/// another, and what each team returned (mean over its agents and the episodes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CrossPlayCell {
    /// The seed index (repeat) both teams were trained under.
    pub repeat: usize,
    /// The row whose adversaries played.
    pub adversaries: String,
    /// The row whose good agents played.
    pub agents: String,
    /// The adversary team's mean return.
    pub adversaries_return: f64,
    /// The good team's mean return.
    pub agents_return: f64,
}

/// Every pairing of one competitive task: what `makrl crossplay` writes to
/// `<results>/<task>/crossplay.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CrossPlay {
    /// The task (scenario name).
    pub task: String,
    /// Episodes per pairing.
    pub episodes: usize,
    /// The panel: every row, in name order.
    pub rows: Vec<String>,
    /// Per row, the config hash its agents were trained under (a stale file is recomputed).
    pub config_hashes: BTreeMap<String, String>,
    /// Seed indices played.
    pub repeats: usize,
    /// Every pairing.
    pub cells: Vec<CrossPlayCell>,
}

impl CrossPlay {
    /// Per team (`adversaries`, `agents`), per row: each repeat's cross-play score, the mean
    /// over the panel's opponents of the team's return against each.
    pub fn team_scores(&self) -> BTreeMap<&'static str, BTreeMap<String, Vec<f64>>> {
        self.team_scores_against(&self.rows)
    }

    /// [`CrossPlay::team_scores`] over the pairings whose opponent is one of `panel` only.
    pub fn team_scores_against(&self, panel: &[String]) -> BTreeMap<&'static str, BTreeMap<String, Vec<f64>>> {
        let mut sums: BTreeMap<(&'static str, String, usize), (f64, usize)> = BTreeMap::new();
        for c in &self.cells {
            for (team, row, opponent, v) in [
                ("adversaries", &c.adversaries, &c.agents, c.adversaries_return),
                ("agents", &c.agents, &c.adversaries, c.agents_return),
            ] {
                if !panel.contains(opponent) {
                    continue;
                }
                let e = sums.entry((team, row.clone(), c.repeat)).or_insert((0.0, 0));
                e.0 += v;
                e.1 += 1;
            }
        }
        let mut out: BTreeMap<&'static str, BTreeMap<String, Vec<f64>>> = BTreeMap::new();
        for ((team, row, _), (s, n)) in sums {
            out.entry(team).or_default().entry(row).or_default().push(s / n as f64);
        }
        out
    }

    /// Per team, the mean return of each (row, opponent) pair over the seed indices: the
    /// cross-play matrix (team row → opponent row → mean).
    pub fn matrix(&self, team: &str) -> BTreeMap<String, BTreeMap<String, f64>> {
        let mut sums: BTreeMap<(String, String), (f64, usize)> = BTreeMap::new();
        for c in &self.cells {
            let (row, opponent, v) = match team {
                "adversaries" => (&c.adversaries, &c.agents, c.adversaries_return),
                _ => (&c.agents, &c.adversaries, c.agents_return),
            };
            let e = sums.entry((row.clone(), opponent.clone())).or_insert((0.0, 0));
            e.0 += v;
            e.1 += 1;
        }
        let mut out: BTreeMap<String, BTreeMap<String, f64>> = BTreeMap::new();
        for ((row, opponent), (s, n)) in sums {
            out.entry(row).or_default().insert(opponent, s / n as f64);
        }
        out
    }
}

/// The seed of the starting states of every pairing at seed index `repeat` of `scenario`.
pub(crate) fn crossplay_seed(scenario: &Scenario, repeat: usize) -> u64 {
    SeedTree::new(scenario.file.protocol.base_seed)
        .child(&scenario.name)
        .child("crossplay")
        .index(repeat as u64)
        .seed_u64()
}

/// The two teams' mean returns over `episodes` greedy episodes from one reset seeded `seed`,
/// the adversaries played by `adversaries` and the good agents by `good` (`None`: the same
/// learner plays both, self-play). A failure is named by `(pairing, repeat)`.
pub(crate) fn play(
    env: &mut Env,
    adversaries: &mut dyn MultiAgentLearner,
    good: Option<&mut dyn MultiAgentLearner>,
    seed: u64,
    episodes: usize,
    (pairing, repeat): (&str, usize),
) -> Result<[f64; 2], RunnerError> {
    let n = env.num_agents();
    let adversary: Vec<bool> = (0..n).map(|i| env.is_adversary(i)).collect();
    // a failure names the pairing as its algorithm: the learner or the environment failed, the
    // input did not
    let fail = |(l, e): (Option<LearnerError>, Option<makrl_mpe::MpeError>)| match (l, e) {
        (Some(source), _) => RunnerError::Learner { algorithm: pairing.to_string(), repeat, source },
        (None, Some(source)) => RunnerError::Env { algorithm: pairing.to_string(), repeat, source },
        (None, None) => RunnerError::Learner {
            algorithm: pairing.to_string(),
            repeat,
            source: LearnerError::Unsupported("an episode failed".into()),
        },
    };
    env.reset(Some(seed));
    let mut matchup;
    let learner: &mut dyn MultiAgentLearner = match good {
        Some(good) => {
            matchup = Matchup::new(adversaries, good, adversary.clone());
            &mut matchup
        }
        None => adversaries,
    };
    let (mut adv, mut agents) = (0.0, 0.0);
    let (na, ng) = (adversary.iter().filter(|a| **a).count(), adversary.iter().filter(|a| !**a).count());
    for _ in 0..episodes {
        let rec = crate::run_episode(env, learner, Mode::Test, None).map_err(fail)?;
        for (i, r) in rec.returns.iter().enumerate() {
            if adversary[i] {
                adv += r / (na * episodes) as f64;
            } else {
                agents += r / (ng * episodes) as f64;
            }
        }
    }
    Ok([adv, agents])
}

/// A row's learners at seed index `repeat`: a reference policy rebuilt from a seed of the
/// pairing `salt`, or a learner loaded from its saved agents, checked against the row's config.
pub(crate) enum Side {
    /// Rebuilt for every pairing.
    Reference(Box<crate::AlgorithmConfig>),
    /// Loaded once.
    Loaded(Box<Learners>),
}

fn agents_path(results: &Path, scenario: &str, row: &str, repeat: usize) -> PathBuf {
    results.join(scenario).join(row).join(format!("repeat_{repeat:03}.agents"))
}

/// Load `row`'s side at seed index `repeat` from `results`.
pub(crate) fn load_side(
    scenario: &Scenario,
    env: &Env,
    results: &Path,
    row: &str,
    repeat: usize,
) -> Result<Side, RunnerError> {
    let cfg = scenario.file.algorithms.get(row).ok_or_else(|| RunnerError::Argument {
        argument: "crossplay".into(),
        message: format!("{} has no algorithm {row:?}", scenario.path.display()),
    })?;
    if cfg.kind() == LearnerKind::Reference {
        return Ok(Side::Reference(Box::new(cfg.clone())));
    }
    let path = agents_path(results, &scenario.name, row, repeat);
    if !path.exists() {
        return Err(RunnerError::Agents {
            path,
            message: "missing: cross-play reads every row's saved agents (run the suite with --save-agents)".into(),
        });
    }
    let (meta, learners) = AgentsFile::load(&path, env)?;
    let hash = scenario.config_hash(row);
    if meta.config_hash != hash || meta.train_episodes != scenario.file.protocol.train_episodes {
        return Err(RunnerError::Agents {
            path,
            message: format!(
                "saved under config hash {} after {} training episodes; the scenario's row is {hash} with {} (rerun it with --save-agents)",
                meta.config_hash, meta.train_episodes, scenario.file.protocol.train_episodes
            ),
        });
    }
    Ok(Side::Loaded(Box::new(learners)))
}

/// A reference side's learners for one pairing.
fn rebuilt(
    cfg: &crate::AlgorithmConfig,
    env: &Env,
    scenario: &Scenario,
    salt: &[&str],
    repeat: usize,
) -> Result<Learners, RunnerError> {
    let seed = salt
        .iter()
        .fold(SeedTree::new(scenario.file.protocol.base_seed).child(&scenario.name).child("crossplay"), |t, s| {
            t.child(s)
        })
        .index(repeat as u64);
    crate::build_learner(cfg, env, seed).map_err(|source| RunnerError::Learner {
        algorithm: salt.join(" vs "),
        repeat,
        source,
    })
}

/// The pairings of one seed index: every row of `team_rows` on each side against every row of
/// `panel` on the other (the adversaries of `team_rows` against the good agents of `panel`, and
/// the good agents of `team_rows` against the adversaries of `panel`), each once.
pub(crate) fn play_seed(
    scenario: &Scenario,
    results: &Path,
    team_rows: &[String],
    panel: &[String],
    repeat: usize,
    episodes: usize,
) -> Result<Vec<CrossPlayCell>, RunnerError> {
    let mut env = Env::new(scenario.file.environment.clone()).map_err(|source| RunnerError::Env {
        algorithm: "crossplay".into(),
        repeat,
        source,
    })?;
    let mut names: Vec<&String> = team_rows.iter().chain(panel).collect();
    names.sort();
    names.dedup();
    let mut sides: BTreeMap<&String, Side> = BTreeMap::new();
    for name in &names {
        sides.insert(name, load_side(scenario, &env, results, name, repeat)?);
    }
    let mut pairs: Vec<(&String, &String)> = Vec::new();
    for t in team_rows {
        for o in panel {
            pairs.push((t, o));
            pairs.push((o, t));
        }
    }
    pairs.sort();
    pairs.dedup();
    let seed = crossplay_seed(scenario, repeat);
    let mut cells = Vec::with_capacity(pairs.len());
    for (adv, good) in pairs {
        let [a, g] = if adv == good {
            match sides.get_mut(adv) {
                Some(Side::Loaded(l)) => play(&mut env, l.as_mut(), None, seed, episodes, (adv, repeat))?,
                Some(Side::Reference(cfg)) => {
                    let mut l = rebuilt(cfg, &env, scenario, &[adv, good], repeat)?;
                    play(&mut env, &mut l, None, seed, episodes, (adv, repeat))?
                }
                None => unreachable_side(adv)?,
            }
        } else {
            // two distinct sides: taken out of the map to borrow both mutably
            let mut adv_side = sides.remove(adv);
            let mut good_side = sides.remove(good);
            let mut adv_ref = reference_of(&adv_side, &env, scenario, &[adv, good, "adversaries"], repeat)?;
            let mut good_ref = reference_of(&good_side, &env, scenario, &[adv, good, "agents"], repeat)?;
            let out = match (side_mut(&mut adv_side, adv_ref.as_mut()), side_mut(&mut good_side, good_ref.as_mut())) {
                (Some(a), Some(g)) => play(&mut env, a, Some(g), seed, episodes, (&format!("{adv} vs {good}"), repeat)),
                _ => unreachable_side(if adv_side.is_none() { adv } else { good }),
            };
            for (row, side) in [(adv, adv_side), (good, good_side)] {
                if let Some(side) = side {
                    sides.insert(row, side);
                }
            }
            out?
        };
        cells.push(CrossPlayCell {
            repeat,
            adversaries: adv.clone(),
            agents: good.clone(),
            adversaries_return: a,
            agents_return: g,
        });
    }
    Ok(cells)
}

/// A reference side's learners rebuilt for one pairing; `None` for a loaded side.
fn reference_of(
    side: &Option<Side>,
    env: &Env,
    scenario: &Scenario,
    salt: &[&str],
    repeat: usize,
) -> Result<Option<Learners>, RunnerError> {
    match side {
        Some(Side::Reference(cfg)) => rebuilt(cfg, env, scenario, salt, repeat).map(Some),
        _ => Ok(None),
    }
}

/// The learner that plays a side: the loaded one, or the reference rebuilt for the pairing.
fn side_mut<'a>(
    side: &'a mut Option<Side>,
    rebuilt: Option<&'a mut Learners>,
) -> Option<&'a mut dyn MultiAgentLearner> {
    match (side, rebuilt) {
        (Some(Side::Loaded(l)), _) => Some(l.as_mut()),
        (_, Some(l)) => Some(l),
        _ => None,
    }
}

fn unreachable_side<T>(row: &str) -> Result<T, RunnerError> {
    Err(RunnerError::Argument { argument: "crossplay".into(), message: format!("no side loaded for {row:?}") })
}

/// Most episodes per pairing.
pub const MAX_CROSSPLAY_EPISODES: usize = 100_000;

/// Cross-play of every row of `scenario` against every row (the full matrix), from the saved
/// agents under `results`, `episodes` episodes per pairing, seed indices in parallel on `jobs`
/// threads (the result does not depend on it). `None` for a task without two teams.
pub fn crossplay(
    scenario: &Scenario,
    results: &Path,
    episodes: usize,
    jobs: usize,
) -> Result<Option<CrossPlay>, RunnerError> {
    if episodes == 0 || episodes > MAX_CROSSPLAY_EPISODES {
        return Err(RunnerError::Argument {
            argument: "episodes".into(),
            message: format!("{episodes}: between 1 and {MAX_CROSSPLAY_EPISODES}"),
        });
    }
    let env = Env::new(scenario.file.environment.clone()).map_err(|source| RunnerError::Env {
        algorithm: "crossplay".into(),
        repeat: 0,
        source,
    })?;
    if !is_competitive(&env) {
        return Ok(None);
    }
    let rows: Vec<String> = scenario.file.algorithms.keys().cloned().collect();
    let repeats = scenario.file.protocol.repeats;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| RunnerError::Argument { argument: "jobs".into(), message: e.to_string() })?;
    let per_seed: Vec<Result<Vec<CrossPlayCell>, RunnerError>> = pool.install(|| {
        (0..repeats).into_par_iter().map(|r| play_seed(scenario, results, &rows, &rows, r, episodes)).collect()
    });
    let mut cells = Vec::new();
    for c in per_seed {
        cells.extend(c?);
    }
    Ok(Some(CrossPlay {
        task: scenario.name.clone(),
        episodes,
        config_hashes: rows.iter().map(|r| (r.clone(), scenario.config_hash(r))).collect(),
        rows,
        repeats,
        cells,
    }))
}

/// Where [`crossplay`]'s result for `task` lives under a results folder.
pub fn crossplay_path(results: &Path, task: &str) -> PathBuf {
    results.join(task).join("crossplay.json")
}

/// The stored cross-play of `scenario` under `results`: `None` when there is none or it is
/// stale (other rows, config hashes or seed count: the suite page then goes without it until
/// `makrl crossplay` runs again). A file that cannot be decoded, or whose pairings, episode
/// count or returns do not fit the scenario, is refused with an error naming the file and the
/// field, so that no page is written from it.
pub fn stored_crossplay(scenario: &Scenario, results: &Path) -> Result<Option<CrossPlay>, RunnerError> {
    let path = crossplay_path(results, &scenario.name);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(RunnerError::Io { path, source }),
    };
    let refuse = |why: String| RunnerError::Incomplete {
        message: format!(
            "{}: {why}; the cross-play file is damaged or edited (remove it and run `makrl crossplay` again)",
            path.display()
        ),
    };
    let c: CrossPlay = serde_json::from_slice(&bytes).map_err(|e| refuse(format!("not a cross-play file: {e}")))?;
    let rows: Vec<String> = scenario.file.algorithms.keys().cloned().collect();
    let hashes: BTreeMap<String, String> = rows.iter().map(|r| (r.clone(), scenario.config_hash(r))).collect();
    if c.rows != rows || c.config_hashes != hashes || c.repeats != scenario.file.protocol.repeats {
        return Ok(None);
    }
    crate::stored::check_crossplay(&c, scenario).map_err(refuse)?;
    Ok(Some(c))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two separately loaded copies of one learner, one per side of a [`Matchup`], play exactly
    /// as the learner plays both sides alone: the matchup takes each side's actions for its
    /// own team only.
    #[test]
    fn a_matchup_of_a_learner_with_itself_is_its_self_play() {
        let text = "[environment]\nscenario = { name = \"simple_tag\", num_good = 1, num_adversaries = 2, num_obstacles = 1 }\n\
                    core = \"modern\"\nmax_cycles = 25\n\n[protocol]\ntrain_episodes = 2\ntest_episodes = 1\nrepeats = 1\n\n\
                    [algorithms.dqn]\nlearner = \"dqn\"\npreset = \"paper-lineage\"\noverrides = { learning_starts = 8, batch_size = 8 }\n";
        let s = Scenario::parse(Path::new("m.toml"), text).unwrap();
        let mut env = Env::new(s.file.environment.clone()).unwrap();
        env.reset(Some(1));
        let mut l = crate::build_learner(&s.file.algorithms["dqn"], &env, SeedTree::new(2)).unwrap();
        for _ in 0..2 {
            crate::run_episode(&mut env, &mut l, Mode::Train, None).unwrap();
        }
        let dir = std::env::temp_dir().join(format!("makrl-matchup-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.agents");
        std::fs::write(&path, AgentsFile::describe(&env, &l).encode(&l).unwrap()).unwrap();
        let (_, mut a) = AgentsFile::load(&path, &env).unwrap();
        let (_, mut b) = AgentsFile::load(&path, &env).unwrap();
        let alone = play(&mut env, &mut l, None, 77, 3, ("dqn", 0)).unwrap();
        let paired = play(&mut env, &mut a, Some(&mut b), 77, 3, ("dqn vs dqn", 0)).unwrap();
        assert_eq!(alone, paired);
        // and a different opponent changes the outcome
        let still = crate::AlgorithmConfig::Reference { preset: crate::ReferencePolicy::Still };
        let mut still = crate::build_learner(&still, &env, SeedTree::new(3)).unwrap();
        let (_, mut a) = AgentsFile::load(&path, &env).unwrap();
        let against_still = play(&mut env, &mut a, Some(&mut still), 77, 3, ("dqn vs still", 0)).unwrap();
        assert_ne!(alone, against_still);
        let _ = std::fs::remove_dir_all(dir);
    }
}
