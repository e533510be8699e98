//! Criterion benchmarks of the filter steps (targets in docs/benchmarks.md).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::{Accum, Mat, Par};
use makrl_kalman::{CovarianceForm, DenseSrReference, Gaussian, MatrixNormal, ProcessNoise, kernels};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn features(rng: &mut Pcg64, l: usize, block: usize) -> Vec<f64> {
    // block-sparse like the RBF state-action features: one non-zero block of `block` entries
    let mut v = vec![0.0; l];
    let start = rng.random_range(0..l / block) * block;
    for x in &mut v[start..start + block] {
        *x = rng.random_range(0.0..1.0);
    }
    v
}

fn dense_vec(rng: &mut Pcg64, l: usize) -> Vec<f64> {
    (0..l).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn scalar_update(c: &mut Criterion) {
    let l = 50;
    let mut group = c.benchmark_group("scalar_update_L50");
    for (name, form) in [("joseph", CovarianceForm::Joseph), ("standard", CovarianceForm::Standard)] {
        let mut rng = Pcg64::seed_from_u64(1);
        let mut g = Gaussian::isotropic(l, 10.0);
        let hs: Vec<Vec<f64>> = (0..64).map(|_| dense_vec(&mut rng, l)).collect();
        let mut i = 0;
        group.bench_function(BenchmarkId::new("dense_h", name), |b| {
            b.iter(|| {
                i = (i + 1) % hs.len();
                g.predict_identity(&ProcessNoise::Isotropic(1e-7)).unwrap();
                let up = g.update_scalar(black_box(&hs[i]), 0.5, 1.0, form).unwrap();
                black_box(up.log_likelihood)
            })
        });
    }
    group.finish();
}

fn sr_step(c: &mut Criterion) {
    let l = 50;
    let mut group = c.benchmark_group("sr_step_L50");
    for (name, form) in [("joseph", CovarianceForm::Joseph), ("standard", CovarianceForm::Standard)] {
        let mut rng = Pcg64::seed_from_u64(2);
        let mut sr = MatrixNormal::isotropic(l, 0.0, 10.0);
        let data: Vec<(Vec<f64>, Vec<f64>)> = (0..64)
            .map(|_| {
                let phi = features(&mut rng, l, 10);
                let next = features(&mut rng, l, 10);
                let g: Vec<f64> = phi.iter().zip(&next).map(|(a, b)| a - 0.95 * b).collect();
                (g, phi)
            })
            .collect();
        let mut i = 0;
        group.bench_function(BenchmarkId::new("predict_update", name), |b| {
            b.iter(|| {
                i = (i + 1) % data.len();
                sr.predict(1.0, &ProcessNoise::Isotropic(1e-2)).unwrap();
                let up = sr.update(black_box(&data[i].0), black_box(&data[i].1), 1.0, form).unwrap();
                black_box(up.log_likelihood)
            })
        });
    }
    group.finish();
}

fn sr_structured_vs_dense(c: &mut Criterion) {
    let mut group = c.benchmark_group("sr_structured_vs_dense");
    group.sample_size(10);
    for l in [10usize, 20] {
        let mut rng = Pcg64::seed_from_u64(3);
        let g = dense_vec(&mut rng, l);
        let phi = dense_vec(&mut rng, l);
        let q = Mat::from_fn(l, l, |i, j| if i == j { 1e-2 } else { 0.0 });
        let mut dense =
            DenseSrReference::new(&Mat::zeros(l, l), &Mat::from_fn(l, l, |i, j| if i == j { 10.0 } else { 0.0 }))
                .unwrap();
        group.bench_function(BenchmarkId::new("dense_joseph", l), |b| {
            b.iter(|| {
                dense.predict(1.0, &q).unwrap();
                black_box(dense.update(&g, &phi, 1.0, CovarianceForm::Joseph).unwrap().log_likelihood)
            })
        });
        let mut sr = MatrixNormal::isotropic(l, 0.0, 10.0);
        let qn = ProcessNoise::Isotropic(1e-2);
        group.bench_function(BenchmarkId::new("structured_joseph", l), |b| {
            b.iter(|| {
                sr.predict(1.0, &qn).unwrap();
                black_box(sr.update(&g, &phi, 1.0, CovarianceForm::Joseph).unwrap().log_likelihood)
            })
        });
    }
    group.finish();
}

/// Is faer's general matmul faster than the hand column-axpy loop for P h at L = 50?
fn matvec_choice(c: &mut Criterion) {
    let l = 50;
    let mut rng = Pcg64::seed_from_u64(4);
    let p = Mat::from_fn(l, l, |_, _| rng.random_range(-1.0..1.0));
    let h = dense_vec(&mut rng, l);
    let h_col = Mat::from_fn(l, 1, |i, _| h[i]);
    let mut out = vec![0.0; l];
    let mut out_col = Mat::<f64>::zeros(l, 1);
    let mut group = c.benchmark_group("matvec_L50");
    group.bench_function("hand_axpy_loop", |b| {
        b.iter(|| {
            kernels::matvec(black_box(&p), black_box(&h), &mut out);
            black_box(out[0])
        })
    });
    group.bench_function("faer_matmul_seq", |b| {
        b.iter(|| {
            faer::linalg::matmul::matmul(
                out_col.as_mut(),
                Accum::Replace,
                black_box(&p).as_ref(),
                black_box(&h_col).as_ref(),
                1.0,
                Par::Seq,
            );
            black_box(out_col[(0, 0)])
        })
    });
    group.finish();
}

/// The memory-bound limit of the large-L updates (docs/benchmarks.md, the kernel table): one
/// dense rank-one update A += x yᵀ (`kernels::rank1_add`, every column: each entry read and
/// written once, 16 L² bytes) of an L × L matrix at L = 485, cycling through three matrices as
/// the principled MAK-SR step does with P, M and the sandwich factor (5.6 MB together, more
/// than a core's 2 MB L2); and one matrix alone, which stays in L2.
fn memory_limit(c: &mut Criterion) {
    let l = 485;
    let mut rng = Pcg64::seed_from_u64(9);
    let x = dense_vec(&mut rng, l);
    let y = dense_vec(&mut rng, l);
    let mut group = c.benchmark_group("memory_limit_rank1_L485");
    group.throughput(criterion::Throughput::Bytes((16 * l * l) as u64));
    let mut mats: Vec<Mat<f64>> = (0..3).map(|k| Mat::from_fn(l, l, |i, j| ((i + j + k) % 7) as f64)).collect();
    let mut turn = 0;
    group.bench_function("three_matrices_in_turn", |b| {
        b.iter(|| {
            turn = (turn + 1) % 3;
            kernels::rank1_add(&mut mats[turn], &x, black_box(&y));
        })
    });
    group.bench_function("one_matrix", |b| b.iter(|| kernels::rank1_add(&mut mats[0], &x, black_box(&y))));
    group.finish();
}

criterion_group!(benches, scalar_update, sr_step, sr_structured_vs_dense, matvec_choice, memory_limit);
criterion_main!(benches);
