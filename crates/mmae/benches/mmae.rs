//! Criterion benchmarks: one MMAE update at L = 50, M = 8 (collapsed vs explicit).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use makrl_kalman::{Gaussian, ProcessNoise};
use makrl_mmae::{Implementation, PAPER_R_CANDIDATES, ScalarBank, WeightRule};
use rand::{RngExt, SeedableRng};

fn bank_update(c: &mut Criterion) {
    let l = 50;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    // TD-like rows: two non-zero blocks of 10
    let rows: Vec<Vec<f64>> = (0..64)
        .map(|_| {
            let mut h = vec![0.0; l];
            let (a, b) = (rng.random_range(0..5usize), rng.random_range(0..5usize));
            for k in 0..10 {
                h[a * 10 + k] += rng.random_range(0.0..1.0);
                h[b * 10 + k] -= 0.95 * rng.random_range(0.0..1.0);
            }
            h
        })
        .collect();
    let mut group = c.benchmark_group("mmae_update_L50_M8");
    for (name, imp) in [("collapsed", Implementation::Collapsed), ("explicit", Implementation::Explicit)] {
        let mut state = Gaussian::isotropic(l, 10.0);
        let mut bank = ScalarBank::new(PAPER_R_CANDIDATES.to_vec(), WeightRule::principled(), imp).expect("bank");
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % rows.len();
                state.predict_identity(&ProcessNoise::Isotropic(1e-7)).expect("predict");
                black_box(bank.update(&mut state, black_box(&rows[i]), 0.3).expect("update").innovation)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bank_update);
criterion_main!(benches);
