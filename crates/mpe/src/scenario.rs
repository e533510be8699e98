//! Scenarios: bodies, resets, observations, rewards and done flags (mpe.md §5,
//! mpe-legacy.md §5 and §8).

use serde::{Deserialize, Serialize};

use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World, dist};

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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "snake_case", deny_unknown_fields)]
pub enum Scenario {
    /// One agent, one landmark; reward −(squared distance) (mpe.md §5.5).
    Simple,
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
    SimplePush,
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
    pub kind: Kind,
    /// Number of adversaries (they come first in world order).
    pub num_adv: usize,
    /// dim_c of the world (2 everywhere but `simple`).
    pub dim_c: usize,
}

#[derive(Clone, Copy, Debug)]
pub(crate) enum Kind {
    Simple,
    Spread { local_ratio: f64, reward: RewardVariant },
    Adversary { reward: RewardVariant },
    Push,
    Tag { catch: f64, shaping: bool },
}

const SPREAD_COLOR: [f64; 3] = [0.35, 0.35, 0.85];
const LANDMARK_COLOR: [f64; 3] = [0.25, 0.25, 0.25];
const GOOD_COLOR: [f64; 3] = [0.35, 0.85, 0.35];
const ADV_COLOR: [f64; 3] = [0.85, 0.35, 0.35];

/// Names in the modern (`adversary_0`, `agent_0`) or legacy (`agent 0`) convention.
fn agent_name(legacy: bool, adversary: bool, team_index: usize, world_index: usize) -> String {
    if legacy {
        format!("agent {world_index}")
    } else if adversary {
        format!("adversary_{team_index}")
    } else {
        format!("agent_{team_index}")
    }
}

fn body(name: String, adversary: bool, size: f64, collide: bool, color: [f64; 3]) -> AgentBody {
    AgentBody { name, adversary, size, accel: None, max_speed: None, collide, mass: 1.0, color }
}

fn landmark(j: usize, size: f64, collide: bool, color: [f64; 3]) -> LandmarkBody {
    LandmarkBody { name: format!("landmark {j}"), size, collide, color }
}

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
        Ok(())
    }

    /// Whether the scenario ends agents that leave the arena by default (the guided ones).
    pub fn default_arena_exit(&self) -> bool {
        matches!(self, Scenario::GuidedTag { .. })
    }

    /// The bodies of the world, in world order.
    pub(crate) fn build(&self, legacy_names: bool) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
        let mut agents = Vec::new();
        let mut landmarks = Vec::new();
        let built = match *self {
            Scenario::Simple => {
                agents.push(body(agent_name(legacy_names, false, 0, 0), false, 0.05, false, [0.25, 0.25, 0.25]));
                landmarks.push(landmark(0, 0.05, false, [0.75, 0.25, 0.25]));
                Built { kind: Kind::Simple, num_adv: 0, dim_c: 0 }
            }
            Scenario::SimpleSpread { n, local_ratio, reward } => {
                for i in 0..n {
                    agents.push(body(agent_name(legacy_names, false, i, i), false, 0.15, true, SPREAD_COLOR));
                }
                for j in 0..n {
                    landmarks.push(landmark(j, 0.05, false, LANDMARK_COLOR));
                }
                Built { kind: Kind::Spread { local_ratio, reward }, num_adv: 0, dim_c: 2 }
            }
            Scenario::SimpleAdversary { n, reward } => {
                agents.push(body(agent_name(legacy_names, true, 0, 0), true, 0.15, false, ADV_COLOR));
                for i in 0..n {
                    agents.push(body(
                        agent_name(legacy_names, false, i, i + 1),
                        false,
                        0.15,
                        false,
                        [0.35, 0.35, 0.85],
                    ));
                }
                for j in 0..n {
                    landmarks.push(landmark(j, 0.08, false, [0.15, 0.15, 0.15]));
                }
                Built { kind: Kind::Adversary { reward }, num_adv: 1, dim_c: 2 }
            }
            Scenario::SimplePush => {
                agents.push(body(agent_name(legacy_names, true, 0, 0), true, 0.05, true, [0.75, 0.25, 0.25]));
                agents.push(body(agent_name(legacy_names, false, 0, 1), false, 0.05, true, [0.25, 0.25, 0.25]));
                for j in 0..2 {
                    let mut color = [0.1, 0.1, 0.1];
                    color[j + 1] += 0.8;
                    landmarks.push(landmark(j, 0.05, false, color));
                }
                Built { kind: Kind::Push, num_adv: 1, dim_c: 2 }
            }
            Scenario::SimpleTag { num_good, num_adversaries, num_obstacles } => {
                tag_bodies(&mut agents, &mut landmarks, legacy_names, num_adversaries, num_good, num_obstacles);
                Built { kind: Kind::Tag { catch: 10.0, shaping: false }, num_adv: num_adversaries, dim_c: 2 }
            }
            Scenario::GuidedTag { variant } => {
                let (adv, good, catch) = match variant {
                    GuidedVariant::OneVsOne => (1, 1, 500.0),
                    GuidedVariant::OneVsTwo => (2, 1, 100.0),
                    GuidedVariant::TwoVsOne => (1, 2, 100.0),
                };
                tag_bodies(&mut agents, &mut landmarks, legacy_names, adv, good, 0);
                Built { kind: Kind::Tag { catch, shaping: true }, num_adv: adv, dim_c: 2 }
            }
        };
        (agents, landmarks, built)
    }
}

fn tag_bodies(
    agents: &mut Vec<AgentBody>,
    landmarks: &mut Vec<LandmarkBody>,
    legacy_names: bool,
    num_adv: usize,
    num_good: usize,
    num_obstacles: usize,
) {
    for i in 0..num_adv + num_good {
        let adversary = i < num_adv;
        let team_index = if adversary { i } else { i - num_adv };
        let mut b = body(
            agent_name(legacy_names, adversary, team_index, i),
            adversary,
            if adversary { 0.075 } else { 0.05 },
            true,
            if adversary { ADV_COLOR } else { GOOD_COLOR },
        );
        b.accel = Some(if adversary { 3.0 } else { 4.0 });
        b.max_speed = Some(if adversary { 1.0 } else { 1.3 });
        agents.push(b);
    }
    for j in 0..num_obstacles {
        landmarks.push(landmark(j, 0.2, true, LANDMARK_COLOR));
    }
}

/// Writes values into a fixed-length buffer.
struct Writer<'a> {
    out: &'a mut [f64],
    at: usize,
}

impl Writer<'_> {
    #[inline]
    fn put2(&mut self, v: [f64; 2]) {
        self.out[self.at] = v[0];
        self.out[self.at + 1] = v[1];
        self.at += 2;
    }
    #[inline]
    fn put(&mut self, vals: &[f64]) {
        self.out[self.at..self.at + vals.len()].copy_from_slice(vals);
        self.at += vals.len();
    }
}

#[inline]
fn rel(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// The boundary penalty of simple_tag's prey.
#[inline]
fn bound(x: f64) -> f64 {
    if x < 0.9 {
        0.0
    } else if x < 1.0 {
        (x - 0.9) * 10.0
    } else {
        (2.0 * x - 2.0).exp().min(10.0)
    }
}

impl Built {
    /// Draw the initial state (mpe.md §5 reset orders).
    pub fn reset(&self, world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
        let mut draws = EpisodeDraws::default();
        if matches!(self.kind, Kind::Adversary { .. } | Kind::Push) {
            draws.goal = Some(rng.choose(world.landmarks.len()));
        }
        for st in &mut world.state.agents {
            let x = rng.uniform(-1.0, 1.0);
            let y = rng.uniform(-1.0, 1.0);
            st.p_pos = [x, y];
            st.p_vel = [0.0, 0.0];
        }
        let lim = if matches!(self.kind, Kind::Tag { .. }) { 0.9 } else { 1.0 };
        for st in &mut world.state.landmarks {
            let x = rng.uniform(-lim, lim);
            let y = rng.uniform(-lim, lim);
            st.p_pos = [x, y];
            st.p_vel = [0.0, 0.0];
        }
        draws
    }

    /// Observation length of agent `i`.
    pub fn obs_dim(&self, world: &World, i: usize) -> usize {
        let n = world.agents.len();
        let nl = world.landmarks.len();
        match self.kind {
            Kind::Simple => 4,
            Kind::Spread { .. } => 4 + 2 * nl + 2 * (n - 1) + self.dim_c * (n - 1),
            Kind::Adversary { .. } => {
                if i < self.num_adv {
                    2 * nl + 2 * (n - 1)
                } else {
                    2 + 2 * nl + 2 * (n - 1)
                }
            }
            Kind::Push => {
                if i < self.num_adv {
                    2 + 2 * nl + 2 * (n - 1)
                } else {
                    2 + 2 + 3 + 2 * nl + 3 * nl + 2 * (n - 1)
                }
            }
            Kind::Tag { .. } => {
                let good = n - self.num_adv;
                let other_good = if i < self.num_adv { good } else { good - 1 };
                4 + 2 * nl + 2 * (n - 1) + 2 * other_good
            }
        }
    }

    /// Write agent `i`'s observation into `out` (its length is [`Built::obs_dim`]).
    pub fn observe(&self, world: &World, draws: EpisodeDraws, i: usize, out: &mut [f64]) {
        let st = &world.state;
        let me = st.agents[i];
        let mut w = Writer { out, at: 0 };
        match self.kind {
            Kind::Simple => {
                w.put2(me.p_vel);
                w.put2(rel(st.landmarks[0].p_pos, me.p_pos));
            }
            Kind::Spread { .. } => {
                w.put2(me.p_vel);
                w.put2(me.p_pos);
                for l in &st.landmarks {
                    w.put2(rel(l.p_pos, me.p_pos));
                }
                for (k, a) in st.agents.iter().enumerate() {
                    if k != i {
                        w.put2(rel(a.p_pos, me.p_pos));
                    }
                }
                // silent agents: every comm slot is zero
                for _ in 0..(st.agents.len() - 1) * self.dim_c {
                    w.put(&[0.0]);
                }
            }
            Kind::Adversary { .. } => {
                if i >= self.num_adv {
                    let goal = draws.goal.unwrap_or(0);
                    w.put2(rel(st.landmarks[goal].p_pos, me.p_pos));
                }
                for l in &st.landmarks {
                    w.put2(rel(l.p_pos, me.p_pos));
                }
                for (k, a) in st.agents.iter().enumerate() {
                    if k != i {
                        w.put2(rel(a.p_pos, me.p_pos));
                    }
                }
            }
            Kind::Push => {
                w.put2(me.p_vel);
                if i < self.num_adv {
                    for l in &st.landmarks {
                        w.put2(rel(l.p_pos, me.p_pos));
                    }
                } else {
                    let goal = draws.goal.unwrap_or(0);
                    w.put2(rel(st.landmarks[goal].p_pos, me.p_pos));
                    w.put(&push_good_color(goal));
                    for l in &st.landmarks {
                        w.put2(rel(l.p_pos, me.p_pos));
                    }
                    for lb in &world.landmarks {
                        w.put(&lb.color);
                    }
                }
                for (k, a) in st.agents.iter().enumerate() {
                    if k != i {
                        w.put2(rel(a.p_pos, me.p_pos));
                    }
                }
            }
            Kind::Tag { .. } => {
                w.put2(me.p_vel);
                w.put2(me.p_pos);
                for l in &st.landmarks {
                    w.put2(rel(l.p_pos, me.p_pos));
                }
                for (k, a) in st.agents.iter().enumerate() {
                    if k != i {
                        w.put2(rel(a.p_pos, me.p_pos));
                    }
                }
                for (k, a) in st.agents.iter().enumerate() {
                    if k != i && k >= self.num_adv {
                        w.put2(a.p_vel);
                    }
                }
            }
        }
        debug_assert_eq!(w.at, w.out.len());
    }

    /// Every agent's reward for the current (post-step) state.
    pub fn rewards(&self, world: &World, draws: EpisodeDraws, out: &mut [f64]) {
        let st = &world.state;
        let n = st.agents.len();
        match self.kind {
            Kind::Simple => {
                let d = rel(st.agents[0].p_pos, st.landmarks[0].p_pos);
                out[0] = -(d[0] * d[0] + d[1] * d[1]);
            }
            Kind::Spread { local_ratio, reward } => {
                let mut global = 0.0;
                for l in &st.landmarks {
                    let m = st.agents.iter().map(|a| dist(a.p_pos, l.p_pos)).fold(f64::INFINITY, f64::min);
                    global -= m;
                }
                match reward {
                    RewardVariant::Modern => {
                        for (i, r) in out.iter_mut().enumerate().take(n) {
                            let mut local = 0.0;
                            for j in 0..n {
                                if j != i && world.agents_touch(j, i) {
                                    local -= 1.0;
                                }
                            }
                            *r = global * (1.0 - local_ratio) + local * local_ratio;
                        }
                    }
                    RewardVariant::Original => {
                        // per agent: global − #{agents within reach, self included}; then shared sum
                        let mut total = 0.0;
                        for i in 0..n {
                            let mut r = global;
                            for j in 0..n {
                                if world.agents_touch(j, i) {
                                    r -= 1.0;
                                }
                            }
                            total += r;
                        }
                        out[..n].fill(total);
                    }
                }
            }
            Kind::Adversary { reward } => {
                let goal = st.landmarks[draws.goal.unwrap_or(0)].p_pos;
                let adv_sum: f64 = (0..self.num_adv).map(|a| dist(st.agents[a].p_pos, goal)).fold(0.0, |s, d| s + d);
                let good_min = (self.num_adv..n).map(|g| dist(st.agents[g].p_pos, goal)).fold(f64::INFINITY, f64::min);
                for (i, r) in out.iter_mut().enumerate().take(n) {
                    *r = if i < self.num_adv {
                        match reward {
                            RewardVariant::Modern => -dist(st.agents[i].p_pos, goal),
                            RewardVariant::Original => {
                                let d = rel(st.agents[i].p_pos, goal);
                                -(d[0] * d[0] + d[1] * d[1])
                            }
                        }
                    } else {
                        -good_min + adv_sum
                    };
                }
            }
            Kind::Push => {
                let goal = st.landmarks[draws.goal.unwrap_or(0)].p_pos;
                let good_min = (self.num_adv..n).map(|g| dist(st.agents[g].p_pos, goal)).fold(f64::INFINITY, f64::min);
                for (i, r) in out.iter_mut().enumerate().take(n) {
                    *r = if i < self.num_adv {
                        good_min - dist(goal, st.agents[i].p_pos)
                    } else {
                        -dist(st.agents[i].p_pos, goal)
                    };
                }
            }
            Kind::Tag { catch, shaping, .. } => {
                let na = self.num_adv;
                // adversary reward is shared by the whole team
                let mut adv = 0.0;
                if shaping {
                    for a in 0..na {
                        let m =
                            (na..n).map(|g| dist(st.agents[g].p_pos, st.agents[a].p_pos)).fold(f64::INFINITY, f64::min);
                        adv -= 0.1 * m;
                    }
                }
                for g in na..n {
                    for a in 0..na {
                        if world.agents_touch(g, a) {
                            adv += catch;
                        }
                    }
                }
                for (i, r) in out.iter_mut().enumerate().take(n) {
                    if i < na {
                        *r = adv;
                        continue;
                    }
                    let mut rew = 0.0;
                    if shaping {
                        for a in 0..na {
                            rew += 0.1 * dist(st.agents[i].p_pos, st.agents[a].p_pos);
                        }
                    }
                    for a in 0..na {
                        if world.agents_touch(a, i) {
                            rew -= catch;
                        }
                    }
                    for p in 0..2 {
                        rew -= bound(st.agents[i].p_pos[p].abs());
                    }
                    *r = rew;
                }
            }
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

fn push_good_color(goal: usize) -> [f64; 3] {
    let mut c = [0.25, 0.25, 0.25];
    c[goal + 1] += 0.5;
    c
}

/// The good agent's colour in simple_push, which depends on the goal drawn at reset.
pub(crate) fn push_color_for_goal(goal: usize) -> [f64; 3] {
    push_good_color(goal)
}
