//! `simple_spread`: N agents cover N landmarks (mpe.md §5.1).
//!
//! Cooperative: every agent is rewarded by how well the team covers the landmarks (the
//! global term) and penalised for touching other agents (the local term). The original
//! repository's reward differs (mpe-legacy.md §8, [`RewardVariant::Original`]).

use super::common::{
    LANDMARK_COLOR, SPREAD_COLOR, Writer, agent_name, body, landmark, put_others, put_self_and_landmarks,
    reset_positions,
};
use super::{Built, EpisodeDraws, Kind, RewardVariant};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World, dist};

/// The bodies: `n` colliding blue agents of radius 0.15, `n` grey landmarks of radius 0.05.
pub(super) fn make(
    legacy_names: bool,
    n: usize,
    local_ratio: f64,
    reward: RewardVariant,
    terminate: bool,
) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let mut agents = Vec::new();
    let mut landmarks = Vec::new();
    for i in 0..n {
        agents.push(body(agent_name(legacy_names, false, i, i), false, 0.15, true, SPREAD_COLOR));
    }
    for j in 0..n {
        landmarks.push(landmark(j, 0.05, false, LANDMARK_COLOR));
    }
    (agents, landmarks, Built { kind: Kind::Spread { local_ratio, reward, terminate }, num_adv: 0, dim_c: 2 })
}

/// Agents and landmarks uniform in [−1, 1]², at rest.
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    reset_positions(world, rng, 1.0);
    EpisodeDraws::default()
}

/// Own velocity and position, every landmark, every other agent and their (silent) comm.
pub(super) fn obs_dim(world: &World, dim_c: usize) -> usize {
    let n = world.agents.len();
    let nl = world.landmarks.len();
    4 + 2 * nl + 2 * (n - 1) + dim_c * (n - 1)
}

/// `[vel, pos, landmarks − pos, other agents − pos, comm]` of agent `i`.
pub(super) fn observation(world: &World, dim_c: usize, i: usize, w: &mut Writer<'_>) {
    put_self_and_landmarks(world, i, w);
    put_others(world, i, w);
    // silent agents: every comm slot is zero
    w.put_zeros((world.state.agents.len() - 1) * dim_c);
}

/// Global term −Σ_landmarks min_agents distance; modern: mixed per agent with the local
/// collision term by `local_ratio`; original: per-agent sums shared by all (see below).
pub(super) fn rewards(world: &World, local_ratio: f64, reward: RewardVariant, out: &mut [f64]) {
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

/// `terminate_on_success`: every landmark has an agent closer than 0.1.
pub(super) fn all_covered(world: &World) -> bool {
    let st = &world.state;
    st.landmarks.iter().all(|l| st.agents.iter().map(|a| dist(a.p_pos, l.p_pos)).fold(f64::INFINITY, f64::min) < 0.1)
}
