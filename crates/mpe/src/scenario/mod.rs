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

mod common;
mod guided_tag;
mod simple;
mod simple_adversary;
mod simple_push;
mod simple_spread;
mod simple_tag;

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
    },
    /// One adversary, N good agents, N landmarks, one secret goal (mpe.md §5.2).
    SimpleAdversary {
        /// Number of good agents (and landmarks).
        #[serde(default = "two")]
        n: usize,
        /// Modern or original reward.
        #[serde(default)]
        reward: RewardVariant,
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
    },
    /// The paper's guided tag scenarios (mpe-legacy.md §5).
    GuidedTag {
        /// 1v1, 1v2 or 2v1.
        variant: GuidedVariant,
    },
}

/// Per-episode randomness a scenario keeps (the goal landmark).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EpisodeDraws {
    /// The shared goal landmark (simple_adversary, simple_push).
    pub goal: Option<usize>,
}

/// A scenario with its team layout resolved.
#[derive(Clone, Debug)]
pub(crate) struct Built {
    /// Which scenario's reset, observation and reward code runs, with its reward parameters.
    pub kind: Kind,
    /// Number of adversaries (they come first in world order).
    pub num_adv: usize,
    /// dim_c of the world (2 everywhere but `simple`).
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
    },
    /// `simple_adversary`.
    Adversary {
        /// Modern or original reward.
        reward: RewardVariant,
    },
    /// `simple_push`.
    Push,
    /// `simple_tag` and the guided tag scenarios.
    Tag {
        /// Reward per predator–prey contact (10 in simple_tag, 500 or 100 in the guided ones).
        catch: f64,
        /// Whether the distance shaping terms of the guided scenarios are added.
        shaping: bool,
    },
}

/// Most agents, and most landmarks, a scenario may have.
pub const MAX_ENTITIES: usize = 256;

impl Scenario {
    /// Check the parameters (counts ≥ 1 where needed, finite ratios).
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            Scenario::SimpleSpread { n, local_ratio, .. } => {
                if n == 0 {
                    return Err("simple_spread: n must be at least 1".into());
                }
                if !(0.0..=1.0).contains(&local_ratio) {
                    return Err(format!("simple_spread: local_ratio = {local_ratio} is outside [0, 1]"));
                }
            }
            Scenario::SimpleAdversary { n: 0, .. } => {
                return Err("simple_adversary: n must be at least 1".into());
            }
            Scenario::SimpleTag { num_good, num_adversaries, .. } if num_good == 0 || num_adversaries == 0 => {
                return Err("simple_tag: num_good and num_adversaries must be at least 1".into());
            }
            _ => {}
        }
        let (agents, landmarks) = match *self {
            Scenario::SimpleSpread { n, .. } => (n, n),
            Scenario::SimpleAdversary { n, .. } => (n + 1, n),
            Scenario::SimpleTag { num_good, num_adversaries, num_obstacles } => {
                (num_good.saturating_add(num_adversaries), num_obstacles)
            }
            _ => (0, 0),
        };
        if agents > MAX_ENTITIES || landmarks > MAX_ENTITIES {
            return Err(format!(
                "{agents} agents and {landmarks} landmarks: at most {MAX_ENTITIES} of each (every step is quadratic in them)"
            ));
        }
        Ok(())
    }

    /// Whether the scenario ends agents that leave the arena by default (the guided ones).
    pub fn default_arena_exit(&self) -> bool {
        matches!(self, Scenario::GuidedTag { .. })
    }

    /// The bodies of the world, in world order, and the resolved layout (the scenario's `make`).
    pub(crate) fn build(&self, legacy_names: bool) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
        match *self {
            Scenario::Simple {} => simple::make(legacy_names),
            Scenario::SimpleSpread { n, local_ratio, reward } => {
                simple_spread::make(legacy_names, n, local_ratio, reward)
            }
            Scenario::SimpleAdversary { n, reward } => simple_adversary::make(legacy_names, n, reward),
            Scenario::SimplePush {} => simple_push::make(legacy_names),
            Scenario::SimpleTag { num_good, num_adversaries, num_obstacles } => {
                simple_tag::make(legacy_names, num_good, num_adversaries, num_obstacles)
            }
            Scenario::GuidedTag { variant } => guided_tag::make(legacy_names, variant),
        }
    }
}

impl Built {
    /// Draw the initial state (mpe.md §5 reset orders).
    pub fn reset(&self, world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
        match self.kind {
            Kind::Simple => simple::reset(world, rng),
            Kind::Spread { .. } => simple_spread::reset(world, rng),
            Kind::Adversary { .. } => simple_adversary::reset(world, rng),
            Kind::Push => simple_push::reset(world, rng),
            Kind::Tag { .. } => simple_tag::reset(world, rng),
        }
    }

    /// Observation length of agent `i`.
    pub fn obs_dim(&self, world: &World, i: usize) -> usize {
        match self.kind {
            Kind::Simple => simple::obs_dim(),
            Kind::Spread { .. } => simple_spread::obs_dim(world, self.dim_c),
            Kind::Adversary { .. } => simple_adversary::obs_dim(world, self.num_adv, i),
            Kind::Push => simple_push::obs_dim(world, self.num_adv, i),
            Kind::Tag { .. } => simple_tag::obs_dim(world, self.num_adv, i),
        }
    }

    /// Write agent `i`'s observation into `out` (its length is [`Built::obs_dim`]).
    pub fn observe(&self, world: &World, draws: EpisodeDraws, i: usize, out: &mut [f64]) {
        let mut w = Writer { out, at: 0 };
        match self.kind {
            Kind::Simple => simple::observation(world, i, &mut w),
            Kind::Spread { .. } => simple_spread::observation(world, self.dim_c, i, &mut w),
            Kind::Adversary { .. } => simple_adversary::observation(world, draws, self.num_adv, i, &mut w),
            Kind::Push => simple_push::observation(world, draws, self.num_adv, i, &mut w),
            Kind::Tag { .. } => simple_tag::observation(world, self.num_adv, i, &mut w),
        }
        debug_assert_eq!(w.at, w.out.len());
    }

    /// Every agent's reward for the current (post-step) state.
    pub fn rewards(&self, world: &World, draws: EpisodeDraws, out: &mut [f64]) {
        match self.kind {
            Kind::Simple => simple::rewards(world, out),
            Kind::Spread { local_ratio, reward } => simple_spread::rewards(world, local_ratio, reward, out),
            Kind::Adversary { reward } => simple_adversary::rewards(world, draws, self.num_adv, reward, out),
            Kind::Push => simple_push::rewards(world, draws, self.num_adv, out),
            Kind::Tag { catch, shaping } => simple_tag::rewards(world, self.num_adv, catch, shaping, out),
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
