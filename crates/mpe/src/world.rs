//! Entities and the physics step (mpe.md §3, mpe-legacy.md §2).

use serde::{Deserialize, Serialize};

/// Which integration order a world step uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// mpe2 / PettingZoo ≥ 1.23: position with the old velocity, then damping, force, clamp.
    #[default]
    Modern,
    /// The original openai core: damping, force, clamp, then position with the new velocity.
    Legacy,
}

/// Static parameters of an agent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentBody {
    /// Name, e.g. `"adversary_0"` (modern) or `"agent 0"` (legacy).
    pub name: String,
    /// Whether it is on the adversary (predator) team.
    pub adversary: bool,
    /// Radius.
    pub size: f64,
    /// Force gain; `None` uses the default sensitivity 5.0.
    pub accel: Option<f64>,
    /// Speed clamp, if any.
    pub max_speed: Option<f64>,
    /// Whether it takes part in contact forces.
    pub collide: bool,
    /// Whether it moves (false for the speakers of simple_speaker_listener and simple_crypto).
    pub movable: bool,
    /// Whether it cannot speak (its communication state stays zero).
    pub silent: bool,
    /// Mass (1 everywhere but collect_treasure's deposits, 2.25).
    pub mass: f64,
    /// RGB colour (observed in simple_push).
    pub color: [f64; 3],
}

/// Static parameters of a landmark (immovable in every scenario here).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LandmarkBody {
    /// Name, e.g. `"landmark 0"`.
    pub name: String,
    /// Radius.
    pub size: f64,
    /// Whether it takes part in contact forces (tag obstacles do).
    pub collide: bool,
    /// RGB colour.
    pub color: [f64; 3],
}

/// Position and velocity of one entity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EntityState {
    /// Position (x, y).
    pub p_pos: [f64; 2],
    /// Velocity (x, y).
    pub p_vel: [f64; 2],
}

/// The dynamic state of a world: agents then landmarks, in world order, and the agents'
/// communication states.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WorldState {
    /// Agent states.
    pub agents: Vec<EntityState>,
    /// Landmark states.
    pub landmarks: Vec<EntityState>,
    /// Every agent's utterance `c`, `dim_c` values per agent in agent order (all zero for
    /// silent agents; empty when the world has no channel).
    #[serde(default)]
    pub comm: Vec<f64>,
}

/// World constants (mpe.md §1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Physics {
    /// Time step (0.1 s).
    pub dt: f64,
    /// Velocity damping (0.25).
    pub damping: f64,
    /// Contact force gain (100).
    pub contact_force: f64,
    /// Contact margin k (0.001).
    pub contact_margin: f64,
    /// Force gain when an agent's accel is unset (5.0).
    pub default_sensitivity: f64,
    /// Integration order.
    pub integrator: Integrator,
}

impl Default for Physics {
    fn default() -> Self {
        Self {
            dt: 0.1,
            damping: 0.25,
            contact_force: 100.0,
            contact_margin: 1e-3,
            default_sensitivity: 5.0,
            integrator: Integrator::Modern,
        }
    }
}

/// numpy's `logaddexp(0, v)`, evaluated with the same branches.
///
/// Two shortcuts give the same bits and skip most of the work for entities far apart (the
/// common case): `exp(v)` is exactly 0 below −746, and `ln_1p(x)` returns `x` itself for
/// `x < 2⁻⁵⁴` (glibc's `log1p` does, and the correctly rounded value is `x` there too).
#[inline]
fn softplus(v: f64) -> f64 {
    const TINY: f64 = 5.551_115_123_125_783e-17; // 2^-54
    let log1p_exp = |w: f64| {
        if w < -746.0 {
            return 0.0;
        }
        let e = w.exp();
        if e < TINY { e } else { e.ln_1p() }
    };
    if v == 0.0 {
        std::f64::consts::LN_2
    } else if v > 0.0 {
        v + log1p_exp(-v)
    } else {
        log1p_exp(v)
    }
}

/// Distance with numpy's evaluation order: sqrt(dx·dx + dy·dy) of a − b.
#[inline]
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    (dx * dx + dy * dy).sqrt()
}

/// A world: static bodies, dynamic state and per-step scratch (no allocation per step).
#[derive(Clone, Debug)]
pub struct World {
    /// Agent bodies, in world order.
    pub agents: Vec<AgentBody>,
    /// Landmark bodies, in world order.
    pub landmarks: Vec<LandmarkBody>,
    /// Constants.
    pub physics: Physics,
    /// Size of the communication channel (`dim_c`).
    pub dim_c: usize,
    /// Current state.
    pub state: WorldState,
    /// Colliding entity pairs (a < b in entity order, at least one of them movable).
    pairs: Vec<(usize, usize)>,
    /// Force on every agent this step.
    force: Vec<[f64; 2]>,
}

impl World {
    /// Build a world with every entity at rest at the origin and every agent silent-zero.
    pub fn new(agents: Vec<AgentBody>, landmarks: Vec<LandmarkBody>, physics: Physics, dim_c: usize) -> Self {
        let n = agents.len();
        let mut collide: Vec<bool> = agents.iter().map(|a| a.collide).collect();
        collide.extend(landmarks.iter().map(|l| l.collide));
        let movable = |e: usize| e < n && agents[e].movable;
        let mut pairs = Vec::new();
        for a in 0..collide.len() {
            for b in (a + 1)..collide.len() {
                // a pair of immovable entities (every landmark, the speakers) has no effect
                if collide[a] && collide[b] && (movable(a) || movable(b)) {
                    pairs.push((a, b));
                }
            }
        }
        let state = WorldState {
            agents: vec![EntityState::default(); n],
            landmarks: vec![EntityState::default(); landmarks.len()],
            comm: vec![0.0; n * dim_c],
        };
        Self { agents, landmarks, physics, dim_c, state, pairs, force: vec![[0.0; 2]; n] }
    }

    /// Agent `i`'s utterance (`dim_c` values).
    #[inline]
    pub fn comm(&self, i: usize) -> &[f64] {
        &self.state.comm[i * self.dim_c..(i + 1) * self.dim_c]
    }

    /// Position of entity `e` in entity order (agents, then landmarks).
    #[inline]
    fn pos(&self, e: usize) -> [f64; 2] {
        let n = self.agents.len();
        if e < n { self.state.agents[e].p_pos } else { self.state.landmarks[e - n].p_pos }
    }

    #[inline]
    fn size(&self, e: usize) -> f64 {
        let n = self.agents.len();
        if e < n { self.agents[e].size } else { self.landmarks[e - n].size }
    }

    /// The force gain of agent `i`.
    #[inline]
    pub fn sensitivity(&self, i: usize) -> f64 {
        self.agents[i].accel.unwrap_or(self.physics.default_sensitivity)
    }

    /// One world step with the scaled action force `u[i]` of every agent (mpe.md §3).
    pub fn step(&mut self, u: &[[f64; 2]]) {
        debug_assert_eq!(u.len(), self.agents.len());
        let n = self.agents.len();
        // 1. action force (+ 0.0: the unset u_noise)
        for (f, ui) in self.force.iter_mut().zip(u) {
            *f = [ui[0] + 0.0, ui[1] + 0.0];
        }
        // 2. contact forces from start-of-step positions, in pair order
        let k = self.physics.contact_margin;
        for idx in 0..self.pairs.len() {
            let (a, b) = self.pairs[idx];
            let pa = self.pos(a);
            let pb = self.pos(b);
            let delta = [pa[0] - pb[0], pa[1] - pb[1]];
            let d = (delta[0] * delta[0] + delta[1] * delta[1]).sqrt();
            let dmin = self.size(a) + self.size(b);
            // Far apart, −(d − dmin)/k < −746: the penetration is exactly 0, so is the force
            // (±0), and adding ±0 leaves every force unchanged (none is ever −0).
            if d - dmin > 750.0 * k {
                continue;
            }
            let penetration = softplus(-(d - dmin) / k) * k;
            let cf = self.physics.contact_force;
            let fx = ((cf * delta[0]) / d) * penetration;
            let fy = ((cf * delta[1]) / d) * penetration;
            // a is an agent (pairs start at an agent or are skipped); b may be a landmark
            if self.agents[a].movable {
                self.force[a] = [fx + self.force[a][0], fy + self.force[a][1]];
            }
            if b < n && self.agents[b].movable {
                self.force[b] = [-fx + self.force[b][0], -fy + self.force[b][1]];
            }
        }
        // 3. integrate every movable entity (the movable agents)
        let dt = self.physics.dt;
        let keep = 1.0 - self.physics.damping;
        for i in 0..n {
            let body = &self.agents[i];
            if !body.movable {
                continue;
            }
            let st = &mut self.state.agents[i];
            let f = self.force[i];
            match self.physics.integrator {
                Integrator::Modern => {
                    st.p_pos = [st.p_pos[0] + st.p_vel[0] * dt, st.p_pos[1] + st.p_vel[1] * dt];
                    st.p_vel = [st.p_vel[0] * keep, st.p_vel[1] * keep];
                    st.p_vel = [st.p_vel[0] + (f[0] / body.mass) * dt, st.p_vel[1] + (f[1] / body.mass) * dt];
                    clamp_speed(&mut st.p_vel, body.max_speed);
                }
                Integrator::Legacy => {
                    st.p_vel = [st.p_vel[0] * keep, st.p_vel[1] * keep];
                    st.p_vel = [st.p_vel[0] + (f[0] / body.mass) * dt, st.p_vel[1] + (f[1] / body.mass) * dt];
                    clamp_speed(&mut st.p_vel, body.max_speed);
                    st.p_pos = [st.p_pos[0] + st.p_vel[0] * dt, st.p_pos[1] + st.p_vel[1] * dt];
                }
            }
        }
    }

    /// Whether agents `i` and `j` overlap: dist < size_i + size_j (strict).
    #[inline]
    pub fn agents_touch(&self, i: usize, j: usize) -> bool {
        dist(self.state.agents[i].p_pos, self.state.agents[j].p_pos) < self.agents[i].size + self.agents[j].size
    }
}

#[inline]
fn clamp_speed(v: &mut [f64; 2], max_speed: Option<f64>) {
    if let Some(max) = max_speed {
        let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
        if speed > max {
            *v = [(v[0] / speed) * max, (v[1] / speed) * max];
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn softplus_shortcuts_give_the_same_bits() {
        let reference = |v: f64| if v > 0.0 { v + (-v).exp().ln_1p() } else { v.exp().ln_1p() };
        let mut v = -800.0;
        while v < 40.0 {
            if v != 0.0 {
                assert_eq!(super::softplus(v).to_bits(), reference(v).to_bits(), "v = {v}");
            }
            v += 0.012_345_678_9;
        }
    }
}
