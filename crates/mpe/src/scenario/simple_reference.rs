//! `simple_reference` (mpe2 `simple_reference_v3`): two agents, three coloured landmarks.
//!
//! Each agent has a goal landmark that only the *other* agent knows (it sees the goal's
//! colour), so both must speak (a 10-word channel) and listen. Every agent moves and speaks:
//! its discrete action is `move + 5 · word` (50 actions), its continuous one
//! `[move (5), word (10)]`. Reward: a mix, by `local_ratio`, of the agent's own term and the
//! team's mean, where an agent's term is −(the *other* agent's distance to this agent's goal).

use super::common::{Writer, body, landmark, rel, reset_positions};
use super::{Built, EpisodeDraws, Kind, ObsPart};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World, dist};

/// The landmark colours, red, green and blue.
const COLORS: [[f64; 3]; 3] = [[0.75, 0.25, 0.25], [0.25, 0.75, 0.25], [0.25, 0.25, 0.75]];

/// Two speaking, non-colliding agents (radius 0.05) and three non-colliding landmarks;
/// a 10-word channel.
pub(super) fn make(local_ratio: f64) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let agents = (0..2)
        .map(|i| {
            let mut b = body(format!("agent_{i}"), false, 0.05, false, [0.25, 0.25, 0.25]);
            b.silent = false;
            b
        })
        .collect();
    let landmarks = (0..3).map(|j| landmark(j, 0.05, false, COLORS[j])).collect();
    (agents, landmarks, Built { kind: Kind::Reference { local_ratio }, num_adv: 0, dim_c: 10 })
}

/// Agent 0's goal, agent 1's goal, then agents and landmarks uniform in [−1, 1]². Each
/// agent is coloured after the goal it must reach (which the other one knows).
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    let goals = vec![rng.choose(3), rng.choose(3)];
    world.agents[1].color = COLORS[goals[0]];
    world.agents[0].color = COLORS[goals[1]];
    reset_positions(world, rng, 1.0);
    EpisodeDraws { agent_goals: goals, ..Default::default() }
}

/// Velocity, the three landmarks, the colour of the goal it knows, the other's word.
pub(super) fn obs_dim(world: &World) -> usize {
    2 + 2 * world.landmarks.len() + 3 + world.dim_c
}

/// `[vel, landmarks − pos, colour of own goal landmark, other agent's utterance]`.
pub(super) fn observation(world: &World, draws: &EpisodeDraws, i: usize, w: &mut Writer<'_>) {
    let st = &world.state;
    let me = st.agents[i];
    w.put2_as(ObsPart::OwnVelocity, me.p_vel);
    for l in &st.landmarks {
        w.put2_as(ObsPart::RelativePosition, rel(l.p_pos, me.p_pos));
    }
    w.put(&world.landmarks[draws.agent_goals[i]].color);
    w.put(world.comm(1 - i));
}

/// Agent i's term −‖other − goal_i‖; reward = mean · (1 − local_ratio) + own · local_ratio.
pub(super) fn rewards(world: &World, draws: &EpisodeDraws, local_ratio: f64, out: &mut [f64]) {
    let st = &world.state;
    let own = |i: usize| -dist(st.agents[1 - i].p_pos, st.landmarks[draws.agent_goals[i]].p_pos);
    let (r0, r1) = (own(0), own(1));
    // Python's sum() starts from the integer 0
    let mean = (0.0 + r0 + r1) / 2.0;
    out[0] = mean * (1.0 - local_ratio) + r0 * local_ratio;
    out[1] = mean * (1.0 - local_ratio) + r1 * local_ratio;
}
