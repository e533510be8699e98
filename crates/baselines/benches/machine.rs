//! The machine's limits, measured (docs/benchmarks.md, "the machine's limits"): the FMA peak of
//! one core in f64 and f32 (independent fused multiply-adds on registers, and faer's matmul at
//! 512³, the practical peak of a tuned kernel), and its memory bandwidth (a stream triad
//! `a = b + s·c` in a core's L2 and in DRAM). Throughputs are printed with criterion's
//! `Throughput::Elements` as FLOP or bytes per second.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use faer::{Accum, Mat, Par};

/// Independent accumulator vectors: enough to cover the FMA latency on every port.
const CHAINS: usize = 16;
/// FMAs per chain per call.
const ROUNDS: usize = 4096;

macro_rules! fma_peak {
    ($name:ident, $t:ty, $lanes:expr) => {
        /// `CHAINS` independent vectors of `$lanes` lanes, each `ROUNDS` times `a = a·x + y`.
        #[inline(never)]
        fn $name(x: $t, y: $t) -> $t {
            let mut acc = [[0.5 as $t; $lanes]; CHAINS];
            for _ in 0..ROUNDS {
                for a in acc.iter_mut() {
                    for v in a.iter_mut() {
                        *v = v.mul_add(x, y);
                    }
                }
            }
            acc.iter().flatten().sum()
        }
    };
}

fma_peak!(fma_f64, f64, 8);
// 8-lane arrays: LLVM packs two chains into each 16-lane register (16-lane arrays it spilled)
fma_peak!(fma_f32, f32, 8);

fn peak(c: &mut Criterion) {
    let mut g = c.benchmark_group("machine_fma_peak");
    g.throughput(Throughput::Elements((2 * CHAINS * 8 * ROUNDS) as u64));
    g.bench_function("f64_register_fma", |b| b.iter(|| fma_f64(black_box(0.999_999), black_box(1e-7))));
    g.throughput(Throughput::Elements((2 * CHAINS * 8 * ROUNDS) as u64));
    g.bench_function("f32_register_fma", |b| b.iter(|| fma_f32(black_box(0.999_9), black_box(1e-5))));
    let n = 512;
    g.throughput(Throughput::Elements(2 * (n * n * n) as u64));
    let a = Mat::<f64>::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 / 11.0);
    let bm = Mat::<f64>::from_fn(n, n, |i, j| ((i * 5 + j) % 13) as f64 / 13.0);
    let mut out = Mat::<f64>::zeros(n, n);
    g.bench_function("f64_faer_matmul_512", |b| {
        b.iter(|| {
            faer::linalg::matmul::matmul(out.as_mut(), Accum::Replace, a.as_ref(), bm.as_ref(), 1.0, Par::Seq);
            black_box(out[(0, 0)])
        })
    });
    let a32 = Mat::<f32>::from_fn(n, n, |i, j| a[(i, j)] as f32);
    let b32 = Mat::<f32>::from_fn(n, n, |i, j| bm[(i, j)] as f32);
    let mut out32 = Mat::<f32>::zeros(n, n);
    g.bench_function("f32_faer_matmul_512", |b| {
        b.iter(|| {
            faer::linalg::matmul::matmul(out32.as_mut(), Accum::Replace, a32.as_ref(), b32.as_ref(), 1.0, Par::Seq);
            black_box(out32[(0, 0)])
        })
    });
    g.finish();
}

/// `a = b + s·c` over `n` f64 each: 24 bytes moved per element (two reads, one write).
fn triad(a: &mut [f64], b: &[f64], c: &[f64], s: f64) {
    for ((x, y), z) in a.iter_mut().zip(b).zip(c) {
        *x = y + s * z;
    }
}

fn bandwidth(c: &mut Criterion) {
    let mut g = c.benchmark_group("machine_bandwidth");
    // 3 × 512 KiB in a 2 MiB L2; 3 × 2 MiB past it (in the L3); 3 × 256 MiB past every cache
    for (name, n) in [("triad_l2_1536k", 64 * 1024), ("triad_l3_6m", 256 * 1024), ("triad_dram_768m", 32 * 1024 * 1024)]
    {
        let (mut a, b, cc) = (vec![0.0f64; n], vec![1.0f64; n], vec![2.0f64; n]);
        g.throughput(Throughput::Bytes((24 * n) as u64));
        g.bench_function(name, |bch| {
            bch.iter(|| {
                triad(&mut a, &b, &cc, black_box(0.5));
                black_box(a[n / 2])
            })
        });
    }
    g.finish();
}

criterion_group!(benches, peak, bandwidth);
criterion_main!(benches);
