//! `simple_adversary`: one adversary, N good agents, N landmarks, one secret goal
//! (mpe.md §5.2).
//!
//! The good agents know which landmark is the goal and are rewarded for one of them being
//! close to it while the adversary, who does not know it, is far; the adversary is rewarded
//! for being close to it. The original repository squares the adversary's distance
//! (mpe-legacy.md §8, [`RewardVariant::Original`]).

use super::common::{ADV_COLOR, Writer, agent_name, body, landmark, rel, reset_positions};
use super::{Built, EpisodeDraws, Kind, ObsPart, RewardVariant};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World, dist};

/// The bodies: one red adversary then `n` blue good agents (radius 0.15, no collisions),
/// `n` dark landmarks of radius 0.08.
pub(super) fn make(legacy_names: bool, n: usize, reward: RewardVariant) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let mut agents = Vec::new();
    let mut landmarks = Vec::new();
    agents.push(body(agent_name(legacy_names, true, 0, 0), true, 0.15, false, ADV_COLOR));
    for i in 0..n {
        agents.push(body(agent_name(legacy_names, false, i, i + 1), false, 0.15, false, [0.35, 0.35, 0.85]));
    }
    for j in 0..n {
        landmarks.push(landmark(j, 0.08, false, [0.15, 0.15, 0.15]));
    }
    (agents, landmarks, Built { kind: Kind::Adversary { reward }, num_adv: 1, dim_c: 2 })
}

/// The goal landmark first, then agents and landmarks uniform in [−1, 1]², at rest.
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    let goal = Some(rng.choose(world.landmarks.len()));
    reset_positions(world, rng, 1.0);
    EpisodeDraws { goal, ..Default::default() }
}

/// Every landmark and every other agent; good agents also see the goal.
pub(super) fn obs_dim(world: &World, num_adv: usize, i: usize) -> usize {
    let n = world.agents.len();
    let nl = world.landmarks.len();
    if i < num_adv { 2 * nl + 2 * (n - 1) } else { 2 + 2 * nl + 2 * (n - 1) }
}

/// `[goal − pos (good agents only), landmarks − pos, other agents − pos]` of agent `i`.
pub(super) fn observation(world: &World, draws: &EpisodeDraws, num_adv: usize, i: usize, w: &mut Writer<'_>) {
    let st = &world.state;
    let me = st.agents[i];
    if i >= num_adv {
        let goal = draws.goal.unwrap_or(0);
        w.put2_as(ObsPart::RelativePosition, rel(st.landmarks[goal].p_pos, me.p_pos));
    }
    for l in &st.landmarks {
        w.put2_as(ObsPart::RelativePosition, rel(l.p_pos, me.p_pos));
    }
    for (k, a) in st.agents.iter().enumerate() {
        if k != i {
            w.put2_as(ObsPart::RelativePosition, rel(a.p_pos, me.p_pos));
        }
    }
}

/// Adversary: −distance to the goal (original: −squared distance). Good agents (shared):
/// −(closest good agent's distance to the goal) + Σ adversaries' distances to it.
pub(super) fn rewards(world: &World, draws: &EpisodeDraws, num_adv: usize, reward: RewardVariant, out: &mut [f64]) {
    let st = &world.state;
    let n = st.agents.len();
    let goal = st.landmarks[draws.goal.unwrap_or(0)].p_pos;
    let adv_sum: f64 = (0..num_adv).map(|a| dist(st.agents[a].p_pos, goal)).fold(0.0, |s, d| s + d);
    let good_min = (num_adv..n).map(|g| dist(st.agents[g].p_pos, goal)).fold(f64::INFINITY, f64::min);
    for (i, r) in out.iter_mut().enumerate().take(n) {
        *r = if i < num_adv {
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
