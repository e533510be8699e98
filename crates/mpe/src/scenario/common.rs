//! Helpers every scenario shares: agent naming, body and landmark constructors, the palette,
//! the observation [`Writer`], relative positions and the uniform reset of positions.

use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World};

/// simple_spread's agents.
pub(super) const SPREAD_COLOR: [f64; 3] = [0.35, 0.35, 0.85];
/// simple_spread's landmarks and simple_tag's obstacles.
pub(super) const LANDMARK_COLOR: [f64; 3] = [0.25, 0.25, 0.25];
/// simple_tag's prey.
pub(super) const GOOD_COLOR: [f64; 3] = [0.35, 0.85, 0.35];
/// The adversaries of simple_adversary and simple_tag.
pub(super) const ADV_COLOR: [f64; 3] = [0.85, 0.35, 0.35];

/// Names in the modern (`adversary_0`, `agent_0`) or legacy (`agent 0`) convention.
pub(super) fn agent_name(legacy: bool, adversary: bool, team_index: usize, world_index: usize) -> String {
    if legacy {
        format!("agent {world_index}")
    } else if adversary {
        format!("adversary_{team_index}")
    } else {
        format!("agent_{team_index}")
    }
}

/// An agent of mass 1 with the default force gain and no speed clamp.
pub(super) fn body(name: String, adversary: bool, size: f64, collide: bool, color: [f64; 3]) -> AgentBody {
    AgentBody { name, adversary, size, accel: None, max_speed: None, collide, mass: 1.0, color }
}

/// Landmark `j`, named `landmark {j}` in both conventions.
pub(super) fn landmark(j: usize, size: f64, collide: bool, color: [f64; 3]) -> LandmarkBody {
    LandmarkBody { name: format!("landmark {j}"), size, collide, color }
}

/// Every agent, then every landmark, at rest at uniform positions: agents in [−1, 1]²,
/// landmarks in [−`landmark_lim`, `landmark_lim`]² (x before y for each entity; mpe.md §5
/// reset orders). A scenario that draws a goal does so before calling this.
pub(super) fn reset_positions(world: &mut World, rng: &mut ResetRng, landmark_lim: f64) {
    for st in &mut world.state.agents {
        let x = rng.uniform(-1.0, 1.0);
        let y = rng.uniform(-1.0, 1.0);
        st.p_pos = [x, y];
        st.p_vel = [0.0, 0.0];
    }
    for st in &mut world.state.landmarks {
        let x = rng.uniform(-landmark_lim, landmark_lim);
        let y = rng.uniform(-landmark_lim, landmark_lim);
        st.p_pos = [x, y];
        st.p_vel = [0.0, 0.0];
    }
}

/// Writes values into a fixed-length buffer (an agent's observation, no allocation).
pub(super) struct Writer<'a> {
    /// The buffer, of the agent's observation length.
    pub(super) out: &'a mut [f64],
    /// How many values have been written.
    pub(super) at: usize,
}

impl Writer<'_> {
    /// Append a 2-vector.
    #[inline]
    pub(super) fn put2(&mut self, v: [f64; 2]) {
        self.out[self.at] = v[0];
        self.out[self.at + 1] = v[1];
        self.at += 2;
    }

    /// Append a slice.
    #[inline]
    pub(super) fn put(&mut self, vals: &[f64]) {
        self.out[self.at..self.at + vals.len()].copy_from_slice(vals);
        self.at += vals.len();
    }
}

/// `a − b`, componentwise (the position of `a` relative to `b`).
#[inline]
pub(super) fn rel(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
