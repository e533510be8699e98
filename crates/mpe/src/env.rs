//! The environment in the PettingZoo Parallel shape (mpe.md §4, mpe-legacy.md §4, §6).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::rng::{Mt19937, NumpyPcg64, ResetRng};
use crate::scenario::{Built, EpisodeDraws, Kind, Scenario, push_color_for_goal};
use crate::world::{Integrator, Physics, World, WorldState};

/// Which reference package the environment reproduces.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Core {
    /// mpe2 1.1.1 / PettingZoo 1.24.3 `*_v3`: modern integrator, integer actions 1 = −x,
    /// 2 = +x, 3 = −y, 4 = +y, continuous Box(0, 1, 5) with u = (a2 − a1, a4 − a3), names
    /// `adversary_0` / `agent_0`, numpy PCG64 resets, 25-step episodes by default.
    #[default]
    Modern,
    /// The original openai core and the paper's fork: legacy integrator, real 5-vector actions
    /// with u = (a1 − a2, a3 − a4), integer actions as one-hot indices in that order
    /// (1 = +x, 2 = −x, 3 = +y, 4 = −y), names `agent 0`, MT19937 resets, no step limit.
    Legacy,
}

/// When an agent is `done` (terminated).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "rule", deny_unknown_fields)]
pub enum DoneRule {
    /// Never (mpe2 default).
    Never,
    /// When |x| > bound or |y| > bound after the step (the guided scenarios, bound 1).
    ArenaExit {
        /// The half-width of the arena.
        bound: f64,
    },
}

/// Environment configuration. Build one with [`EnvConfig::mpe2`] or [`EnvConfig::legacy`]
/// and adjust fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    /// The scenario.
    pub scenario: Scenario,
    /// Reference semantics (actions, names, resets, default integrator).
    #[serde(default)]
    pub core: Core,
    /// Integration order; `None` follows the core.
    #[serde(default)]
    pub integrator: Option<Integrator>,
    /// Time step (0.1; ambiguities.md item 34).
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Truncate after this many steps (mpe2: 25; the paper's code: none).
    #[serde(default)]
    pub max_cycles: Option<usize>,
    /// Done rule; `None` follows the scenario (arena exit for the guided ones).
    #[serde(default)]
    pub done_rule: Option<DoneRule>,
    /// Added to the reward of every agent whose own done flag is set (the paper: −50).
    #[serde(default)]
    pub done_penalty: f64,
    /// End the episode at the first step where any agent is done (the paper's loop). With
    /// `false` the environment keeps stepping and done can return to false (the legacy goldens).
    #[serde(default = "yes")]
    pub end_on_done: bool,
    /// Value of an adversary's one-hot entry for integer actions under the legacy core
    /// (the paper's DQN: 0.9, "speed"; ambiguities.md item 38).
    #[serde(default = "one_f")]
    pub adversary_action_scale: f64,
}

fn default_dt() -> f64 {
    0.1
}
fn yes() -> bool {
    true
}
fn one_f() -> f64 {
    1.0
}

impl EnvConfig {
    /// mpe2 defaults: modern core, 25-step episodes.
    pub fn mpe2(scenario: Scenario) -> Self {
        Self {
            scenario,
            core: Core::Modern,
            integrator: None,
            dt: 0.1,
            max_cycles: Some(25),
            done_rule: None,
            done_penalty: 0.0,
            end_on_done: true,
            adversary_action_scale: 1.0,
        }
    }

    /// The paper's code lineage: legacy core, no step cap, 0.9-scaled adversary one-hots.
    pub fn legacy(scenario: Scenario) -> Self {
        Self {
            scenario,
            core: Core::Legacy,
            integrator: None,
            dt: 0.1,
            max_cycles: None,
            done_rule: None,
            done_penalty: 0.0,
            end_on_done: true,
            adversary_action_scale: 0.9,
        }
    }

    /// The integrator in force.
    pub fn effective_integrator(&self) -> Integrator {
        self.integrator.unwrap_or(match self.core {
            Core::Modern => Integrator::Modern,
            Core::Legacy => Integrator::Legacy,
        })
    }

    /// The done rule in force.
    pub fn effective_done_rule(&self) -> DoneRule {
        self.done_rule.unwrap_or(if self.scenario.default_arena_exit() {
            DoneRule::ArenaExit { bound: 1.0 }
        } else {
            DoneRule::Never
        })
    }

    /// Check every field; the message names the field.
    pub fn validate(&self) -> Result<(), MpeError> {
        self.scenario.validate().map_err(|m| MpeError::Config { field: "scenario", message: m })?;
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(MpeError::Config {
                field: "dt",
                message: format!("must be a positive number, got {}", self.dt),
            });
        }
        if self.max_cycles == Some(0) {
            return Err(MpeError::Config { field: "max_cycles", message: "must be at least 1".into() });
        }
        if !self.done_penalty.is_finite() {
            return Err(MpeError::Config { field: "done_penalty", message: "must be finite".into() });
        }
        if !self.adversary_action_scale.is_finite() {
            return Err(MpeError::Config { field: "adversary_action_scale", message: "must be finite".into() });
        }
        if let Some(DoneRule::ArenaExit { bound }) = self.done_rule {
            if !(bound.is_finite() && bound > 0.0) {
                return Err(MpeError::Config {
                    field: "done_rule.bound",
                    message: format!("must be positive, got {bound}"),
                });
            }
        }
        Ok(())
    }
}

/// An action for one agent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MpeAction {
    /// An index 0..5 (order depends on the [`Core`]).
    Discrete(usize),
    /// A real 5-vector (no-op, and the four direction entries of the core's rule).
    Vector([f64; 5]),
}

/// Errors of the environment API.
#[derive(Debug, Error, PartialEq)]
pub enum MpeError {
    /// The joint action has the wrong number of entries.
    #[error("expected {expected} actions (one per agent), got {got}")]
    WrongActionCount {
        /// Number of agents.
        expected: usize,
        /// Number of actions given.
        got: usize,
    },
    /// A discrete action outside 0..5.
    #[error("agent {agent} ({name}): action {action} is out of range 0..5")]
    ActionOutOfRange {
        /// Agent index.
        agent: usize,
        /// Agent name.
        name: String,
        /// The action.
        action: usize,
    },
    /// A continuous action outside its box or not finite.
    #[error("agent {agent} ({name}): continuous action component {component} = {value} is invalid ({why})")]
    InvalidContinuousAction {
        /// Agent index.
        agent: usize,
        /// Agent name.
        name: String,
        /// Component index.
        component: usize,
        /// The value.
        value: f64,
        /// Why.
        why: &'static str,
    },
    /// `step` after the episode ended (truncation, or a done with `end_on_done`).
    #[error("step called after the episode ended; call reset first")]
    EpisodeOver,
    /// `step` before the first `reset`.
    #[error("step called before reset")]
    NotReset,
    /// A state with the wrong number of entities or non-finite values.
    #[error("invalid world state: {0}")]
    InvalidState(String),
    /// A configuration field is invalid.
    #[error("invalid environment configuration `{field}`: {message}")]
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
}

/// What one step returns (borrowed from the environment's buffers).
#[derive(Clone, Copy, Debug)]
pub struct StepOutput<'a> {
    /// Observations after the step, f64, one per agent.
    pub observations: &'a [Vec<f64>],
    /// Rewards (including the done penalty).
    pub rewards: &'a [f64],
    /// Per-agent done flags.
    pub terminations: &'a [bool],
    /// Per-agent truncation flags (max_cycles).
    pub truncations: &'a [bool],
    /// The episode is over: reset before the next step.
    pub episode_over: bool,
}

/// A Multi-Agent Particle Environment. `Clone` is cheap (a few small vectors), which is what a
/// one-step lookahead needs.
#[derive(Clone, Debug)]
pub struct Env {
    config: EnvConfig,
    world: World,
    built: Built,
    done_rule: DoneRule,
    draws: EpisodeDraws,
    rng: ResetRng,
    obs: Vec<Vec<f64>>,
    raw_rewards: Vec<f64>,
    rewards: Vec<f64>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
    collisions: Vec<u32>,
    forces: Vec<[f64; 2]>,
    steps: usize,
    started: bool,
    over: bool,
}

impl Env {
    /// Build an environment (not yet reset).
    pub fn new(config: EnvConfig) -> Result<Self, MpeError> {
        config.validate()?;
        let legacy = config.core == Core::Legacy;
        let (agents, landmarks, built) = config.scenario.build(legacy);
        let physics = Physics { dt: config.dt, integrator: config.effective_integrator(), ..Physics::default() };
        let world = World::new(agents, landmarks, physics);
        let n = world.agents.len();
        let obs = (0..n).map(|i| vec![0.0; built.obs_dim(&world, i)]).collect();
        let rng = match config.core {
            Core::Modern => ResetRng::Numpy(NumpyPcg64::new(0)),
            Core::Legacy => ResetRng::Legacy(Mt19937::new(0)),
        };
        Ok(Self {
            done_rule: config.effective_done_rule(),
            config,
            world,
            built,
            draws: EpisodeDraws::default(),
            rng,
            obs,
            raw_rewards: vec![0.0; n],
            rewards: vec![0.0; n],
            terminations: vec![false; n],
            truncations: vec![false; n],
            collisions: vec![0; n],
            forces: vec![[0.0; 2]; n],
            steps: 0,
            started: false,
            over: false,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// Number of agents.
    pub fn num_agents(&self) -> usize {
        self.world.agents.len()
    }

    /// Agent names, in world order.
    pub fn agent_names(&self) -> impl Iterator<Item = &str> {
        self.world.agents.iter().map(|a| a.name.as_str())
    }

    /// Whether agent `i` is an adversary.
    pub fn is_adversary(&self, i: usize) -> bool {
        self.world.agents[i].adversary
    }

    /// Observation length of every agent.
    pub fn obs_dims(&self) -> Vec<usize> {
        self.obs.iter().map(Vec::len).collect()
    }

    /// Number of discrete actions per agent (5: movable, silent).
    pub fn action_count(&self) -> usize {
        5
    }

    /// The world (bodies and state), read-only.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The goal landmark drawn at reset, if the scenario has one.
    pub fn goal(&self) -> Option<usize> {
        self.draws.goal
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Reset. With a seed the reset stream is re-created exactly as the reference package
    /// does (`reset(seed=s)` for mpe2; `np.random.seed(s)` then `reset()` for the legacy
    /// core); without one it continues the current stream.
    pub fn reset(&mut self, seed: Option<u64>) -> &[Vec<f64>] {
        if let Some(s) = seed {
            self.rng = match self.config.core {
                Core::Modern => ResetRng::Numpy(NumpyPcg64::new(s)),
                // numpy's legacy seeding takes 32-bit seeds
                Core::Legacy => ResetRng::Legacy(Mt19937::new(s as u32)),
            };
        }
        self.draws = self.built.reset(&mut self.world, &mut self.rng);
        self.begin_episode();
        &self.obs
    }

    fn begin_episode(&mut self) {
        if let (Kind::Push, Some(goal)) = (self.built.kind, self.draws.goal) {
            self.world.agents[1].color = push_color_for_goal(goal);
        }
        self.steps = 0;
        self.started = true;
        self.over = false;
        self.terminations.fill(false);
        self.truncations.fill(false);
        self.refresh_observations();
    }

    /// Set an exact world state (and goal) and start an episode from it (for goldens).
    pub fn set_state(&mut self, state: &WorldState, goal: Option<usize>) -> Result<&[Vec<f64>], MpeError> {
        if state.agents.len() != self.world.agents.len() || state.landmarks.len() != self.world.landmarks.len() {
            return Err(MpeError::InvalidState(format!(
                "expected {} agents and {} landmarks, got {} and {}",
                self.world.agents.len(),
                self.world.landmarks.len(),
                state.agents.len(),
                state.landmarks.len()
            )));
        }
        let finite = |e: &crate::world::EntityState| e.p_pos.iter().chain(&e.p_vel).all(|v| v.is_finite());
        if !state.agents.iter().chain(&state.landmarks).all(finite) {
            return Err(MpeError::InvalidState("non-finite position or velocity".into()));
        }
        if let Some(g) = goal {
            if g >= self.world.landmarks.len() {
                return Err(MpeError::InvalidState(format!("goal landmark {g} does not exist")));
            }
        }
        self.world.state.clone_from(state);
        self.draws = EpisodeDraws { goal: goal.or(self.draws.goal) };
        if matches!(self.built.kind, Kind::Adversary { .. } | Kind::Push) && self.draws.goal.is_none() {
            self.draws.goal = Some(0);
        }
        self.begin_episode();
        Ok(&self.obs)
    }

    /// The current world state.
    pub fn state(&self) -> &WorldState {
        &self.world.state
    }

    /// PettingZoo's `state()`: all observations concatenated in agent order.
    pub fn global_state(&self) -> Vec<f64> {
        self.obs.concat()
    }

    /// Current observations (f64).
    pub fn observations(&self) -> &[Vec<f64>] {
        &self.obs
    }

    /// Agent `i`'s observation cast to f32 (what mpe2 returns), written into `out`.
    pub fn observation_f32(&self, i: usize, out: &mut [f32]) {
        for (o, v) in out.iter_mut().zip(&self.obs[i]) {
            *o = *v as f32;
        }
    }

    /// The scaled action force of every agent in the last step.
    pub fn action_forces(&self) -> &[[f64; 2]] {
        &self.forces
    }

    /// Per-agent other-team overlaps after the last step (the fork's collision statistic).
    pub fn collisions(&self) -> &[u32] {
        &self.collisions
    }

    /// Rewards of the last step before the done penalty.
    pub fn raw_rewards(&self) -> &[f64] {
        &self.raw_rewards
    }

    fn refresh_observations(&mut self) {
        for i in 0..self.obs.len() {
            self.built.observe(&self.world, self.draws, i, &mut self.obs[i]);
        }
    }

    fn action_force(&self, i: usize, action: &MpeAction) -> Result<[f64; 2], MpeError> {
        let s = self.world.sensitivity(i);
        let name = || self.world.agents[i].name.clone();
        match (self.config.core, action) {
            (_, MpeAction::Discrete(a)) if *a >= 5 => {
                Err(MpeError::ActionOutOfRange { agent: i, name: name(), action: *a })
            }
            (Core::Modern, MpeAction::Discrete(a)) => {
                let mut u = [0.0f64; 2];
                match a {
                    1 => u[0] = -1.0,
                    2 => u[0] = 1.0,
                    3 => u[1] = -1.0,
                    4 => u[1] = 1.0,
                    _ => {}
                }
                Ok([u[0] * s, u[1] * s])
            }
            (Core::Legacy, MpeAction::Discrete(a)) => {
                let mut v = [0.0f64; 5];
                v[*a] = if self.world.agents[i].adversary { self.config.adversary_action_scale } else { 1.0 };
                Ok(legacy_vector_force(&v, s))
            }
            (core, MpeAction::Vector(v)) => {
                for (c, x) in v.iter().enumerate() {
                    let why = if !x.is_finite() {
                        Some("not finite")
                    } else if core == Core::Modern && !(0.0..=1.0).contains(x) {
                        Some("outside [0, 1]")
                    } else {
                        None
                    };
                    if let Some(why) = why {
                        return Err(MpeError::InvalidContinuousAction {
                            agent: i,
                            name: name(),
                            component: c,
                            value: *x,
                            why,
                        });
                    }
                }
                Ok(match core {
                    Core::Modern => [(0.0 + (v[2] - v[1])) * s, (0.0 + (v[4] - v[3])) * s],
                    Core::Legacy => legacy_vector_force(v, s),
                })
            }
        }
    }

    /// Advance one world step with one action per agent.
    pub fn step(&mut self, actions: &[MpeAction]) -> Result<StepOutput<'_>, MpeError> {
        let n = self.num_agents();
        if !self.started {
            return Err(MpeError::NotReset);
        }
        if self.over {
            return Err(MpeError::EpisodeOver);
        }
        if actions.len() != n {
            return Err(MpeError::WrongActionCount { expected: n, got: actions.len() });
        }
        for (i, a) in actions.iter().enumerate() {
            self.forces[i] = self.action_force(i, a)?;
        }
        self.world.step(&self.forces);
        self.steps += 1;
        self.built.rewards(&self.world, self.draws, &mut self.raw_rewards);
        self.refresh_observations();
        self.built.collisions(&self.world, &mut self.collisions);
        let mut any_done = false;
        for i in 0..n {
            let done = match self.done_rule {
                DoneRule::Never => false,
                DoneRule::ArenaExit { bound } => {
                    let p = self.world.state.agents[i].p_pos;
                    p[0].abs() > bound || p[1].abs() > bound
                }
            };
            self.terminations[i] = done;
            any_done |= done;
            self.rewards[i] = if done { self.raw_rewards[i] + self.config.done_penalty } else { self.raw_rewards[i] };
        }
        let truncated = self.config.max_cycles.is_some_and(|m| self.steps >= m);
        self.truncations.fill(truncated);
        self.over = truncated || (any_done && self.config.end_on_done);
        Ok(StepOutput {
            observations: &self.obs,
            rewards: &self.rewards,
            terminations: &self.terminations,
            truncations: &self.truncations,
            episode_over: self.over,
        })
    }
}

/// The legacy 5-vector rule: u = ((0 + (a1 − a2)) s, (0 + (a3 − a4)) s).
fn legacy_vector_force(v: &[f64; 5], s: f64) -> [f64; 2] {
    [(0.0 + (v[1] - v[2])) * s, (0.0 + (v[3] - v[4])) * s]
}
