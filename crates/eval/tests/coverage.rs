//! Coverage of the stratified-bootstrap 95 % percentile interval on synthetic data with a known
//! answer.
//!
//! Each trial draws `M = 5` tasks × `N = 20` runs, task `m` normal with mean `μ_m ∈ {−1, −½, 0,
//! ½, 1}` and s.d. 1, so the population value of the aggregate mean is `(1/M) Σ μ_m = 0`; the
//! pooled scores are a mixture symmetric about 0, so the population IQM is 0 as well (and by the
//! same symmetry the sample IQM is median-unbiased for it). `TRIALS = 2 000` trials, each with a
//! `B = 1 000`-replication interval (instead of rliable's 50 000, to keep the test at a few
//! seconds: `B` only adds Monte-Carlo noise to the endpoints, of about 0.01 s.e. each, and barely
//! moves the coverage).
//!
//! **Why the band [0.92, 0.97].** The percentile bootstrap of a mean undercovers for small
//! samples: the bootstrap variance of task `m`'s mean is the plug-in `σ̂²/N` with
//! `σ̂² = ((N−1)/N) s²`, so the interval is about `√((N−1)/N) = 0.975` times too narrow, and the
//! standardised error has a `t` law with `M(N−1) = 95` degrees of freedom rather than a normal
//! one: the coverage to expect is `P(|t₉₅| ≤ 1.96 · 0.975) ≈ 0.941` (5 × 10 runs would give
//! `P(|t₄₅| ≤ 1.96 · √0.9) ≈ 0.930`). With 2 000 trials the binomial s.e. of the measured coverage
//! is `√(0.941 · 0.059 / 2000) ≈ 0.0053`, so [0.92, 0.97] lies 4 s.e. below and 5.5 s.e. above the
//! prediction: wide enough for the approximation, narrow enough to catch a broken resampler (no
//! stratification, wrong percentiles, an off-by-one in the run draws each move the coverage by
//! several points).
//!
//! Measured (seeded, so deterministic): coverage 0.9280 for the mean and 0.9380 for the IQM
//! (about 5 s at opt-level 2). A one-off run with 20 000 trials (other data seed) gave 0.9388 and
//! 0.9399 for 5 × 20 runs, 0.9316 and 0.9355 for 5 × 10 runs, matching the predictions above.

use makrl_eval::{Bootstrap, Scores, aggregate_iqm, aggregate_mean};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

const TASKS: [f64; 5] = [-1.0, -0.5, 0.0, 0.5, 1.0];
const RUNS: usize = 20;
const TRIALS: usize = 2_000;
const REPS: usize = 1_000;

/// A standard normal by Box–Muller.
fn normal(rng: &mut Pcg64) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[test]
fn percentile_interval_covers_near_nominal() {
    let mut data_rng = Pcg64::seed_from_u64(0xC0FFEE);
    let (mut mean_hits, mut iqm_hits) = (0usize, 0usize);
    for trial in 0..TRIALS {
        let tasks = TASKS.iter().map(|&mu| (0..RUNS).map(|_| mu + normal(&mut data_rng)).collect()).collect();
        let s = Scores::new(tasks).unwrap();
        let b = Bootstrap { reps: REPS, ..Bootstrap::aggregates(trial as u64) };
        mean_hits += usize::from(b.interval(&s, aggregate_mean).unwrap().contains(0.0));
        iqm_hits += usize::from(b.interval(&s, aggregate_iqm).unwrap().contains(0.0));
    }
    let mean_cov = mean_hits as f64 / TRIALS as f64;
    let iqm_cov = iqm_hits as f64 / TRIALS as f64;
    println!("coverage over {TRIALS} trials: mean {mean_cov:.4}, IQM {iqm_cov:.4}");
    assert!((0.92..=0.97).contains(&mean_cov), "mean coverage {mean_cov}");
    assert!((0.92..=0.97).contains(&iqm_cov), "IQM coverage {iqm_cov}");
}
