//! Scenario files: `[environment]`, `[protocol]`, `[algorithms.<name>]` (unknown keys rejected).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use makrl_mpe::EnvConfig;
use serde::{Deserialize, Serialize};

use crate::RunnerError;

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

/// Which learner an algorithm entry runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LearnerKind {
    /// MAK-TD (crates/td).
    MakTd,
    /// MAK-SR (crates/sr).
    MakSr,
    /// DQN (crates/baselines).
    Dqn,
    /// DDPG (crates/baselines).
    Ddpg,
    /// MADDPG (crates/baselines).
    Maddpg,
    /// A fixed reference policy that never learns (`preset` names it: random, still,
    /// nearest-wall); the anchors of score normalisation and of the results report.
    Reference,
}

/// A named parameter set of a learner.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PresetName {
    /// Every paper-faithful choice (MAK-TD, MAK-SR).
    Faithful,
    /// Every principled choice (MAK-TD, MAK-SR).
    Principled,
    /// The principled choices with the paper's Kalman filters and UCB on their posterior
    /// (MAK-TD, MAK-SR: `principled_kalman()`).
    PrincipledKalman,
    /// The paper's baseline code lineage (DQN, DDPG, MADDPG).
    PaperLineage,
    /// The MADDPG paper's defaults (DQN, DDPG, MADDPG).
    OpenaiMaddpg,
    /// Uniformly random discrete actions (reference).
    Random,
    /// The no-op action at every step (reference).
    Still,
    /// Straight towards the nearest arena wall (reference; scenarios whose observation starts
    /// with the agent's velocity and position: simple_spread, simple_tag, guided_tag).
    NearestWall,
}

/// One `[algorithms.<name>]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgorithmConfig {
    /// The learner.
    pub learner: LearnerKind,
    /// Its preset.
    pub preset: PresetName,
    /// Single parameters changed from the preset (`[algorithms.<name>.overrides]`).
    #[serde(default, skip_serializing_if = "Overrides::is_empty")]
    pub overrides: Overrides,
}

/// Parameters an algorithm entry may change from its preset. Each applies to the learners named
/// in its doc; setting one a learner does not have is a config error naming the key.
/// Unset fields are not serialised, so adding an override changes the config hash and an
/// entry without overrides keeps the hash it had before overrides existed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overrides {
    /// Discount γ in [0, 1) (every learner).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f64>,
    /// Process noise Q_θ = q·I (MAK-TD, MAK-SR).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_theta: Option<f64>,
    /// Prior covariance P₀ = p₀·I (MAK-TD, MAK-SR).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub p0: Option<f64>,
    /// The MMAE candidate measurement-noise variances (MAK-TD, MAK-SR).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_candidates: Option<Vec<f64>>,
    /// RBFs per bank (MAK-TD, MAK-SR); with this or `rbf_width` the centres are random, also
    /// for a preset whose layout is a grid (the principled MAK-TD).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub n_rbf: Option<usize>,
    /// Input scale x̃ = scale · x before the RBFs (MAK-TD, MAK-SR; item 19).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub input_scale: Option<f64>,
    /// Initial RBF width: Σ₀ = rbf_width · d · I in the scaled inputs (MAK-TD, MAK-SR; item 16).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rbf_width: Option<f64>,
    /// RBFs on an additive grid instead of random centres (MAK-TD, MAK-SR):
    /// `{ per_axis = 4, range = 1.5, width = 1.0, group = 2 }` (`makrl_rbf::Layout::AdditiveGrid`;
    /// `width` defaults to 1, `group` to 2). Not together with `n_rbf` or `rbf_width`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rbf_grid: Option<GridOverride>,
    /// RGD step size of the centres (MAK-TD, MAK-SR).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rgd_lr_mu: Option<f64>,
    /// RGD step size of the widths (MAK-TD, MAK-SR).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rgd_lr_sigma: Option<f64>,
    /// The training action rule (MAK-TD, MAK-SR), e.g. `{ rule = "epsilon-greedy", ... }`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub action_rule: Option<makrl_core::ActionRule>,
    /// How MAK-TD estimates θ, or MAK-SR the successor matrix M: `{ kind = "kalman" }` (the
    /// paper's filters: Alg. 1 with MMAE over the R candidates; Alg. 2 l.13 with `r_m` or
    /// `sr_bank`) or `{ kind = "instrumental", r = 100.0 }` (the TD fixed point;
    /// `makrl_td::Estimator`, `makrl_sr::SrEstimator`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimator: Option<EstimatorOverride>,
    /// SR process noise Q_M = q_M·I (MAK-SR).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_m: Option<f64>,
    /// SR measurement noise R_M = r_M·I (MAK-SR).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_m: Option<f64>,
    /// Candidate r_M values of a merged SR bank (MAK-SR; item 25 P).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sr_bank: Option<Vec<f64>>,
    /// Adam step size (DQN, MADDPG; DDPG: both actor and critic).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lr: Option<f64>,
    /// Minibatch size (DQN, DDPG, MADDPG).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batch_size: Option<usize>,
    /// Replay capacity (DQN, DDPG, MADDPG).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay_capacity: Option<usize>,
    /// One update every this many steps (DQN, DDPG, MADDPG).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub update_every: Option<usize>,
    /// Soft target rate τ (DQN, DDPG, MADDPG).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tau: Option<f64>,
    /// Hidden layer widths of every network (DQN, DDPG, MADDPG).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hidden: Option<Vec<usize>>,
    /// Learning starts once the replay memory holds this many transitions (DQN, DDPG,
    /// MADDPG): the warm-up, to be scaled to the budget of a short run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learning_starts: Option<usize>,
}

/// The `estimator` override of MAK-TD and MAK-SR.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum EstimatorOverride {
    /// The Kalman update with MMAE over R (Alg. 1).
    Kalman,
    /// Recursive instrumental-variable least squares with noise `r`.
    Instrumental {
        /// Measurement noise.
        r: f64,
    },
}

/// The `rbf_grid` override: an additive grid of 2-D RBFs (see `makrl_rbf::Layout`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridOverride {
    /// Centres per axis.
    pub per_axis: usize,
    /// Half-width of the grid in (scaled) observation units.
    pub range: f64,
    /// Standard deviation in grid spacings.
    #[serde(default = "one")]
    pub width: f64,
    /// Observation components per group.
    #[serde(default = "two")]
    pub group: usize,
}

fn one() -> f64 {
    1.0
}

fn two() -> usize {
    2
}

impl Overrides {
    /// True when nothing is overridden.
    pub fn is_empty(&self) -> bool {
        self == &Self::default()
    }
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
        for (name, a) in &self.algorithms {
            let ok = match a.learner {
                LearnerKind::MakTd | LearnerKind::MakSr => {
                    matches!(a.preset, PresetName::Faithful | PresetName::Principled | PresetName::PrincipledKalman)
                }
                LearnerKind::Reference => {
                    matches!(a.preset, PresetName::Random | PresetName::Still | PresetName::NearestWall)
                }
                _ => matches!(a.preset, PresetName::PaperLineage | PresetName::OpenaiMaddpg),
            };
            if !ok {
                return Err((
                    format!("algorithms.{name}.preset"),
                    format!(
                        "{:?} has no preset {:?} (MAK-* take faithful / principled / principled-kalman; DQN, DDPG, MADDPG take paper-lineage / openai-maddpg; reference takes random / still / nearest-wall)",
                        a.learner, a.preset
                    ),
                ));
            }
            if a.preset == PresetName::NearestWall && !crate::reference::observes_position(&self.environment.scenario) {
                return Err((
                    format!("algorithms.{name}.preset"),
                    "nearest-wall reads the agent's position from its observation, which only simple_spread, simple_tag and guided_tag observations start with (after the velocity)".into(),
                ));
            }
            crate::learners::resolve_params(a)
                .map_err(|(key, message)| (format!("algorithms.{name}.{key}"), message))?;
        }
        Ok(())
    }
}

/// Line (1-based) of a byte offset in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].bytes().filter(|b| *b == b'\n').count() + 1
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
        file.validate().map_err(|(key, message)| {
            let line = text.lines().position(|l| {
                let last = key.rsplit('.').next().unwrap_or(&key);
                l.trim_start().starts_with(last)
                    || l.contains(&format!(" {last} ="))
                    || l.contains(&format!("{{{last} ="))
                    || l.contains(&format!("[{key}]"))
            });
            RunnerError::Config { path: path.to_path_buf(), line: line.map(|l| l + 1), key: Some(key), message }
        })?;
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scenario".into());
        Ok(Self { path: path.to_path_buf(), name, file, quick: false })
    }

    /// Read and parse a scenario file.
    pub fn load(path: &Path) -> Result<Self, RunnerError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| RunnerError::Io { path: path.to_path_buf(), source: e })?;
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
        let resolved = entry.map(|a| format!("{:?}", crate::learners::resolve_params(a)));
        let key = serde_json::json!({
            "environment": self.file.environment,
            "protocol": self.file.protocol,
            "algorithm": entry,
            "name": algorithm,
            "parameters": resolved,
        })
        .to_string();
        let h =
            key.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3));
        format!("{h:016x}")
    }
}
