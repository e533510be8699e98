//! `simple_world_comm` (mpe2 `simple_world_comm_v3`): predators led by a speaking leader hunt
//! prey that eat food and hide in forests.
//!
//! World order: the leader (`leadadversary_0`), the other predators (`adversary_k`), the prey
//! (`agent_k`); landmarks: obstacles (colliding), food, forests. Only the leader speaks
//! (4 words: discrete action `move + 5 · word`). Forests hide: an agent sees another one's
//! position and velocity only if both are in one forest, or neither is in any, or it is the
//! leader; otherwise it sees zeros in those slots. Every observation also says which forests
//! the agent itself is in (±1) and, for predators, the leader's word.

use super::common::{
    Writer, body, boundary_penalty, landmark, overlap, put_self_and_landmarks, rel, reset_agents, reset_landmarks,
};
use super::{Built, EpisodeDraws, Kind, ObsPart};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World, dist};

/// How many landmarks of each sort, in world order (obstacles, food, forests).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Layout {
    /// Colliding obstacles (radius 0.2).
    pub obstacles: usize,
    /// Food (radius 0.03).
    pub food: usize,
    /// Forests (radius 0.3).
    pub forests: usize,
}

impl Layout {
    fn food(&self) -> std::ops::Range<usize> {
        self.obstacles..self.obstacles + self.food
    }
    fn forests(&self) -> std::ops::Range<usize> {
        self.obstacles + self.food..self.obstacles + self.food + self.forests
    }
}

/// Predators (radius 0.075, accel 3, max speed 1; the first leads and speaks), prey
/// (radius 0.045, accel 4, max speed 1.3), all colliding; a 4-word channel.
pub(super) fn make(
    num_good: usize,
    num_adv: usize,
    obstacles: usize,
    food: usize,
    forests: usize,
) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let mut agents = Vec::new();
    for i in 0..num_adv + num_good {
        let adversary = i < num_adv;
        let name = match i {
            0 => "leadadversary_0".to_string(),
            _ if adversary => format!("adversary_{}", i - 1),
            _ => format!("agent_{}", i - num_adv),
        };
        let color = match (adversary, i == 0) {
            (true, true) => [0.95 - 0.3, 0.45 - 0.3, 0.45 - 0.3],
            (true, false) => [0.95, 0.45, 0.45],
            _ => [0.45, 0.95, 0.45],
        };
        let mut b = body(name, adversary, if adversary { 0.075 } else { 0.045 }, true, color);
        b.accel = Some(if adversary { 3.0 } else { 4.0 });
        b.max_speed = Some(if adversary { 1.0 } else { 1.3 });
        b.silent = i > 0;
        agents.push(b);
    }
    let mut landmarks: Vec<LandmarkBody> = (0..obstacles).map(|j| landmark(j, 0.2, true, [0.25, 0.25, 0.25])).collect();
    for j in 0..food {
        let mut l = landmark(j, 0.03, false, [0.15, 0.15, 0.65]);
        l.name = format!("food {j}");
        landmarks.push(l);
    }
    for j in 0..forests {
        let mut l = landmark(j, 0.3, false, [0.6, 0.9, 0.6]);
        l.name = format!("forest {j}");
        landmarks.push(l);
    }
    let layout = Layout { obstacles, food, forests };
    (agents, landmarks, Built { kind: Kind::WorldComm { layout }, num_adv, dim_c: 4 })
}

/// Agents in [−1, 1]²; every landmark in [−0.9, 0.9]²; then food and forests drawn again
/// (mpe2's reset loops over them twice: the second draws stand).
pub(super) fn reset(world: &mut World, layout: Layout, rng: &mut ResetRng) -> EpisodeDraws {
    reset_agents(world, rng);
    let nl = world.landmarks.len();
    reset_landmarks(world, rng, 0..nl, 0.9);
    reset_landmarks(world, rng, layout.food(), 0.9);
    reset_landmarks(world, rng, layout.forests(), 0.9);
    EpisodeDraws::default()
}

/// Predators: velocity, position, landmarks, others, prey velocities, forests, the word;
/// prey: the same without the word and with the other prey's velocities last.
pub(super) fn obs_dim(world: &World, layout: Layout, num_adv: usize, i: usize) -> usize {
    let n = world.agents.len();
    let nl = world.landmarks.len();
    let good = n - num_adv;
    let other_good = if i < num_adv { good } else { good - 1 };
    let word = if i < num_adv { world.dim_c } else { 0 };
    4 + 2 * nl + 2 * (n - 1) + 2 * other_good + layout.forests + word
}

/// Whether agent `i` is inside forest `f` (a landmark index).
fn in_forest(world: &World, i: usize, f: usize) -> bool {
    overlap(world.state.agents[i].p_pos, world.state.landmarks[f].p_pos, world.agents[i].size, world.landmarks[f].size)
}

/// Whether agent `i` sees agent `k` (mpe2's forest rule).
fn sees(world: &World, layout: Layout, i: usize, k: usize) -> bool {
    let mut mine_any = false;
    let mut theirs_any = false;
    for f in layout.forests() {
        let (mine, theirs) = (in_forest(world, i, f), in_forest(world, k, f));
        if mine && theirs {
            return true;
        }
        mine_any |= mine;
        theirs_any |= theirs;
    }
    (!mine_any && !theirs_any) || i == 0
}

/// `[vel, pos, landmarks − pos, others − pos (or 0), (prey vel), forests ±1, (word)]`.
pub(super) fn observation(world: &World, layout: Layout, num_adv: usize, i: usize, w: &mut Writer<'_>) {
    let st = &world.state;
    let me = st.agents[i];
    put_self_and_landmarks(world, i, w);
    for (k, a) in st.agents.iter().enumerate() {
        if k != i {
            w.put2_as(
                ObsPart::RelativePosition,
                if sees(world, layout, i, k) { rel(a.p_pos, me.p_pos) } else { [0.0, 0.0] },
            );
        }
    }
    let prey_velocities = |w: &mut Writer<'_>| {
        for (k, a) in st.agents.iter().enumerate().skip(num_adv) {
            if k != i {
                w.put2_as(ObsPart::OtherVelocity, if sees(world, layout, i, k) { a.p_vel } else { [0.0, 0.0] });
            }
        }
    };
    let forests = |w: &mut Writer<'_>| {
        for f in layout.forests() {
            w.put(&[if in_forest(world, i, f) { 1.0 } else { -1.0 }]);
        }
    };
    if i < num_adv {
        prey_velocities(w);
        forests(w);
        w.put(world.comm(0));
    } else {
        forests(w);
        prey_velocities(w);
    }
}

/// Predators: −0.1 × distance to the nearest prey, +5 per predator–prey contact (any
/// predator). Prey: −5 per predator touching it, −2 × boundary penalty per coordinate, +2 per
/// food touched, −0.05 × distance to the nearest food.
pub(super) fn rewards(world: &World, layout: Layout, num_adv: usize, out: &mut [f64]) {
    let st = &world.state;
    let n = st.agents.len();
    let mut contacts = 0.0;
    for g in num_adv..n {
        for a in 0..num_adv {
            if world.agents_touch(g, a) {
                contacts += 5.0;
            }
        }
    }
    for (i, r) in out.iter_mut().enumerate().take(n) {
        let me = st.agents[i].p_pos;
        if i < num_adv {
            let nearest = (num_adv..n).map(|g| dist(st.agents[g].p_pos, me)).fold(f64::INFINITY, f64::min);
            let mut rew = 0.0 - 0.1 * nearest;
            // one +5 per contact, added one at a time as mpe2 does
            let mut left = contacts;
            while left > 0.0 {
                rew += 5.0;
                left -= 5.0;
            }
            *r = rew;
            continue;
        }
        let mut rew = 0.0;
        for a in 0..num_adv {
            if world.agents_touch(a, i) {
                rew -= 5.0;
            }
        }
        for x in me {
            rew -= 2.0 * boundary_penalty(x.abs());
        }
        for f in layout.food() {
            if overlap(me, st.landmarks[f].p_pos, world.agents[i].size, world.landmarks[f].size) {
                rew += 2.0;
            }
        }
        let nearest = layout.food().map(|f| dist(st.landmarks[f].p_pos, me)).fold(f64::INFINITY, f64::min);
        rew -= 0.05 * nearest;
        *r = rew;
    }
}
