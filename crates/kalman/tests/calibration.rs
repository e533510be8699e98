//! Calibration of the TD fixed point's posterior ([`LstdPosterior`]) on a policy-evaluation
//! chain with a known value function.
//!
//! A random walk on 8 states (left or right with probability ½, staying put at the ends),
//! reward μ_s + N(0, 1) with μ_s = s/7, discount 0.9, tabular features φ(s) = e_s, so the
//! TD fixed point is the true V = (I − γP)⁻¹μ and the only error is the estimate's. After
//! 4000 steps the 95 % interval θ̂_s ± 1.96 √Σ_ss must cover V(s) for 90–98 % of the
//! 8 × 256 (state, seed) pairs.

use makrl_kalman::{LstdPosterior, PosteriorStep, robust};
use rand::{RngExt, SeedableRng};

const N: usize = 8;
const GAMMA: f64 = 0.9;
/// Seeds: the states of one seed share its trajectory, so coverage is estimated over many
/// (on 32 seeds alone it is 0.988 by chance: the mean squared error over the sandwich variance
/// is 0.96–1.13 across the states over 400 seeds).
const SEEDS: u64 = 256;

fn next_state(s: usize, rng: &mut rand_pcg::Pcg64) -> usize {
    if rng.random::<bool>() { s.saturating_sub(1) } else { (s + 1).min(N - 1) }
}

fn mean_reward(s: usize) -> f64 {
    s as f64 / (N - 1) as f64
}

/// V = (I − γP)⁻¹μ by value iteration to convergence.
fn true_values() -> Vec<f64> {
    let mut v = vec![0.0; N];
    for _ in 0..2000 {
        v = (0..N)
            .map(|s| {
                let (left, right) = (s.saturating_sub(1), (s + 1).min(N - 1));
                mean_reward(s) + GAMMA * 0.5 * (v[left] + v[right])
            })
            .collect();
    }
    v
}

/// A standard normal by Box–Muller (the test needs no distribution crate).
fn normal(rng: &mut rand_pcg::Pcg64) -> f64 {
    let (u, w): (f64, f64) = (1.0 - rng.random::<f64>(), rng.random::<f64>());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * w).cos()
}

/// The posterior after 4000 steps of the chain from seed `1000 + seed`, with noise `r` and
/// the noise level `noise` (robust or pooled).
fn learn_chain(seed: u64, r: f64, mut noise: impl FnMut(f64) -> f64) -> LstdPosterior {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1000 + seed);
    let mut post = LstdPosterior::isotropic(N, 100.0, r, 1.0).unwrap();
    let (mut z, mut h) = (vec![0.0; N], vec![0.0; N]);
    let mut s = rng.random_range(0..N);
    for _ in 0..4000 {
        let s_next = next_state(s, &mut rng);
        let reward = mean_reward(s) + normal(&mut rng);
        z.fill(0.0);
        h.fill(0.0);
        z[s] = 1.0;
        h[s] += 1.0;
        h[s_next] -= GAMMA;
        assert!(matches!(post.update(&z, &h, reward, &mut noise).unwrap(), PosteriorStep::Applied(_)));
        s = s_next;
    }
    post
}

/// Coverage of the 95 % intervals with the noise level `pooled` (a running mean of the
/// squared innovations, the homoscedastic posterior an MMAE bank gives) or robust (each step's
/// own squared innovation).
fn coverage(pooled: bool) -> f64 {
    let v = true_values();
    let (mut covered, mut total) = (0, 0);
    for seed in 0..SEEDS {
        let (mut sum_sq, mut count) = (0.0, 0.0);
        let post = learn_chain(seed, 1.0, |e: f64| {
            if pooled {
                sum_sq += e * e;
                count += 1.0;
                sum_sq / count
            } else {
                robust(e)
            }
        });
        let sigma = post.covariance();
        for (state, value) in v.iter().enumerate() {
            let half_width = 1.96 * sigma[(state, state)].sqrt();
            covered += usize::from((post.mean()[state] - value).abs() <= half_width);
            total += 1;
        }
    }
    let coverage = covered as f64 / total as f64;
    eprintln!(
        "coverage of the 95 % intervals ({}): {covered}/{total} = {coverage:.3}",
        if pooled { "pooled" } else { "robust" }
    );
    coverage
}

#[test]
fn ninety_five_percent_intervals_cover_the_true_values() {
    for pooled in [false, true] {
        let c = coverage(pooled);
        assert!((0.90..=0.98).contains(&c), "pooled {pooled}: coverage {c}");
    }
}

/// The same chain with the prior covariance alone (no data) and the point estimate's P as if
/// it were a covariance would not be calibrated: P = A⁻¹ ignores the noise level. This guards
/// the test against passing for a posterior that is merely wide.
#[test]
fn the_gain_matrix_alone_is_not_a_calibrated_covariance() {
    let v = true_values();
    let (mut covered, mut total) = (0, 0);
    for seed in 0..SEEDS {
        // r = 100: the mean is the same LSTD solution up to the ridge, but P is 100× too large
        let post = learn_chain(seed, 100.0, robust);
        let (p, sigma) = (post.gain_matrix(), post.covariance());
        for (state, value) in v.iter().enumerate() {
            let err = (post.mean()[state] - value).abs();
            covered += usize::from(err <= 1.96 * p[(state, state)].abs().sqrt());
            total += 1;
            // the sandwich does not depend on r's scale: still a sensible width
            assert!(sigma[(state, state)] < p[(state, state)].abs(), "state {state}");
        }
    }
    let coverage = covered as f64 / total as f64;
    eprintln!("coverage with P as the covariance (r = 100): {coverage:.3}");
    assert!(coverage > 0.99, "P is far too wide at r = 100: {coverage}");
}
