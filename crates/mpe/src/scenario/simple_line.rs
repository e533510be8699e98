//! `simple_line` (mpe2 `simple_line_v1`): N agents spread evenly on a segment of length
//! 1.25 between two landmarks.
//!
//! At reset landmark 0 is drawn near the centre and landmark 1 at 1.25 in a random
//! direction, turned by 5° steps until it lies inside the arena; the N ideal places are
//! evenly spaced from landmark 0 along that direction. Each step agents are matched to the
//! places as in simple_formation and share −mean(clip(distance, 0, 2)).

use super::common::{body, landmark, reset_agents};
use super::simple_formation::shared_reward;
use super::{Built, EpisodeDraws, Kind};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World};

/// Length of the segment.
const TOTAL_SEP: f64 = 1.25;

/// Most 5° turns tried before landmark 1 is left where it is (a full turn is 72; landmark 0
/// lies in [−0.25, 0.25]², from where some direction always fits).
const MAX_TURNS: usize = 1000;

/// N colliding, silent agents of radius 0.03 and two landmarks of radius 0.02; no channel.
pub(super) fn make(n: usize, terminate: bool) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let agents = (0..n).map(|i| body(format!("agent_{i}"), false, 0.03, true, [0.35, 0.35, 0.85])).collect();
    let landmarks = (0..2)
        .map(|j| {
            let mut l = landmark(j, 0.02, false, [0.25, 0.25, 0.25]);
            l.name = format!("landmark_{j}");
            l
        })
        .collect();
    (agents, landmarks, Built { kind: Kind::Line { terminate }, num_adv: 0, dim_c: 0 })
}

/// Agents in [−1, 1]², landmark 0 in [−0.25, 0.25]², a direction θ ∈ [0, 2π), landmark 1
/// and the places (module docs).
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    reset_agents(world, rng);
    let x = rng.uniform(-0.25, 0.25);
    let y = rng.uniform(-0.25, 0.25);
    let start = [x, y];
    world.state.landmarks[0].p_pos = start;
    world.state.landmarks[0].p_vel = [0.0, 0.0];
    let mut theta = rng.uniform(0.0, 2.0 * std::f64::consts::PI);
    let step = 5.0 * (std::f64::consts::PI / 180.0);
    let end = |theta: f64| {
        let dir = [theta.cos(), theta.sin()];
        (dir, [start[0] + TOTAL_SEP * dir[0], start[1] + TOTAL_SEP * dir[1]])
    };
    let (mut dir, mut loc) = end(theta);
    for _ in 0..MAX_TURNS {
        if loc[0].abs() < 1.0 && loc[1].abs() < 1.0 {
            break;
        }
        theta += step;
        (dir, loc) = end(theta);
    }
    world.state.landmarks[1].p_pos = loc;
    world.state.landmarks[1].p_vel = [0.0, 0.0];
    let n = world.agents.len();
    let sep = if n > 1 { TOTAL_SEP / (n - 1) as f64 } else { 0.0 };
    let targets = (0..n)
        .map(|i| {
            let k = i as f64 * sep;
            [start[0] + k * dir[0], start[1] + k * dir[1]]
        })
        .collect();
    EpisodeDraws { targets, ..Default::default() }
}

/// Everyone: the shared line reward.
pub(super) fn rewards(world: &World, draws: &mut EpisodeDraws, out: &mut [f64]) {
    let places = std::mem::take(&mut draws.targets);
    let global = shared_reward(world, draws, &places);
    draws.targets = places;
    let n = world.agents.len();
    out[..n].fill(global * 1.0 + 0.0 * 0.0);
}
