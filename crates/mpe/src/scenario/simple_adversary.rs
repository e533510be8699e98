//! `simple_adversary`: one adversary, N good agents, N landmarks, one secret goal
//! (mpe.md §5.2).
//!
//! The good agents know which landmark is the goal and are rewarded for one of them being
//! close to it while the adversary, who does not know it, is far; the adversary is rewarded
//! for being close to it. The original repository squares the adversary's distance
//! (mpe-legacy.md §8, [`RewardVariant::Original`]).

use super::common::{
    ADV_COLOR, Writer, agent_name, body, landmark, put_landmarks_seen, put_others_seen, rel, reset_positions,
};
use super::{BenchmarkData, Built, EpisodeDraws, Kind, Neighbours, ObsPart, RewardVariant, SortScratch};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World, dist};

/// The bodies: one red adversary then `n` blue good agents (radius 0.15, no collisions),
/// `n` dark landmarks of radius 0.08 (`kind` is a [`Kind::Adversary`]).
pub(super) fn make(legacy_names: bool, n: usize, kind: Kind) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let mut agents = Vec::new();
    let mut landmarks = Vec::new();
    agents.push(body(agent_name(legacy_names, true, 0, 0), true, 0.15, false, ADV_COLOR));
    for i in 0..n {
        agents.push(body(agent_name(legacy_names, false, i, i + 1), false, 0.15, false, [0.35, 0.35, 0.85]));
    }
    for j in 0..n {
        landmarks.push(landmark(j, 0.08, false, [0.15, 0.15, 0.15]));
    }
    (agents, landmarks, Built { kind, num_adv: 1, dim_c: 2 })
}

/// The goal landmark first, then agents and landmarks uniform in [−1, 1]², at rest.
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    let goal = Some(rng.choose(world.landmarks.len()));
    reset_positions(world, rng, 1.0);
    EpisodeDraws { goal, ..Default::default() }
}

/// The landmarks and other agents seen; good agents also see the goal.
pub(super) fn obs_dim(world: &World, num_adv: usize, nb: Neighbours, i: usize) -> usize {
    let others = nb.agents.unwrap_or(world.agents.len() - 1);
    let landmarks = nb.landmarks.unwrap_or(world.landmarks.len());
    let goal = if i < num_adv { 0 } else { 2 };
    goal + 2 * landmarks + 2 * others
}

/// `[goal − pos (good agents only), landmarks − pos, other agents − pos]` of agent `i`; under
/// partial observability the nearest landmarks and agents, zero-padded (the goal is always
/// seen).
pub(super) fn observation(
    world: &World,
    draws: &EpisodeDraws,
    num_adv: usize,
    nb: Neighbours,
    i: usize,
    w: &mut Writer<'_>,
    scratch: &mut SortScratch,
) {
    let st = &world.state;
    let me = st.agents[i];
    if i >= num_adv {
        let goal = draws.goal.unwrap_or(0);
        w.put2_as(ObsPart::RelativePosition, rel(st.landmarks[goal].p_pos, me.p_pos));
    }
    put_landmarks_seen(world, i, nb.landmarks, w, scratch);
    put_others_seen(world, i, nb.agents, w, scratch);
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

/// mpe2's `benchmark_data`: the adversary's squared distance to the goal; a good agent's
/// squared distance to every landmark, then to the goal.
pub(super) fn benchmark(world: &World, draws: &EpisodeDraws, num_adv: usize, i: usize) -> BenchmarkData {
    let st = &world.state;
    let me = st.agents[i].p_pos;
    let sq = |p: [f64; 2]| {
        let d = rel(me, p);
        d[0] * d[0] + d[1] * d[1]
    };
    let goal = st.landmarks[draws.goal.unwrap_or(0)].p_pos;
    if i < num_adv {
        BenchmarkData::SquaredDistance(sq(goal))
    } else {
        BenchmarkData::SquaredDistances(st.landmarks.iter().map(|l| sq(l.p_pos)).chain([sq(goal)]).collect())
    }
}
