//! A small multi-layer perceptron with hand-written backpropagation and Adam, on faer.
//!
//! Batches are column-major matrices with one sample per column: an input batch is
//! `in_dim × batch`. Every gradient is checked against central finite differences in the
//! crate's tests.

use faer::{Accum, Mat, Par};
use rand::{Rng, RngExt};

/// Element-wise activation of a layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Activation {
    /// f(z) = z.
    Identity,
    /// f(z) = max(z, 0).
    Relu,
    /// f(z) = tanh z.
    Tanh,
}

/// One dense layer y = f(W x + b).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Layer {
    /// Weights, `out × in`.
    #[serde(with = "makrl_snapshot::mat")]
    pub w: Mat<f64>,
    /// Biases, length `out`.
    pub b: Vec<f64>,
    /// Activation.
    pub act: Activation,
}

/// Per-layer values a backward pass needs: pre-activations and outputs.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Cache {
    #[serde(with = "makrl_snapshot::mat")]
    input: Mat<f64>,
    #[serde(with = "makrl_snapshot::mat_vec")]
    pre: Vec<Mat<f64>>,
    #[serde(with = "makrl_snapshot::mat_vec")]
    out: Vec<Mat<f64>>,
}

impl Default for Cache {
    fn default() -> Self {
        Self { input: Mat::zeros(0, 0), pre: Vec::new(), out: Vec::new() }
    }
}

impl Cache {
    /// The network output of the last forward pass (`out_dim × batch`).
    pub fn output(&self) -> &Mat<f64> {
        self.out.last().unwrap_or(&self.input)
    }

    /// The input batch matrix, shaped `rows × cols`, for [`Mlp::forward_cached`] to read
    /// (its entries are left as they were when the shape already fits).
    pub fn input_mut(&mut self, rows: usize, cols: usize) -> &mut Mat<f64> {
        resize(&mut self.input, rows, cols);
        &mut self.input
    }
}

/// Scratch of a backward pass: the δ at every layer's input (`deltas[k]`, `deltas[0]` being
/// ∂ℒ/∂input) and at the output (`deltas[n]`), each kept at its own shape between calls.
#[derive(Clone, Debug, Default)]
pub struct Backprop {
    deltas: Vec<Mat<f64>>,
}

impl Backprop {
    /// ∂ℒ/∂input of the last [`Mlp::backward_into`] called with `input_gradient`
    /// (`in_dim × batch`).
    pub fn input_gradient(&self) -> &Mat<f64> {
        &self.deltas[0]
    }

    fn take_input_gradient(mut self) -> Mat<f64> {
        self.deltas.swap_remove(0)
    }
}

/// Give `m` the shape `rows × cols` (fresh zeros when the shape changes).
fn resize(m: &mut Mat<f64>, rows: usize, cols: usize) {
    if m.nrows() != rows || m.ncols() != cols {
        *m = Mat::zeros(rows, cols);
    }
}

/// `z ← z + b` entry by entry, then `y = f(z)`.
#[inline(always)]
fn add_bias_then(z: &mut [f64], y: &mut [f64], b: &[f64], f: impl Fn(f64) -> f64) {
    for ((zi, yi), bi) in z.iter_mut().zip(y.iter_mut()).zip(b) {
        *zi += bi;
        *yi = f(*zi);
    }
}

/// Gradients (or any per-parameter quantity) with the network's shapes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Grads {
    /// ∂/∂W per layer.
    #[serde(with = "makrl_snapshot::mat_vec")]
    pub w: Vec<Mat<f64>>,
    /// ∂/∂b per layer.
    pub b: Vec<Vec<f64>>,
}

impl Grads {
    /// Zeros shaped like `net`.
    pub fn zeros_like(net: &Mlp) -> Self {
        Self {
            w: net.layers.iter().map(|l| Mat::zeros(l.w.nrows(), l.w.ncols())).collect(),
            b: net.layers.iter().map(|l| vec![0.0; l.b.len()]).collect(),
        }
    }

    /// The Euclidean norm over every entry.
    pub fn norm(&self) -> f64 {
        let mut s = 0.0;
        for w in &self.w {
            for j in 0..w.ncols() {
                s += w.col_as_slice(j).iter().map(|x| x * x).sum::<f64>();
            }
        }
        for b in &self.b {
            s += b.iter().map(|x| x * x).sum::<f64>();
        }
        s.sqrt()
    }

    /// Scale every entry.
    pub fn scale(&mut self, c: f64) {
        for w in &mut self.w {
            for j in 0..w.ncols() {
                w.col_as_slice_mut(j).iter_mut().for_each(|x| *x *= c);
            }
        }
        for b in &mut self.b {
            b.iter_mut().for_each(|x| *x *= c);
        }
    }

    /// Rescale so that the norm is at most `max_norm`; returns the norm before clipping.
    pub fn clip_norm(&mut self, max_norm: f64) -> f64 {
        let n = self.norm();
        if n > max_norm && n > 0.0 {
            self.scale(max_norm / n);
        }
        n
    }
}

/// A multi-layer perceptron.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Mlp {
    /// The layers, input first.
    pub layers: Vec<Layer>,
}

impl Mlp {
    /// Layers of sizes `sizes[0] → sizes[1] → …`, `hidden` activation on every layer but the
    /// last, `output` on the last; weights and biases ~ U(−1/√in, 1/√in).
    pub fn new<R: Rng>(sizes: &[usize], hidden: Activation, output: Activation, rng: &mut R) -> Self {
        let n = sizes.len().saturating_sub(1);
        let layers = (0..n)
            .map(|k| {
                let (i, o) = (sizes[k], sizes[k + 1]);
                let bound = 1.0 / (i.max(1) as f64).sqrt();
                Layer {
                    w: Mat::from_fn(o, i, |_, _| rng.random_range(-bound..bound)),
                    b: (0..o).map(|_| rng.random_range(-bound..bound)).collect(),
                    act: if k + 1 == n { output } else { hidden },
                }
            })
            .collect();
        Self { layers }
    }

    /// Input dimension.
    pub fn in_dim(&self) -> usize {
        self.layers.first().map_or(0, |l| l.w.ncols())
    }

    /// Output dimension.
    pub fn out_dim(&self) -> usize {
        self.layers.last().map_or(0, |l| l.w.nrows())
    }

    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.layers.iter().map(|l| l.w.nrows() * l.w.ncols() + l.b.len()).sum()
    }

    /// Bytes held by the parameters.
    pub fn memory_bytes(&self) -> usize {
        self.n_params() * std::mem::size_of::<f64>()
    }

    /// Forward pass of a batch `x` (`in_dim × batch`); the output is `cache.output()`.
    pub fn forward(&self, x: &Mat<f64>, cache: &mut Cache) {
        cache.input.clone_from(x);
        self.forward_cached(cache);
    }

    /// Forward pass of the batch already in the cache ([`Cache::input_mut`]), which saves
    /// the copy [`Mlp::forward`] makes.
    pub fn forward_cached(&self, cache: &mut Cache) {
        let n = self.layers.len();
        let batch = cache.input.ncols();
        cache.pre.resize(n, Mat::zeros(0, 0));
        cache.out.resize(n, Mat::zeros(0, 0));
        for (k, layer) in self.layers.iter().enumerate() {
            let (prev, rest) = cache.out.split_at_mut(k);
            let input = if k == 0 { &cache.input } else { &prev[k - 1] };
            let z = &mut cache.pre[k];
            resize(z, layer.w.nrows(), batch);
            faer::linalg::matmul::matmul(z.as_mut(), Accum::Replace, layer.w.as_ref(), input.as_ref(), 1.0, Par::Seq);
            let y = &mut rest[0];
            resize(y, layer.w.nrows(), batch);
            // z ← z + b, then y = f(z); the activation is matched once per column, not per
            // entry, so the loops vectorise
            for j in 0..batch {
                let (zc, yc) = (z.col_as_slice_mut(j), y.col_as_slice_mut(j));
                match layer.act {
                    Activation::Identity => add_bias_then(zc, yc, &layer.b, |v| v),
                    Activation::Relu => add_bias_then(zc, yc, &layer.b, |v| v.max(0.0)),
                    Activation::Tanh => add_bias_then(zc, yc, &layer.b, f64::tanh),
                }
            }
        }
    }

    /// Backward pass: given ∂ℒ/∂output (`out_dim × batch`) for the batch of the last
    /// `forward`, write the parameter gradients into `grads` and return ∂ℒ/∂input.
    pub fn backward(&self, cache: &Cache, d_out: &Mat<f64>, grads: &mut Grads) -> Mat<f64> {
        let mut scratch = Backprop::default();
        self.backward_into(cache, d_out, Some(grads), &mut scratch, true);
        scratch.take_input_gradient()
    }

    /// [`Mlp::backward`] with its intermediate δ's in `scratch` (no allocation once the
    /// scratch has the shapes). The parameter gradients go into `grads` (with `None` they
    /// are not computed: a pass for ∂ℒ/∂input alone). With `input_gradient` the result
    /// ∂ℒ/∂input is left in [`Backprop::input_gradient`]; without, the first layer's product
    /// Wᵀδ is skipped.
    pub fn backward_into(
        &self,
        cache: &Cache,
        d_out: &Mat<f64>,
        mut grads: Option<&mut Grads>,
        scratch: &mut Backprop,
        input_gradient: bool,
    ) {
        let n = self.layers.len();
        scratch.deltas.resize(n + 1, Mat::zeros(0, 0));
        scratch.deltas[n].clone_from(d_out);
        for k in (0..n).rev() {
            let layer = &self.layers[k];
            let (below, above) = scratch.deltas.split_at_mut(k + 1);
            let delta = &mut above[0];
            let (z, y) = (&cache.pre[k], &cache.out[k]);
            // δ ← δ ⊙ f′(z) (f′ = 1 leaves δ as it is)
            for j in 0..delta.ncols() {
                let (zc, yc, dc) = (z.col_as_slice(j), y.col_as_slice(j), delta.col_as_slice_mut(j));
                match layer.act {
                    Activation::Identity => {}
                    Activation::Relu => {
                        for (d, &zi) in dc.iter_mut().zip(zc) {
                            *d *= if zi > 0.0 { 1.0 } else { 0.0 };
                        }
                    }
                    Activation::Tanh => {
                        for (d, &yi) in dc.iter_mut().zip(yc) {
                            *d *= 1.0 - yi * yi;
                        }
                    }
                }
            }
            if let Some(grads) = grads.as_deref_mut() {
                let input = if k == 0 { &cache.input } else { &cache.out[k - 1] };
                faer::linalg::matmul::matmul(
                    grads.w[k].as_mut(),
                    Accum::Replace,
                    delta.as_ref(),
                    input.transpose(),
                    1.0,
                    Par::Seq,
                );
                // ∂ℒ/∂b_i = Σ_j δ_ij, summed over j in order from −0.0, as `Iterator::sum` does
                let gb = &mut grads.b[k];
                gb.fill(-0.0);
                for j in 0..delta.ncols() {
                    for (g, &d) in gb.iter_mut().zip(delta.col_as_slice(j)) {
                        *g += d;
                    }
                }
            }
            if k == 0 && !input_gradient {
                break;
            }
            let next = &mut below[k];
            resize(next, layer.w.ncols(), delta.ncols());
            faer::linalg::matmul::matmul(
                next.as_mut(),
                Accum::Replace,
                layer.w.transpose(),
                delta.as_ref(),
                1.0,
                Par::Seq,
            );
        }
    }

    /// θ_target ← τ θ + (1 − τ) θ_target (soft target update).
    pub fn soft_update_from(&mut self, source: &Mlp, tau: f64) {
        for (t, s) in self.layers.iter_mut().zip(&source.layers) {
            for j in 0..t.w.ncols() {
                for (a, b) in t.w.col_as_slice_mut(j).iter_mut().zip(s.w.col_as_slice(j)) {
                    *a = tau * b + (1.0 - tau) * *a;
                }
            }
            for (a, b) in t.b.iter_mut().zip(&s.b) {
                *a = tau * b + (1.0 - tau) * *a;
            }
        }
    }
}

/// Adam (Kingma & Ba 2015) with bias correction.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Adam {
    /// Step size.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator guard.
    pub eps: f64,
    t: u64,
    m: Grads,
    v: Grads,
}

impl Adam {
    /// Adam for `net` with the usual β = (0.9, 0.999), ε = 1e−8.
    pub fn new(net: &Mlp, lr: f64) -> Self {
        Self { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, t: 0, m: Grads::zeros_like(net), v: Grads::zeros_like(net) }
    }

    /// One descent step on `net` with gradients `g`.
    pub fn step(&mut self, net: &mut Mlp, g: &Grads) {
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let c1 = 1.0 - b1.powi(self.t as i32);
        let c2 = 1.0 - b2.powi(self.t as i32);
        let (lr, eps) = (self.lr, self.eps);
        let upd = |p: &mut f64, g: f64, m: &mut f64, v: &mut f64| {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
        };
        for (k, layer) in net.layers.iter_mut().enumerate() {
            // zipped slices, no index: the loop vectorises (square roots and divisions included)
            for j in 0..layer.w.ncols() {
                let gw = g.w[k].col_as_slice(j);
                let (mw, vw) = (self.m.w[k].col_as_slice_mut(j), self.v.w[k].col_as_slice_mut(j));
                for (((p, &gi), m), v) in layer.w.col_as_slice_mut(j).iter_mut().zip(gw).zip(mw).zip(vw) {
                    upd(p, gi, m, v);
                }
            }
            let (mb, vb) = (&mut self.m.b[k], &mut self.v.b[k]);
            for (((p, &gi), m), v) in layer.b.iter_mut().zip(&g.b[k]).zip(mb.iter_mut()).zip(vb.iter_mut()) {
                upd(p, gi, m, v);
            }
        }
    }

    /// Bytes held by the moment estimates.
    pub fn memory_bytes(&self, net: &Mlp) -> usize {
        2 * net.memory_bytes()
    }
}

/// Mean squared error ½·mean((pred − target)²) over every entry and its gradient.
pub fn mse(pred: &Mat<f64>, target: &Mat<f64>) -> (f64, Mat<f64>) {
    let n = (pred.nrows() * pred.ncols()).max(1) as f64;
    let grad = Mat::from_fn(pred.nrows(), pred.ncols(), |i, j| (pred[(i, j)] - target[(i, j)]) / n);
    let loss = (0..pred.ncols())
        .map(|j| (0..pred.nrows()).map(|i| (pred[(i, j)] - target[(i, j)]).powi(2)).sum::<f64>())
        .sum::<f64>()
        / (2.0 * n);
    (loss, grad)
}

/// Huber loss (δ = 1) averaged over every entry, and its gradient.
pub fn huber(pred: &Mat<f64>, target: &Mat<f64>) -> (f64, Mat<f64>) {
    let n = (pred.nrows() * pred.ncols()).max(1) as f64;
    let mut loss = 0.0;
    let grad = Mat::from_fn(pred.nrows(), pred.ncols(), |i, j| {
        let d = pred[(i, j)] - target[(i, j)];
        if d.abs() <= 1.0 {
            loss += 0.5 * d * d;
            d / n
        } else {
            loss += d.abs() - 0.5;
            d.signum() / n
        }
    });
    (loss / n, grad)
}

/// Softmax of every column.
pub fn softmax_columns(x: &Mat<f64>) -> Mat<f64> {
    let mut y = x.clone();
    for j in 0..y.ncols() {
        let c = y.col_as_slice_mut(j);
        let m = c.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let mut s = 0.0;
        for v in c.iter_mut() {
            *v = (*v - m).exp();
            s += *v;
        }
        c.iter_mut().for_each(|v| *v /= s);
    }
    y
}

/// Backward pass of y = softmax(z / T) for one column: returns ∂ℒ/∂z = y ⊙ (∂ℒ/∂y − yᵀ∂ℒ/∂y) / T.
pub fn softmax_backward(y: &[f64], dy: &[f64], temperature: f64) -> Vec<f64> {
    let dot: f64 = y.iter().zip(dy).map(|(a, b)| a * b).sum();
    y.iter().zip(dy).map(|(yi, di)| yi * (di - dot) / temperature).collect()
}
