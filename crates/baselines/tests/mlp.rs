//! The MLP's gradients against central finite differences; Adam on a convex problem.

use faer::Mat;
use makrl_baselines::mlp::{
    Activation, Adam, Backprop, Cache, Grads, Mlp, huber, mse, softmax_backward, softmax_columns,
};
use rand::{RngExt, SeedableRng};

fn rng(seed: u64) -> rand_pcg::Pcg64 {
    rand_pcg::Pcg64::seed_from_u64(seed)
}

fn loss_of(net: &Mlp, x: &Mat<f64>, y: &Mat<f64>, use_huber: bool) -> f64 {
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
    let a = Mlp::new(&[2, 3], Activation::Relu, Activation::Identity, &mut r);
    let mut b = Mlp::new(&[2, 3], Activation::Relu, Activation::Identity, &mut r);
    let before = b.layers[0].w[(0, 0)];
    b.soft_update_from(&a, 0.25);
    assert!((b.layers[0].w[(0, 0)] - (0.25 * a.layers[0].w[(0, 0)] + 0.75 * before)).abs() < 1e-15);
    let mut g = Grads::zeros_like(&a);
    g.w[0][(0, 0)] = 3.0;
    g.b[0][0] = 4.0;
    assert_eq!(g.clip_norm(1.0), 5.0);
    assert!((g.norm() - 1.0).abs() < 1e-15);
    let s = softmax_columns(&Mat::from_fn(3, 1, |i, _| [1000.0, 1000.0, 0.0][i]));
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
