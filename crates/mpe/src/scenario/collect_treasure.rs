//! `collect_treasure` (mpe2 `collect_treasure_v1`): collectors pick up treasures and carry
//! them to the deposit agent of the treasure's type.
//!
//! World order: `collector_0..`, then `deposit_0..` (deposit k accepts type k; mass 2.25);
//! landmarks are the treasures. Nobody collides physically (overlapping collectors are
//! penalised in the reward instead). After each physics step, [`post_step`]:
//! 1. every live treasure touched by an empty-handed collector is picked up by the first
//!    such collector (+5 to everyone) and parked at (−999, −999); every treasure already dead
//!    before this step respawns (a uniform draw against the respawn probability 1, a position
//!    in [−0.95, 0.95]², a type);
//! 2. every holding collector touching the deposit of its type delivers (+5 to everyone).
//!
//! Respawns draw from a copy of the reset stream taken before the reset's own draws (mpe2
//! deep-copies its generator into the world), so they never advance the reset stream.

use super::common::{Writer, blas_norm, body, overlap, rel};
use super::{Built, EpisodeDraws, Kind, ObsPart, SortScratch, TreasureState};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World, dist};

/// One colour per treasure type (blue, orange, green, red, purple, brown).
const TYPE_COLORS: [[f64; 3]; 6] = [
    [0.212, 0.408, 0.776],
    [0.945, 0.553, 0.000],
    [0.169, 0.627, 0.173],
    [0.839, 0.149, 0.157],
    [0.580, 0.404, 0.741],
    [0.549, 0.337, 0.294],
];

/// Most deposit (treasure) types.
pub(super) const MAX_TYPES: usize = TYPE_COLORS.len();

/// Where a picked-up treasure waits until it respawns.
const PARKED: [f64; 2] = [-999.0, -999.0];

/// Collectors' colour when empty-handed.
const EMPTY: [f64; 3] = [0.85, 0.85, 0.85];

/// Collectors (radius 0.05) and deposits (radius 0.075, mass 2.25), all silent, accel 1.5,
/// max speed 1, not colliding; treasures of radius 0.025.
pub(super) fn make(collectors: usize, deposits: usize, treasures: usize) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let mut agents = Vec::new();
    for i in 0..collectors + deposits {
        let collector = i < collectors;
        let (name, size, color) = if collector {
            (format!("collector_{i}"), 0.05, EMPTY)
        } else {
            (format!("deposit_{}", i - collectors), 0.075, TYPE_COLORS[i - collectors].map(|c| c * 0.35))
        };
        let mut b = body(name, false, size, false, color);
        b.accel = Some(1.5);
        b.max_speed = Some(1.0);
        b.mass = if collector { 1.0 } else { 2.25 };
        agents.push(b);
    }
    let landmarks = (0..treasures)
        .map(|j| LandmarkBody { name: format!("treasure_{j}"), size: 0.025, collide: false, color: TYPE_COLORS[0] })
        .collect();
    (agents, landmarks, Built { kind: Kind::Treasure { collectors }, num_adv: 0, dim_c: 2 })
}

fn types(world: &World, collectors: usize) -> usize {
    world.agents.len() - collectors
}

/// Copy the stream for the respawns; agents in [−1, 1]² holding nothing; each treasure a
/// type, then a position in [−0.95, 0.95]².
pub(super) fn reset(world: &mut World, collectors: usize, rng: &mut ResetRng) -> EpisodeDraws {
    let step_rng = Some(rng.clone());
    super::common::reset_agents(world, rng);
    for a in &mut world.agents[..collectors] {
        a.color = EMPTY;
    }
    let n_types = types(world, collectors);
    let nt = world.landmarks.len();
    let mut kind = Vec::with_capacity(nt);
    for j in 0..nt {
        let t = rng.choose(n_types);
        kind.push(t);
        world.landmarks[j].color = TYPE_COLORS[t];
        let x = rng.uniform(-0.95, 0.95);
        let y = rng.uniform(-0.95, 0.95);
        world.state.landmarks[j].p_pos = [x, y];
        world.state.landmarks[j].p_vel = [0.0, 0.0];
    }
    let treasure = TreasureState {
        holding: vec![None; world.agents.len()],
        alive: vec![true; nt],
        kind,
        collected: 0.0,
        delivered: 0.0,
    };
    EpisodeDraws { treasure, step_rng, ..Default::default() }
}

/// Pickups and respawns, then deliveries (module docs).
pub(super) fn post_step(world: &mut World, draws: &mut EpisodeDraws, collectors: usize) {
    let n_types = types(world, collectors);
    let ts = &mut draws.treasure;
    ts.collected = 0.0;
    ts.delivered = 0.0;
    for j in 0..world.landmarks.len() {
        if ts.alive[j] {
            let lm = world.state.landmarks[j].p_pos;
            for c in 0..collectors {
                let touching = overlap(lm, world.state.agents[c].p_pos, world.landmarks[j].size, world.agents[c].size);
                if ts.holding[c].is_none() && touching {
                    ts.collected += 5.0;
                    ts.alive[j] = false;
                    ts.holding[c] = Some(ts.kind[j]);
                    world.agents[c].color = world.landmarks[j].color.map(|v| 0.85 * v);
                    world.state.landmarks[j].p_pos = PARKED;
                    break;
                }
            }
        } else if let Some(rng) = draws.step_rng.as_mut() {
            // respawn probability 1: the draw is taken and always passes
            if rng.uniform(0.0, 1.0) <= 1.0 {
                let x = rng.uniform(-0.95, 0.95);
                let y = rng.uniform(-0.95, 0.95);
                world.state.landmarks[j].p_pos = [x, y];
                let t = rng.choose(n_types);
                ts.kind[j] = t;
                world.landmarks[j].color = TYPE_COLORS[t];
                ts.alive[j] = true;
            }
        }
    }
    let n = world.agents.len();
    for c in 0..collectors {
        if let Some(held) = ts.holding[c] {
            let deposit = collectors + held;
            if deposit < n && world.agents_touch(c, deposit) {
                ts.delivered += 5.0;
                ts.holding[c] = None;
                world.agents[c].color = EMPTY;
            }
        }
    }
}

/// Collectors: position, velocity, holding (one-hot); everyone: the other agents nearest
/// first (relative position, velocity, encoding), then the treasures nearest first.
pub(super) fn obs_dim(world: &World, collectors: usize, i: usize) -> usize {
    let n_types = types(world, collectors);
    let n = world.agents.len();
    let own = if i < collectors { 4 + n_types } else { 4 };
    own + (n - 1) * (4 + 2 * n_types) + world.landmarks.len() * (2 + n_types)
}

fn put_one_hot(w: &mut Writer<'_>, k: Option<usize>, n: usize) {
    for j in 0..n {
        w.put(&[if k == Some(j) { 1.0 } else { 0.0 }]);
    }
}

/// `[pos, vel, (holding), per other agent by distance: rel pos, vel, [deposit type, holding
/// type], per treasure by distance (dead ones last, zeroed): rel pos, type]`. Ties keep world
/// order, as Python's stable sort does.
pub(super) fn observation(
    world: &World,
    draws: &EpisodeDraws,
    collectors: usize,
    i: usize,
    w: &mut Writer<'_>,
    scratch: &mut SortScratch,
) {
    let n_types = types(world, collectors);
    let st = &world.state;
    let ts = &draws.treasure;
    let me = st.agents[i];
    w.put2_as(ObsPart::OwnPosition, me.p_pos);
    w.put2_as(ObsPart::OwnVelocity, me.p_vel);
    if i < collectors {
        put_one_hot(w, ts.holding[i], n_types);
    }
    scratch.pairs.clear();
    scratch
        .pairs
        .extend(st.agents.iter().enumerate().filter(|(k, _)| *k != i).map(|(k, a)| (dist(a.p_pos, me.p_pos), k)));
    scratch.pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    for &(_, k) in scratch.pairs.iter() {
        let a = st.agents[k];
        w.put2_as(ObsPart::RelativePosition, rel(a.p_pos, me.p_pos));
        w.put2_as(ObsPart::OtherVelocity, a.p_vel);
        let (deposit, holding) = if k < collectors { (None, ts.holding[k]) } else { (Some(k - collectors), None) };
        put_one_hot(w, deposit, n_types);
        put_one_hot(w, holding, n_types);
    }
    scratch.pairs.clear();
    scratch.pairs.extend(
        st.landmarks.iter().enumerate().map(|(j, l)| (if ts.alive[j] { dist(l.p_pos, me.p_pos) } else { 1e6 }, j)),
    );
    scratch.pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    for &(_, j) in scratch.pairs.iter() {
        if ts.alive[j] {
            w.put2_as(ObsPart::RelativePosition, rel(st.landmarks[j].p_pos, me.p_pos));
            put_one_hot(w, Some(ts.kind[j]), n_types);
        } else {
            // a collected treasure's slot: no position to see
            w.put2_as(ObsPart::RelativePosition, [0.0, 0.0]);
            put_one_hot(w, None, n_types);
        }
    }
}

/// Collectors: −5 per overlapping collector, −0.1 × distance to the nearest live treasure
/// (or to its deposit while holding); deposits: −0.1 × distance to the nearest collector
/// holding its type, or to the collectors' centroid; everyone + this step's pickups and
/// deliveries.
pub(super) fn rewards(world: &World, draws: &EpisodeDraws, collectors: usize, out: &mut [f64]) {
    let st = &world.state;
    let ts = &draws.treasure;
    let shared = ts.collected + ts.delivered;
    let n = st.agents.len();
    for (i, r) in out.iter_mut().enumerate().take(n) {
        let me = st.agents[i].p_pos;
        let mut rew = 0.0;
        if i < collectors {
            for c in 0..collectors {
                if c != i && world.agents_touch(i, c) {
                    rew -= 5.0;
                }
            }
            let nearest = match ts.holding[i] {
                None => st
                    .landmarks
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| ts.alive[*j])
                    .map(|(_, l)| dist(l.p_pos, me))
                    .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d)))),
                Some(t) => (collectors + t < n).then(|| dist(st.agents[collectors + t].p_pos, me)),
            };
            if let Some(d) = nearest {
                rew -= 0.1 * d;
            }
        } else {
            let kind = i - collectors;
            let nearest = (0..collectors)
                .filter(|c| ts.holding[*c] == Some(kind))
                .map(|c| dist(st.agents[c].p_pos, me))
                .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))));
            match nearest {
                Some(d) => rew -= 0.1 * d,
                None => {
                    // np.mean over axis 0: a running sum down the rows, then one division
                    let mut sum = st.agents[0].p_pos;
                    for a in &st.agents[1..collectors] {
                        sum = [sum[0] + a.p_pos[0], sum[1] + a.p_pos[1]];
                    }
                    let k = collectors as f64;
                    let centroid = [sum[0] / k, sum[1] / k];
                    rew -= 0.1 * blas_norm(rel(centroid, me));
                }
            }
        }
        *r = rew + shared;
    }
}
