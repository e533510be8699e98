//! Scenario files: `[environment]`, `[protocol]`, `[algorithms.<name>]` (unknown keys rejected).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use makrl_mpe::EnvConfig;
use serde::{Deserialize, Serialize};

use crate::RunnerError;
use crate::algorithms::{AlgorithmConfig, PresetName};
use crate::reference::ReferencePolicy;

/// The experiment protocol (ambiguities.md item 40: 1000 training + 1000 test episodes, 10
/// repeats in the paper).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Protocol {
    /// Training episodes per repeat.
    pub train_episodes: usize,
    /// Test episodes per repeat (greedy policies, no learning).
    pub test_episodes: usize,
    /// Monte-Carlo repeats.
    pub repeats: usize,
    /// The base seed every random stream derives from.
    #[serde(default)]
    pub base_seed: u64,
    /// Greedy evaluation every this many training episodes: with `Some(K)`, every repeat also
    /// records the greedy return before training, after K, 2K, … training episodes and at the
    /// end of training (a learning curve). The evaluation episodes run on an environment of
    /// their own with its own seed stream, never learn, and leave the training run unchanged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval_every: Option<usize>,
    /// Greedy episodes per evaluation point (each point replays the same starting states).
    #[serde(default = "default_eval_episodes", skip_serializing_if = "is_default_eval_episodes")]
    pub eval_episodes: usize,
}

/// Greedy episodes per evaluation point unless the file says otherwise.
pub const DEFAULT_EVAL_EPISODES: usize = 10;

fn default_eval_episodes() -> usize {
    DEFAULT_EVAL_EPISODES
}

fn is_default_eval_episodes(n: &usize) -> bool {
    *n == DEFAULT_EVAL_EPISODES
}

/// A whole scenario file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// The environment (makrl-mpe's `EnvConfig`).
    pub environment: EnvConfig,
    /// The protocol.
    pub protocol: Protocol,
    /// The algorithms, by name (a table keeps them in name order).
    pub algorithms: BTreeMap<String, AlgorithmConfig>,
}

/// A parsed and validated scenario with where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The file.
    pub path: PathBuf,
    /// Its name (the file stem), part of every seed path.
    pub name: String,
    /// The content.
    pub file: ScenarioFile,
    /// Whether this is the `--quick` smoke form of the file ([`Scenario::quick`]).
    pub quick: bool,
}

impl ScenarioFile {
    /// Check the semantics the types do not: counts, learner / preset pairs.
    pub fn validate(&self) -> Result<(), (String, String)> {
        self.environment.validate().map_err(|e| ("environment".to_string(), e.to_string()))?;
        let p = &self.protocol;
        if p.repeats == 0 {
            return Err(("protocol.repeats".into(), "must be at least 1".into()));
        }
        for (key, value, limit) in [
            ("protocol.repeats", p.repeats, MAX_REPEATS),
            ("protocol.train_episodes", p.train_episodes, MAX_EPISODES),
            ("protocol.test_episodes", p.test_episodes, MAX_EPISODES),
            ("protocol.eval_episodes", p.eval_episodes, MAX_EPISODES),
            ("environment.max_cycles", self.environment.max_cycles.unwrap_or(0), MAX_STEPS_PER_EPISODE),
        ] {
            if value > limit {
                return Err((key.into(), format!("{value} is more than the limit of {limit}")));
            }
        }
        if p.train_episodes == 0 && p.test_episodes == 0 {
            return Err(("protocol".into(), "train_episodes and test_episodes are both 0: nothing to run".into()));
        }
        if p.eval_every == Some(0) {
            return Err(("protocol.eval_every".into(), "must be at least 1 (omit it for no learning curve)".into()));
        }
        if p.eval_every.is_some() && p.eval_episodes == 0 {
            return Err(("protocol.eval_episodes".into(), "must be at least 1 when eval_every is set".into()));
        }
        if self.algorithms.is_empty() {
            return Err(("algorithms".into(), "no algorithm is listed (add an [algorithms.<name>] table)".into()));
        }
        // built once, to build every learner for it below
        let env =
            makrl_mpe::Env::new(self.environment.clone()).map_err(|e| ("environment".to_string(), e.to_string()))?;
        for (name, a) in &self.algorithms {
            if let Some(why) = name_problem(name) {
                return Err((format!("algorithms.{name}"), format!("the algorithm name {name:?} {why}")));
            }
            if a.preset() == PresetName::Reference(ReferencePolicy::NearestWall)
                && !crate::reference::observes_position(&self.environment.scenario)
            {
                return Err((
                    format!("algorithms.{name}.preset"),
                    "nearest-wall reads the agent's position from its observation, which only simple_spread, simple_tag and guided_tag observations start with (after the velocity)".into(),
                ));
            }
            if a.preset() == PresetName::Reference(ReferencePolicy::Greedy)
                && !crate::reference::has_script(&self.environment.scenario)
            {
                return Err((
                    format!("algorithms.{name}.preset"),
                    "greedy has scripts for simple, simple_tag, simple_push and simple_adversary only, fully observed (no num_agent_neighbors or num_landmark_neighbors)".into(),
                ));
            }
            a.resolve().map_err(|(key, message)| (format!("algorithms.{name}.{key}"), message))?;
            if let Some(on) = a.stops_on().filter(|on| on.uses_layout()) {
                for i in 0..env.obs_dims().len() {
                    crate::learners::layout_stops(&env, i, on)
                        .map_err(|e| (format!("algorithms.{name}.overrides.stopping_points_on"), e.to_string()))?;
                }
            }
            // what only the environment's sizes decide (an observation too long for an RBF
            // grid, too many RBFs) fails here, not in every repeat of the run
            crate::learners::build_learner(a, &env, makrl_core::SeedTree::new(0))
                .map_err(|e| (format!("algorithms.{name}"), format!("cannot be built for this environment: {e}")))?;
        }
        // no done rule guarantees an end (an agent that never leaves the arena is never done)
        if self.environment.max_cycles.is_none() {
            return Err((
                "environment.max_cycles".into(),
                "a run needs a step cap: without one an episode whose agents are never done never ends (the paper's guided tag runs use 200)".into(),
            ));
        }
        Ok(())
    }
}

/// Most repeats a scenario file may ask for.
pub const MAX_REPEATS: usize = 100_000;
/// Most training, test or evaluation episodes per repeat.
pub const MAX_EPISODES: usize = 10_000_000;
/// Largest step cap.
pub const MAX_STEPS_PER_EPISODE: usize = 10_000_000;

/// Longest algorithm or scenario name.
pub const MAX_NAME_LEN: usize = 64;

/// Algorithm and scenario names become folder names under `--out`, so they are data, not
/// paths: 1 to [`MAX_NAME_LEN`] characters from `A–Z a–z 0–9 _ - .`, starting with a letter
/// or a digit (no separators, no `..`, nothing hidden, nothing that breaks a log line or a
/// Markdown table). `None` when `name` is one, else why not.
pub fn name_problem(name: &str) -> Option<String> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    if name.is_empty() {
        Some("is empty".into())
    } else if name.chars().count() > MAX_NAME_LEN {
        Some(format!("is longer than {MAX_NAME_LEN} characters"))
    } else if !name.starts_with(|c: char| c.is_ascii_alphanumeric()) {
        Some("must start with a letter or a digit".into())
    } else if let Some(c) = name.chars().find(|c| !allowed(*c)) {
        Some(format!("contains {c:?}; names may use only letters, digits, `_`, `-` and `.`"))
    } else if name.contains("..") {
        Some("contains `..`".into())
    } else {
        None
    }
}

/// Line (1-based) of a byte offset in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].bytes().filter(|b| *b == b'\n').count() + 1
}

/// Line of the dotted `key` (`algorithms.a.overrides.gamma`) in the TOML `text`, from the
/// parser's spans: the line of the deepest part of the path the file spells out (a key that
/// is missing, or set by default, points at its table).
fn key_line(text: &str, key: &str) -> Option<usize> {
    let doc = toml::de::DeTable::parse(text).ok()?;
    let mut table = doc.get_ref();
    let mut line = None;
    for part in key.split('.') {
        let Some((k, v)) = table.iter().find(|(k, _)| k.get_ref().as_ref() == part) else { break };
        line = Some(line_of(text, k.span().start));
        match v.get_ref() {
            toml::de::DeValue::Table(t) => table = t,
            _ => break,
        }
    }
    line
}

impl Scenario {
    /// Parse `text` as the scenario file `path`; errors name the file, the line and the key.
    pub fn parse(path: &Path, text: &str) -> Result<Self, RunnerError> {
        let file: ScenarioFile = toml::from_str(text).map_err(|e| RunnerError::Config {
            path: path.to_path_buf(),
            line: e.span().map(|s| line_of(text, s.start)),
            key: None,
            message: e.message().to_string(),
        })?;
        file.validate().map_err(|(key, message)| RunnerError::Config {
            path: path.to_path_buf(),
            line: key_line(text, &key),
            key: Some(key),
            message,
        })?;
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if let Some(why) = name_problem(&name) {
            return Err(RunnerError::Config {
                path: path.to_path_buf(),
                line: None,
                key: None,
                message: format!("the scenario name (the file's stem) {name:?} {why}; rename the file"),
            });
        }
        Ok(Self { path: path.to_path_buf(), name, file, quick: false })
    }

    /// Read and parse a scenario file.
    pub fn load(path: &Path) -> Result<Self, RunnerError> {
        // an unreadable scenario file is bad input (exit code 2), like a malformed one
        let text = std::fs::read_to_string(path).map_err(|e| RunnerError::Config {
            path: path.to_path_buf(),
            line: None,
            key: None,
            message: format!("cannot read the scenario file: {e}"),
        })?;
        Self::parse(path, &text)
    }

    /// A quick variant for smoke runs: at most 5 training and 5 test episodes, 2 repeats, and a
    /// 50-step cap; a learning curve, if the file asks for one, every 2 episodes with 2 greedy
    /// episodes a point. Its results are marked as a smoke run's, and are never written over a
    /// full run's.
    pub fn quick(mut self) -> Self {
        self.quick = true;
        let p = &mut self.file.protocol;
        p.train_episodes = p.train_episodes.min(5);
        p.test_episodes = p.test_episodes.min(5);
        p.repeats = p.repeats.min(2);
        if let Some(k) = p.eval_every.as_mut() {
            *k = (*k).min(2);
            p.eval_episodes = p.eval_episodes.min(2);
        }
        self.file.environment.max_cycles = Some(self.file.environment.max_cycles.unwrap_or(50).min(50));
        self
    }

    /// A stable hash of everything that determines an algorithm's results: the environment,
    /// the protocol, the algorithm entry and the learner parameters it resolves to (so that a
    /// changed preset recomputes too, not only a changed file).
    pub fn config_hash(&self, algorithm: &str) -> String {
        let entry = self.file.algorithms.get(algorithm);
        let resolved = entry.and_then(|a| a.resolve().ok());
        let key = serde_json::json!({
            "environment": self.file.environment,
            "protocol": self.file.protocol,
            "algorithm": entry,
            "name": algorithm,
            "parameters": resolved,
        })
        .to_string();
        format!("{:016x}", crate::fnv1a(key.as_bytes()))
    }
}
