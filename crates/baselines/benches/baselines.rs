//! Criterion benchmarks: one DQN update at the paper-lineage size, an MLP forward pass at
//! batch 1, a forward+backward+Adam step at the openai-maddpg size (2×64, batch 1024), the
//! MLP's products, the cost of uninitialised matrix padding on a heap of subnormals, and the
//! products in a batch-major layout against the networks' feature-major one.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use faer::Mat;
use makrl_baselines::mlp::{Activation, Adam, Cache, Grads, Mlp, mse};
use makrl_baselines::{Dqn, DqnParams};
use makrl_core::{ActContext, Action, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use rand::{RngExt, SeedableRng};

fn dqn_step(c: &mut Criterion) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let obs: Vec<Vec<f64>> = (0..256).map(|_| (0..12).map(|_| rng.random_range(-1.0..1.0)).collect()).collect();
    for (name, params) in [
        ("dqn_act_learn_paper_lineage_batch128", DqnParams::paper_lineage()),
        (
            "dqn_update_openai_batch1024",
            DqnParams { learning_starts: 1024, update_every: 1, ..DqnParams::openai_maddpg() },
        ),
    ] {
        let mut dqn = Dqn::new(params, 5, 12, SeedTree::new(1)).expect("dqn");
        let mut diag = StepDiagnostics::default();
        // fill past learning_starts so every step trains on a batch
        for i in 0..2000 {
            let t = AgentTransition {
                agent: 0,
                observation: &obs[i % 255],
                action: Action::Discrete(i % 5),
                reward: -0.1,
                next_observation: &obs[i % 255 + 1],
                terminal: false,
                episode_end: false,
            };
            dqn.learn(&t, &mut diag).expect("learn");
        }
        let mut i = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % 255;
                let a = dqn.act(&obs[i], Mode::Train, ActContext { agent: 0, lookahead: None }).expect("act");
                let t = AgentTransition {
                    agent: 0,
                    observation: &obs[i],
                    action: a,
                    reward: -0.1,
                    next_observation: &obs[i + 1],
                    terminal: false,
                    episode_end: false,
                };
                dqn.learn(&t, &mut diag).expect("learn");
                black_box(diag.loss)
            })
        });
    }
}

fn mlp(c: &mut Criterion) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
    // f32, as the learners train
    let net = Mlp::<f32>::new(&[18, 64, 64, 5], Activation::Relu, Activation::Tanh, &mut rng);
    let x1 = Mat::from_fn(18, 1, |_, _| rng.random_range(-1.0f32..1.0));
    let mut cache = Cache::default();
    c.bench_function("mlp_forward_18_64_64_5_batch1", |b| {
        b.iter(|| {
            net.forward(black_box(&x1), &mut cache);
            black_box(cache.output()[(0, 0)])
        })
    });
    let mut critic = Mlp::<f32>::new(&[69, 64, 64, 1], Activation::Relu, Activation::Identity, &mut rng);
    let x = Mat::from_fn(69, 1024, |_, _| rng.random_range(-1.0f32..1.0));
    let y = Mat::from_fn(1, 1024, |_, _| rng.random_range(-1.0f32..1.0));
    let mut adam = Adam::new(&critic, 1e-2);
    let mut g = Grads::zeros_like(&critic);
    c.bench_function("mlp_update_69_64_64_1_batch1024", |b| {
        b.iter(|| {
            critic.forward(&x, &mut cache);
            let (loss, d) = mse(cache.output(), &y);
            critic.backward(&cache, &d, &mut g);
            g.clip_norm(0.5);
            adam.step(&mut critic, &g);
            black_box(loss)
        })
    });
}

fn maddpg_update(c: &mut Criterion) {
    use makrl_baselines::{Maddpg, MaddpgParams};
    use makrl_core::{JointTransition, MultiAgentLearner};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let dims = [12usize, 10, 10];
    let obs: Vec<Vec<Vec<f64>>> = (0..64)
        .map(|_| dims.iter().map(|d| (0..*d).map(|_| rng.random_range(-1.0..1.0)).collect()).collect())
        .collect();
    for (name, params) in [
        ("maddpg_update_paper_lineage_3_agents", MaddpgParams::paper_lineage()),
        (
            "maddpg_update_openai_3_agents_batch1024",
            MaddpgParams { learning_starts: 1024, update_every: 1, ..MaddpgParams::openai_maddpg() },
        ),
    ] {
        let mut m = Maddpg::new(params, &dims, 5, &[0.8, 1.0, 1.0], SeedTree::new(1)).expect("maddpg");
        let mut actions = vec![Action::Discrete(0); 3];
        let mut diag = vec![StepDiagnostics::default(); 3];
        let step = |i: usize, m: &mut Maddpg, actions: &mut Vec<Action>, diag: &mut Vec<StepDiagnostics>| {
            m.act(&obs[i], Mode::Train, None, actions).expect("act");
            let t = JointTransition {
                observations: &obs[i],
                actions,
                rewards: &[-0.1, 0.1, 0.1],
                next_observations: &obs[i + 1],
                terminals: &[false; 3],
                episode_end: false,
            };
            m.learn(&t, diag).expect("learn");
        };
        for i in 0..1100 {
            step(i % 63, &mut m, &mut actions, &mut diag);
        }
        let mut i = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % 63;
                step(i, &mut m, &mut actions, &mut diag);
                black_box(diag[0].loss)
            })
        });
    }
}

fn ddpg_update(c: &mut Criterion) {
    use makrl_baselines::{Ddpg, DdpgParams};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
    let obs: Vec<Vec<f64>> = (0..256).map(|_| (0..12).map(|_| rng.random_range(-1.0..1.0)).collect()).collect();
    for (name, params) in [
        ("ddpg_act_learn_paper_lineage_batch32", DdpgParams::paper_lineage()),
        (
            "ddpg_update_openai_batch1024",
            DdpgParams { learning_starts: 1024, update_every: 1, ..DdpgParams::openai_maddpg() },
        ),
    ] {
        let mut agent = Ddpg::new(params, 12, 5, 1.0, SeedTree::new(1)).expect("ddpg");
        let mut diag = StepDiagnostics::default();
        let mut step = |i: usize, agent: &mut Ddpg| {
            let a = agent.act(&obs[i], Mode::Train, ActContext { agent: 0, lookahead: None }).expect("act");
            let t = AgentTransition {
                agent: 0,
                observation: &obs[i],
                action: a,
                reward: -0.1,
                next_observation: &obs[i + 1],
                terminal: false,
                episode_end: false,
            };
            agent.learn(&t, &mut diag).expect("learn");
            diag.loss
        };
        for i in 0..1100 {
            step(i % 255, &mut agent);
        }
        let mut i = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % 255;
                black_box(step(i, &mut agent))
            })
        });
    }
}

/// A hand-written alternative to faer's `matmul` for the MLP's three products, kept here to
/// measure against it (docs/benchmarks.md): each output column is built in place as
/// `c ← Σ_p β_p a_p` over contiguous columns, four terms per pass over `c`, the loops over `c`
/// vectorised by the compiler. faer won at most shapes, so the MLP uses faer.
mod kernels {
    use faer::Mat;
    use makrl_baselines::mlp::{Real, resize};
    /// `c ← Σ_{p < k} coef(p) · col(p)`, four terms per pass over `c`.
    #[inline(always)]
    fn combine<'a, T: Real>(c: &mut [T], k: usize, col: impl Fn(usize) -> &'a [T], coef: impl Fn(usize) -> T) {
        c.fill(T::zero());
        let mut p = 0;
        while p + 4 <= k {
            let (a0, a1, a2, a3) = (col(p), col(p + 1), col(p + 2), col(p + 3));
            let (b0, b1, b2, b3) = (coef(p), coef(p + 1), coef(p + 2), coef(p + 3));
            for ((((ci, &x0), &x1), &x2), &x3) in c.iter_mut().zip(a0).zip(a1).zip(a2).zip(a3) {
                *ci = x3.mul_add(b3, x2.mul_add(b2, x1.mul_add(b1, x0.mul_add(b0, *ci))));
            }
            p += 4;
        }
        while p < k {
            let (a, b) = (col(p), coef(p));
            for (ci, &x) in c.iter_mut().zip(a) {
                *ci = x.mul_add(b, *ci);
            }
            p += 1;
        }
    }

    /// `c ← a · b` (`a` is m × k, `b` k × n, `c` m × n already shaped).
    pub fn matmul_nn<T: Real>(c: &mut Mat<T>, a: &Mat<T>, b: &Mat<T>) {
        assert!(a.ncols() == b.nrows() && c.nrows() == a.nrows() && c.ncols() == b.ncols(), "matmul_nn shapes");
        for j in 0..b.ncols() {
            let bj = b.col_as_slice(j);
            combine(c.col_as_slice_mut(j), a.ncols(), |p| a.col_as_slice(p), |p| bj[p]);
        }
    }

    /// `c ← a · bᵀ` (`a` is m × k, `b` n × k, `c` m × n already shaped).
    pub fn matmul_nt<T: Real>(c: &mut Mat<T>, a: &Mat<T>, b: &Mat<T>) {
        assert!(a.ncols() == b.ncols() && c.nrows() == a.nrows() && c.ncols() == b.nrows(), "matmul_nt shapes");
        for j in 0..b.nrows() {
            combine(c.col_as_slice_mut(j), a.ncols(), |p| a.col_as_slice(p), |p| b[(j, p)]);
        }
    }

    /// `c ← aᵀ · b` (`a` is k × m, `b` k × n, `c` m × n already shaped), through `at ← aᵀ`
    /// (reshaped to fit): the transpose costs one pass over `a`, against `n` in the product.
    pub fn matmul_tn<T: Real>(c: &mut Mat<T>, a: &Mat<T>, b: &Mat<T>, at: &mut Mat<T>) {
        resize(at, a.ncols(), a.nrows());
        for j in 0..a.ncols() {
            for (i, &v) in a.col_as_slice(j).iter().enumerate() {
                at[(j, i)] = v;
            }
        }
        matmul_nn(c, at, b);
    }
}

/// The MLP's three products at the networks' shapes, f32: faer's `matmul` against
/// [`kernels`].
fn products(c: &mut Criterion) {
    use faer::{Accum, Par};
    use kernels::{matmul_nn, matmul_nt, matmul_tn};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let mut rand = |r: usize, k: usize| Mat::<f32>::from_fn(r, k, |_, _| rng.random_range(-1.0f32..1.0));
    // (out, in, batch): DQN paper-lineage layers, the MADDPG critic's first layer, openai sizes
    for (m, k, n) in [(50, 12, 128), (50, 50, 128), (5, 50, 128), (64, 47, 32), (64, 64, 1024), (64, 69, 1024)] {
        let (w, x, d) = (rand(m, k), rand(k, n), rand(m, n));
        let (mut z, mut gw, mut gx, mut wt) = (Mat::zeros(m, n), Mat::zeros(m, k), Mat::zeros(k, n), Mat::zeros(0, 0));
        let mut g = c.benchmark_group(format!("products_{m}x{k}_batch{n}"));
        g.bench_function("faer_w_x", |b| {
            b.iter(|| faer::linalg::matmul::matmul(z.as_mut(), Accum::Replace, w.as_ref(), x.as_ref(), 1.0, Par::Seq))
        });
        g.bench_function("faer_w_x_as_xt_wt", |b| {
            b.iter(|| {
                faer::linalg::matmul::matmul(
                    z.as_mut().transpose_mut(),
                    Accum::Replace,
                    x.transpose(),
                    w.transpose(),
                    1.0,
                    Par::Seq,
                )
            })
        });
        g.bench_function("kernel_w_x", |b| b.iter(|| matmul_nn(&mut z, &w, &x)));
        g.bench_function("faer_d_xt", |b| {
            b.iter(|| {
                faer::linalg::matmul::matmul(gw.as_mut(), Accum::Replace, d.as_ref(), x.transpose(), 1.0, Par::Seq)
            })
        });
        g.bench_function("kernel_d_xt", |b| b.iter(|| matmul_nt(&mut gw, &d, &x)));
        g.bench_function("faer_wt_d", |b| {
            b.iter(|| {
                faer::linalg::matmul::matmul(gx.as_mut(), Accum::Replace, w.transpose(), d.as_ref(), 1.0, Par::Seq)
            })
        });
        g.bench_function("kernel_wt_d", |b| b.iter(|| matmul_tn(&mut gx, &w, &d, &mut wt)));
        g.finish();
    }
}

/// Fill freed heap memory with a subnormal f32, as a long run's heap can be (freed Adam moments
/// and activations): matrices allocated next start with it in their uninitialised padding.
fn poison_heap_with_subnormals() {
    let bufs: Vec<Vec<f32>> =
        [64usize, 256, 1024, 4096, 16384, 65536].iter().flat_map(|&n| (0..8).map(move |_| vec![1e-40f32; n])).collect();
    drop(black_box(bufs));
}

/// The DQN's products with faer's matrices as `Mat::zeros` / `Mat::from_fn` make them (padding
/// rows uninitialised, here on a heap of subnormals) and as `mlp::padded` makes them (padding
/// zeroed): faer's kernels multiply the padding lanes, and on Intel CPUs a subnormal there costs
/// a microcode assist per operation.
fn padding(c: &mut Criterion) {
    use faer::{Accum, Par};
    use makrl_baselines::mlp::padded;
    let value = |i: usize, j: usize| ((i * 7 + j * 3) % 11) as f32 * 0.01 - 0.05;
    for (m, k, n) in [(5, 50, 128), (50, 50, 128), (50, 12, 128)] {
        let mut g = c.benchmark_group(format!("padding_{m}x{k}_batch{n}"));
        poison_heap_with_subnormals();
        let (w, x, mut z) =
            (Mat::<f32>::from_fn(m, k, value), Mat::<f32>::from_fn(k, n, value), Mat::<f32>::zeros(m, n));
        g.bench_function("uninitialised_padding_subnormal_heap", |b| {
            b.iter(|| faer::linalg::matmul::matmul(z.as_mut(), Accum::Replace, w.as_ref(), x.as_ref(), 1.0, Par::Seq))
        });
        poison_heap_with_subnormals();
        let (w, x, mut z) = (padded::copy(w.as_ref()), padded::copy(x.as_ref()), padded::zeros::<f32>(m, n));
        g.bench_function("zeroed_padding_subnormal_heap", |b| {
            b.iter(|| faer::linalg::matmul::matmul(z.as_mut(), Accum::Replace, w.as_ref(), x.as_ref(), 1.0, Par::Seq))
        });
        g.finish();
    }
}

/// Three paper-lineage DQN agents stepped in turn with full 10⁴-transition replay memories, as
/// in the paper protocol's three-agent environments: their 3.2 MB of replay (f32 rows) does not fit in
/// the L2, so the batch gathers pay what they pay in a real run (the single-agent benchmark
/// above keeps 2000 transitions, in cache).
fn dqn_three_agents_full_replay(c: &mut Criterion) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(6);
    let n_obs = 4096;
    let obs: Vec<Vec<f64>> = (0..n_obs).map(|_| (0..12).map(|_| rng.random_range(-1.0..1.0)).collect()).collect();
    let mut agents: Vec<Dqn> =
        (0..3).map(|k| Dqn::new(DqnParams::paper_lineage(), 5, 12, SeedTree::new(10 + k)).expect("dqn")).collect();
    let step = |i: usize, agents: &mut Vec<Dqn>, train: bool| -> Option<f64> {
        let mut diag = StepDiagnostics::default();
        for (k, dqn) in agents.iter_mut().enumerate() {
            let o = (i * 3 + k) % (n_obs - 1);
            let t = AgentTransition {
                agent: k,
                observation: &obs[o],
                action: Action::Discrete((i + k) % 5),
                reward: -0.1,
                next_observation: &obs[o + 1],
                terminal: false,
                episode_end: false,
            };
            if train {
                let a = dqn.act(&obs[o], Mode::Train, ActContext { agent: k, lookahead: None }).expect("act");
                dqn.learn(&AgentTransition { action: a, ..t }, &mut diag).expect("learn");
            } else {
                dqn.learn(&t, &mut diag).expect("learn");
            }
        }
        diag.loss
    };
    // fill every memory to its capacity (learning runs from step 1280 on)
    for i in 0..10_000 {
        step(i, &mut agents, false);
    }
    let mut i = 0;
    c.bench_function("dqn_3_agents_act_learn_paper_lineage_full_replay", |b| {
        b.iter(|| {
            i += 1;
            black_box(step(i, &mut agents, true))
        })
    });
}

/// The MLP's three products with the batch along the rows (batch-major, `batch × features`)
/// against the layout the networks use (feature-major, `features × batch`), faer on both,
/// padding zeroed. Before timing it asserts that the two layouts give the same bits at these
/// shapes (faer sums each entry over k in the same order either way). W is stored out × in in
/// both, so the batch-major W·X reads Wᵀ as a row-major operand.
fn layout(c: &mut Criterion) {
    use faer::{Accum, Par};
    use makrl_baselines::mlp::padded;
    let value = |i: usize, j: usize| ((i * 7 + j * 3) % 11) as f32 * 0.01 - 0.05;
    for (m, k, n) in [(50, 12, 128), (50, 50, 128), (5, 50, 128), (64, 47, 32)] {
        let mut g = c.benchmark_group(format!("layout_{m}x{k}_batch{n}"));
        let w = padded::copy(Mat::<f32>::from_fn(m, k, value).as_ref());
        let x = padded::copy(Mat::<f32>::from_fn(k, n, value).as_ref());
        let d = padded::copy(Mat::<f32>::from_fn(m, n, |i, j| value(j, i)).as_ref());
        let xb = padded::copy(x.transpose());
        let db = padded::copy(d.transpose());
        let (mut z, mut zb) = (padded::zeros::<f32>(m, n), padded::zeros::<f32>(n, m));
        let (mut gw, mut gwb) = (padded::zeros::<f32>(m, k), padded::zeros::<f32>(m, k));
        let (mut gx, mut gxb) = (padded::zeros::<f32>(k, n), padded::zeros::<f32>(n, k));
        let mm = |dst: faer::MatMut<'_, f32>, a: faer::MatRef<'_, f32>, b: faer::MatRef<'_, f32>| {
            faer::linalg::matmul::matmul(dst, Accum::Replace, a, b, 1.0, Par::Seq)
        };
        mm(z.as_mut(), w.as_ref(), x.as_ref());
        mm(zb.as_mut(), xb.as_ref(), w.transpose());
        mm(gw.as_mut(), d.as_ref(), x.transpose());
        mm(gwb.as_mut(), db.transpose(), xb.as_ref());
        mm(gx.as_mut(), w.transpose(), d.as_ref());
        mm(gxb.as_mut(), db.as_ref(), w.as_ref());
        let same = |a: faer::MatRef<'_, f32>, b: faer::MatRef<'_, f32>| {
            (0..a.nrows()).all(|i| (0..a.ncols()).all(|j| a[(i, j)].to_bits() == b[(i, j)].to_bits()))
        };
        assert!(same(z.as_ref(), zb.transpose()), "W·X differs between the layouts at {m} × {k}, batch {n}");
        assert!(same(gw.as_ref(), gwb.as_ref()), "Δ·Xᵀ differs between the layouts at {m} × {k}, batch {n}");
        assert!(same(gx.as_ref(), gxb.transpose()), "Wᵀ·Δ differs between the layouts at {m} × {k}, batch {n}");
        g.bench_function("fm_w_x", |b| b.iter(|| mm(z.as_mut(), w.as_ref(), x.as_ref())));
        g.bench_function("bm_x_wt", |b| b.iter(|| mm(zb.as_mut(), xb.as_ref(), w.transpose())));
        g.bench_function("fm_d_xt", |b| b.iter(|| mm(gw.as_mut(), d.as_ref(), x.transpose())));
        g.bench_function("bm_dt_x", |b| b.iter(|| mm(gwb.as_mut(), db.transpose(), xb.as_ref())));
        g.bench_function("fm_wt_d", |b| b.iter(|| mm(gx.as_mut(), w.transpose(), d.as_ref())));
        g.bench_function("bm_d_w", |b| b.iter(|| mm(gxb.as_mut(), db.as_ref(), w.as_ref())));
        g.finish();
    }
}

criterion_group!(
    benches,
    dqn_step,
    dqn_three_agents_full_replay,
    mlp,
    maddpg_update,
    ddpg_update,
    products,
    padding,
    layout
);
criterion_main!(benches);
