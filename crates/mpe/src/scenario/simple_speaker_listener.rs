//! `simple_speaker_listener` (mpe2 `simple_speaker_listener_v4`): an immovable speaker sees
//! the goal landmark's colour and says one of three words; a silent listener hears the word
//! and must reach the goal. Both share −(listener's squared distance to the goal).

use super::common::{Writer, body, landmark, rel, reset_positions};
use super::{Built, EpisodeDraws, Kind, ObsPart};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World};

/// The landmark colours, red, green and blue.
const COLORS: [[f64; 3]; 3] = [[0.65, 0.15, 0.15], [0.15, 0.65, 0.15], [0.15, 0.15, 0.65]];

/// `speaker_0` (immovable, speaking) and `listener_0` (movable, silent), radius 0.075,
/// non-colliding; three landmarks of radius 0.04; a 3-word channel.
pub(super) fn make() -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let mut speaker = body("speaker_0".into(), false, 0.075, false, [0.25, 0.25, 0.25]);
    speaker.movable = false;
    speaker.silent = false;
    let listener = body("listener_0".into(), false, 0.075, false, [0.25, 0.25, 0.25]);
    let landmarks = (0..3).map(|j| landmark(j, 0.04, false, COLORS[j])).collect();
    (vec![speaker, listener], landmarks, Built { kind: Kind::SpeakerListener, num_adv: 0, dim_c: 3 })
}

/// The goal, then both agents and the landmarks uniform in [−1, 1]²; the listener takes a
/// light tint of the goal's colour.
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    let goal = rng.choose(3);
    world.agents[0].color = [0.25, 0.25, 0.25];
    world.agents[1].color = COLORS[goal].map(|c| c + 0.45);
    reset_positions(world, rng, 1.0);
    EpisodeDraws { goal: Some(goal), ..Default::default() }
}

/// Speaker: the goal colour (3). Listener: velocity, landmarks, the speaker's word.
pub(super) fn obs_dim(world: &World, i: usize) -> usize {
    if i == 0 { 3 } else { 2 + 2 * world.landmarks.len() + world.dim_c }
}

/// Speaker: `[goal colour]`; listener: `[vel, landmarks − pos, speaker's utterance]`.
pub(super) fn observation(world: &World, draws: &EpisodeDraws, i: usize, w: &mut Writer<'_>) {
    if i == 0 {
        w.put(&world.landmarks[draws.goal.unwrap_or(0)].color);
        return;
    }
    let st = &world.state;
    let me = st.agents[i];
    w.put2_as(ObsPart::OwnVelocity, me.p_vel);
    for l in &st.landmarks {
        w.put2_as(ObsPart::RelativePosition, rel(l.p_pos, me.p_pos));
    }
    w.put(world.comm(0));
}

/// Both agents: −(listener − goal)ᵀ(listener − goal).
pub(super) fn rewards(world: &World, draws: &EpisodeDraws, out: &mut [f64]) {
    let st = &world.state;
    let d = rel(st.agents[1].p_pos, st.landmarks[draws.goal.unwrap_or(0)].p_pos);
    let r = -(d[0] * d[0] + d[1] * d[1]);
    out[0] = r;
    out[1] = r;
}
