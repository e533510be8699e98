//! `simple_push`: one adversary keeps one good agent from its goal landmark (mpe.md §5.3).
//!
//! The good agent knows its goal (and is coloured after it, [`push_color_for_goal`]); the
//! adversary sees only the landmarks and must infer the goal from the good agent's motion.

use super::common::{Writer, agent_name, body, landmark, rel, reset_positions};
use super::{Built, EpisodeDraws, Kind, ObsPart};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World, dist};

/// The bodies: a red adversary and a grey good agent (radius 0.05, colliding), two
/// landmarks of radius 0.05, one green and one blue.
pub(super) fn make(legacy_names: bool) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let agents = vec![
        body(agent_name(legacy_names, true, 0, 0), true, 0.05, true, [0.75, 0.25, 0.25]),
        body(agent_name(legacy_names, false, 0, 1), false, 0.05, true, [0.25, 0.25, 0.25]),
    ];
    let mut landmarks = Vec::new();
    for j in 0..2 {
        let mut color = [0.1, 0.1, 0.1];
        color[j + 1] += 0.8;
        landmarks.push(landmark(j, 0.05, false, color));
    }
    (agents, landmarks, Built { kind: Kind::Push, num_adv: 1, dim_c: 2 })
}

/// The goal landmark first, then agents and landmarks uniform in [−1, 1]², at rest.
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    let goal = Some(rng.choose(world.landmarks.len()));
    reset_positions(world, rng, 1.0);
    EpisodeDraws { goal, ..Default::default() }
}

/// Velocity, landmarks and other agents; the good agent also sees the goal, its own colour
/// and every landmark's colour.
pub(super) fn obs_dim(world: &World, num_adv: usize, i: usize) -> usize {
    let n = world.agents.len();
    let nl = world.landmarks.len();
    if i < num_adv { 2 + 2 * nl + 2 * (n - 1) } else { 2 + 2 + 3 + 2 * nl + 3 * nl + 2 * (n - 1) }
}

/// Adversary: `[vel, landmarks − pos, other agents − pos]`; good agent: `[vel, goal − pos,
/// own colour, landmarks − pos, landmark colours, other agents − pos]`.
pub(super) fn observation(world: &World, draws: &EpisodeDraws, num_adv: usize, i: usize, w: &mut Writer<'_>) {
    let st = &world.state;
    let me = st.agents[i];
    w.put2_as(ObsPart::OwnVelocity, me.p_vel);
    if i < num_adv {
        for l in &st.landmarks {
            w.put2_as(ObsPart::RelativePosition, rel(l.p_pos, me.p_pos));
        }
    } else {
        let goal = draws.goal.unwrap_or(0);
        w.put2_as(ObsPart::RelativePosition, rel(st.landmarks[goal].p_pos, me.p_pos));
        w.put(&push_color_for_goal(goal));
        for l in &st.landmarks {
            w.put2_as(ObsPart::RelativePosition, rel(l.p_pos, me.p_pos));
        }
        for lb in &world.landmarks {
            w.put(&lb.color);
        }
    }
    for (k, a) in st.agents.iter().enumerate() {
        if k != i {
            w.put2_as(ObsPart::RelativePosition, rel(a.p_pos, me.p_pos));
        }
    }
}

/// Good agent: −distance to the goal. Adversary: (closest good agent's distance to the
/// goal) − its own distance to the goal.
pub(super) fn rewards(world: &World, draws: &EpisodeDraws, num_adv: usize, out: &mut [f64]) {
    let st = &world.state;
    let n = st.agents.len();
    let goal = st.landmarks[draws.goal.unwrap_or(0)].p_pos;
    let good_min = (num_adv..n).map(|g| dist(st.agents[g].p_pos, goal)).fold(f64::INFINITY, f64::min);
    for (i, r) in out.iter_mut().enumerate().take(n) {
        *r = if i < num_adv { good_min - dist(goal, st.agents[i].p_pos) } else { -dist(st.agents[i].p_pos, goal) };
    }
}

/// The good agent's colour in simple_push, which depends on the goal drawn at reset: grey
/// with the goal landmark's channel raised (it is part of the good agent's observation).
pub(crate) fn push_color_for_goal(goal: usize) -> [f64; 3] {
    let mut c = [0.25, 0.25, 0.25];
    c[goal + 1] += 0.5;
    c
}
