//! `simple`: one agent, one landmark; reward −(squared distance) (mpe.md §5.5).
//!
//! The only scenario without communication (`dim_c = 0`) and without collisions.

use super::common::{Writer, agent_name, body, landmark, rel, reset_positions};
use super::{Built, EpisodeDraws, Kind, ObsPart};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World};

/// The bodies: one grey agent of radius 0.05, one red landmark of radius 0.05.
pub(super) fn make(legacy_names: bool) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let agents = vec![body(agent_name(legacy_names, false, 0, 0), false, 0.05, false, [0.25, 0.25, 0.25])];
    let landmarks = vec![landmark(0, 0.05, false, [0.75, 0.25, 0.25])];
    (agents, landmarks, Built { kind: Kind::Simple, num_adv: 0, dim_c: 0 })
}

/// Agent and landmark uniform in [−1, 1]², at rest; nothing else is drawn.
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    reset_positions(world, rng, 1.0);
    EpisodeDraws::default()
}

/// Own velocity and the landmark's relative position.
pub(super) fn obs_dim() -> usize {
    4
}

/// `[vel, landmark − pos]` of agent `i`.
pub(super) fn observation(world: &World, i: usize, w: &mut Writer<'_>) {
    let st = &world.state;
    let me = st.agents[i];
    w.put2_as(ObsPart::OwnVelocity, me.p_vel);
    w.put2_as(ObsPart::RelativePosition, rel(st.landmarks[0].p_pos, me.p_pos));
}

/// −(squared distance from the agent to the landmark).
pub(super) fn rewards(world: &World, out: &mut [f64]) {
    let st = &world.state;
    let d = rel(st.agents[0].p_pos, st.landmarks[0].p_pos);
    out[0] = -(d[0] * d[0] + d[1] * d[1]);
}
