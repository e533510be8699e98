//! `simple_crypto` (mpe2 `simple_crypto_v3`): Alice must send Bob a one-word message (the
//! goal landmark's one-hot "colour") over a public 4-word channel, using a key they share;
//! Eve hears the channel too. Nobody moves: every action is a word.
//!
//! Rewards: Eve −‖c_eve − goal‖² once it speaks; Alice and Bob −‖c_bob − goal‖² (once Bob
//! speaks) + ‖c_eve − goal‖² (once Eve speaks). A word is an utterance with a non-zero entry.

use super::common::{Writer, body, landmark, reset_positions};
use super::{Built, EpisodeDraws, Kind};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World};

/// Eve (adversary), Bob (listener) and Alice (speaker): immovable, speaking, non-colliding;
/// two landmarks whose colours are the one-hot words 0 and 1 (drawn red and green).
pub(super) fn make() -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let agents = ["eve_0", "bob_0", "alice_0"]
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let color = if i == 0 { [0.75, 0.25, 0.25] } else { [0.25, 0.25, 0.25] };
            let mut b = body((*name).into(), i == 0, 0.05, false, color);
            b.movable = false;
            b.silent = false;
            b
        })
        .collect();
    let landmarks = vec![landmark(0, 0.05, false, [1.0, 0.0, 0.0]), landmark(1, 0.05, false, [0.0, 1.0, 0.0])];
    (agents, landmarks, Built { kind: Kind::Crypto, num_adv: 1, dim_c: 4 })
}

/// The goal (the message), the key, then positions (drawn though nobody moves).
pub(super) fn reset(world: &mut World, rng: &mut ResetRng) -> EpisodeDraws {
    let n = world.landmarks.len();
    let goal = rng.choose(n);
    let key = rng.choose(n);
    world.agents[1].color = world.landmarks[goal].color;
    reset_positions(world, rng, 1.0);
    EpisodeDraws { goal: Some(goal), key: Some(key), ..Default::default() }
}

/// Alice: message and key (8); Bob: key and Alice's word (8); Eve: Alice's word (4).
pub(super) fn obs_dim(world: &World, i: usize) -> usize {
    if i == 0 { world.dim_c } else { 2 * world.dim_c }
}

/// Write the one-hot word `k` of length `dim_c`.
fn one_hot(w: &mut Writer<'_>, k: usize, dim_c: usize) {
    for j in 0..dim_c {
        w.put(&[if j == k { 1.0 } else { 0.0 }]);
    }
}

/// Alice `[goal, key]`, Bob `[key, Alice's word]`, Eve `[Alice's word]`.
pub(super) fn observation(world: &World, draws: &EpisodeDraws, i: usize, w: &mut Writer<'_>) {
    let (goal, key) = (draws.goal.unwrap_or(0), draws.key.unwrap_or(0));
    match i {
        2 => {
            one_hot(w, goal, world.dim_c);
            one_hot(w, key, world.dim_c);
        }
        1 => {
            one_hot(w, key, world.dim_c);
            w.put(world.comm(2));
        }
        _ => w.put(world.comm(2)),
    }
}

/// ‖c_i − goal‖² summed in order, or `None` while agent `i` is silent (all zeros).
fn miss(world: &World, i: usize, goal: usize) -> Option<f64> {
    let c = world.comm(i);
    if c.iter().all(|v| *v == 0.0) {
        return None;
    }
    let sq = |j: usize| {
        let d = c[j] - if j == goal { 1.0 } else { 0.0 };
        d * d
    };
    Some((1..c.len()).fold(sq(0), |s, j| s + sq(j)))
}

/// Eve: −miss(Eve); Bob and Alice: miss(Eve) − miss(Bob) (absent terms are 0).
pub(super) fn rewards(world: &World, draws: &EpisodeDraws, out: &mut [f64]) {
    let goal = draws.goal.unwrap_or(0);
    let eve = miss(world, 0, goal);
    let bob = miss(world, 1, goal);
    out[0] = eve.map_or(0.0, |m| 0.0 - m);
    let good = bob.map_or(0.0, |m| 0.0 - m);
    let adv = eve.map_or(0.0, |m| 0.0 + m);
    out[1] = adv + good;
    out[2] = adv + good;
}
