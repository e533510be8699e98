//! Criterion benchmarks for makrl-rbf.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use makrl_rbf::{BlockFeatures, CovarianceKind, Features, RbfBank, RgdMode, RgdParams, Sharing, rgd_step};
use rand::{RngExt, SeedableRng};

fn setup(kind: CovarianceKind) -> (Features, Vec<Vec<f64>>, Vec<f64>) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let bank = RbfBank::random(9, 12, (-1.0, 1.0), 1.0, kind, &mut rng).expect("bank");
    let f = Features::new(5, Sharing::Shared, vec![bank]).expect("features");
    let obs = (0..64).map(|_| (0..12).map(|_| rng.random_range(-1.0..1.0)).collect()).collect();
    let theta = (0..50).map(|_| rng.random_range(-1.0..1.0)).collect();
    (f, obs, theta)
}

fn eval(c: &mut Criterion) {
    let mut group = c.benchmark_group("rbf_features_d12_nb9");
    for (name, kind) in [("full", CovarianceKind::Full), ("diagonal", CovarianceKind::Diagonal)] {
        let (f, obs, _) = setup(kind);
        let mut block = [0.0; 10];
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % obs.len();
                f.block_into(black_box(&obs[i]), 2, &mut block).expect("eval");
                black_box(block[1])
            })
        });
    }
    group.finish();
}

fn rgd(c: &mut Criterion) {
    let (mut f, obs, theta) = setup(CovarianceKind::Full);
    let params =
        RgdParams { mode: RgdMode::Principled { max_halvings: 4, min_variance: 0.0 }, lr_mu: 1e-3, lr_sigma: 1e-3 };
    let mut i = 0;
    c.bench_function("rgd_principled_reward_step_d12_nb9", |b| {
        b.iter(|| {
            i = (i + 1) % obs.len();
            let (e, terms) = f.reward_loss_terms(&obs[i], 1, &theta, 0.3).expect("terms");
            black_box(rgd_step(&mut f, &terms, &theta, e + 0.3, e, &params))
        })
    });
}

criterion_group!(benches, eval, rgd);
criterion_main!(benches);
