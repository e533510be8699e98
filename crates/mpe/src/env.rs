//! The environment in the PettingZoo Parallel shape (mpe.md §4, mpe-legacy.md §4, §6).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::rng::{Mt19937, NumpyPcg64, ResetRng};
use crate::scenario::{
    BenchmarkData, Built, EpisodeDraws, Kind, ObsSegment, Scenario, SortScratch, push_color_for_goal,
};
use crate::world::{AgentBody, Integrator, LandmarkBody, Physics, World, WorldState};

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
        if self.core == Core::Legacy && !self.scenario.has_legacy_form() {
            return Err(MpeError::Config {
                field: "core",
                message: format!(
                    "{} is an mpe2 scenario (or an mpe2-only option of one): use core = \"modern\"",
                    self.scenario.module_name()
                ),
            });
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

/// Most entries of a continuous action (5 movement entries and simple_reference's 10 words).
pub const MAX_ACTION_DIM: usize = 16;

/// A continuous action in mpe2's `Box(0, 1, (k,))` layout, in f32 as PettingZoo passes it:
/// `[no-op, −x, +x, −y, +y]` for an agent that moves, then `dim_c` word entries for one that
/// speaks. mpe2 subtracts the direction entries in f32 before widening, and keeps the word
/// entries as f32 utterances; so does this crate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxAction {
    values: [f32; MAX_ACTION_DIM],
    len: u8,
}

impl BoxAction {
    /// An action of `values.len()` ≤ [`MAX_ACTION_DIM`] entries; `None` when longer.
    pub fn new(values: &[f32]) -> Option<Self> {
        if values.len() > MAX_ACTION_DIM {
            return None;
        }
        let mut v = [0.0; MAX_ACTION_DIM];
        v[..values.len()].copy_from_slice(values);
        Some(Self { values: v, len: values.len() as u8 })
    }

    /// The entries.
    pub fn as_slice(&self) -> &[f32] {
        &self.values[..usize::from(self.len)]
    }
}

/// An action for one agent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MpeAction {
    /// An index into the agent's `Discrete(n)` space: for an agent that moves and speaks,
    /// `move + 5 · word` (mpe2); the movement order depends on the [`Core`].
    Discrete(usize),
    /// A real 5-vector (no-op, and the four direction entries of the core's rule), in f64,
    /// for an agent that moves and does not speak.
    Vector([f64; 5]),
    /// mpe2's continuous action for any agent, in f32 ([`BoxAction`]).
    Box(BoxAction),
}

/// The action space of one agent (mpe2's rule: 5 movement choices if it moves, times or plus
/// `dim_c` words if it speaks).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ActionSpace {
    /// Whether the agent moves.
    pub movable: bool,
    /// Its number of words (0 for a silent agent).
    pub words: usize,
}

impl ActionSpace {
    /// Size of the `Discrete(n)` space: (5 or 1) × (words or 1).
    pub fn discrete(&self) -> usize {
        (if self.movable { 5 } else { 1 }) * self.words.max(1)
    }

    /// Length of the `Box` action: (5 or 0) + words.
    pub fn continuous(&self) -> usize {
        (if self.movable { 5 } else { 0 }) + self.words
    }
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
    /// A discrete action outside the agent's `Discrete(n)`.
    #[error("agent {agent} ({name}): action {action} is out of range 0..{n}")]
    ActionOutOfRange {
        /// Agent index.
        agent: usize,
        /// Agent name.
        name: String,
        /// The action.
        action: usize,
        /// Size of the agent's discrete space.
        n: usize,
    },
    /// An action of the wrong form or length for the agent.
    #[error("agent {agent} ({name}): {message}")]
    ActionShape {
        /// Agent index.
        agent: usize,
        /// Agent name.
        name: String,
        /// What was expected.
        message: String,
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
    spaces: Vec<ActionSpace>,
    words: Vec<f64>,
    scratch: SortScratch,
    /// The camera range at the episode's start (mpe2's `original_cam_range`).
    original_cam_range: f64,
    curriculum_stage: usize,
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
        let world = World::new(agents, landmarks, physics, built.dim_c);
        let n = world.agents.len();
        let obs = (0..n).map(|i| vec![0.0; built.obs_dim(&world, i)]).collect();
        let spaces = world
            .agents
            .iter()
            .map(|a| ActionSpace { movable: a.movable, words: if a.silent { 0 } else { built.dim_c } })
            .collect();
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
            spaces,
            words: Vec::new(),
            scratch: SortScratch::default(),
            original_cam_range: 1.0,
            curriculum_stage: 0,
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

    /// Size of agent `i`'s discrete action space (5 for an agent that moves and is silent).
    pub fn action_count(&self, i: usize) -> usize {
        self.spaces[i].discrete()
    }

    /// Every agent's action space.
    pub fn action_spaces(&self) -> &[ActionSpace] {
        &self.spaces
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

    /// The curriculum stage (mpe2's `curriculum_stage`; 0 at first).
    ///
    /// With `curriculum = true`, simple_spread's stage 0 has no collision penalty and stage 1
    /// restores it (from the next step on); simple_tag's stages 0, 1, 2 give the prey 50 %,
    /// 75 % and 100 % of their speed limit and acceleration (from the next reset on). Without
    /// it, and in the other scenarios, the stage is kept but changes nothing, as in mpe2.
    pub fn curriculum_stage(&self) -> usize {
        self.curriculum_stage
    }

    /// How many curriculum stages the scenario has ([`Scenario::curriculum_stages`]).
    pub fn curriculum_stages(&self) -> usize {
        self.config.scenario.curriculum_stages()
    }

    /// Go to the next curriculum stage; at the last one, stay (mpe2's `advance_curriculum`).
    pub fn advance_curriculum(&mut self) {
        self.set_curriculum_stage(self.curriculum_stage.saturating_add(1));
    }

    /// Go to curriculum stage `stage`, clamped to the last one (mpe2's
    /// `set_curriculum_stage`, whose negative stages clamp to 0).
    pub fn set_curriculum_stage(&mut self, stage: usize) {
        self.curriculum_stage = stage.min(self.curriculum_stages() - 1);
    }

    /// Agent `i`'s benchmark data for the current state: after a step, what mpe2 with
    /// `benchmark_data=True` puts in `infos[agent]["benchmark_data"]`.
    pub fn benchmark_data(&self, i: usize) -> BenchmarkData {
        self.built.benchmark(&self.world, &self.draws, &self.raw_rewards, i)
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
        self.draws = self.built.reset(&mut self.world, &mut self.rng, self.curriculum_stage);
        self.begin_episode();
        &self.obs
    }

    /// An RGB frame of the current state in the look of mpe2's pygame renderer
    /// ([`crate::render::render_rgb`]): `width × height × 3` bytes. `dynamic_rescaling` is
    /// mpe2's option of that name (on by default there): radii shrink as the camera zooms out
    /// from the episode's first frame.
    pub fn render_rgb(&self, width: u32, height: u32, dynamic_rescaling: bool) -> Vec<u8> {
        let alive = &self.draws.treasure.alive;
        let visible = (!alive.is_empty()).then_some(alive.as_slice());
        let original = dynamic_rescaling.then_some(self.original_cam_range);
        crate::render::render_rgb(&self.world, &self.world.state, visible, original, width, height)
    }

    fn begin_episode(&mut self) {
        let st = &self.world.state;
        self.original_cam_range = crate::render::camera_range(st.agents.iter().chain(&st.landmarks).map(|e| e.p_pos));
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

    /// Set an exact world state (and goal) and start an episode from it (for goldens). Other
    /// hidden draws of the last reset (simple_reference's goals, collect_treasure's treasure
    /// types, simple_line's places) are kept.
    pub fn set_state(&mut self, state: &WorldState, goal: Option<usize>) -> Result<&[Vec<f64>], MpeError> {
        let comm_len = self.world.agents.len() * self.world.dim_c;
        if !(state.comm.is_empty() || state.comm.len() == comm_len) {
            return Err(MpeError::InvalidState(format!(
                "expected {comm_len} communication values (or none), got {}",
                state.comm.len()
            )));
        }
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
        if !state.agents.iter().chain(&state.landmarks).all(finite) || !state.comm.iter().all(|v| v.is_finite()) {
            return Err(MpeError::InvalidState("non-finite position or velocity".into()));
        }
        if let Some(g) = goal {
            if g >= self.world.landmarks.len() {
                return Err(MpeError::InvalidState(format!("goal landmark {g} does not exist")));
            }
        }
        self.world.state.clone_from(state);
        if state.comm.is_empty() {
            self.world.state.comm = vec![0.0; comm_len];
        }
        self.draws.goal = goal.or(self.draws.goal);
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

    /// What each stretch of agent `i`'s observation holds, in order, covering all of it
    /// (the same for every state: a hidden body keeps its slot). Learners use it to treat
    /// relative positions as such, e.g. `makrl_rbf`'s stopping points.
    /// Before the first reset the episode's draws (goals, treasures) do not exist yet, so the
    /// layout is read off a copy reset with seed 0; the environment itself is not touched.
    pub fn observation_layout(&self, i: usize) -> Vec<ObsSegment> {
        if self.started {
            return self.built.observation_layout(&self.world, &self.draws, i);
        }
        let mut reset = self.clone();
        reset.reset(Some(0));
        reset.built.observation_layout(&reset.world, &reset.draws, i)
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
            self.built.observe(&self.world, &self.draws, i, &mut self.obs[i], &mut self.scratch);
        }
    }

    fn shape_error(&self, i: usize, message: String) -> MpeError {
        MpeError::ActionShape { agent: i, name: self.world.agents[i].name.clone(), message }
    }

    /// Check one continuous entry against the core's box.
    fn check_entry(&self, i: usize, component: usize, x: f64) -> Result<(), MpeError> {
        let why = if !x.is_finite() {
            Some("not finite")
        } else if self.config.core == Core::Modern && !(0.0..=1.0).contains(&x) {
            Some("outside [0, 1]")
        } else {
            None
        };
        match why {
            Some(why) => Err(MpeError::InvalidContinuousAction {
                agent: i,
                name: self.world.agents[i].name.clone(),
                component,
                value: x,
                why,
            }),
            None => Ok(()),
        }
    }

    /// Agent `i`'s scaled action force, and its word written into `word` (mpe2's
    /// `_set_action`; the word stays zero for a silent agent).
    fn action_force(
        &self,
        i: usize,
        action: &MpeAction,
        word: &mut [f64],
        force: &mut [f64; 2],
    ) -> Result<(), MpeError> {
        let s = self.world.sensitivity(i);
        let space = self.spaces[i];
        word.fill(0.0);
        match (self.config.core, action) {
            (_, MpeAction::Discrete(a)) if *a >= space.discrete() => Err(MpeError::ActionOutOfRange {
                agent: i,
                name: self.world.agents[i].name.clone(),
                action: *a,
                n: space.discrete(),
            }),
            (Core::Modern, MpeAction::Discrete(a)) => {
                let (movement, said) = if space.movable { (a % 5, a / 5) } else { (0, *a) };
                if space.words > 0 {
                    word[said] = 1.0;
                }
                if !space.movable {
                    *force = [0.0, 0.0];
                    return Ok(());
                }
                let mut u = [0.0f64; 2];
                match movement {
                    1 => u[0] = -1.0,
                    2 => u[0] = 1.0,
                    3 => u[1] = -1.0,
                    4 => u[1] = 1.0,
                    _ => {}
                }
                *force = [u[0] * s, u[1] * s];
                Ok(())
            }
            (Core::Legacy, MpeAction::Discrete(a)) => {
                let mut v = [0.0f64; 5];
                v[*a] = if self.world.agents[i].adversary { self.config.adversary_action_scale } else { 1.0 };
                *force = legacy_vector_force(&v, s);
                Ok(())
            }
            (core, MpeAction::Vector(v)) => {
                if !space.movable || space.words > 0 {
                    return Err(self.shape_error(
                        i,
                        format!("a 5-vector action is for agents that move and are silent; this one takes a Box action of {} entries", space.continuous()),
                    ));
                }
                for (c, x) in v.iter().enumerate() {
                    self.check_entry(i, c, *x)?;
                }
                *force = match core {
                    Core::Modern => [(0.0 + (v[2] - v[1])) * s, (0.0 + (v[4] - v[3])) * s],
                    Core::Legacy => legacy_vector_force(v, s),
                };
                Ok(())
            }
            (core, MpeAction::Box(b)) => {
                let v = b.as_slice();
                if v.len() != space.continuous() {
                    return Err(self.shape_error(
                        i,
                        format!("expected a Box action of {} entries, got {}", space.continuous(), v.len()),
                    ));
                }
                for (c, x) in v.iter().enumerate() {
                    self.check_entry(i, c, f64::from(*x))?;
                }
                let (movement, said) = if space.movable { v.split_at(5) } else { v.split_at(0) };
                for (w, x) in word.iter_mut().zip(said) {
                    // mpe2 adds the (unset) noise 0.0 to the f32 word
                    *w = f64::from(*x + 0.0);
                }
                if !space.movable {
                    *force = [0.0, 0.0];
                    return Ok(());
                }
                *force = match core {
                    // the differences are taken in f32, as numpy does on PettingZoo's f32 actions
                    Core::Modern => [
                        (0.0 + f64::from(movement[2] - movement[1])) * s,
                        (0.0 + f64::from(movement[4] - movement[3])) * s,
                    ],
                    Core::Legacy => {
                        let w: [f64; 5] = std::array::from_fn(|k| f64::from(movement[k]));
                        legacy_vector_force(&w, s)
                    }
                };
                Ok(())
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
        // the words go into a buffer first: a bad action later in the list changes nothing
        let dim_c = self.world.dim_c;
        let mut words = std::mem::take(&mut self.words);
        let mut forces = std::mem::take(&mut self.forces);
        words.resize(n * dim_c, 0.0);
        for (i, a) in actions.iter().enumerate() {
            // written into the caller's slot: a returned Result<[f64; 2]> went through the stack
            // and cost a store-forwarding stall per agent
            if let Err(e) = self.action_force(i, a, &mut words[i * dim_c..(i + 1) * dim_c], &mut forces[i]) {
                self.words = words;
                self.forces = forces;
                return Err(e);
            }
        }
        self.forces = forces;
        self.world.step(&self.forces);
        // mpe2's update_agent_state: the utterance is the word (zero for silent agents)
        self.world.state.comm.copy_from_slice(&words);
        self.words = words;
        self.steps += 1;
        self.built.post_step(&mut self.world, &mut self.draws);
        self.built.rewards(&self.world, &mut self.draws, self.curriculum_stage, &mut self.raw_rewards);
        self.refresh_observations();
        self.built.collisions(&self.world, &mut self.collisions);
        let truncated = self.config.max_cycles.is_some_and(|m| self.steps >= m);
        // mpe2 checks success only when the step did not truncate
        let success = !truncated && self.built.is_terminal(&self.world, &self.draws);
        let mut any_done = false;
        for i in 0..n {
            let left = match self.done_rule {
                DoneRule::Never => false,
                DoneRule::ArenaExit { bound } => {
                    let p = self.world.state.agents[i].p_pos;
                    p[0].abs() > bound || p[1].abs() > bound
                }
            };
            let done = left || success;
            self.terminations[i] = done;
            any_done |= done;
            self.rewards[i] = if done { self.raw_rewards[i] + self.config.done_penalty } else { self.raw_rewards[i] };
        }
        self.truncations.fill(truncated);
        self.over = truncated || success || (any_done && self.config.end_on_done);
        Ok(StepOutput {
            observations: &self.obs,
            rewards: &self.rewards,
            terminations: &self.terminations,
            truncations: &self.truncations,
            episode_over: self.over,
        })
    }
}

/// The whole state of an [`Env`] mid-episode, for copying it across processes (Python's
/// pickle, a checkpoint): its configuration, the bodies (whose colours and sizes some scenarios
/// redraw at reset), the world's positions, velocities and utterances, the scenario's
/// per-episode draws, the reset stream, the last step's outputs and the step counters.
/// [`Env::from_state`] gives an environment that continues bit-identically. [`Env::save_state`] takes it. Scratch buffers
/// are not state: a restored environment rebuilds them. Serde gives the format; the shapes are
/// checked by [`Env::from_state`], not by deserialisation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EnvState {
    config: EnvConfig,
    agents: Vec<AgentBody>,
    landmarks: Vec<LandmarkBody>,
    world: WorldState,
    draws: EpisodeDraws,
    rng: ResetRng,
    obs: Vec<Vec<f64>>,
    raw_rewards: Vec<f64>,
    rewards: Vec<f64>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
    collisions: Vec<u32>,
    forces: Vec<[f64; 2]>,
    original_cam_range: f64,
    #[serde(default)]
    curriculum_stage: usize,
    steps: usize,
    started: bool,
    over: bool,
}

impl EnvState {
    /// The configuration of the environment the state belongs to.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }
}

impl Env {
    /// The environment's whole state (see [`EnvState`]).
    pub fn save_state(&self) -> EnvState {
        EnvState {
            config: self.config.clone(),
            agents: self.world.agents.clone(),
            landmarks: self.world.landmarks.clone(),
            world: self.world.state.clone(),
            draws: self.draws.clone(),
            rng: self.rng.clone(),
            obs: self.obs.clone(),
            raw_rewards: self.raw_rewards.clone(),
            rewards: self.rewards.clone(),
            terminations: self.terminations.clone(),
            truncations: self.truncations.clone(),
            collisions: self.collisions.clone(),
            forces: self.forces.clone(),
            original_cam_range: self.original_cam_range,
            curriculum_stage: self.curriculum_stage,
            steps: self.steps,
            started: self.started,
            over: self.over,
        }
    }

    /// An environment in `state`, which continues exactly as the one [`Env::state`] was taken
    /// from. A state whose shapes do not fit its configuration's scenario (entity counts,
    /// observation lengths, per-agent vectors, the draws' indices), or whose reals are not
    /// finite, is refused with [`MpeError::InvalidState`] naming the field.
    pub fn from_state(state: EnvState) -> Result<Self, MpeError> {
        let mut env = Env::new(state.config.clone())?;
        let (n, m) = (env.world.agents.len(), env.world.landmarks.len());
        let bad = |field: &str, why: String| MpeError::InvalidState(format!("{field}: {why}"));
        let len = |field: &str, got: usize, want: usize| {
            if got == want { Ok(()) } else { Err(bad(field, format!("length {got}, expected {want}"))) }
        };
        len("agents", state.agents.len(), n)?;
        len("landmarks", state.landmarks.len(), m)?;
        for (i, (a, fresh)) in state.agents.iter().zip(&env.world.agents).enumerate() {
            // what the scenario fixed when it built the world stays; colours, sizes and masses
            // are the state's (some scenarios redraw them)
            if a.name != fresh.name
                || a.adversary != fresh.adversary
                || a.movable != fresh.movable
                || a.silent != fresh.silent
                || a.collide != fresh.collide
            {
                return Err(bad(&format!("agents[{i}]"), format!("is not the scenario's agent {:?}", fresh.name)));
            }
            all_finite(
                &format!("agents[{i}]"),
                [a.size, a.mass].into_iter().chain(a.color).chain(a.accel).chain(a.max_speed),
            )?;
            if !(a.size >= 0.0 && a.mass > 0.0) {
                return Err(bad(
                    &format!("agents[{i}]"),
                    format!("size {} and mass {} (a mass must be positive)", a.size, a.mass),
                ));
            }
        }
        for (j, (l, fresh)) in state.landmarks.iter().zip(&env.world.landmarks).enumerate() {
            if l.name != fresh.name || l.collide != fresh.collide {
                return Err(bad(
                    &format!("landmarks[{j}]"),
                    format!("is not the scenario's landmark {:?}", fresh.name),
                ));
            }
            all_finite(&format!("landmarks[{j}]"), std::iter::once(l.size).chain(l.color))?;
        }
        len("world.agents", state.world.agents.len(), n)?;
        len("world.landmarks", state.world.landmarks.len(), m)?;
        len("world.comm", state.world.comm.len(), env.world.state.comm.len())?;
        let entities = state.world.agents.iter().chain(&state.world.landmarks);
        all_finite(
            "world",
            entities.flat_map(|e| e.p_pos.into_iter().chain(e.p_vel)).chain(state.world.comm.iter().copied()),
        )?;
        len("obs", state.obs.len(), n)?;
        for (i, (o, fresh)) in state.obs.iter().zip(&env.obs).enumerate() {
            len(&format!("obs[{i}]"), o.len(), fresh.len())?;
        }
        all_finite("obs", state.obs.iter().flatten().copied())?;
        len("raw_rewards", state.raw_rewards.len(), n)?;
        len("rewards", state.rewards.len(), n)?;
        len("terminations", state.terminations.len(), n)?;
        len("truncations", state.truncations.len(), n)?;
        len("collisions", state.collisions.len(), n)?;
        len("forces", state.forces.len(), n)?;
        all_finite("rewards", state.raw_rewards.iter().chain(&state.rewards).copied())?;
        all_finite("forces", state.forces.iter().flatten().copied())?;
        all_finite("original_cam_range", std::iter::once(state.original_cam_range))?;
        // the draws index landmarks and agents; their lengths are those a reset gives
        let d = &state.draws;
        let mut probe = env.clone();
        probe.reset(Some(0));
        let p = &probe.draws;
        for (field, got, want) in [
            ("draws.agent_goals", d.agent_goals.len(), p.agent_goals.len()),
            ("draws.targets", d.targets.len(), p.targets.len()),
            ("draws.matched", d.matched.len(), p.matched.len()),
            ("draws.treasure.holding", d.treasure.holding.len(), p.treasure.holding.len()),
            ("draws.treasure.alive", d.treasure.alive.len(), p.treasure.alive.len()),
            ("draws.treasure.kind", d.treasure.kind.len(), p.treasure.kind.len()),
        ] {
            // before the first reset a vector may still be empty, and the places and
            // distances that simple_formation computes at each step have one entry per agent
            let per_step = field == "draws.targets" || field == "draws.matched";
            let allowed = got == want || (got == 0 && !state.started) || (per_step && want == 0 && got == n);
            if !allowed {
                return Err(bad(field, format!("length {got}, expected {want}")));
            }
        }
        for (field, v) in [("draws.goal", d.goal), ("draws.key", d.key)] {
            if v.is_some_and(|g| g >= m) {
                return Err(bad(field, format!("landmark {} of {m}", v.unwrap_or_default())));
            }
        }
        if let Some(g) = d.agent_goals.iter().find(|g| **g >= m) {
            return Err(bad("draws.agent_goals", format!("landmark {g} of {m}")));
        }
        let types = match env.config.scenario {
            Scenario::CollectTreasure { num_deposits, .. } => num_deposits,
            _ => 0,
        };
        let held = d.treasure.holding.iter().flatten();
        if let Some(t) = d.treasure.kind.iter().chain(held).find(|t| **t >= types) {
            return Err(bad("draws.treasure", format!("treasure type {t} of {types}")));
        }
        all_finite(
            "draws",
            d.targets.iter().flatten().chain(&d.matched).copied().chain([d.treasure.collected, d.treasure.delivered]),
        )?;
        if d.step_rng.as_ref().is_some_and(|r| std::mem::discriminant(r) != std::mem::discriminant(&env.rng))
            || std::mem::discriminant(&state.rng) != std::mem::discriminant(&env.rng)
        {
            return Err(bad("rng", "a stream of the other core".into()));
        }
        if state.curriculum_stage >= env.curriculum_stages() {
            return Err(bad(
                "curriculum_stage",
                format!("stage {} of a scenario with {} stages", state.curriculum_stage, env.curriculum_stages()),
            ));
        }
        if state.over && !state.started {
            return Err(bad("over", "an episode that is over but never started".into()));
        }
        env.world.agents = state.agents;
        env.world.landmarks = state.landmarks;
        env.world.state = state.world;
        env.draws = state.draws;
        env.rng = state.rng;
        env.obs = state.obs;
        env.raw_rewards = state.raw_rewards;
        env.rewards = state.rewards;
        env.terminations = state.terminations;
        env.truncations = state.truncations;
        env.collisions = state.collisions;
        env.forces = state.forces;
        env.original_cam_range = state.original_cam_range;
        env.curriculum_stage = state.curriculum_stage;
        env.steps = state.steps;
        env.started = state.started;
        env.over = state.over;
        Ok(env)
    }
}

/// `Ok` when every value of `xs` is finite, else [`MpeError::InvalidState`] naming `field`.
fn all_finite(field: &str, xs: impl IntoIterator<Item = f64>) -> Result<(), MpeError> {
    if xs.into_iter().all(f64::is_finite) {
        Ok(())
    } else {
        Err(MpeError::InvalidState(format!("{field}: holds a value that is not finite")))
    }
}

/// The legacy 5-vector rule: u = ((0 + (a1 − a2)) s, (0 + (a3 − a4)) s).
fn legacy_vector_force(v: &[f64; 5], s: f64) -> [f64; 2] {
    [(0.0 + (v[1] - v[2])) * s, (0.0 + (v[3] - v[4])) * s]
}
