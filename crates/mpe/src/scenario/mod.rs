//! Scenarios: bodies, resets, observations, rewards and done flags (mpe.md §5,
//! mpe-legacy.md §5 and §8).
//!
//! One module per scenario, laid out like PettingZoo/mpe2's scenario files: each has `make`
//! (the bodies and the resolved [`Built`] layout), `reset`, `obs_dim`, `observation` and
//! `rewards`. This module holds the public configuration types, [`Scenario::build`] and thin
//! dispatch methods on [`Built`] that forward to the scenario of its [`Kind`]; `common`
//! holds the helpers they share. The guided tag scenarios only have a `make`
//! (`guided_tag.rs`): the rest is simple_tag's.

use serde::{Deserialize, Serialize};

use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World};

mod argsort;
mod assignment;
mod collect_treasure;
mod common;
mod guided_tag;
mod simple;
mod simple_adversary;
mod simple_crypto;
mod simple_formation;
mod simple_line;
mod simple_push;
mod simple_reference;
mod simple_speaker_listener;
mod simple_spread;
mod simple_tag;
mod simple_world_comm;

use common::Writer;
pub(crate) use simple_push::push_color_for_goal;

/// Which reward formula a scenario uses where mpe2 and the original repository differ
/// (mpe-legacy.md §8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardVariant {
    /// mpe2 / PettingZoo v3.
    #[default]
    Modern,
    /// openai/multiagent-particle-envs: spread's summed (shared) reward with the self pair
    /// counted; adversary's squared distance.
    Original,
}

/// The three guided tag scenarios of the paper's code lineage (mpe-legacy.md §5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum GuidedVariant {
    /// `simple_tag_guided`: 1 predator, 1 prey, catch reward ±500.
    #[serde(rename = "1v1")]
    OneVsOne,
    /// `simple_tag_guided_1v2`: 2 predators, 1 prey, ±100.
    #[serde(rename = "1v2")]
    OneVsTwo,
    /// `simple_tag_guided_2v1`: 1 predator, 2 prey, ±100 (observation sizes 12/10/10).
    #[serde(rename = "2v1")]
    TwoVsOne,
}

// serde defaults of the scenario parameters
fn three() -> usize {
    3
}
fn two() -> usize {
    2
}
fn one() -> usize {
    1
}
/// Options that default to off are left out when a scenario is written, so a file or a
/// config hash from before the option existed stays the same.
fn is_false(b: &bool) -> bool {
    !*b
}
fn four() -> usize {
    4
}
fn six() -> usize {
    6
}
fn half() -> f64 {
    0.5
}

/// A scenario and its parameters, as a TOML/JSON value: `{ name = "simple_tag", num_good = 2 }`.
/// A key the scenario does not take is refused; the parameter-less scenarios are empty struct
/// variants (`Scenario::Simple {}`) because serde's `deny_unknown_fields` does not reach unit
/// variants of an internally tagged enum.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "snake_case", deny_unknown_fields)]
pub enum Scenario {
    /// One agent, one landmark; reward −(squared distance) (mpe.md §5.5).
    Simple {},
    /// N agents cover N landmarks (mpe.md §5.1).
    SimpleSpread {
        /// Number of agents and landmarks.
        #[serde(default = "three")]
        n: usize,
        /// Weight of the local (collision) term in the modern reward.
        #[serde(default = "half")]
        local_ratio: f64,
        /// Modern or original reward.
        #[serde(default)]
        reward: RewardVariant,
        /// End the episode (every agent terminated) once every landmark has an agent within
        /// 0.1 (mpe2's `terminate_on_success`).
        #[serde(default, skip_serializing_if = "is_false")]
        terminate_on_success: bool,
        /// mpe2's curriculum: the stages of [`crate::Env::set_curriculum_stage`] change the
        /// rules (see the scenario's stages); off, the stage is kept but changes nothing.
        #[serde(default, skip_serializing_if = "is_false")]
        curriculum: bool,
        /// Partial observability: each agent sees only its this many nearest other agents
        /// (mpe2's `num_agent_neighbors`; `None`: all of them). Missing slots are zeros.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        num_agent_neighbors: Option<usize>,
        /// Partial observability: each agent sees only its this many nearest landmarks
        /// (mpe2's `num_landmark_neighbors`; `None`: all of them). Missing slots are zeros.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        num_landmark_neighbors: Option<usize>,
    },
    /// One adversary, N good agents, N landmarks, one secret goal (mpe.md §5.2).
    SimpleAdversary {
        /// Number of good agents (and landmarks).
        #[serde(default = "two")]
        n: usize,
        /// Modern or original reward.
        #[serde(default)]
        reward: RewardVariant,
        /// Partial observability: each agent sees only its this many nearest other agents
        /// (mpe2's `num_agent_neighbors`; `None`: all of them). Missing slots are zeros.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        num_agent_neighbors: Option<usize>,
        /// Partial observability: each agent sees only its this many nearest landmarks
        /// (mpe2's `num_landmark_neighbors`; `None`: all of them). Missing slots are zeros.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        num_landmark_neighbors: Option<usize>,
    },
    /// One adversary keeps one good agent from its goal landmark (mpe.md §5.3).
    SimplePush {},
    /// Predators chase prey around obstacles (mpe.md §5.4).
    SimpleTag {
        /// Number of prey.
        #[serde(default = "one")]
        num_good: usize,
        /// Number of predators.
        #[serde(default = "three")]
        num_adversaries: usize,
        /// Number of obstacles.
        #[serde(default = "two")]
        num_obstacles: usize,
        /// End the episode once every prey touches a predator (mpe2's `terminate_on_success`).
        #[serde(default, skip_serializing_if = "is_false")]
        terminate_on_success: bool,
        /// mpe2's curriculum: the stages of [`crate::Env::set_curriculum_stage`] change the
        /// rules (see the scenario's stages); off, the stage is kept but changes nothing.
        #[serde(default, skip_serializing_if = "is_false")]
        curriculum: bool,
        /// Partial observability: each agent sees only its this many nearest other agents
        /// (mpe2's `num_agent_neighbors`; `None`: all of them). Missing slots are zeros.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        num_agent_neighbors: Option<usize>,
        /// Partial observability: each agent sees only its this many nearest landmarks
        /// (mpe2's `num_landmark_neighbors`; `None`: all of them). Missing slots are zeros.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        num_landmark_neighbors: Option<usize>,
    },
    /// The paper's guided tag scenarios (mpe-legacy.md §5).
    GuidedTag {
        /// 1v1, 1v2 or 2v1.
        variant: GuidedVariant,
    },
    /// Two agents, each speaking the goal of the other (mpe2 `simple_reference_v3`).
    SimpleReference {
        /// Weight of each agent's own distance against the team's mean.
        #[serde(default = "half")]
        local_ratio: f64,
    },
    /// An immovable speaker tells a silent listener its goal (mpe2 `simple_speaker_listener_v4`).
    SimpleSpeakerListener {},
    /// Alice encrypts one word for Bob with a shared key; Eve listens (mpe2 `simple_crypto_v3`).
    SimpleCrypto {},
    /// Predators with a speaking leader hunt prey that eat food and hide in forests (mpe2
    /// `simple_world_comm_v3`).
    SimpleWorldComm {
        /// Number of prey.
        #[serde(default = "two")]
        num_good: usize,
        /// Number of predators, the leader included.
        #[serde(default = "four")]
        num_adversaries: usize,
        /// Number of obstacles.
        #[serde(default = "one")]
        num_obstacles: usize,
        /// Number of food landmarks (at least 1).
        #[serde(default = "two")]
        num_food: usize,
        /// Number of forests.
        #[serde(default = "two")]
        num_forests: usize,
    },
    /// Collectors carry treasures to the deposit of their type (mpe2 `collect_treasure_v1`).
    CollectTreasure {
        /// Number of collectors.
        #[serde(default = "six")]
        num_collectors: usize,
        /// Number of deposits, one per treasure type (1 to 6).
        #[serde(default = "two")]
        num_deposits: usize,
        /// Number of treasures.
        #[serde(default = "six")]
        num_treasures: usize,
    },
    /// N agents form a circle of radius 0.5 around a landmark (mpe2 `simple_formation_v1`).
    SimpleFormation {
        /// Number of agents.
        #[serde(default = "four")]
        n: usize,
        /// End the episode once every agent is within 0.05 of its assigned place.
        #[serde(default, skip_serializing_if = "is_false")]
        terminate_on_success: bool,
    },
    /// N agents spread evenly on the segment between two landmarks (mpe2 `simple_line_v1`).
    SimpleLine {
        /// Number of agents.
        #[serde(default = "four")]
        n: usize,
        /// End the episode once every agent is within 0.05 of its assigned place.
        #[serde(default, skip_serializing_if = "is_false")]
        terminate_on_success: bool,
    },
}

/// The hidden state of collect_treasure: what each collector holds and each treasure's type
/// and liveness.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TreasureState {
    /// The treasure type each agent holds (always `None` for deposits).
    pub holding: Vec<Option<usize>>,
    /// Whether each treasure is in the world (a picked-up one respawns the next step).
    pub alive: Vec<bool>,
    /// Each treasure's type (the deposit that accepts it).
    pub kind: Vec<usize>,
    /// This step's pickup reward (+5 each), shared by every agent.
    pub collected: f64,
    /// This step's delivery reward (+5 each), shared by every agent.
    pub delivered: f64,
}

/// Per-episode draws and hidden state a scenario keeps between steps.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct EpisodeDraws {
    /// The shared goal landmark (simple_adversary, simple_push, simple_speaker_listener,
    /// simple_crypto).
    pub goal: Option<usize>,
    /// Each agent's goal landmark, which the other agent sees (simple_reference).
    pub agent_goals: Vec<usize>,
    /// The landmark whose one-hot colour is the key (simple_crypto).
    pub key: Option<usize>,
    /// collect_treasure's holdings and treasures.
    pub treasure: TreasureState,
    /// The ideal places of simple_line (fixed at reset).
    pub targets: Vec<[f64; 2]>,
    /// Each agent's distance to its assigned place after the last step (formation, line).
    pub matched: Vec<f64>,
    /// The stream collect_treasure's respawns draw from: a copy of the reset stream taken
    /// before the reset's own draws, as mpe2 keeps one.
    pub step_rng: Option<ResetRng>,
    /// Scratch of the assignment solver (formation, line): not state, so a restored
    /// environment starts with empty buffers.
    #[serde(skip)]
    pub assignment: assignment::Solver,
}

/// mpe2's `benchmark_data` of one agent after a step: with `benchmark_data=True`, mpe2 puts it
/// in `infos[agent]["benchmark_data"]` after every step ([`crate::Env::benchmark_data`]).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum BenchmarkData {
    /// The scenario has none (mpe2 gives `{}`): simple, simple_push, simple_reference,
    /// simple_formation and simple_line.
    None,
    /// simple_spread: `(reward, collisions, min_dists, occupied_landmarks)`.
    Spread {
        /// −Σ over landmarks of the nearest agent's distance, −1 per collision.
        reward: f64,
        /// Other agents the agent overlaps.
        collisions: usize,
        /// Σ over landmarks of the nearest agent's distance.
        min_dists: f64,
        /// Landmarks with an agent closer than 0.1.
        occupied_landmarks: usize,
    },
    /// simple_tag (and the guided tag scenarios) and simple_world_comm: a predator's contacts
    /// with prey (0 for a prey).
    Collisions(usize),
    /// simple_adversary's adversary: its squared distance to the goal.
    SquaredDistance(f64),
    /// simple_adversary's good agents: squared distances to every landmark, then to the goal.
    SquaredDistances(Vec<f64>),
    /// simple_speaker_listener: the agent's reward.
    Reward(f64),
    /// simple_crypto: the agent's utterance and the goal's one-hot word (`dim_c` values each).
    Crypto {
        /// The agent's utterance after the step.
        comm: Vec<f64>,
        /// The goal landmark's word.
        goal: Vec<f64>,
    },
    /// collect_treasure's collectors: `(holding, treasures alive)`.
    TreasureCollector {
        /// The type of the treasure it holds.
        holding: Option<usize>,
        /// Treasures in the world.
        alive: usize,
    },
    /// collect_treasure's deposits: `(collectors holding its type, treasures alive)`.
    TreasureDeposit {
        /// Collectors holding a treasure of the deposit's type.
        carrying: usize,
        /// Treasures in the world.
        alive: usize,
    },
}

/// Scratch space of the observations that sort entities by distance (collect_treasure, the
/// partial observability of simple_spread, simple_tag and simple_adversary).
#[derive(Clone, Debug, Default)]
pub(crate) struct SortScratch {
    /// `(distance, index)` pairs sorted in Python's stable order (collect_treasure).
    pub pairs: Vec<(f64, usize)>,
    /// The distances numpy's `argsort` orders (partial observability).
    pub keys: Vec<f64>,
    /// The entity index of each key.
    pub ids: Vec<usize>,
    /// numpy's `argsort` of `keys`, cut to the entities seen.
    pub order: Vec<usize>,
}

impl SortScratch {
    /// The entities [`common::nearest`] selected, nearest first.
    pub fn seen(&self) -> impl Iterator<Item = usize> + '_ {
        self.order.iter().map(|&o| self.ids[o])
    }
}

/// What a stretch of an agent's observation holds ([`crate::Env::observation_layout`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ObsPart {
    /// The agent's own velocity (2 values).
    OwnVelocity,
    /// The agent's own absolute position (2 values).
    OwnPosition,
    /// Another body's position minus the agent's own (2 values): a landmark, a goal, an
    /// obstacle, another agent, a treasure; zeros when the scenario hides that body.
    RelativePosition,
    /// Another agent's velocity (2 values; zeros when hidden).
    OtherVelocity,
    /// Anything else: colours, communication, one-hot codes, flags.
    Other,
}

/// A stretch `start..start + len` of an observation that holds one [`ObsPart`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ObsSegment {
    /// What it holds.
    pub part: ObsPart,
    /// Its first component.
    pub start: usize,
    /// Its length.
    pub len: usize,
}

/// A scenario with its team layout resolved.
#[derive(Clone, Debug)]
pub(crate) struct Built {
    /// Which scenario's reset, observation and reward code runs, with its reward parameters.
    pub kind: Kind,
    /// Number of adversaries (they come first in world order).
    pub num_adv: usize,
    /// dim_c of the world.
    pub dim_c: usize,
}

/// The scenario family a [`Built`] dispatches to (the guided tag scenarios are [`Kind::Tag`]).
#[derive(Clone, Copy, Debug)]
pub(crate) enum Kind {
    /// `simple`.
    Simple,
    /// `simple_spread`.
    Spread {
        /// Weight of the local (collision) term in the modern reward.
        local_ratio: f64,
        /// Modern or original reward.
        reward: RewardVariant,
        /// mpe2's `terminate_on_success`.
        terminate: bool,
        /// mpe2's `curriculum` (stage 0: no collision penalty).
        curriculum: bool,
        /// Partial observability.
        nb: Neighbours,
    },
    /// `simple_adversary`.
    Adversary {
        /// Modern or original reward.
        reward: RewardVariant,
        /// Partial observability.
        nb: Neighbours,
    },
    /// `simple_push`.
    Push,
    /// `simple_tag` and the guided tag scenarios.
    Tag {
        /// Reward per predator–prey contact (10 in simple_tag, 500 or 100 in the guided ones).
        catch: f64,
        /// Whether the distance shaping terms of the guided scenarios are added.
        shaping: bool,
        /// mpe2's `terminate_on_success`.
        terminate: bool,
        /// mpe2's `curriculum` (the prey's speed and acceleration by stage).
        curriculum: bool,
        /// Partial observability.
        nb: Neighbours,
    },
    /// `simple_reference`.
    Reference {
        /// Weight of the agent's own term.
        local_ratio: f64,
    },
    /// `simple_speaker_listener`.
    SpeakerListener,
    /// `simple_crypto`.
    Crypto,
    /// `simple_world_comm`.
    WorldComm {
        /// Obstacles, food and forests, in world order.
        layout: simple_world_comm::Layout,
    },
    /// `collect_treasure`.
    Treasure {
        /// Number of collectors (they come first, then the deposits).
        collectors: usize,
    },
    /// `simple_formation`.
    Formation {
        /// mpe2's `terminate_on_success`.
        terminate: bool,
    },
    /// `simple_line`.
    Line {
        /// mpe2's `terminate_on_success`.
        terminate: bool,
    },
}

/// mpe2's partial observability: how many of the nearest other agents and landmarks each agent
/// sees (`None`: all, in world order).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Neighbours {
    /// `num_agent_neighbors`.
    pub agents: Option<usize>,
    /// `num_landmark_neighbors`.
    pub landmarks: Option<usize>,
}

/// Most agents, and most landmarks, a scenario may have.
pub const MAX_ENTITIES: usize = 256;

impl Scenario {
    /// `simple_spread` with `n` agents and mpe2's defaults for the rest (local ratio 0.5, the
    /// modern reward, full observability, no curriculum, no early end).
    pub fn simple_spread(n: usize) -> Self {
        Scenario::SimpleSpread {
            n,
            local_ratio: 0.5,
            reward: RewardVariant::Modern,
            terminate_on_success: false,
            curriculum: false,
            num_agent_neighbors: None,
            num_landmark_neighbors: None,
        }
    }

    /// `simple_tag` with these counts and mpe2's defaults for the rest (full observability, no
    /// curriculum, no early end).
    pub fn simple_tag(num_good: usize, num_adversaries: usize, num_obstacles: usize) -> Self {
        Scenario::SimpleTag {
            num_good,
            num_adversaries,
            num_obstacles,
            terminate_on_success: false,
            curriculum: false,
            num_agent_neighbors: None,
            num_landmark_neighbors: None,
        }
    }

    /// Check the parameters (counts ≥ 1 where needed, finite ratios).
    pub fn validate(&self) -> Result<(), String> {
        let ratio = |name: &str, r: f64| {
            if (0.0..=1.0).contains(&r) { Ok(()) } else { Err(format!("{name}: local_ratio = {r} is outside [0, 1]")) }
        };
        if let Some((agents, landmarks)) = self.neighbours() {
            for (key, v) in [("num_agent_neighbors", agents), ("num_landmark_neighbors", landmarks)] {
                if v == Some(0) {
                    return Err(format!("{}: {key} must be a positive integer (or absent)", self.module_name()));
                }
                if let Some(k) = v.filter(|k| *k > MAX_ENTITIES) {
                    return Err(format!(
                        "{}: {key} = {k}: at most {MAX_ENTITIES} (no scenario has more entities; the rest would only be zero padding)",
                        self.module_name()
                    ));
                }
            }
        }
        match *self {
            Scenario::SimpleSpread { n, local_ratio, reward, curriculum, .. } => {
                if n == 0 {
                    return Err("simple_spread: n must be at least 1".into());
                }
                if curriculum && reward == RewardVariant::Original {
                    return Err("simple_spread: curriculum is mpe2's and takes the modern reward".into());
                }
                ratio("simple_spread", local_ratio)?;
            }
            Scenario::SimpleReference { local_ratio } => ratio("simple_reference", local_ratio)?,
            Scenario::SimpleAdversary { n: 0, .. } => {
                return Err("simple_adversary: n must be at least 1".into());
            }
            Scenario::SimpleTag { num_good, num_adversaries, .. } if num_good == 0 || num_adversaries == 0 => {
                return Err("simple_tag: num_good and num_adversaries must be at least 1".into());
            }
            Scenario::SimpleWorldComm { num_good, num_adversaries, num_food, .. }
                if num_good == 0 || num_adversaries == 0 || num_food == 0 =>
            {
                return Err("simple_world_comm: num_good, num_adversaries and num_food must be at least 1".into());
            }
            Scenario::CollectTreasure { num_collectors, num_deposits, num_treasures } => {
                if num_collectors == 0 || num_treasures == 0 {
                    return Err("collect_treasure: num_collectors and num_treasures must be at least 1".into());
                }
                if !(1..=collect_treasure::MAX_TYPES).contains(&num_deposits) {
                    return Err(format!(
                        "collect_treasure: num_deposits = {num_deposits}; it must be 1 to {} (one colour per type)",
                        collect_treasure::MAX_TYPES
                    ));
                }
            }
            Scenario::SimpleFormation { n: 0, .. } | Scenario::SimpleLine { n: 0, .. } => {
                return Err("simple_formation / simple_line: n must be at least 1".into());
            }
            _ => {}
        }
        let (agents, landmarks) = match *self {
            Scenario::SimpleSpread { n, .. } => (n, n),
            Scenario::SimpleAdversary { n, .. } => (n + 1, n),
            Scenario::SimpleTag { num_good, num_adversaries, num_obstacles, .. } => {
                (num_good.saturating_add(num_adversaries), num_obstacles)
            }
            Scenario::SimpleWorldComm { num_good, num_adversaries, num_obstacles, num_food, num_forests } => (
                num_good.saturating_add(num_adversaries),
                num_obstacles.saturating_add(num_food).saturating_add(num_forests),
            ),
            Scenario::CollectTreasure { num_collectors, num_deposits, num_treasures } => {
                (num_collectors.saturating_add(num_deposits), num_treasures)
            }
            Scenario::SimpleFormation { n, .. } | Scenario::SimpleLine { n, .. } => (n, 2),
            _ => (0, 0),
        };
        if agents > MAX_ENTITIES || landmarks > MAX_ENTITIES {
            return Err(format!(
                "{agents} agents and {landmarks} landmarks: at most {MAX_ENTITIES} of each (every step is quadratic in them)"
            ));
        }
        Ok(())
    }

    /// `(num_agent_neighbors, num_landmark_neighbors)` of the scenarios that take them.
    fn neighbours(&self) -> Option<(Option<usize>, Option<usize>)> {
        match *self {
            Scenario::SimpleSpread { num_agent_neighbors, num_landmark_neighbors, .. }
            | Scenario::SimpleAdversary { num_agent_neighbors, num_landmark_neighbors, .. }
            | Scenario::SimpleTag { num_agent_neighbors, num_landmark_neighbors, .. } => {
                Some((num_agent_neighbors, num_landmark_neighbors))
            }
            _ => None,
        }
    }

    /// How many curriculum stages the scenario has (mpe2: 2 for simple_spread, 3 for
    /// simple_tag; 1 for the others, whose only stage changes nothing).
    pub fn curriculum_stages(&self) -> usize {
        match self {
            Scenario::SimpleSpread { .. } => 2,
            Scenario::SimpleTag { .. } => 3,
            _ => 1,
        }
    }

    /// Whether the scenario ends agents that leave the arena by default (the guided ones).
    pub fn default_arena_exit(&self) -> bool {
        matches!(self, Scenario::GuidedTag { .. })
    }

    /// Whether the scenario exists in the original openai core as well as in mpe2 (the
    /// scenarios the legacy core reproduces).
    pub fn has_legacy_form(&self) -> bool {
        matches!(
            self,
            Scenario::Simple {}
                | Scenario::SimpleSpread {
                    terminate_on_success: false,
                    curriculum: false,
                    num_agent_neighbors: None,
                    num_landmark_neighbors: None,
                    ..
                }
                | Scenario::SimpleAdversary { num_agent_neighbors: None, num_landmark_neighbors: None, .. }
                | Scenario::SimplePush {}
                | Scenario::SimpleTag {
                    terminate_on_success: false,
                    curriculum: false,
                    num_agent_neighbors: None,
                    num_landmark_neighbors: None,
                    ..
                }
                | Scenario::GuidedTag { .. }
        )
    }

    /// The mpe2 module name of the scenario (`simple_spread_v3`); the guided tag scenarios
    /// give their original names.
    pub fn module_name(&self) -> &'static str {
        match self {
            Scenario::Simple {} => "simple_v3",
            Scenario::SimpleSpread { .. } => "simple_spread_v3",
            Scenario::SimpleAdversary { .. } => "simple_adversary_v3",
            Scenario::SimplePush {} => "simple_push_v3",
            Scenario::SimpleTag { .. } => "simple_tag_v3",
            Scenario::GuidedTag { variant: GuidedVariant::OneVsOne } => "simple_tag_guided",
            Scenario::GuidedTag { variant: GuidedVariant::OneVsTwo } => "simple_tag_guided_1v2",
            Scenario::GuidedTag { variant: GuidedVariant::TwoVsOne } => "simple_tag_guided_2v1",
            Scenario::SimpleReference { .. } => "simple_reference_v3",
            Scenario::SimpleSpeakerListener {} => "simple_speaker_listener_v4",
            Scenario::SimpleCrypto {} => "simple_crypto_v3",
            Scenario::SimpleWorldComm { .. } => "simple_world_comm_v3",
            Scenario::CollectTreasure { .. } => "collect_treasure_v1",
            Scenario::SimpleFormation { .. } => "simple_formation_v1",
            Scenario::SimpleLine { .. } => "simple_line_v1",
        }
    }

    /// The bodies of the world, in world order, and the resolved layout (the scenario's `make`).
    pub(crate) fn build(&self, legacy_names: bool) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
        match *self {
            Scenario::Simple {} => simple::make(legacy_names),
            Scenario::SimpleSpread {
                n,
                local_ratio,
                reward,
                terminate_on_success,
                curriculum,
                num_agent_neighbors,
                num_landmark_neighbors,
            } => {
                let nb = Neighbours { agents: num_agent_neighbors, landmarks: num_landmark_neighbors };
                let kind = Kind::Spread { local_ratio, reward, terminate: terminate_on_success, curriculum, nb };
                simple_spread::make(legacy_names, n, kind)
            }
            Scenario::SimpleAdversary { n, reward, num_agent_neighbors, num_landmark_neighbors } => {
                let nb = Neighbours { agents: num_agent_neighbors, landmarks: num_landmark_neighbors };
                simple_adversary::make(legacy_names, n, Kind::Adversary { reward, nb })
            }
            Scenario::SimplePush {} => simple_push::make(legacy_names),
            Scenario::SimpleTag {
                num_good,
                num_adversaries,
                num_obstacles,
                terminate_on_success,
                curriculum,
                num_agent_neighbors,
                num_landmark_neighbors,
            } => {
                let nb = Neighbours { agents: num_agent_neighbors, landmarks: num_landmark_neighbors };
                let kind = Kind::Tag { catch: 10.0, shaping: false, terminate: terminate_on_success, curriculum, nb };
                simple_tag::make(legacy_names, num_good, num_adversaries, num_obstacles, kind)
            }
            Scenario::GuidedTag { variant } => guided_tag::make(legacy_names, variant),
            Scenario::SimpleReference { local_ratio } => simple_reference::make(local_ratio),
            Scenario::SimpleSpeakerListener {} => simple_speaker_listener::make(),
            Scenario::SimpleCrypto {} => simple_crypto::make(),
            Scenario::SimpleWorldComm { num_good, num_adversaries, num_obstacles, num_food, num_forests } => {
                simple_world_comm::make(num_good, num_adversaries, num_obstacles, num_food, num_forests)
            }
            Scenario::CollectTreasure { num_collectors, num_deposits, num_treasures } => {
                collect_treasure::make(num_collectors, num_deposits, num_treasures)
            }
            Scenario::SimpleFormation { n, terminate_on_success } => simple_formation::make(n, terminate_on_success),
            Scenario::SimpleLine { n, terminate_on_success } => simple_line::make(n, terminate_on_success),
        }
    }
}

impl Built {
    /// Draw the initial state (mpe.md §5 reset orders; the mpe2 scenario files for the rest);
    /// `stage` is the curriculum stage.
    pub fn reset(&self, world: &mut World, rng: &mut ResetRng, stage: usize) -> EpisodeDraws {
        match self.kind {
            Kind::Simple => simple::reset(world, rng),
            Kind::Spread { .. } => simple_spread::reset(world, rng),
            Kind::Adversary { .. } => simple_adversary::reset(world, rng),
            Kind::Push => simple_push::reset(world, rng),
            Kind::Tag { curriculum, .. } => simple_tag::reset(world, self.num_adv, curriculum.then_some(stage), rng),
            Kind::Reference { .. } => simple_reference::reset(world, rng),
            Kind::SpeakerListener => simple_speaker_listener::reset(world, rng),
            Kind::Crypto => simple_crypto::reset(world, rng),
            Kind::WorldComm { layout } => simple_world_comm::reset(world, layout, rng),
            Kind::Treasure { collectors } => collect_treasure::reset(world, collectors, rng),
            Kind::Formation { .. } => simple_formation::reset(world, rng),
            Kind::Line { .. } => simple_line::reset(world, rng),
        }
    }

    /// Observation length of agent `i`.
    pub fn obs_dim(&self, world: &World, i: usize) -> usize {
        match self.kind {
            Kind::Simple => simple::obs_dim(),
            Kind::Spread { nb, .. } => simple_spread::obs_dim(world, self.dim_c, nb),
            Kind::Adversary { nb, .. } => simple_adversary::obs_dim(world, self.num_adv, nb, i),
            Kind::Push => simple_push::obs_dim(world, self.num_adv, i),
            Kind::Tag { nb, .. } => simple_tag::obs_dim(world, self.num_adv, nb, i),
            Kind::Reference { .. } => simple_reference::obs_dim(world),
            Kind::SpeakerListener => simple_speaker_listener::obs_dim(world, i),
            Kind::Crypto => simple_crypto::obs_dim(world, i),
            Kind::WorldComm { layout } => simple_world_comm::obs_dim(world, layout, self.num_adv, i),
            Kind::Treasure { collectors } => collect_treasure::obs_dim(world, collectors, i),
            Kind::Formation { .. } | Kind::Line { .. } => 4 + 2 * world.landmarks.len(),
        }
    }

    /// Write agent `i`'s observation into `out` (its length is [`Built::obs_dim`]).
    pub fn observe(&self, world: &World, draws: &EpisodeDraws, i: usize, out: &mut [f64], scratch: &mut SortScratch) {
        let mut w = Writer { out, at: 0, layout: None };
        self.write_observation(world, draws, i, &mut w, scratch);
        debug_assert_eq!(w.at, w.out.len());
    }

    /// What each stretch of agent `i`'s observation holds, in order, covering all of it:
    /// its own velocity and position, other bodies' positions relative to it, their
    /// velocities, and the rest ([`ObsPart::Other`]: colours, communication, flags). The
    /// layout does not depend on the state (a body out of sight keeps its slot, as zeros).
    pub fn observation_layout(&self, world: &World, draws: &EpisodeDraws, i: usize) -> Vec<ObsSegment> {
        let mut out = vec![0.0; self.obs_dim(world, i)];
        let mut layout = Vec::new();
        let mut w = Writer { out: &mut out, at: 0, layout: Some(&mut layout) };
        self.write_observation(world, draws, i, &mut w, &mut SortScratch::default());
        layout
    }

    fn write_observation(
        &self,
        world: &World,
        draws: &EpisodeDraws,
        i: usize,
        w: &mut Writer<'_>,
        scratch: &mut SortScratch,
    ) {
        match self.kind {
            Kind::Simple => simple::observation(world, i, w),
            Kind::Spread { nb, .. } => simple_spread::observation(world, self.dim_c, nb, i, w, scratch),
            Kind::Adversary { nb, .. } => simple_adversary::observation(world, draws, self.num_adv, nb, i, w, scratch),
            Kind::Push => simple_push::observation(world, draws, self.num_adv, i, w),
            Kind::Tag { nb, .. } => simple_tag::observation(world, self.num_adv, nb, i, w, scratch),
            Kind::Reference { .. } => simple_reference::observation(world, draws, i, w),
            Kind::SpeakerListener => simple_speaker_listener::observation(world, draws, i, w),
            Kind::Crypto => simple_crypto::observation(world, draws, i, w),
            Kind::WorldComm { layout } => simple_world_comm::observation(world, layout, self.num_adv, i, w),
            Kind::Treasure { collectors } => {
                collect_treasure::observation(world, draws, collectors, i, w, scratch);
            }
            Kind::Formation { .. } | Kind::Line { .. } => simple_formation::observation(world, i, w),
        }
    }

    /// Scenario logic between the physics step and the rewards (collect_treasure's pickups,
    /// deliveries and respawns).
    pub fn post_step(&self, world: &mut World, draws: &mut EpisodeDraws) {
        if let Kind::Treasure { collectors } = self.kind {
            collect_treasure::post_step(world, draws, collectors);
        }
    }

    /// Every agent's reward for the current (post-step) state; `stage` is the curriculum
    /// stage.
    pub fn rewards(&self, world: &World, draws: &mut EpisodeDraws, stage: usize, out: &mut [f64]) {
        match self.kind {
            Kind::Simple => simple::rewards(world, out),
            Kind::Spread { local_ratio, reward, curriculum, .. } => {
                // the collision penalty is off in the curriculum's first stage
                let collisions = !curriculum || stage >= 1;
                simple_spread::rewards(world, local_ratio, reward, collisions, out);
            }
            Kind::Adversary { reward, .. } => simple_adversary::rewards(world, draws, self.num_adv, reward, out),
            Kind::Push => simple_push::rewards(world, draws, self.num_adv, out),
            Kind::Tag { catch, shaping, .. } => simple_tag::rewards(world, self.num_adv, catch, shaping, out),
            Kind::Reference { local_ratio } => simple_reference::rewards(world, draws, local_ratio, out),
            Kind::SpeakerListener => simple_speaker_listener::rewards(world, draws, out),
            Kind::Crypto => simple_crypto::rewards(world, draws, out),
            Kind::WorldComm { layout } => simple_world_comm::rewards(world, layout, self.num_adv, out),
            Kind::Treasure { collectors } => collect_treasure::rewards(world, draws, collectors, out),
            Kind::Formation { .. } => simple_formation::rewards(world, draws, out),
            Kind::Line { .. } => simple_line::rewards(world, draws, out),
        }
    }

    /// Agent `i`'s benchmark data for the current (post-step) state; `raw_rewards` are the
    /// step's rewards before any done penalty.
    pub fn benchmark(&self, world: &World, draws: &EpisodeDraws, raw_rewards: &[f64], i: usize) -> BenchmarkData {
        let st = &world.state;
        match self.kind {
            Kind::Spread { .. } => simple_spread::benchmark(world, i),
            Kind::Adversary { .. } => simple_adversary::benchmark(world, draws, self.num_adv, i),
            Kind::Tag { .. } | Kind::WorldComm { .. } => {
                let n = world.agents.len();
                let contacts =
                    if i < self.num_adv { (self.num_adv..n).filter(|&g| world.agents_touch(g, i)).count() } else { 0 };
                BenchmarkData::Collisions(contacts)
            }
            Kind::SpeakerListener => BenchmarkData::Reward(raw_rewards[i]),
            Kind::Crypto => {
                let d = world.dim_c;
                let goal = draws.goal.unwrap_or(0);
                BenchmarkData::Crypto {
                    comm: st.comm[i * d..(i + 1) * d].to_vec(),
                    goal: (0..d).map(|j| if j == goal { 1.0 } else { 0.0 }).collect(),
                }
            }
            Kind::Treasure { collectors } => {
                let ts = &draws.treasure;
                let alive = ts.alive.iter().filter(|a| **a).count();
                if i < collectors {
                    BenchmarkData::TreasureCollector { holding: ts.holding[i], alive }
                } else {
                    let carrying = ts.holding[..collectors].iter().filter(|h| **h == Some(i - collectors)).count();
                    BenchmarkData::TreasureDeposit { carrying, alive }
                }
            }
            _ => BenchmarkData::None,
        }
    }

    /// mpe2's `is_terminal` after the rewards of a step: the `terminate_on_success` rules.
    pub fn is_terminal(&self, world: &World, draws: &EpisodeDraws) -> bool {
        match self.kind {
            Kind::Spread { terminate: true, .. } => simple_spread::all_covered(world),
            Kind::Tag { terminate: true, .. } => simple_tag::all_caught(world, self.num_adv),
            Kind::Formation { terminate: true } | Kind::Line { terminate: true } => simple_formation::all_placed(draws),
            _ => false,
        }
    }

    /// The fork's `count_agent_collisions`: for each agent, how many agents of the other team
    /// it overlaps (mpe-legacy.md §6). Agents of a scenario without teams count nothing.
    pub fn collisions(&self, world: &World, out: &mut [u32]) {
        let n = world.agents.len();
        for (i, c) in out.iter_mut().enumerate().take(n) {
            *c = 0;
            if self.num_adv == 0 {
                continue;
            }
            let mine = i < self.num_adv;
            for j in 0..n {
                if (j < self.num_adv) != mine && world.agents_touch(i, j) {
                    *c += 1;
                }
            }
        }
    }
}
