//! `simple_spread`: N agents cover N landmarks (mpe.md §5.1).
//!
//! Cooperative: every agent is rewarded by how well the team covers the landmarks (the
//! global term) and penalised for touching other agents (the local term). The original
//! repository's reward differs (mpe-legacy.md §8, [`RewardVariant::Original`]).

use super::common::{
    LANDMARK_COLOR, SPREAD_COLOR, Writer, agent_name, body, landmark, put_landmarks_seen, put_others_seen, put_self,
    reset_positions,
};
use super::{BenchmarkData, Built, EpisodeDraws, Kind, Neighbours, RewardVariant, SortScratch};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World, dist};

/// The bodies: `n` colliding blue agents of radius 0.15, `n` grey landmarks of radius 0.05.
/// `kind` is a [`Kind::Spread`].
pub(super) fn make(legacy_names: bool, n: usize, kind: Kind) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let mut agents = Vec::new();
    let mut landmarks = Vec::new();
    for i in 0..n {
        agents.push(body(agent_name(legacy_names, false, i, i), false, 0.15, true, SPREAD_COLOR));
    }
    for j in 0..n {
        landmarks.push(landmark(j, 0.05, false, LANDMARK_COLOR));
    }
    (agents, landmarks, Built { kind, num_adv: 0, dim_c: 2 })
}

/// Agents and landmarks uniform in [−1, 1]², at rest.
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    reset_positions(world, rng, 1.0);
    EpisodeDraws::default()
}

/// Own velocity and position, the landmarks and other agents seen, and those agents' (silent)
/// comm.
pub(super) fn obs_dim(world: &World, dim_c: usize, nb: Neighbours) -> usize {
    let others = nb.agents.unwrap_or(world.agents.len() - 1);
    let landmarks = nb.landmarks.unwrap_or(world.landmarks.len());
    4 + 2 * landmarks + 2 * others + dim_c * others
}

/// `[vel, pos, landmarks − pos, other agents − pos, comm]` of agent `i`; under partial
/// observability the nearest ones only, zero-padded.
pub(super) fn observation(
    world: &World,
    dim_c: usize,
    nb: Neighbours,
    i: usize,
    w: &mut Writer<'_>,
    scratch: &mut SortScratch,
) {
    put_self(world, i, w);
    put_landmarks_seen(world, i, nb.landmarks, w, scratch);
    put_others_seen(world, i, nb.agents, w, scratch);
    // silent agents: every comm slot is zero, padded ones too
    w.put_zeros(nb.agents.unwrap_or(world.state.agents.len() - 1) * dim_c);
}

/// Global term −Σ_landmarks min_agents distance; modern: mixed per agent with the local
/// collision term by `local_ratio`; original: per-agent sums shared by all (see below).
/// `collisions: false` drops the collision term (the curriculum's first stage).
pub(super) fn rewards(world: &World, local_ratio: f64, reward: RewardVariant, collisions: bool, out: &mut [f64]) {
    let st = &world.state;
    let n = st.agents.len();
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
                    if collisions && j != i && world.agents_touch(j, i) {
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

/// `terminate_on_success`: every landmark has an agent closer than 0.1.
pub(super) fn all_covered(world: &World) -> bool {
    let st = &world.state;
    st.landmarks.iter().all(|l| st.agents.iter().map(|a| dist(a.p_pos, l.p_pos)).fold(f64::INFINITY, f64::min) < 0.1)
}

/// mpe2's `benchmark_data` of agent `i`: `(−Σ min distance, collisions with other agents,
/// Σ min distance, landmarks with an agent closer than 0.1)`, the first counting −1 per
/// collision too.
pub(super) fn benchmark(world: &World, i: usize) -> BenchmarkData {
    let st = &world.state;
    let mut reward = 0.0;
    let mut min_dists = 0.0;
    let mut occupied = 0;
    for l in &st.landmarks {
        let m = st.agents.iter().map(|a| dist(a.p_pos, l.p_pos)).fold(f64::INFINITY, f64::min);
        min_dists += m;
        reward -= m;
        if m < 0.1 {
            occupied += 1;
        }
    }
    let mut collisions = 0;
    for j in 0..st.agents.len() {
        if j != i && world.agents_touch(j, i) {
            reward -= 1.0;
            collisions += 1;
        }
    }
    BenchmarkData::Spread { reward, collisions, min_dists, occupied_landmarks: occupied }
}
