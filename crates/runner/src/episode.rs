//! The episode loop and its per-episode records.

use makrl_core::{Action, JointTransition, Lookahead, LookaheadError, Mode, MultiAgentLearner, Peek, StepDiagnostics};
use makrl_mpe::{Env, MpeAction, WorldState};
use serde::{Deserialize, Serialize};

/// Per-episode, per-agent numbers (ambiguities.md item 39: each quantity separately).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Steps of the episode (Table 3).
    pub steps: usize,
    /// Per agent: the sum of rewards, including the done penalty.
    pub returns: Vec<f64>,
    /// Per agent: the per-step average reward (Table 2's definition).
    pub reward_per_step: Vec<f64>,
    /// Per agent: the mean of the loss the learner reports (Table 1), over the steps that had one.
    pub loss: Vec<Option<f64>>,
    /// Per agent: mean squared TD error, where defined.
    pub td_sq_error: Vec<Option<f64>>,
    /// Per agent: mean SR feature-prediction error ‖φ − Mg‖²/L (MAK-SR).
    pub sr_feature_sq_error: Vec<Option<f64>>,
    /// Per agent: other-team overlaps summed over the steps (the fork's statistic).
    pub collisions: Vec<u64>,
    /// Per agent: ties of the paper's action rule in this episode.
    pub ties: Vec<u64>,
    /// Per agent: the MMAE weights over the R candidates at the episode's end (MAK-*; training
    /// episodes only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mmae_weights: Vec<Option<Vec<f64>>>,
    /// Per agent: mean squared reward-prediction error (φ(s,a)ᵀθ − r)², θ before the step's
    /// update (MAK-TD, MAK-SR; training episodes).
    #[serde(default)]
    pub reward_prediction_sq_error: Vec<Option<f64>>,
    /// Per agent: `[alive, total]` RBFs, alive meaning above 1e-12 at one or more states the
    /// episode visited (MAK-TD, MAK-SR; `makrl_core::FeatureUsage`).
    #[serde(default)]
    pub features_alive: Vec<Option<[usize; 2]>>,
    /// Per agent: instrumental steps skipped for a non-positive denominator r + hᵀPz
    /// (`makrl_kalman::SKIPPED_STEP_DIAGNOSTIC`; written only when one was).
    /// Empty when none was.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub skipped_steps: Vec<u64>,
}

/// The greedy performance of a repeat's learner at one point of its training (a point of a
/// learning curve): the mean over `Protocol::eval_episodes` test-mode episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalPoint {
    /// Training episodes finished before this point.
    pub train_episodes: usize,
    /// Training environment steps taken before this point.
    pub env_steps: u64,
    /// Per agent: mean return of the greedy episodes.
    pub returns: Vec<f64>,
    /// Per agent: mean per-step reward of the greedy episodes.
    pub reward_per_step: Vec<f64>,
    /// Mean steps of the greedy episodes.
    pub steps: f64,
}

/// Everything one repeat of one algorithm produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RepeatResult {
    /// The scenario's name.
    pub scenario: String,
    /// The algorithm's name.
    pub algorithm: String,
    /// The repeat index.
    pub repeat: usize,
    /// The 64-bit seed of the repeat's stream root.
    pub seed: u64,
    /// The config hash the result belongs to.
    pub config_hash: String,
    /// Training episodes.
    pub train: Vec<EpisodeRecord>,
    /// Test episodes.
    pub test: Vec<EpisodeRecord>,
    /// Bytes of learner state per agent at the end.
    pub memory_bytes: Vec<usize>,
    /// The learning curve: greedy evaluations before, during and after training (empty
    /// unless the protocol sets `eval_every`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub evaluations: Vec<EvalPoint>,
    /// Per agent: whether the agent is an adversary (a team of its own where teams compete).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub adversary: Vec<bool>,
    /// Whether this is a `--quick` smoke run's result (never written over a full run's).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub quick: bool,
    /// FNV-1a 64 of the result's compact JSON with this field empty ([`RepeatResult::sealed`]):
    /// a file whose content was edited, copied or damaged no longer matches it.
    #[serde(default)]
    pub checksum: String,
}

impl RepeatResult {
    /// The checksum of everything but the checksum.
    fn payload_checksum(&self) -> String {
        let mut unsealed = self.clone();
        unsealed.checksum.clear();
        let json = serde_json::to_vec(&unsealed).unwrap_or_default();
        format!("{:016x}", crate::fnv1a(&json))
    }

    /// The result with its checksum set.
    pub fn sealed(mut self) -> Self {
        self.checksum = self.payload_checksum();
        self
    }

    /// Why this result does not belong at (scenario, algorithm, repeat) with config hash
    /// `hash`, or does not match its checksum; `None` when it does.
    pub fn mismatch(&self, scenario: &str, algorithm: &str, repeat: usize, hash: &str) -> Option<String> {
        if self.checksum != self.payload_checksum() {
            return Some("its content does not match its checksum (edited or damaged)".into());
        }
        for (what, found, expected) in [
            ("scenario", self.scenario.as_str(), scenario),
            ("algorithm", self.algorithm.as_str(), algorithm),
            ("config hash", self.config_hash.as_str(), hash),
        ] {
            if found != expected {
                return Some(format!("it records {what} {found:?}, not {expected:?}"));
            }
        }
        (self.repeat != repeat).then(|| format!("it records repeat {}, not {repeat}", self.repeat))
    }
}

/// A learner's action as an MPE action. Continuous actors output [−1, 1]⁵ (tanh); the legacy
/// core takes those values as they are, mpe2's modern core takes [0, 1]⁵, so there each
/// component is mapped affinely, x ↦ (x + 1)/2, and clamped.
fn to_mpe(a: &Action, unit_box: bool) -> MpeAction {
    match a {
        Action::Discrete(i) => MpeAction::Discrete(*i),
        Action::Continuous(v) => {
            let mut out = [0.0; 5];
            for (o, x) in out.iter_mut().zip(v.as_slice()) {
                *o = if unit_box { (0.5 * (x + 1.0)).clamp(0.0, 1.0) } else { *x };
            }
            MpeAction::Vector(out)
        }
    }
}

/// Whether the environment's continuous actions live in [0, 1] (mpe2's core).
fn unit_box(env: &Env) -> bool {
    env.config().core == makrl_mpe::Core::Modern
}

/// The one-step lookahead of item 1 F: a clone of the environment, the other agents held at
/// their previous actions (no-op at an episode's first step).
struct CloneLookahead<'a> {
    env: &'a Env,
    previous: &'a [MpeAction],
}

impl Lookahead for CloneLookahead<'_> {
    fn peek(&mut self, agent: usize, action: &Action, next: &mut [f64]) -> Result<Peek, LookaheadError> {
        let mut sim = self.env.clone();
        let mut joint = self.previous.to_vec();
        joint[agent] = to_mpe(action, unit_box(self.env));
        let out = sim.step(&joint).map_err(|e| LookaheadError::Step(e.to_string()))?;
        next.copy_from_slice(&out.observations[agent]);
        Ok(Peek { reward: out.rewards[agent], done: out.terminations[agent] })
    }
}

/// Running means of optional per-step numbers.
#[derive(Default, Clone, Copy)]
struct Mean {
    sum: f64,
    n: u64,
}

impl Mean {
    fn add(&mut self, v: Option<f64>) {
        if let Some(x) = v {
            self.sum += x;
            self.n += 1;
        }
    }
    fn get(self) -> Option<f64> {
        (self.n > 0).then(|| self.sum / self.n as f64)
    }
}

/// Run one episode: every agent acts on its local observation, one environment step per joint
/// action, until any agent is done or the step cap is hit; the learner learns in `Mode::Train`.
/// With `frames`, the world state after the reset and after every step is appended to it.
pub fn run_episode(
    env: &mut Env,
    learner: &mut dyn MultiAgentLearner,
    mode: Mode,
    mut frames: Option<&mut Vec<WorldState>>,
) -> Result<EpisodeRecord, (Option<makrl_core::LearnerError>, Option<makrl_mpe::MpeError>)> {
    let n = env.num_agents();
    let mut obs = env.reset(None).to_vec();
    if let Some(f) = frames.as_deref_mut() {
        f.push(env.state().clone());
    }
    let mut previous = vec![MpeAction::Discrete(0); n];
    let mut actions = vec![Action::Discrete(0); n];
    let mut diag = vec![StepDiagnostics::default(); n];
    let (mut returns, mut collisions, mut ties) = (vec![0.0; n], vec![0u64; n], vec![0u64; n]);
    let mut skipped_steps = vec![0u64; n];
    let (mut loss, mut td, mut sr) = (vec![Mean::default(); n], vec![Mean::default(); n], vec![Mean::default(); n]);
    let mut reward_prediction = vec![Mean::default(); n];
    learner.begin_episode(mode);
    let mut steps = 0;
    loop {
        {
            let mut la = CloneLookahead { env, previous: &previous };
            learner.act(&obs, mode, Some(&mut la), &mut actions).map_err(|e| (Some(e), None))?;
        }
        let joint: Vec<MpeAction> = actions.iter().map(|a| to_mpe(a, unit_box(env))).collect();
        let out = env.step(&joint).map_err(|e| (None, Some(e)))?;
        let (next, rewards, terminals, over) =
            (out.observations.to_vec(), out.rewards.to_vec(), out.terminations.to_vec(), out.episode_over);
        steps += 1;
        if let Some(f) = frames.as_deref_mut() {
            f.push(env.state().clone());
        }
        for i in 0..n {
            returns[i] += rewards[i];
            collisions[i] += u64::from(env.collisions()[i]);
        }
        if mode == Mode::Train {
            diag.fill(StepDiagnostics::default());
            let t = JointTransition {
                observations: &obs,
                actions: &actions,
                rewards: &rewards,
                next_observations: &next,
                terminals: &terminals,
                episode_end: over,
            };
            learner.learn(&t, &mut diag).map_err(|e| (Some(e), None))?;
            for i in 0..n {
                loss[i].add(diag[i].loss);
                td[i].add(diag[i].td_sq_error);
                sr[i].add(diag[i].named.get(makrl_sr::SR_FEATURE_SQ_ERROR));
                reward_prediction[i].add(diag[i].reward_prediction_sq_error);
                ties[i] += u64::from(diag[i].action_tie == Some(true));
                skipped_steps[i] += u64::from(diag[i].named.get(makrl_kalman::SKIPPED_STEP_DIAGNOSTIC).is_some());
            }
        }
        previous = joint;
        obs = next;
        if over {
            break;
        }
    }
    let weights = |i| learner.named_vector(i, makrl_mmae::WEIGHTS_DIAGNOSTIC);
    let mmae_weights = if mode == Mode::Train && (0..n).any(|i| weights(i).is_some()) {
        (0..n).map(|i| weights(i).map(<[f64]>::to_vec)).collect()
    } else {
        Vec::new()
    };
    Ok(EpisodeRecord {
        mmae_weights,
        reward_prediction_sq_error: reward_prediction.iter().map(|m| m.get()).collect(),
        features_alive: (0..n).map(|i| learner.feature_usage(i).map(|u| [u.alive, u.total])).collect(),
        steps,
        reward_per_step: returns.iter().map(|r| r / steps as f64).collect(),
        returns,
        loss: loss.iter().map(|m| m.get()).collect(),
        td_sq_error: td.iter().map(|m| m.get()).collect(),
        sr_feature_sq_error: sr.iter().map(|m| m.get()).collect(),
        collisions,
        ties,
        skipped_steps: if skipped_steps.iter().all(|k| *k == 0) { Vec::new() } else { skipped_steps },
    })
}

/// Where a repeat's side outputs go. None of them changes the repeat's result.
#[derive(Clone, Copy, Debug, Default)]
pub struct RepeatOutputs<'a> {
    /// Append one JSON line per episode and per learning-curve point to this file (created or
    /// emptied when the repeat starts), each line written through at once, so that `tail -f`
    /// follows the run and a crash keeps every line written before it.
    pub metrics: Option<&'a std::path::Path>,
    /// Write TensorBoard scalars to a new event file in this folder (older makrl event files
    /// there, of an earlier attempt at the repeat, are removed when it starts).
    pub tensorboard: Option<&'a std::path::Path>,
    /// Save the agents, as training left them, to this file; see [`RepeatOutputs::save_every`].
    pub agents: Option<&'a std::path::Path>,
    /// With [`RepeatOutputs::agents`], also save them every this many training episodes, beside
    /// it as `<stem>.episode_<k>.agents` (k training episodes behind them, five digits).
    pub save_every: Option<usize>,
}

/// One line of a repeat's metrics file (`repeat_<r>.metrics.jsonl`): a training or test
/// episode (its [`EpisodeRecord`] fields, flattened, and the MMAE weights' entropy) or a point
/// of the learning curve (an [`EvalPoint`]'s fields).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "phase", rename_all = "kebab-case")]
pub enum MetricsLine {
    /// A training episode.
    Train {
        /// Its index among the training episodes.
        episode: usize,
        /// Training environment steps up to and including it.
        env_steps: u64,
        /// Per agent: the entropy −Σ w ln w of the MMAE weights at its end (MAK-*).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        mmae_entropy: Vec<Option<f64>>,
        /// The episode's record.
        #[serde(flatten)]
        record: EpisodeRecord,
    },
    /// A greedy evaluation (a point of the learning curve).
    Evaluation(EvalPoint),
    /// A test episode.
    Test {
        /// Its index among the test episodes.
        episode: usize,
        /// The episode's record.
        #[serde(flatten)]
        record: EpisodeRecord,
    },
}

/// The entropy −Σ w ln w (in nats) of each agent's MMAE weights in `record`.
pub(crate) fn mmae_entropy(record: &EpisodeRecord) -> Vec<Option<f64>> {
    record
        .mmae_weights
        .iter()
        .map(|w| w.as_ref().map(|w| -w.iter().filter(|x| **x > 0.0).map(|x| x * x.ln()).sum::<f64>()))
        .collect()
}

/// The open side outputs of a running repeat.
struct Sinks<'a> {
    outputs: RepeatOutputs<'a>,
    metrics: Option<std::fs::File>,
    events: Option<crate::tensorboard::EventWriter>,
}

impl<'a> Sinks<'a> {
    fn open(outputs: RepeatOutputs<'a>) -> Result<Self, crate::RunnerError> {
        fn io(path: &std::path::Path) -> impl Fn(std::io::Error) -> crate::RunnerError + '_ {
            move |source| crate::RunnerError::Io { path: path.to_path_buf(), source }
        }
        let metrics = match outputs.metrics {
            Some(path) => {
                if let Some(dir) = path.parent() {
                    std::fs::create_dir_all(dir).map_err(io(dir))?;
                }
                Some(std::fs::File::create(path).map_err(io(path))?)
            }
            None => None,
        };
        let events = match outputs.tensorboard {
            Some(dir) => {
                // an earlier attempt at this repeat (one that crashed) left its own file
                if let Ok(entries) = std::fs::read_dir(dir) {
                    for e in entries.flatten() {
                        let name = e.file_name().to_string_lossy().into_owned();
                        if name.starts_with("events.out.tfevents.") && name.contains(".makrl.") {
                            let _ = std::fs::remove_file(e.path());
                        }
                    }
                }
                Some(crate::tensorboard::EventWriter::create(dir).map_err(io(dir))?)
            }
            None => None,
        };
        // an earlier attempt's agents belong to its result, not to this one
        if let Some(beside) = outputs.agents.or(outputs.metrics) {
            remove_saved_agents(beside);
        }
        Ok(Self { outputs, metrics, events })
    }

    fn line(&mut self, line: &MetricsLine) -> Result<(), crate::RunnerError> {
        use std::io::Write;
        let (Some(file), Some(path)) = (self.metrics.as_mut(), self.outputs.metrics) else { return Ok(()) };
        let mut text = serde_json::to_string(line).map_err(|e| crate::RunnerError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e.to_string()),
        })?;
        text.push('\n');
        file.write_all(text.as_bytes()).map_err(|source| crate::RunnerError::Io { path: path.to_path_buf(), source })
    }

    fn scalars(&mut self, step: u64, scalars: &[(String, f64)]) -> Result<(), crate::RunnerError> {
        let Some(w) = self.events.as_mut() else { return Ok(()) };
        let tagged: Vec<(&str, f32)> = scalars.iter().map(|(t, v)| (t.as_str(), *v as f32)).collect();
        let path = w.path().to_path_buf();
        w.scalars(i64::try_from(step).unwrap_or(i64::MAX), &tagged)
            .map_err(|source| crate::RunnerError::Io { path, source })
    }

    fn episode(&mut self, line: MetricsLine) -> Result<(), crate::RunnerError> {
        if self.events.is_some() {
            let (prefix, step, record, entropy) = match &line {
                MetricsLine::Train { env_steps, record, mmae_entropy, .. } => {
                    ("train", *env_steps, record, mmae_entropy.as_slice())
                }
                MetricsLine::Test { episode, record } => ("test", *episode as u64, record, &[][..]),
                MetricsLine::Evaluation(p) => {
                    let mut v: Vec<(String, f64)> =
                        p.returns.iter().enumerate().map(|(i, r)| (format!("eval/return/agent_{i}"), *r)).collect();
                    v.push(("eval/steps".into(), p.steps));
                    let step = p.env_steps;
                    self.scalars(step, &v)?;
                    return self.line(&line);
                }
            };
            let mut v = vec![(format!("{prefix}/steps"), record.steps as f64)];
            for (i, r) in record.returns.iter().enumerate() {
                v.push((format!("{prefix}/return/agent_{i}"), *r));
            }
            let per_agent = [("loss", &record.loss), ("td_sq_error", &record.td_sq_error)];
            for (name, values) in per_agent {
                for (i, x) in values.iter().enumerate() {
                    if let Some(x) = x {
                        v.push((format!("{prefix}/{name}/agent_{i}"), *x));
                    }
                }
            }
            for (i, h) in entropy.iter().enumerate() {
                if let Some(h) = h {
                    v.push((format!("{prefix}/mmae_entropy/agent_{i}"), *h));
                }
            }
            self.scalars(step, &v)?;
        }
        self.line(&line)
    }

    /// Save `learner`'s agents to `path` atomically.
    fn save(
        &self,
        path: &std::path::Path,
        learner: &crate::Learners,
        meta: crate::AgentsFile,
    ) -> Result<(), crate::RunnerError> {
        let bytes = meta
            .encode(learner)
            .map_err(|e| crate::RunnerError::Agents { path: path.to_path_buf(), message: e.to_string() })?;
        crate::write_atomic(path, &bytes)
    }
}

/// Remove the saved agents (`repeat_<r>.agents`, `repeat_<r>.episode_<k>.agents`) of the repeat
/// whose agents or metrics file is `beside`: a repeat that starts again replaces its result, and
/// agents of the replaced run would no longer belong to it.
fn remove_saved_agents(beside: &std::path::Path) {
    let Some(name) = beside.file_name().map(|n| n.to_string_lossy().into_owned()) else { return };
    let Some(stem) = name.split('.').next().filter(|s| s.starts_with("repeat_")) else { return };
    let Some(dir) = beside.parent() else { return };
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        if file.starts_with(&format!("{stem}.")) && file.ends_with(".agents") {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Where the agents of a repeat are saved every `every` episodes: `<stem>.episode_<k>.agents`.
pub fn checkpoint_path(agents: &std::path::Path, train_episodes: usize) -> std::path::PathBuf {
    let stem = agents.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let stem = stem.strip_suffix(".agents").unwrap_or(&stem);
    agents.with_file_name(format!("{stem}.episode_{train_episodes:05}.agents"))
}

/// One repeat of one algorithm on one scenario: training, then testing.
pub fn run_repeat(
    scenario: &crate::Scenario,
    algorithm: &str,
    repeat: usize,
) -> Result<RepeatResult, crate::RunnerError> {
    run_repeat_observed(scenario, algorithm, repeat, &|_| {})
}

/// [`run_repeat`], calling `on_episode(k)` after each of its episodes (training episodes
/// `0..train`, then test episodes), e.g. for a progress bar. The result does not depend on it.
pub fn run_repeat_observed(
    scenario: &crate::Scenario,
    algorithm: &str,
    repeat: usize,
    on_episode: &(dyn Fn(usize) + Sync),
) -> Result<RepeatResult, crate::RunnerError> {
    drive(scenario, algorithm, repeat, on_episode, None, RepeatOutputs::default()).map(|(r, _)| r)
}

/// [`run_repeat_observed`] with side outputs: a metrics file, TensorBoard scalars, saved
/// agents. The result is the same as without them.
pub fn run_repeat_with_outputs(
    scenario: &crate::Scenario,
    algorithm: &str,
    repeat: usize,
    on_episode: &(dyn Fn(usize) + Sync),
    outputs: RepeatOutputs<'_>,
) -> Result<RepeatResult, crate::RunnerError> {
    drive(scenario, algorithm, repeat, on_episode, None, outputs).map(|(r, _)| r)
}

/// The states of one episode of one repeat (training episodes first, then test), replayed
/// from the repeat's seed, and the environment whose bodies they belong to.
pub fn episode_states(
    scenario: &crate::Scenario,
    algorithm: &str,
    repeat: usize,
    episode: usize,
) -> Result<(Env, Vec<WorldState>), crate::RunnerError> {
    let p = &scenario.file.protocol;
    if repeat >= p.repeats {
        return Err(crate::RunnerError::Argument {
            argument: "repeat".into(),
            message: format!(
                "{repeat} is past the last repeat (the protocol runs {} repeats, 0 to {})",
                p.repeats,
                p.repeats - 1
            ),
        });
    }
    let total = p.train_episodes + p.test_episodes;
    if episode >= total {
        return Err(crate::RunnerError::Argument {
            argument: "episode".into(),
            message: format!(
                "{episode} is past the last episode ({} training + {} test)",
                p.train_episodes, p.test_episodes
            ),
        });
    }
    let (_, frames) = drive(scenario, algorithm, repeat, &|_| {}, Some(episode), RepeatOutputs::default())?;
    let env = Env::new(scenario.file.environment.clone()).map_err(|source| crate::RunnerError::Env {
        algorithm: algorithm.to_string(),
        repeat,
        source,
    })?;
    Ok((env, frames))
}

/// SVG frames of one episode of one repeat, each with the trail so far and a caption.
pub fn render_episode(
    scenario: &crate::Scenario,
    algorithm: &str,
    repeat: usize,
    episode: usize,
) -> Result<Vec<String>, crate::RunnerError> {
    let (env, frames) = episode_states(scenario, algorithm, repeat, episode)?;
    let phase = if episode < scenario.file.protocol.train_episodes { "training" } else { "test" };
    Ok(frames_svg(
        &env,
        &frames,
        &format!("{} · {algorithm} · repeat {repeat} · {phase} episode {episode}", scenario.name),
    ))
}

/// SVG frames of the states `frames` of `env`, each with the trail so far and the caption
/// `<caption> · step <k>`.
pub fn frames_svg(env: &Env, frames: &[WorldState], caption: &str) -> Vec<String> {
    (0..frames.len())
        .map(|k| {
            let caption = format!("{caption} · step {k}");
            makrl_mpe::render::render_svg(env.world(), &frames[k], &frames[..k], Some(&caption), Default::default())
        })
        .collect()
}

/// An animated GIF (10 frames per second, `size × size` pixels) of one episode of one repeat
/// ([`frames_gif`]).
pub fn render_episode_gif(
    scenario: &crate::Scenario,
    algorithm: &str,
    repeat: usize,
    episode: usize,
    size: u16,
) -> Result<Vec<u8>, crate::RunnerError> {
    check_gif_size(size)?;
    let (env, frames) = episode_states(scenario, algorithm, repeat, episode)?;
    frames_gif(&env, &frames, size)
}

/// Largest GIF side, in pixels (a frame is kept in memory for every state of the episode).
pub const MAX_GIF_SIZE: u16 = 2048;

/// Refuse a GIF side below 16 or above [`MAX_GIF_SIZE`] pixels (an argument error naming
/// `size`).
pub fn check_gif_size(size: u16) -> Result<(), crate::RunnerError> {
    if !(16..=MAX_GIF_SIZE).contains(&size) {
        return Err(crate::RunnerError::Argument {
            argument: "size".into(),
            message: format!("{size} pixels: between 16 and {MAX_GIF_SIZE}"),
        });
    }
    Ok(())
}

/// An animated GIF (10 frames per second, `size × size` pixels) of the states `frames` of
/// `env`, in the look of mpe2's renderer ([`makrl_mpe::render::render_rgb`], its camera fitted
/// per frame and its radii rescaled against the first frame). Landmarks parked at
/// (−999, −999), collect_treasure's picked-up treasures, are hidden.
pub fn frames_gif(env: &Env, frames: &[WorldState], size: u16) -> Result<Vec<u8>, crate::RunnerError> {
    check_gif_size(size)?;
    let first = frames
        .first()
        .map_or(1.0, |st| makrl_mpe::render::camera_range(st.agents.iter().chain(&st.landmarks).map(|e| e.p_pos)));
    let rgb: Vec<Vec<u8>> = frames
        .iter()
        .map(|st| {
            let visible: Vec<bool> = st.landmarks.iter().map(|l| l.p_pos != [-999.0, -999.0]).collect();
            makrl_mpe::render::render_rgb(
                env.world(),
                st,
                Some(&visible),
                Some(first),
                u32::from(size),
                u32::from(size),
            )
        })
        .collect();
    makrl_mpe::render::encode_gif(&rgb, size, size, 10)
        .map_err(|message| crate::RunnerError::Argument { argument: "gif".into(), message })
}

/// The repeat's loop; with `record = Some(k)` it stops after episode k and returns its states.
fn drive(
    scenario: &crate::Scenario,
    algorithm: &str,
    repeat: usize,
    on_episode: &(dyn Fn(usize) + Sync),
    record: Option<usize>,
    outputs: RepeatOutputs<'_>,
) -> Result<(RepeatResult, Vec<WorldState>), crate::RunnerError> {
    use makrl_core::SeedTree;
    let file = &scenario.file;
    let cfg = file.algorithms.get(algorithm).ok_or_else(|| crate::RunnerError::Config {
        path: scenario.path.clone(),
        line: None,
        key: Some(format!("algorithms.{algorithm}")),
        message: format!(
            "no such algorithm (the file has: {})",
            file.algorithms.keys().cloned().collect::<Vec<_>>().join(", ")
        ),
    })?;
    // every stream derives from (base seed, scenario, algorithm, repeat) only
    let root = SeedTree::new(file.protocol.base_seed).child(&scenario.name).child(algorithm).index(repeat as u64);
    let learner_err = |source| crate::RunnerError::Learner { algorithm: algorithm.to_string(), repeat, source };
    let env_err = |source| crate::RunnerError::Env { algorithm: algorithm.to_string(), repeat, source };
    let mut env = Env::new(file.environment.clone()).map_err(env_err)?;
    let mut learner = crate::build_learner(cfg, &env, root.child("learner")).map_err(learner_err)?;
    env.reset(Some(root.child("environment").seed_u64()));
    let mut frames = Vec::new();
    let (mut train, mut test) = (Vec::new(), Vec::new());
    let p = &file.protocol;
    // the learning curve's greedy episodes: an environment and a seed stream of their own,
    // the same starting states at every point
    let mut evaluations = Vec::new();
    let eval_seed = root.child("evaluation").seed_u64();
    let mut eval_env = match (p.eval_every, record) {
        (Some(_), None) => Some(Env::new(file.environment.clone()).map_err(env_err)?),
        _ => None,
    };
    let mut env_steps = 0u64;
    let mut sinks = Sinks::open(outputs)?;
    let base_meta = crate::AgentsFile::describe(&env, &learner);
    let describe = |done: usize, env_steps: u64| crate::AgentsFile {
        scenario: scenario.name.clone(),
        algorithm: algorithm.to_string(),
        repeat,
        config_hash: scenario.config_hash(algorithm),
        train_episodes: done,
        env_steps,
        evaluation_seed: eval_seed,
        ..base_meta.clone()
    };
    let mut evaluate = |learner: &mut dyn MultiAgentLearner, done: usize, env_steps: u64| {
        let Some(eval_env) = eval_env.as_mut() else { return Ok(None) };
        let due = p.eval_every.is_some_and(|k| done % k == 0) || done == p.train_episodes;
        if !due {
            return Ok(None);
        }
        eval_env.reset(Some(eval_seed));
        let n = eval_env.num_agents();
        let (mut returns, mut per_step, mut steps) = (vec![0.0; n], vec![0.0; n], 0.0);
        for _ in 0..p.eval_episodes {
            let rec = run_episode(eval_env, learner, Mode::Test, None)?;
            for i in 0..n {
                returns[i] += rec.returns[i] / p.eval_episodes as f64;
                per_step[i] += rec.reward_per_step[i] / p.eval_episodes as f64;
            }
            steps += rec.steps as f64 / p.eval_episodes as f64;
        }
        let point = EvalPoint { train_episodes: done, env_steps, returns, reward_per_step: per_step, steps };
        evaluations.push(point.clone());
        Ok(Some(point))
    };
    let failure = |(l, e): (Option<makrl_core::LearnerError>, Option<makrl_mpe::MpeError>)| match (l, e) {
        (Some(l), _) => learner_err(l),
        (None, Some(e)) => env_err(e),
        (None, None) => learner_err(makrl_core::LearnerError::Unsupported("unknown failure".into())),
    };
    if let Some(point) = evaluate(&mut learner, 0, 0).map_err(failure)? {
        sinks.episode(MetricsLine::Evaluation(point))?;
    }
    // without training, the agents are saved as built (before the test episodes, as always)
    if let (Some(path), 0) = (outputs.agents, p.train_episodes) {
        sinks.save(path, &learner, describe(0, 0))?;
    }
    for k in 0..p.train_episodes + p.test_episodes {
        let mode = if k < p.train_episodes { Mode::Train } else { Mode::Test };
        let watch = (record == Some(k)).then_some(&mut frames);
        let rec = run_episode(&mut env, &mut learner, mode, watch).map_err(failure)?;
        if mode == Mode::Train {
            env_steps += rec.steps as u64;
            let line =
                MetricsLine::Train { episode: k, env_steps, mmae_entropy: mmae_entropy(&rec), record: rec.clone() };
            train.push(rec);
            sinks.episode(line)?;
            if let Some(point) = evaluate(&mut learner, k + 1, env_steps).map_err(failure)? {
                sinks.episode(MetricsLine::Evaluation(point))?;
            }
            if let Some(path) = outputs.agents {
                let done = k + 1;
                if outputs.save_every.is_some_and(|every| every > 0 && done % every == 0 && done < p.train_episodes) {
                    sinks.save(&checkpoint_path(path, done), &learner, describe(done, env_steps))?;
                }
                if done == p.train_episodes {
                    sinks.save(path, &learner, describe(done, env_steps))?;
                }
            }
        } else {
            sinks.episode(MetricsLine::Test { episode: k - p.train_episodes, record: rec.clone() })?;
            test.push(rec)
        }
        on_episode(k);
        if record == Some(k) {
            break;
        }
    }
    let result = RepeatResult {
        scenario: scenario.name.clone(),
        algorithm: algorithm.to_string(),
        repeat,
        seed: root.seed_u64(),
        config_hash: scenario.config_hash(algorithm),
        train,
        test,
        memory_bytes: (0..env.num_agents()).map(|i| learner.memory_bytes(i)).collect(),
        evaluations,
        adversary: (0..env.num_agents()).map(|i| env.is_adversary(i)).collect(),
        quick: scenario.quick,
        checksum: String::new(),
    }
    .sealed();
    Ok((result, frames))
}
