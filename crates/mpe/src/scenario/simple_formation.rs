//! `simple_formation` (mpe2 `simple_formation_v1`): N agents form a circle of radius 0.5
//! around a landmark.
//!
//! Each step the ideal places are anchored at the smallest polar angle (in [0, 2π)) of the
//! agents around the landmark and spaced 2π/N apart; agents are matched to places by a
//! minimum-cost assignment of distances, and everyone shares −mean(clip(distance, 0, 2)).
//! simple_line shares the observation and the matching ([`shared_reward`]).

use super::common::{Writer, blas_norm, body, landmark, numpy_sum, put_self_and_landmarks, rel, reset_agents};
use super::{Built, EpisodeDraws, Kind};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World};

/// Radius of the circle.
const TARGET_RADIUS: f64 = 0.5;

/// A place is reached within this distance (`terminate_on_success`).
const DIST_THRESHOLD: f64 = 0.05;

/// N colliding, silent agents of radius 0.05 and one landmark of radius 0.03; no channel.
pub(super) fn make(n: usize, terminate: bool) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let agents = (0..n).map(|i| body(format!("agent_{i}"), false, 0.05, true, [0.35, 0.35, 0.85])).collect();
    let mut l = landmark(0, 0.03, false, [0.25, 0.25, 0.25]);
    l.name = "landmark_0".into();
    (agents, vec![l], Built { kind: Kind::Formation { terminate }, num_adv: 0, dim_c: 0 })
}

/// Agents in [−1, 1]², the landmark in [−0.5, 0.5]².
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    reset_agents(world, rng);
    let x = rng.uniform(-0.5, 0.5);
    let y = rng.uniform(-0.5, 0.5);
    world.state.landmarks[0].p_pos = [x, y];
    world.state.landmarks[0].p_vel = [0.0, 0.0];
    EpisodeDraws::default()
}

/// `[vel, pos, landmarks − pos]` (formation and line).
pub(super) fn observation(world: &World, i: usize, w: &mut Writer<'_>) {
    put_self_and_landmarks(world, i, w);
}

/// Match agents to `places`, keep each agent's distance in `draws.matched`, and return
/// −mean(clip(distance, 0, 2)) with numpy's summation order.
pub(super) fn shared_reward(world: &World, draws: &mut EpisodeDraws, places: &[[f64; 2]]) -> f64 {
    let n = world.agents.len();
    let solver = &mut draws.assignment;
    solver.cost.clear();
    for a in &world.state.agents {
        for p in places {
            solver.cost.push(blas_norm(rel(a.p_pos, *p)));
        }
    }
    solver.solve(n);
    draws.matched.clear();
    draws.matched.extend((0..n).map(|i| solver.cost[i * n + solver.row_col[i]].clamp(0.0, 2.0)));
    let mean = numpy_sum(&draws.matched) / n as f64;
    // keep the unclipped distances for the success test
    draws.matched.clear();
    draws.matched.extend((0..n).map(|i| solver.cost[i * n + solver.row_col[i]]));
    -mean
}

/// numpy's `arctan2(y, x)` moved into [0, 2π).
fn angle(v: [f64; 2]) -> f64 {
    let a = v[1].atan2(v[0]);
    if a < 0.0 { a + 2.0 * std::f64::consts::PI } else { a }
}

/// Everyone: the shared formation reward (mpe2 blends it with a zero local term by
/// `local_ratio = 0`).
pub(super) fn rewards(world: &World, draws: &mut EpisodeDraws, out: &mut [f64]) {
    let n = world.agents.len();
    let centre = world.state.landmarks[0].p_pos;
    let sep = (2.0 * std::f64::consts::PI) / n as f64;
    let theta_min = world.state.agents.iter().map(|a| angle(rel(a.p_pos, centre))).fold(f64::INFINITY, f64::min);
    let mut places = std::mem::take(&mut draws.targets);
    places.clear();
    for i in 0..n {
        let t = theta_min + i as f64 * sep;
        places.push([centre[0] + TARGET_RADIUS * t.cos(), centre[1] + TARGET_RADIUS * t.sin()]);
    }
    let global = shared_reward(world, draws, &places);
    draws.targets = places;
    let r = global * 1.0 + 0.0 * 0.0;
    out[..n].fill(r);
}

/// `terminate_on_success`: every agent within 0.05 of its place after the last step.
pub(super) fn all_placed(draws: &EpisodeDraws) -> bool {
    !draws.matched.is_empty() && draws.matched.iter().all(|d| *d < DIST_THRESHOLD)
}
