//! The MLP's gradients against central finite differences; Adam on a convex problem.

use faer::Mat;
use makrl_nn::mlp::{Activation, Adam, Backprop, Cache, Grads, Mlp, huber, mse, softmax_backward, softmax_columns};
use rand::{RngExt, SeedableRng};

fn rng(seed: u64) -> rand_pcg::Pcg64 {
    rand_pcg::Pcg64::seed_from_u64(seed)
}

fn loss_of(net: &Mlp<f64>, x: &Mat<f64>, y: &Mat<f64>, use_huber: bool) -> f64 {
    let mut c = Cache::default();
    net.forward(x, &mut c);
    if use_huber { huber(c.output(), y).0 } else { mse(c.output(), y).0 }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-6)
}

#[test]
fn every_gradient_matches_finite_differences() {
    for (seed, hidden, out, use_huber) in [
        (1, Activation::Tanh, Activation::Identity, false),
        (2, Activation::Relu, Activation::Tanh, false),
        (3, Activation::Tanh, Activation::Tanh, true),
    ] {
        let mut r = rng(seed);
        let net = Mlp::new(&[4, 6, 5, 3], hidden, out, &mut r);
        let x = Mat::from_fn(4, 7, |_, _| r.random_range(-1.0..1.0));
        let y = Mat::from_fn(3, 7, |_, _| r.random_range(-2.0..2.0));
        let mut c = Cache::default();
        net.forward(&x, &mut c);
        let (_, d_out) = if use_huber { huber(c.output(), &y) } else { mse(c.output(), &y) };
        let mut g = Grads::zeros_like(&net);
        let d_in = net.backward(&c, &d_out, &mut g);
        let h = 1e-6;
        let mut worst = 0.0f64;
        for k in 0..net.layers.len() {
            for i in 0..net.layers[k].w.nrows() {
                for j in 0..net.layers[k].w.ncols() {
                    let (mut p, mut m) = (net.clone(), net.clone());
                    p.layers[k].w[(i, j)] += h;
                    m.layers[k].w[(i, j)] -= h;
                    let fd = (loss_of(&p, &x, &y, use_huber) - loss_of(&m, &x, &y, use_huber)) / (2.0 * h);
                    worst = worst.max(rel(g.w[k][(i, j)], fd));
                }
                let (mut p, mut m) = (net.clone(), net.clone());
                p.layers[k].b[i] += h;
                m.layers[k].b[i] -= h;
                let fd = (loss_of(&p, &x, &y, use_huber) - loss_of(&m, &x, &y, use_huber)) / (2.0 * h);
                worst = worst.max(rel(g.b[k][i], fd));
            }
        }
        for i in 0..4 {
            for j in 0..7 {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[(i, j)] += h;
                xm[(i, j)] -= h;
                let fd = (loss_of(&net, &xp, &y, use_huber) - loss_of(&net, &xm, &y, use_huber)) / (2.0 * h);
                worst = worst.max(rel(d_in[(i, j)], fd));
            }
        }
        assert!(worst < 1e-5, "seed {seed} ({hidden:?}/{out:?}, huber {use_huber}): relative error {worst:e}");
    }
}

/// The bits of every entry of a matrix.
fn bits(m: &Mat<f64>) -> Vec<u64> {
    (0..m.ncols()).flat_map(|j| m.col_as_slice(j).iter().map(|v| v.to_bits()).collect::<Vec<_>>()).collect()
}

#[test]
fn partial_backward_passes_give_the_full_passes_bits() {
    let mut r = rng(7);
    let net = Mlp::new(&[5, 8, 6, 2], Activation::Relu, Activation::Tanh, &mut r);
    let mut scratch = Backprop::default();
    // the same scratch across batch sizes: its matrices change shape between calls
    for batch in [9, 1, 33] {
        let x = Mat::from_fn(5, batch, |_, _| r.random_range(-1.0..1.0));
        let y = Mat::from_fn(2, batch, |_, _| r.random_range(-1.0..1.0));
        let (mut full, mut cached) = (Cache::default(), Cache::default());
        net.forward(&x, &mut full);
        cached.input_mut(5, batch).copy_from(&x);
        net.forward_cached(&mut cached);
        assert_eq!(bits(full.output()), bits(cached.output()));
        let (_, d_out) = mse(full.output(), &y);
        let mut g = Grads::zeros_like(&net);
        let d_in = net.backward(&full, &d_out, &mut g);
        // the input gradient alone
        net.backward_into(&full, &d_out, None, &mut scratch, true);
        assert_eq!(bits(scratch.input_gradient()), bits(&d_in), "batch {batch}");
        // the parameter gradients alone
        let mut g2 = Grads::zeros_like(&net);
        net.backward_into(&full, &d_out, Some(&mut g2), &mut scratch, false);
        for k in 0..net.layers.len() {
            assert_eq!(bits(&g2.w[k]), bits(&g.w[k]), "batch {batch}, layer {k}");
            let (a, b): (Vec<u64>, Vec<u64>) =
                (g2.b[k].iter().map(|v| v.to_bits()).collect(), g.b[k].iter().map(|v| v.to_bits()).collect());
            assert_eq!(a, b, "batch {batch}, layer {k}");
            // ∂ℒ/∂b is the row sum of δ: never the zero it started from unless δ is
            assert!(g.b[k].iter().any(|v| *v != 0.0));
        }
    }
}

#[test]
fn adam_converges_to_the_least_squares_solution() {
    // a linear layer y = W x + b fitted to exact data: the optimum is the generating W, b
    let mut r = rng(4);
    let w_true = Mat::from_fn(2, 3, |_, _| r.random_range(-1.0..1.0));
    let b_true = [0.5, -0.25];
    let x = Mat::from_fn(3, 64, |_, _| r.random_range(-1.0..1.0));
    let y = Mat::from_fn(2, 64, |i, j| (0..3).map(|k| w_true[(i, k)] * x[(k, j)]).sum::<f64>() + b_true[i]);
    let mut net = Mlp::new(&[3, 2], Activation::Identity, Activation::Identity, &mut r);
    let mut adam = Adam::new(&net, 0.05);
    let mut g = Grads::zeros_like(&net);
    let mut c = Cache::default();
    for _ in 0..3000 {
        net.forward(&x, &mut c);
        let (_, d) = mse(c.output(), &y);
        net.backward(&c, &d, &mut g);
        adam.step(&mut net, &g);
    }
    for i in 0..2 {
        for k in 0..3 {
            assert!((net.layers[0].w[(i, k)] - w_true[(i, k)]).abs() < 1e-4);
        }
        assert!((net.layers[0].b[i] - b_true[i]).abs() < 1e-4);
    }
}

#[test]
fn clipping_soft_updates_and_softmax() {
    let mut r = rng(5);
    let a = Mlp::<f64>::new(&[2, 3], Activation::Relu, Activation::Identity, &mut r);
    let mut b = Mlp::<f64>::new(&[2, 3], Activation::Relu, Activation::Identity, &mut r);
    let before = b.layers[0].w[(0, 0)];
    b.soft_update_from(&a, 0.25);
    assert!((b.layers[0].w[(0, 0)] - (0.25 * a.layers[0].w[(0, 0)] + 0.75 * before)).abs() < 1e-15);
    let mut g = Grads::zeros_like(&a);
    g.w[0][(0, 0)] = 3.0;
    g.b[0][0] = 4.0;
    assert_eq!(g.clip_norm(1.0), 5.0);
    assert!((g.norm() - 1.0).abs() < 1e-15);
    let s = softmax_columns(&Mat::<f64>::from_fn(3, 1, |i, _| [1000.0, 1000.0, 0.0][i]));
    assert!((s[(0, 0)] - 0.5).abs() < 1e-12 && s[(2, 0)] < 1e-300 + 1e-12);
}

#[test]
fn softmax_backward_matches_finite_differences() {
    let mut r = rng(6);
    for t in [0.5, 1.0, 2.0] {
        let z: Vec<f64> = (0..5).map(|_| r.random_range(-2.0..2.0)).collect();
        let w: Vec<f64> = (0..5).map(|_| r.random_range(-1.0..1.0)).collect();
        // ℒ = wᵀ softmax(z / T)
        let loss = |z: &[f64]| {
            let y = softmax_columns(&Mat::from_fn(5, 1, |i, _| z[i] / t));
            (0..5).map(|i| w[i] * y[(i, 0)]).sum::<f64>()
        };
        let y = softmax_columns(&Mat::from_fn(5, 1, |i, _| z[i] / t));
        let yv: Vec<f64> = (0..5).map(|i| y[(i, 0)]).collect();
        let g = softmax_backward(&yv, &w, t);
        for i in 0..5 {
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[i] += 1e-6;
            zm[i] -= 1e-6;
            let fd = (loss(&zp) - loss(&zm)) / 2e-6;
            assert!(rel(g[i], fd) < 1e-6, "T = {t}, i = {i}: {} vs {fd}", g[i]);
        }
    }
}

/// max |a − b| over max |b|, entry by entry over two equally shaped matrices.
fn rel_err(a: &Mat<f32>, b: &Mat<f64>) -> f64 {
    assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()));
    let (mut diff, mut scale) = (0.0f64, 1e-30f64);
    for j in 0..b.ncols() {
        for i in 0..b.nrows() {
            diff = diff.max((f64::from(a[(i, j)]) - b[(i, j)]).abs());
            scale = scale.max(b[(i, j)].abs());
        }
    }
    diff / scale
}

#[test]
fn f32_passes_match_the_f64_reference() {
    // the learners' f32 network against its f64 twin on the same (rounded) weights and batch:
    // outputs, every parameter gradient and the input gradient agree to f32 round-off
    for (seed, sizes, hidden, out, batch) in [
        (11, vec![12, 50, 50, 5], Activation::Relu, Activation::Identity, 128),
        (12, vec![69, 64, 64, 1], Activation::Relu, Activation::Identity, 1024),
        (13, vec![18, 64, 64, 5], Activation::Relu, Activation::Tanh, 32),
    ] {
        let mut r = rng(seed);
        let net32 = Mlp::<f32>::new(&sizes, hidden, out, &mut r);
        let net64: Mlp<f64> = net32.cast();
        let x64 = Mat::from_fn(sizes[0], batch, |_, _| f64::from(r.random_range(-1.0f32..1.0)));
        let y64 = Mat::from_fn(*sizes.last().unwrap(), batch, |_, _| f64::from(r.random_range(-1.0f32..1.0)));
        let (x32, y32) = (
            Mat::from_fn(sizes[0], batch, |i, j| x64[(i, j)] as f32),
            Mat::from_fn(y64.nrows(), batch, |i, j| y64[(i, j)] as f32),
        );
        let (mut c32, mut c64) = (Cache::default(), Cache::default());
        net32.forward(&x32, &mut c32);
        net64.forward(&x64, &mut c64);
        assert!(
            rel_err(c32.output(), c64.output()) < 1e-5,
            "seed {seed}: output {:e}",
            rel_err(c32.output(), c64.output())
        );
        let ((l32, d32), (l64, d64)) = (mse(c32.output(), &y32), mse(c64.output(), &y64));
        assert!((f64::from(l32) - l64).abs() < 1e-5 * l64, "seed {seed}: loss {l32} vs {l64}");
        let (mut g32, mut g64) = (Grads::zeros_like(&net32), Grads::zeros_like(&net64));
        let in32 = net32.backward(&c32, &d32, &mut g32);
        let in64 = net64.backward(&c64, &d64, &mut g64);
        for k in 0..sizes.len() - 1 {
            let e = rel_err(&g32.w[k], &g64.w[k]);
            assert!(e < 1e-4, "seed {seed}, layer {k}: ∂W {e:e}");
            let gb32 = Mat::from_fn(g32.b[k].len(), 1, |i, _| g32.b[k][i]);
            let gb64 = Mat::from_fn(g64.b[k].len(), 1, |i, _| g64.b[k][i]);
            let e = rel_err(&gb32, &gb64);
            assert!(e < 1e-4, "seed {seed}, layer {k}: ∂b {e:e}");
        }
        let e = rel_err(&in32, &in64);
        assert!(e < 1e-4, "seed {seed}: ∂input {e:e}");
        // and the relative error is that of f32, not of a wrong formula: f64 vs f64 is exact
        let mut g64b = Grads::zeros_like(&net64);
        net64.backward(&c64, &d64, &mut g64b);
        assert_eq!(bits(&g64b.w[0]), bits(&g64.w[0]));
    }
}

#[test]
fn adam_never_keeps_a_subnormal_moment() {
    // one gradient, then zeros: m decays by 0.9 a step and would pass through the subnormal
    // range (below 1.18e-38 in f32) around steps 830-970; v (by 0.999) stays normal
    let mut r = rng(14);
    let mut net = Mlp::<f32>::new(&[2, 2], Activation::Identity, Activation::Identity, &mut r);
    let mut adam = Adam::new(&net, 1e-3);
    let mut g = Grads::zeros_like(&net);
    g.w[0][(0, 0)] = 1.0;
    g.b[0][1] = -0.5;
    adam.step(&mut net, &g);
    let zero = Grads::zeros_like(&net);
    let subnormal = |x: f32| x != 0.0 && !x.is_normal();
    for step in 0..1500 {
        adam.step(&mut net, &zero);
        let (m, v) = adam.moments();
        for moments in [m, v] {
            for w in &moments.w {
                for j in 0..w.ncols() {
                    assert!(!w.col_as_slice(j).iter().any(|&x| subnormal(x)), "step {step}");
                }
            }
            assert!(!moments.b.iter().flatten().any(|&x| subnormal(x)), "step {step}");
        }
    }
    let (m, v) = adam.moments();
    assert_eq!(m.w[0][(0, 0)], 0.0);
    assert!(v.w[0][(0, 0)].is_normal() && v.b[0][1].is_normal());
}

/// The padded matrices have the shapes and entries asked for, and clones and snapshot round
/// trips of a network (which go through `mlp::padded`) are equal to it and give the same outputs.
#[test]
fn padded_matrices_keep_shapes_entries_and_outputs() {
    use makrl_nn::mlp::{Activation as A, Cache as C, padded};
    let z = padded::zeros::<f32>(5, 7);
    assert_eq!((z.nrows(), z.ncols()), (5, 7));
    assert!((0..7).all(|j| z.col_as_slice(j).iter().all(|&v| v == 0.0)));
    let src = Mat::<f32>::from_fn(5, 3, |i, j| (i * 3 + j) as f32 - 4.5);
    let c = padded::copy(src.as_ref());
    assert_eq!(c, src);
    let mut dst = padded::zeros::<f32>(2, 2);
    padded::assign(&mut dst, &src);
    assert_eq!(dst, src);
    let net = Mlp::<f32>::new(&[12, 50, 50, 5], A::Relu, A::Identity, &mut rng(3));
    let copy = net.clone();
    assert_eq!(copy, net);
    let bytes = makrl_snapshot::write("mlp", 1, &(), &net).unwrap();
    let ((), back): ((), Mlp<f32>) = makrl_snapshot::read(&bytes, "mlp", 1).unwrap();
    assert_eq!(back, net);
    let x = Mat::<f32>::from_fn(12, 128, |i, j| ((i * 7 + j) % 13) as f32 * 0.1 - 0.6);
    let outputs = |m: &Mlp<f32>| {
        let mut cache = C::default();
        m.forward(&x, &mut cache);
        cache.output().clone()
    };
    assert_eq!(outputs(&copy), outputs(&net));
    assert_eq!(outputs(&back), outputs(&net));
}
