//! A small multi-layer perceptron with hand-written backpropagation and Adam, on faer.
//!
//! Batches are column-major matrices with one sample per column: an input batch is
//! `in_dim × batch`. The network is generic over its scalar ([`Real`]): the learners train in
//! f32, the field's standard and twice the SIMD lanes of f64; the crate's tests check every
//! gradient in f64 against central finite differences, and the f32 passes against the f64
//! ones on the same weights.
//!
//! Adam flushes moments that decay below the smallest normal number to zero: the moments of a
//! dead ReLU unit shrink geometrically, and once subnormal every operation on them takes a
//! microcode assist that made a long DQN run's step 1.8× slower.

use faer::{Accum, Mat, MatRef, Par};
use makrl_core::{FieldPath, InvalidState, Validate};
use rand::{Rng, RngExt};

/// The scalar of a network: `f32` (the learners) or `f64` (the reference in the tests).
pub trait Real:
    num_traits::Float
    + faer::traits::RealField
    + Default
    + std::fmt::Debug
    + serde::Serialize
    + serde::de::DeserializeOwned
    + Send
    + Sync
    + 'static
{
    /// `x` rounded to this type.
    fn of(x: f64) -> Self;
    /// The value as an f64 (exact).
    fn f64(self) -> f64;
}

impl Real for f32 {
    #[inline(always)]
    fn of(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        f64::from(self)
    }
}

impl Real for f64 {
    #[inline(always)]
    fn of(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self
    }
}

/// `dst ← lhs · rhs`, sequential (the matrices here are far too small to split).
#[inline]
fn matmul_into<T: Real>(dst: &mut Mat<T>, lhs: MatRef<'_, T>, rhs: MatRef<'_, T>) {
    faer::linalg::matmul::matmul(dst.as_mut(), Accum::Replace, lhs, rhs, T::one(), Par::Seq);
}

/// Matrices whose padding is zero.
///
/// faer rounds every column of a `Mat` up to a multiple of 64 bytes (16 f32, 8 f64; its
/// allocation alignment) and leaves the rows past `nrows` uninitialised; its matmul micro-kernels load,
/// multiply and then discard those padding lanes. When the allocator hands back memory that
/// held subnormal bit patterns, every such multiply takes a microcode assist on Intel CPUs:
/// the DQN's 5 × 50 × 128 output-layer product measured 580–640 µs on heap memory poisoned
/// with subnormals against 5–8 µs with zeroed padding (2-core Xeon VM; docs/benchmarks.md).
/// So every matrix the networks multiply is made here, with its padding zeroed once; the
/// products' values do not depend on the padding, so results are unchanged.
pub mod padded {
    use super::Real;
    use faer::{Mat, MatRef};

    /// Entries per 64-byte vector: faer rounds a column's capacity up to a multiple of this.
    fn lanes<T>() -> usize {
        (64 / std::mem::size_of::<T>()).max(1)
    }

    /// A `rows × cols` matrix of zeros whose padding rows are zero too.
    pub fn zeros<T: Real>(rows: usize, cols: usize) -> Mat<T> {
        let mut m = Mat::zeros(rows.div_ceil(lanes::<T>()) * lanes::<T>(), cols);
        m.truncate(rows, cols);
        m
    }

    /// A copy of `src` with zeroed padding (what `Mat::clone` does not give).
    pub fn copy<T: Real>(src: MatRef<'_, T>) -> Mat<T> {
        let mut m = zeros(src.nrows(), src.ncols());
        m.copy_from(src);
        m
    }

    /// `dst ← src`, reusing `dst` when the shapes match (for `clone_from`).
    pub fn assign<T: Real>(dst: &mut Mat<T>, src: &Mat<T>) {
        super::resize(dst, src.nrows(), src.ncols());
        dst.copy_from(src);
    }

    /// `#[serde(with = "padded::serde_mat")]`: `makrl_snapshot::mat`, read back with zeroed
    /// padding.
    pub mod serde_mat {
        use super::Real;
        use serde::{Deserializer, Serializer};

        /// As `makrl_snapshot::mat::serialize`.
        pub fn serialize<T: Real, S: Serializer>(m: &faer::Mat<T>, s: S) -> Result<S::Ok, S::Error> {
            makrl_snapshot::mat::serialize(m, s)
        }

        /// As `makrl_snapshot::mat::deserialize`, with zeroed padding.
        pub fn deserialize<'de, T: Real, D: Deserializer<'de>>(d: D) -> Result<faer::Mat<T>, D::Error> {
            makrl_snapshot::mat::deserialize(d).map(|m: faer::Mat<T>| super::copy(m.as_ref()))
        }
    }

    /// `#[serde(with = "padded::serde_mat_vec")]`: `makrl_snapshot::mat_vec`, read back with
    /// zeroed padding.
    pub mod serde_mat_vec {
        use super::Real;
        use serde::{Deserializer, Serializer};

        /// As `makrl_snapshot::mat_vec::serialize`.
        pub fn serialize<T: Real, S: Serializer>(ms: &[faer::Mat<T>], s: S) -> Result<S::Ok, S::Error> {
            makrl_snapshot::mat_vec::serialize(ms, s)
        }

        /// As `makrl_snapshot::mat_vec::deserialize`, with zeroed padding.
        pub fn deserialize<'de, T: Real, D: Deserializer<'de>>(d: D) -> Result<Vec<faer::Mat<T>>, D::Error> {
            makrl_snapshot::mat_vec::deserialize(d)
                .map(|ms: Vec<faer::Mat<T>>| ms.iter().map(|m| super::copy(m.as_ref())).collect())
        }
    }
}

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
#[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct Layer<T: Real = f32> {
    /// Weights, `out × in`.
    #[serde(with = "padded::serde_mat")]
    pub w: Mat<T>,
    /// Biases, length `out`.
    pub b: Vec<T>,
    /// Activation.
    pub act: Activation,
}

/// Per-layer values a backward pass needs: pre-activations and outputs.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct Cache<T: Real = f32> {
    #[serde(with = "padded::serde_mat")]
    input: Mat<T>,
    #[serde(with = "padded::serde_mat_vec")]
    pre: Vec<Mat<T>>,
    #[serde(with = "padded::serde_mat_vec")]
    out: Vec<Mat<T>>,
}

/// Copies of matrices with their padding zeroed ([`padded`]), which `Mat::clone` does not give.
fn copies<T: Real>(ms: &[Mat<T>]) -> Vec<Mat<T>> {
    ms.iter().map(|m| padded::copy(m.as_ref())).collect()
}

impl<T: Real> Clone for Layer<T> {
    fn clone(&self) -> Self {
        Self { w: padded::copy(self.w.as_ref()), b: self.b.clone(), act: self.act }
    }
}

impl<T: Real> Clone for Cache<T> {
    fn clone(&self) -> Self {
        Self { input: padded::copy(self.input.as_ref()), pre: copies(&self.pre), out: copies(&self.out) }
    }
}

impl<T: Real> Clone for Backprop<T> {
    fn clone(&self) -> Self {
        Self { deltas: copies(&self.deltas) }
    }
}

impl<T: Real> Clone for Grads<T> {
    fn clone(&self) -> Self {
        Self { w: copies(&self.w), b: self.b.clone() }
    }
}

impl<T: Real> Default for Cache<T> {
    fn default() -> Self {
        Self { input: Mat::zeros(0, 0), pre: Vec::new(), out: Vec::new() }
    }
}

impl<T: Real> Cache<T> {
    /// The network output of the last forward pass (`out_dim × batch`).
    pub fn output(&self) -> &Mat<T> {
        self.out.last().unwrap_or(&self.input)
    }

    /// The input batch matrix, shaped `rows × cols`, for [`Mlp::forward_cached`] to read
    /// (its entries are left as they were when the shape already fits).
    pub fn input_mut(&mut self, rows: usize, cols: usize) -> &mut Mat<T> {
        resize(&mut self.input, rows, cols);
        &mut self.input
    }
}

/// Scratch of a backward pass: the δ at every layer's input (`deltas[k]`, `deltas[0]` being
/// ∂ℒ/∂input) and at the output (`deltas[n]`), each kept at its own shape between calls.
#[derive(Debug, Default)]
pub struct Backprop<T: Real = f32> {
    deltas: Vec<Mat<T>>,
}

impl<T: Real> Backprop<T> {
    /// ∂ℒ/∂input of the last [`Mlp::backward_into`] called with `input_gradient`
    /// (`in_dim × batch`).
    pub fn input_gradient(&self) -> &Mat<T> {
        &self.deltas[0]
    }

    fn take_input_gradient(mut self) -> Mat<T> {
        self.deltas.swap_remove(0)
    }
}

/// An empty matrix: the starting value of scratch matrices that are shaped on first use (and
/// the serde default of those a saved learner skips).
pub fn empty_mat() -> Mat<f32> {
    Mat::zeros(0, 0)
}

/// Give `m` the shape `rows × cols` (fresh zeros when the shape changes).
pub fn resize<T: Real>(m: &mut Mat<T>, rows: usize, cols: usize) {
    if m.nrows() != rows || m.ncols() != cols {
        *m = padded::zeros(rows, cols);
    }
}

/// `z ← z + b` entry by entry, then `y = f(z)`.
#[inline(always)]
fn add_bias_then<T: Real>(z: &mut [T], y: &mut [T], b: &[T], f: impl Fn(T) -> T) {
    for ((zi, yi), &bi) in z.iter_mut().zip(y.iter_mut()).zip(b) {
        *zi += bi;
        *yi = f(*zi);
    }
}

/// `x`, or zero when `|x|` is below the smallest normal number.
#[inline(always)]
fn flush_subnormal<T: Real>(x: T) -> T {
    if x.abs() < T::min_positive_value() { T::zero() } else { x }
}

/// Gradients (or any per-parameter quantity) with the network's shapes.
#[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct Grads<T: Real = f32> {
    /// ∂/∂W per layer.
    #[serde(with = "padded::serde_mat_vec")]
    pub w: Vec<Mat<T>>,
    /// ∂/∂b per layer.
    pub b: Vec<Vec<T>>,
}

impl<T: Real> Grads<T> {
    /// Zeros shaped like `net`.
    pub fn zeros_like(net: &Mlp<T>) -> Self {
        Self {
            w: net.layers.iter().map(|l| padded::zeros(l.w.nrows(), l.w.ncols())).collect(),
            b: net.layers.iter().map(|l| vec![T::zero(); l.b.len()]).collect(),
        }
    }

    /// The Euclidean norm over every entry.
    pub fn norm(&self) -> T {
        let mut s = T::zero();
        for w in &self.w {
            for j in 0..w.ncols() {
                s += w.col_as_slice(j).iter().fold(T::zero(), |acc, &x| acc + x * x);
            }
        }
        for b in &self.b {
            s += b.iter().fold(T::zero(), |acc, &x| acc + x * x);
        }
        s.sqrt()
    }

    /// Scale every entry.
    pub fn scale(&mut self, c: T) {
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
    pub fn clip_norm(&mut self, max_norm: T) -> T {
        let n = self.norm();
        if n > max_norm && n > T::zero() {
            self.scale(max_norm / n);
        }
        n
    }
}

/// A multi-layer perceptron.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct Mlp<T: Real = f32> {
    /// The layers, input first.
    pub layers: Vec<Layer<T>>,
}

impl<T: Real> Mlp<T> {
    /// Layers of sizes `sizes[0] → sizes[1] → …`, `hidden` activation on every layer but the
    /// last, `output` on the last; weights and biases ~ U(−1/√in, 1/√in), drawn in f64 and
    /// rounded to `T` (so an f32 network starts as its f64 twin, rounded).
    pub fn new<R: Rng>(sizes: &[usize], hidden: Activation, output: Activation, rng: &mut R) -> Self {
        let n = sizes.len().saturating_sub(1);
        let layers = (0..n)
            .map(|k| {
                let (i, o) = (sizes[k], sizes[k + 1]);
                let bound = 1.0 / (i.max(1) as f64).sqrt();
                Layer {
                    w: padded::copy(Mat::from_fn(o, i, |_, _| T::of(rng.random_range(-bound..bound))).as_ref()),
                    b: (0..o).map(|_| T::of(rng.random_range(-bound..bound))).collect(),
                    act: if k + 1 == n { output } else { hidden },
                }
            })
            .collect();
        Self { layers }
    }

    /// The same network in another scalar type (rounded when narrowing).
    pub fn cast<U: Real>(&self) -> Mlp<U> {
        Mlp {
            layers: self
                .layers
                .iter()
                .map(|l| Layer {
                    w: padded::copy(Mat::from_fn(l.w.nrows(), l.w.ncols(), |i, j| U::of(l.w[(i, j)].f64())).as_ref()),
                    b: l.b.iter().map(|v| U::of(v.f64())).collect(),
                    act: l.act,
                })
                .collect(),
        }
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
        self.n_params() * std::mem::size_of::<T>()
    }

    /// Forward pass of a batch `x` (`in_dim × batch`); the output is `cache.output()`.
    pub fn forward(&self, x: &Mat<T>, cache: &mut Cache<T>) {
        padded::assign(&mut cache.input, x);
        self.forward_cached(cache);
    }

    /// Forward pass of the batch already in the cache ([`Cache::input_mut`]), which saves
    /// the copy [`Mlp::forward`] makes.
    pub fn forward_cached(&self, cache: &mut Cache<T>) {
        let n = self.layers.len();
        let batch = cache.input.ncols();
        cache.pre.resize(n, Mat::zeros(0, 0));
        cache.out.resize(n, Mat::zeros(0, 0));
        for (k, layer) in self.layers.iter().enumerate() {
            let (prev, rest) = cache.out.split_at_mut(k);
            let input = if k == 0 { &cache.input } else { &prev[k - 1] };
            let z = &mut cache.pre[k];
            resize(z, layer.w.nrows(), batch);
            matmul_into(z, layer.w.as_ref(), input.as_ref());
            let y = &mut rest[0];
            resize(y, layer.w.nrows(), batch);
            // z ← z + b, then y = f(z); the activation is matched once per column, not per
            // entry, so the loops vectorise
            for j in 0..batch {
                let (zc, yc) = (z.col_as_slice_mut(j), y.col_as_slice_mut(j));
                match layer.act {
                    Activation::Identity => add_bias_then(zc, yc, &layer.b, |v| v),
                    Activation::Relu => add_bias_then(zc, yc, &layer.b, |v| v.max(T::zero())),
                    Activation::Tanh => add_bias_then(zc, yc, &layer.b, |v| v.tanh()),
                }
            }
        }
    }

    /// Backward pass: given ∂ℒ/∂output (`out_dim × batch`) for the batch of the last
    /// `forward`, write the parameter gradients into `grads` and return ∂ℒ/∂input.
    pub fn backward(&self, cache: &Cache<T>, d_out: &Mat<T>, grads: &mut Grads<T>) -> Mat<T> {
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
        cache: &Cache<T>,
        d_out: &Mat<T>,
        mut grads: Option<&mut Grads<T>>,
        scratch: &mut Backprop<T>,
        input_gradient: bool,
    ) {
        let n = self.layers.len();
        scratch.deltas.resize(n + 1, Mat::zeros(0, 0));
        padded::assign(&mut scratch.deltas[n], d_out);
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
                            *d *= if zi > T::zero() { T::one() } else { T::zero() };
                        }
                    }
                    Activation::Tanh => {
                        for (d, &yi) in dc.iter_mut().zip(yc) {
                            *d *= T::one() - yi * yi;
                        }
                    }
                }
            }
            if let Some(grads) = grads.as_deref_mut() {
                let input = if k == 0 { &cache.input } else { &cache.out[k - 1] };
                matmul_into(&mut grads.w[k], delta.as_ref(), input.transpose());
                // ∂ℒ/∂b_i = Σ_j δ_ij, summed over j in order from −0, as `Iterator::sum` does
                let gb = &mut grads.b[k];
                gb.fill(-T::zero());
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
            matmul_into(next, layer.w.transpose(), delta.as_ref());
        }
    }

    /// θ_target ← τ θ + (1 − τ) θ_target (soft target update).
    pub fn soft_update_from(&mut self, source: &Mlp<T>, tau: T) {
        let keep = T::one() - tau;
        for (t, s) in self.layers.iter_mut().zip(&source.layers) {
            for j in 0..t.w.ncols() {
                for (a, &b) in t.w.col_as_slice_mut(j).iter_mut().zip(s.w.col_as_slice(j)) {
                    *a = tau * b + keep * *a;
                }
            }
            for (a, &b) in t.b.iter_mut().zip(&s.b) {
                *a = tau * b + keep * *a;
            }
        }
    }
}

/// Adam (Kingma & Ba 2015) with bias correction; moments that fall below the smallest normal
/// number are flushed to zero (the module docs say why).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct Adam<T: Real = f32> {
    /// Step size.
    pub lr: T,
    /// First-moment decay.
    pub beta1: T,
    /// Second-moment decay.
    pub beta2: T,
    /// Denominator guard.
    pub eps: T,
    t: u64,
    m: Grads<T>,
    v: Grads<T>,
}

impl<T: Real> Adam<T> {
    /// Adam for `net` with the usual β = (0.9, 0.999), ε = 1e−8.
    pub fn new(net: &Mlp<T>, lr: f64) -> Self {
        Self {
            lr: T::of(lr),
            beta1: T::of(0.9),
            beta2: T::of(0.999),
            eps: T::of(1e-8),
            t: 0,
            m: Grads::zeros_like(net),
            v: Grads::zeros_like(net),
        }
    }

    /// One descent step on `net` with gradients `g`.
    pub fn step(&mut self, net: &mut Mlp<T>, g: &Grads<T>) {
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let power = i32::try_from(self.t).unwrap_or(i32::MAX);
        let c1 = T::one() - b1.powi(power);
        let c2 = T::one() - b2.powi(power);
        let (lr, eps) = (self.lr, self.eps);
        let (one_b1, one_b2) = (T::one() - b1, T::one() - b2);
        let upd = |p: &mut T, g: T, m: &mut T, v: &mut T| {
            *m = flush_subnormal(b1 * *m + one_b1 * g);
            *v = flush_subnormal(b2 * *v + one_b2 * g * g);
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

    /// The first and second moment estimates.
    pub fn moments(&self) -> (&Grads<T>, &Grads<T>) {
        (&self.m, &self.v)
    }

    /// Bytes held by the moment estimates.
    pub fn memory_bytes(&self, net: &Mlp<T>) -> usize {
        2 * net.memory_bytes()
    }
}

/// ½·mean((pred − target)²) over every entry; its gradient goes into `grad` (reshaped to fit).
pub fn mse_into<T: Real>(pred: &Mat<T>, target: &Mat<T>, grad: &mut Mat<T>) -> T {
    let n = T::of((pred.nrows() * pred.ncols()).max(1) as f64);
    resize(grad, pred.nrows(), pred.ncols());
    let mut sq = T::zero();
    for j in 0..pred.ncols() {
        let (p, t, g) = (pred.col_as_slice(j), target.col_as_slice(j), grad.col_as_slice_mut(j));
        for ((gi, &pi), &ti) in g.iter_mut().zip(p).zip(t) {
            let d = pi - ti;
            sq += d * d;
            *gi = d / n;
        }
    }
    sq / (T::of(2.0) * n)
}

/// Mean squared error ½·mean((pred − target)²) over every entry and its gradient.
pub fn mse<T: Real>(pred: &Mat<T>, target: &Mat<T>) -> (T, Mat<T>) {
    let mut grad = Mat::zeros(0, 0);
    let loss = mse_into(pred, target, &mut grad);
    (loss, grad)
}

/// The Huber (δ = 1) loss of one error `d` and its derivative.
#[inline(always)]
pub fn huber_term<T: Real>(d: T) -> (T, T) {
    if d.abs() <= T::one() { (T::of(0.5) * d * d, d) } else { (d.abs() - T::of(0.5), d.signum()) }
}

/// Huber loss (δ = 1) averaged over every entry, and its gradient.
pub fn huber<T: Real>(pred: &Mat<T>, target: &Mat<T>) -> (T, Mat<T>) {
    let n = T::of((pred.nrows() * pred.ncols()).max(1) as f64);
    let mut loss = T::zero();
    let grad = Mat::from_fn(pred.nrows(), pred.ncols(), |i, j| {
        let (l, g) = huber_term(pred[(i, j)] - target[(i, j)]);
        loss += l;
        g / n
    });
    (loss / n, padded::copy(grad.as_ref()))
}

/// Softmax of every column.
pub fn softmax_columns<T: Real>(x: &Mat<T>) -> Mat<T> {
    let mut y = padded::copy(x.as_ref());
    for j in 0..y.ncols() {
        softmax_in_place(y.col_as_slice_mut(j));
    }
    y
}

/// `v ← softmax(v)`, shifted by the maximum for range.
pub fn softmax_in_place<T: Real>(v: &mut [T]) {
    let m = v.iter().fold(T::neg_infinity(), |a, &b| a.max(b));
    let mut s = T::zero();
    for x in v.iter_mut() {
        *x = (*x - m).exp();
        s += *x;
    }
    v.iter_mut().for_each(|x| *x /= s);
}

/// Backward pass of y = softmax(z / T) for one column: writes ∂ℒ/∂z = y ⊙ (∂ℒ/∂y − yᵀ∂ℒ/∂y) / T
/// over `dy`.
pub fn softmax_backward_in_place<T: Real>(y: &[T], dy: &mut [T], temperature: T) {
    let dot = y.iter().zip(dy.iter()).fold(T::zero(), |acc, (&a, &b)| acc + a * b);
    for (d, &yi) in dy.iter_mut().zip(y) {
        *d = yi * (*d - dot) / temperature;
    }
}

/// Backward pass of y = softmax(z / T) for one column: returns ∂ℒ/∂z = y ⊙ (∂ℒ/∂y − yᵀ∂ℒ/∂y) / T.
pub fn softmax_backward<T: Real>(y: &[T], dy: &[T], temperature: T) -> Vec<T> {
    let mut out = dy.to_vec();
    softmax_backward_in_place(y, &mut out, temperature);
    out
}

/// Every entry of the matrix `field` is finite.
fn check_mat_finite<T: Real>(path: &FieldPath, field: &str, m: &Mat<T>) -> Result<(), InvalidState> {
    for j in 0..m.ncols() {
        path.check_all(field, m.col_as_slice(j).iter().map(|v| v.f64()), f64::is_finite, "not finite")?;
    }
    Ok(())
}

/// A decoded network: at least one layer, at most [`crate::replay::MAX_LAYERS`] + 1, each
/// layer's input the previous one's output, each bias as long as its layer's output, every
/// weight and bias finite.
impl<T: Real> Validate for Mlp<T> {
    fn validate_state(&self, path: &mut FieldPath) -> Result<(), InvalidState> {
        path.check_at_least("layers (count)", self.layers.len(), 1)?;
        path.check_len_at_most("layers", self.layers.len(), crate::replay::MAX_LAYERS + 1)?;
        path.at("layers", |path| {
            for (k, layer) in self.layers.iter().enumerate() {
                path.index(k, |path| {
                    if k > 0 {
                        path.check_eq("w (columns)", layer.w.ncols(), self.layers[k - 1].w.nrows())?;
                    }
                    path.check_len("b", layer.b.len(), layer.w.nrows())?;
                    check_mat_finite(path, "w", &layer.w)?;
                    path.check_all("b", layer.b.iter().map(|v| v.f64()), f64::is_finite, "not finite")
                })?;
            }
            Ok(())
        })
    }
}

impl<T: Real> Mlp<T> {
    /// Check a decoded network at `path`: valid, with the layer widths `sizes` (input first).
    pub fn validate_sizes(&self, path: &mut FieldPath, sizes: &[usize]) -> Result<(), InvalidState> {
        self.validate_state(path)?;
        let mut have = vec![self.in_dim()];
        have.extend(self.layers.iter().map(|l| l.w.nrows()));
        if have == sizes {
            Ok(())
        } else {
            Err(path.invalid("layers", format!("layer widths {have:?}, expected {sizes:?}")))
        }
    }

    /// Whether `other` has this network's layer shapes.
    fn same_shape(&self, other: &Mlp<T>) -> bool {
        self.layers.len() == other.layers.len()
            && self
                .layers
                .iter()
                .zip(&other.layers)
                .all(|(a, b)| (a.w.nrows(), a.w.ncols(), a.b.len()) == (b.w.nrows(), b.w.ncols(), b.b.len()))
    }

    /// Check a decoded copy of this network (a target) at `path`: valid and of this shape.
    pub fn validate_copy(&self, path: &mut FieldPath, copy: &Mlp<T>) -> Result<(), InvalidState> {
        copy.validate_state(path)?;
        if self.same_shape(copy) { Ok(()) } else { Err(path.invalid("layers", "not the shape of its network")) }
    }
}

impl<T: Real> Grads<T> {
    /// Check decoded gradients (or moments) at `path`: one finite matrix and bias per layer of
    /// `net`, of its shapes; with `non_negative`, every entry ≥ 0 too (Adam's second moments,
    /// whose square roots the step takes).
    pub fn validate_like(&self, path: &FieldPath, net: &Mlp<T>, non_negative: bool) -> Result<(), InvalidState> {
        path.check_len("w", self.w.len(), net.layers.len())?;
        path.check_len("b", self.b.len(), net.layers.len())?;
        let ok = |v: f64| v.is_finite() && (!non_negative || v >= 0.0);
        let want = if non_negative { "not a finite non-negative number" } else { "not finite" };
        for (k, (layer, (w, b))) in net.layers.iter().zip(self.w.iter().zip(&self.b)).enumerate() {
            path.check_shape(&format!("w[{k}]"), (w.nrows(), w.ncols()), layer.w.nrows(), layer.w.ncols())?;
            path.check_len(&format!("b[{k}]"), b.len(), layer.b.len())?;
            for j in 0..w.ncols() {
                path.check_all(&format!("w[{k}]"), w.col_as_slice(j).iter().map(|v| v.f64()), ok, want)?;
            }
            path.check_all(&format!("b[{k}]"), b.iter().map(|v| v.f64()), ok, want)?;
        }
        Ok(())
    }
}

impl<T: Real> Adam<T> {
    /// Check a decoded optimiser of `net` at `path`: step size and ε positive, β₁, β₂ in
    /// [0, 1), the step counter in range, both moments shaped like `net` and finite, the second
    /// non-negative.
    pub fn validate_for(&self, path: &mut FieldPath, net: &Mlp<T>) -> Result<(), InvalidState> {
        path.check_positive("lr", self.lr.f64())?;
        path.check_positive("eps", self.eps.f64())?;
        for (field, b) in [("beta1", self.beta1.f64()), ("beta2", self.beta2.f64())] {
            if !(0.0..1.0).contains(&b) {
                return Err(path.invalid(field, format!("{b} is outside [0, 1)")));
            }
        }
        path.check_counter("t", self.t)?;
        path.at("m", |p| self.m.validate_like(p, net, false))?;
        path.at("v", |p| self.v.validate_like(p, net, true))
    }
}

/// A decoded forward-pass cache (scratch every pass resizes): as many pre-activations as
/// outputs, every entry finite.
impl<T: Real> Validate for Cache<T> {
    fn validate_state(&self, path: &mut FieldPath) -> Result<(), InvalidState> {
        path.check_len("pre", self.pre.len(), self.out.len())?;
        check_mat_finite(path, "input", &self.input)?;
        for (k, (pre, out)) in self.pre.iter().zip(&self.out).enumerate() {
            check_mat_finite(path, &format!("pre[{k}]"), pre)?;
            check_mat_finite(path, &format!("out[{k}]"), out)?;
        }
        Ok(())
    }
}
