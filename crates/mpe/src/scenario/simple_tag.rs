//! `simple_tag`: predators chase prey around obstacles (mpe.md §5.4).
//!
//! Adversaries (predators, slower and larger) share a reward for every contact with a prey;
//! the prey are penalised for contacts and for leaving the arena (`boundary_penalty`). The guided tag
//! scenarios (mpe-legacy.md §5) are this scenario with distance shaping, other catch rewards
//! and no obstacles: their bodies are made in `guided_tag.rs`, and their reset, observation
//! and rewards are the ones here, selected by `Kind::Tag { catch, shaping }`.

use super::common::{
    ADV_COLOR, GOOD_COLOR, LANDMARK_COLOR, Writer, agent_name, body, boundary_penalty, landmark, put_landmarks_seen,
    put_others_seen, put_self, reset_positions,
};
use super::{Built, EpisodeDraws, Kind, Neighbours, ObsPart, SortScratch};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World, dist};

/// mpe2's simple_tag (`kind` is a [`Kind::Tag`]: catch reward 10, no shaping).
pub(super) fn make(
    legacy_names: bool,
    num_good: usize,
    num_adversaries: usize,
    num_obstacles: usize,
    kind: Kind,
) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let (agents, landmarks) = bodies(legacy_names, num_adversaries, num_good, num_obstacles);
    (agents, landmarks, Built { kind, num_adv: num_adversaries, dim_c: 2 })
}

/// The bodies of a tag world: `num_adv` red predators (radius 0.075, accel 3, max speed 1),
/// then `num_good` green prey (radius 0.05, accel 4, max speed 1.3), all colliding; then
/// `num_obstacles` grey colliding obstacles of radius 0.2.
pub(super) fn bodies(
    legacy_names: bool,
    num_adv: usize,
    num_good: usize,
    num_obstacles: usize,
) -> (Vec<AgentBody>, Vec<LandmarkBody>) {
    let mut agents = Vec::new();
    let mut landmarks = Vec::new();
    for i in 0..num_adv + num_good {
        let adversary = i < num_adv;
        let team_index = if adversary { i } else { i - num_adv };
        let mut b = body(
            agent_name(legacy_names, adversary, team_index, i),
            adversary,
            if adversary { 0.075 } else { 0.05 },
            true,
            if adversary { ADV_COLOR } else { GOOD_COLOR },
        );
        b.accel = Some(if adversary { 3.0 } else { 4.0 });
        b.max_speed = Some(if adversary { 1.0 } else { 1.3 });
        agents.push(b);
    }
    for j in 0..num_obstacles {
        landmarks.push(landmark(j, 0.2, true, LANDMARK_COLOR));
    }
    (agents, landmarks)
}

/// The prey's speed factor of each curriculum stage (mpe2's `CURRICULUM_STAGES`).
const PREY_SPEED_FACTOR: [f64; 3] = [0.5, 0.75, 1.0];

/// Agents uniform in [−1, 1]², obstacles in [−0.9, 0.9]², at rest. In curriculum stage
/// `stage`, the prey's acceleration and speed limit become the stage's factor times 4 and 1.3.
pub(super) fn reset(world: &mut World, num_adv: usize, stage: Option<usize>, rng: &mut ResetRng) -> EpisodeDraws {
    reset_positions(world, rng, 0.9);
    if let Some(stage) = stage {
        let factor = PREY_SPEED_FACTOR[stage.min(PREY_SPEED_FACTOR.len() - 1)];
        for prey in &mut world.agents[num_adv..] {
            prey.max_speed = Some(1.3 * factor);
            prey.accel = Some(4.0 * factor);
        }
    }
    EpisodeDraws::default()
}

/// Own velocity and position, obstacles, other agents, and the other prey's velocities; under
/// partial observability one velocity slot per agent seen.
pub(super) fn obs_dim(world: &World, num_adv: usize, nb: Neighbours, i: usize) -> usize {
    let n = world.agents.len();
    let landmarks = nb.landmarks.unwrap_or(world.landmarks.len());
    let good = n - num_adv;
    let other_good = if i < num_adv { good } else { good - 1 };
    let (others, velocities) = match nb.agents {
        None => (n - 1, other_good),
        Some(k) => (k, k),
    };
    4 + 2 * landmarks + 2 * others + 2 * velocities
}

/// `[vel, pos, obstacles − pos, other agents − pos, other prey's vel]` of agent `i`. Under
/// partial observability: the nearest obstacles and agents, then the velocity of each agent
/// seen (zeros for a predator), zero-padded (mpe2's `padded_velocities`).
pub(super) fn observation(
    world: &World,
    num_adv: usize,
    nb: Neighbours,
    i: usize,
    w: &mut Writer<'_>,
    scratch: &mut SortScratch,
) {
    put_self(world, i, w);
    put_landmarks_seen(world, i, nb.landmarks, w, scratch);
    put_others_seen(world, i, nb.agents, w, scratch);
    let st = &world.state;
    match nb.agents {
        None => {
            for (k, a) in st.agents.iter().enumerate() {
                if k != i && k >= num_adv {
                    w.put2_as(ObsPart::OtherVelocity, a.p_vel);
                }
            }
        }
        Some(limit) => {
            for k in scratch.seen() {
                let v = if k >= num_adv { st.agents[k].p_vel } else { [0.0, 0.0] };
                w.put2_as(ObsPart::OtherVelocity, v);
            }
            w.put_zeros(2 * (limit - scratch.order.len()));
        }
    }
}

/// Predators (shared): +`catch` per predator–prey contact, with `shaping` −0.1 × each
/// predator's distance to its nearest prey. Prey: −`catch` per contact, −[`bound`] per
/// coordinate, with `shaping` +0.1 × its distance to each predator.
pub(super) fn rewards(world: &World, num_adv: usize, catch: f64, shaping: bool, out: &mut [f64]) {
    let st = &world.state;
    let n = st.agents.len();
    let na = num_adv;
    // adversary reward is shared by the whole team
    let mut adv = 0.0;
    if shaping {
        for a in 0..na {
            let m = (na..n).map(|g| dist(st.agents[g].p_pos, st.agents[a].p_pos)).fold(f64::INFINITY, f64::min);
            adv -= 0.1 * m;
        }
    }
    for g in na..n {
        for a in 0..na {
            if world.agents_touch(g, a) {
                adv += catch;
            }
        }
    }
    for (i, r) in out.iter_mut().enumerate().take(n) {
        if i < na {
            *r = adv;
            continue;
        }
        let mut rew = 0.0;
        if shaping {
            for a in 0..na {
                rew += 0.1 * dist(st.agents[i].p_pos, st.agents[a].p_pos);
            }
        }
        for a in 0..na {
            if world.agents_touch(a, i) {
                rew -= catch;
            }
        }
        for p in 0..2 {
            rew -= boundary_penalty(st.agents[i].p_pos[p].abs());
        }
        *r = rew;
    }
}
/// `terminate_on_success`: every prey touches at least one predator.
pub(super) fn all_caught(world: &World, num_adv: usize) -> bool {
    let n = world.agents.len();
    (num_adv..n).all(|g| (0..num_adv).any(|a| world.agents_touch(g, a)))
}
