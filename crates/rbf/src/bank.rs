//! A bank of Gaussian RBFs with cached Cholesky factors.

use rand::{Rng, RngExt};
use thiserror::Error;

/// Largest observation dimension (RBFs evaluate with stack buffers of this size).
pub const MAX_DIM: usize = 64;

/// Errors building or updating an RBF bank.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RbfError {
    /// A size is zero, too large or inconsistent.
    #[error("{what}: {message}")]
    Shape {
        /// Which argument.
        what: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A covariance is not symmetric positive definite.
    #[error("covariance of RBF {index} is not symmetric positive definite")]
    NotSpd {
        /// RBF index.
        index: usize,
    },
    /// A non-finite value.
    #[error("non-finite {what}")]
    NonFinite {
        /// Which value.
        what: &'static str,
    },
}

/// Full or diagonal covariances.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum CovarianceKind {
    /// Full SPD Σ_n (paper).
    #[default]
    Full,
    /// Σ_n = diag(σ²) (cheaper; the gradient keeps only the diagonal).
    Diagonal,
}

/// Lower Cholesky factor of a d×d row-major symmetric matrix `a`, written into `l`
/// (row-major, upper part zeroed). Returns false if `a` is not positive definite.
pub fn cholesky(a: &[f64], d: usize, l: &mut [f64]) -> bool {
    l[..d * d].fill(0.0);
    for i in 0..d {
        for j in 0..=i {
            let mut sum = a[i * d + j];
            for k in 0..j {
                sum -= l[i * d + k] * l[j * d + k];
            }
            if i == j {
                if !(sum > 0.0 && sum.is_finite()) {
                    return false;
                }
                l[i * d + i] = sum.sqrt();
            } else {
                l[i * d + j] = sum / l[j * d + j];
            }
        }
    }
    true
}

/// A bank of N_b Gaussian RBFs over ℝ^d.
#[derive(Clone, Debug, PartialEq)]
pub struct RbfBank {
    d: usize,
    kind: CovarianceKind,
    /// centres, n_b × d row-major
    mu: Vec<f64>,
    /// covariances: n_b × d × d row-major (full) or n_b × d (diagonal)
    sigma: Vec<f64>,
    /// Cholesky factors (full) or standard deviations (diagonal), same layout as `sigma`
    chol: Vec<f64>,
    /// per-dimension input scale (item 19); empty means none
    scale: Vec<f64>,
    /// scratch for a factorisation or a saved Σ_n (2 × d²), so updates never allocate
    scratch: Vec<f64>,
}

impl RbfBank {
    /// A bank from centres and covariances (row-major d×d, or length-d diagonals).
    pub fn new(centres: Vec<Vec<f64>>, covariances: Vec<Vec<f64>>, kind: CovarianceKind) -> Result<Self, RbfError> {
        let n_b = centres.len();
        if n_b == 0 {
            return Err(RbfError::Shape { what: "centres", message: "at least one RBF is needed".into() });
        }
        let d = centres[0].len();
        if d == 0 || d > MAX_DIM {
            return Err(RbfError::Shape {
                what: "observation dimension",
                message: format!("must be in 1..={MAX_DIM}, got {d}"),
            });
        }
        if covariances.len() != n_b {
            return Err(RbfError::Shape {
                what: "covariances",
                message: format!("expected {n_b}, got {}", covariances.len()),
            });
        }
        let per = match kind {
            CovarianceKind::Full => d * d,
            CovarianceKind::Diagonal => d,
        };
        let mut mu = Vec::with_capacity(n_b * d);
        let mut sigma = Vec::with_capacity(n_b * per);
        for (c, s) in centres.iter().zip(&covariances) {
            if c.len() != d || s.len() != per {
                return Err(RbfError::Shape {
                    what: "centre or covariance",
                    message: format!("expected {d} and {per} entries"),
                });
            }
            mu.extend_from_slice(c);
            sigma.extend_from_slice(s);
        }
        if !mu.iter().chain(&sigma).all(|v| v.is_finite()) {
            return Err(RbfError::NonFinite { what: "RBF parameter" });
        }
        let mut bank =
            Self { d, kind, mu, sigma, chol: vec![0.0; n_b * per], scale: Vec::new(), scratch: vec![0.0; 2 * d * d] };
        for n in 0..n_b {
            if !bank.refactor(n) {
                return Err(RbfError::NotSpd { index: n });
            }
        }
        Ok(bank)
    }

    /// Centres drawn from N(0, I) clipped to `[lo, hi]` per dimension, Σ_n = σ₀² I
    /// (ambiguities.md item 16 F with σ₀ = 1).
    pub fn random<R: Rng>(
        n_b: usize,
        d: usize,
        range: (f64, f64),
        sigma0_sq: f64,
        kind: CovarianceKind,
        rng: &mut R,
    ) -> Result<Self, RbfError> {
        let centres =
            (0..n_b).map(|_| (0..d).map(|_| standard_normal(rng).clamp(range.0, range.1)).collect()).collect();
        let covs = (0..n_b).map(|_| isotropic(d, sigma0_sq, kind)).collect();
        Self::new(centres, covs, kind)
    }

    /// Centres by k-means (k-means++ seeding, 20 Lloyd iterations) of `samples` and diagonal
    /// widths from the per-dimension variance (item 16 P).
    pub fn from_data<R: Rng>(
        samples: &[Vec<f64>],
        n_b: usize,
        kind: CovarianceKind,
        rng: &mut R,
    ) -> Result<Self, RbfError> {
        if samples.len() < n_b || n_b == 0 {
            return Err(RbfError::Shape {
                what: "samples",
                message: format!("need at least {n_b} samples, got {}", samples.len()),
            });
        }
        let d = samples[0].len();
        let sq = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
        let mut centres: Vec<Vec<f64>> = vec![samples[rng.random_range(0..samples.len())].clone()];
        while centres.len() < n_b {
            let w: Vec<f64> =
                samples.iter().map(|s| centres.iter().map(|c| sq(s, c)).fold(f64::INFINITY, f64::min)).collect();
            let total: f64 = w.iter().sum();
            let mut pick = rng.random::<f64>() * total;
            let mut idx = samples.len() - 1;
            for (i, wi) in w.iter().enumerate() {
                if pick < *wi {
                    idx = i;
                    break;
                }
                pick -= wi;
            }
            centres.push(samples[idx].clone());
        }
        for _ in 0..20 {
            let mut sums = vec![vec![0.0; d]; n_b];
            let mut counts = vec![0usize; n_b];
            for s in samples {
                let k = (0..n_b).min_by(|&a, &b| sq(s, &centres[a]).total_cmp(&sq(s, &centres[b]))).unwrap_or(0);
                counts[k] += 1;
                sums[k].iter_mut().zip(s).for_each(|(a, x)| *a += x);
            }
            for k in 0..n_b {
                if counts[k] > 0 {
                    centres[k] = sums[k].iter().map(|x| x / counts[k] as f64).collect();
                }
            }
        }
        let mean: Vec<f64> = (0..d).map(|i| samples.iter().map(|s| s[i]).sum::<f64>() / samples.len() as f64).collect();
        let var: Vec<f64> = (0..d)
            .map(|i| (samples.iter().map(|s| (s[i] - mean[i]).powi(2)).sum::<f64>() / samples.len() as f64).max(1e-6))
            .collect();
        let cov = match kind {
            CovarianceKind::Diagonal => var.clone(),
            CovarianceKind::Full => {
                let mut m = vec![0.0; d * d];
                for i in 0..d {
                    m[i * d + i] = var[i];
                }
                m
            }
        };
        Self::new(centres, vec![cov; n_b], kind)
    }

    /// Scale every input dimension before the RBFs: x̃_i = x_i · scale_i (item 19 P).
    pub fn with_input_scale(mut self, scale: Vec<f64>) -> Result<Self, RbfError> {
        if scale.len() != self.d {
            return Err(RbfError::Shape {
                what: "input scale",
                message: format!("expected {} entries, got {}", self.d, scale.len()),
            });
        }
        if !scale.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(RbfError::NonFinite { what: "input scale (must be positive)" });
        }
        self.scale = scale;
        Ok(self)
    }

    /// Number of RBFs N_b.
    pub fn len(&self) -> usize {
        self.mu.len() / self.d
    }

    /// Always false (a bank has at least one RBF).
    pub fn is_empty(&self) -> bool {
        self.mu.is_empty()
    }

    /// Observation dimension d.
    pub fn dim(&self) -> usize {
        self.d
    }

    /// Covariance kind.
    pub fn kind(&self) -> CovarianceKind {
        self.kind
    }

    fn per(&self) -> usize {
        match self.kind {
            CovarianceKind::Full => self.d * self.d,
            CovarianceKind::Diagonal => self.d,
        }
    }

    /// Centre μ_n.
    pub fn centre(&self, n: usize) -> &[f64] {
        &self.mu[n * self.d..(n + 1) * self.d]
    }

    /// Covariance Σ_n (row-major d×d, or its diagonal).
    pub fn covariance(&self, n: usize) -> &[f64] {
        let p = self.per();
        &self.sigma[n * p..(n + 1) * p]
    }

    /// Set centre μ_n.
    pub fn set_centre(&mut self, n: usize, centre: &[f64]) -> Result<(), RbfError> {
        if centre.len() != self.d || !centre.iter().all(|v| v.is_finite()) {
            return Err(RbfError::Shape { what: "centre", message: format!("need {} finite values", self.d) });
        }
        self.mu[n * self.d..(n + 1) * self.d].copy_from_slice(centre);
        Ok(())
    }

    /// Set covariance Σ_n (row-major d×d, or the diagonal); rejected unless SPD.
    pub fn set_covariance(&mut self, n: usize, cov: &[f64]) -> Result<(), RbfError> {
        let p = self.per();
        if cov.len() != p {
            return Err(RbfError::Shape { what: "covariance", message: format!("need {p} values") });
        }
        let old = self.sigma[n * p..(n + 1) * p].to_vec();
        self.sigma[n * p..(n + 1) * p].copy_from_slice(cov);
        if self.refactor(n) {
            Ok(())
        } else {
            self.sigma[n * p..(n + 1) * p].copy_from_slice(&old);
            self.refactor(n);
            Err(RbfError::NotSpd { index: n })
        }
    }

    /// Recompute RBF n's factor; false (factor unchanged in meaning) if Σ_n is not SPD.
    fn refactor(&mut self, n: usize) -> bool {
        let p = self.per();
        let d = self.d;
        let (s, c) = (&self.sigma[n * p..(n + 1) * p], &mut self.chol[n * p..(n + 1) * p]);
        match self.kind {
            CovarianceKind::Full => {
                for i in 0..d {
                    for j in 0..i {
                        if (s[i * d + j] - s[j * d + i]).abs() > 1e-12 * (1.0 + s[i * d + j].abs()) {
                            return false;
                        }
                    }
                }
                let tmp = &mut self.scratch[..d * d];
                if !cholesky(s, d, tmp) || !well_conditioned((0..d).map(|i| tmp[i * d + i])) {
                    return false;
                }
                c.copy_from_slice(tmp);
                true
            }
            CovarianceKind::Diagonal => {
                if s.iter().all(|v| *v > 0.0 && v.is_finite()) && well_conditioned(s.iter().map(|v| v.sqrt())) {
                    c.iter_mut().zip(s).for_each(|(ci, si)| *ci = si.sqrt());
                    true
                } else {
                    false
                }
            }
        }
    }

    /// The scaled input x̃ written into `out[..d]`.
    #[inline]
    pub(crate) fn scaled_input(&self, s: &[f64], out: &mut [f64]) {
        if self.scale.is_empty() {
            out[..self.d].copy_from_slice(&s[..self.d]);
        } else {
            for i in 0..self.d {
                out[i] = s[i] * self.scale[i];
            }
        }
    }

    /// φ_n(x̃) and, if `sinv_d` is given, Σ_n⁻¹(x̃ − μ_n) written into it. `x` is already scaled.
    #[inline]
    pub(crate) fn eval_one(&self, n: usize, x: &[f64], sinv_d: Option<&mut [f64]>) -> f64 {
        let d = self.d;
        let mu = &self.mu[n * d..(n + 1) * d];
        let mut z = [0.0; MAX_DIM];
        match self.kind {
            CovarianceKind::Full => {
                let l = &self.chol[n * d * d..(n + 1) * d * d];
                // forward substitution L z = (x − μ)
                for i in 0..d {
                    let mut v = x[i] - mu[i];
                    for k in 0..i {
                        v -= l[i * d + k] * z[k];
                    }
                    z[i] = v / l[i * d + i];
                }
                let q: f64 = z[..d].iter().map(|v| v * v).sum();
                let phi = far_limit(q);
                if let Some(out) = sinv_d {
                    if phi == 0.0 {
                        // φ_n Σ⁻¹d → 0 as φ_n underflows; the solve itself may have overflowed
                        out[..d].fill(0.0);
                    } else {
                        // backward substitution Lᵀ w = z, w = Σ⁻¹(x − μ)
                        for i in (0..d).rev() {
                            let mut v = z[i];
                            for k in (i + 1)..d {
                                v -= l[k * d + i] * out[k];
                            }
                            out[i] = v / l[i * d + i];
                        }
                    }
                }
                phi
            }
            CovarianceKind::Diagonal => {
                let sd = &self.chol[n * d..(n + 1) * d];
                let mut q = 0.0;
                for i in 0..d {
                    z[i] = (x[i] - mu[i]) / sd[i];
                    q += z[i] * z[i];
                }
                let phi = far_limit(q);
                if let Some(out) = sinv_d {
                    for i in 0..d {
                        out[i] = if phi == 0.0 { 0.0 } else { z[i] / sd[i] };
                    }
                }
                phi
            }
        }
    }

    /// φ_1(s) … φ_{N_b}(s) written into `out` (paper Eq. 28n, 29). `s` has length d.
    pub fn eval(&self, s: &[f64], out: &mut [f64]) {
        let mut x = [0.0; MAX_DIM];
        self.scaled_input(s, &mut x);
        for (n, o) in out.iter_mut().enumerate().take(self.len()) {
            *o = self.eval_one(n, &x[..self.d], None);
        }
    }

    /// Move centre n by `delta` (x̃ space).
    /// Returns false, and leaves μ_n unchanged, if the step is not finite (the paper mode's
    /// inflated coefficient can overflow).
    pub(crate) fn shift_centre(&mut self, n: usize, delta: &[f64], step: f64) -> bool {
        let d = self.d;
        let mu = &mut self.mu[n * d..(n + 1) * d];
        if !mu.iter().zip(delta).all(|(m, g)| (*m - step * g).is_finite()) {
            return false;
        }
        for (m, g) in mu.iter_mut().zip(delta) {
            *m -= step * g;
        }
        true
    }

    /// The smallest diagonal entry of Σ_n − step·G.
    pub(crate) fn min_diagonal_after(&self, n: usize, grad: &[f64], step: f64) -> f64 {
        let d = self.d;
        let s = self.covariance(n);
        (0..d)
            .map(|i| {
                let sii = match self.kind {
                    CovarianceKind::Full => s[i * d + i],
                    CovarianceKind::Diagonal => s[i],
                };
                sii - step * grad[i * d + i]
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Try Σ_n ← Σ_n − step·G (G symmetric, row-major d×d; only its diagonal is used for a
    /// diagonal bank). Keeps the old Σ_n and returns false if the result is not SPD.
    pub(crate) fn try_sigma_step(&mut self, n: usize, grad: &[f64], step: f64) -> bool {
        let p = self.per();
        let d = self.d;
        // keep the old Σ_n in the second half of the scratch (refactor uses the first half)
        self.scratch[d * d..d * d + p].copy_from_slice(&self.sigma[n * p..(n + 1) * p]);
        {
            let s = &mut self.sigma[n * p..(n + 1) * p];
            match self.kind {
                CovarianceKind::Full => s.iter_mut().zip(grad).for_each(|(a, g)| *a -= step * g),
                CovarianceKind::Diagonal => {
                    for i in 0..d {
                        s[i] -= step * grad[i * d + i];
                    }
                }
            }
        }
        if self.refactor(n) {
            true
        } else {
            let (old, sigma) = (&self.scratch[d * d..d * d + p], &mut self.sigma[n * p..(n + 1) * p]);
            sigma.copy_from_slice(old);
            let ok = self.refactor(n);
            debug_assert!(ok);
            false
        }
    }

    /// Bytes held by the parameters and factors.
    pub fn memory_bytes(&self) -> usize {
        (self.mu.len() + self.sigma.len() + self.chol.len() + self.scale.len() + self.scratch.len())
            * std::mem::size_of::<f64>()
    }
}

/// exp(−q/2), with the limit 0 when the Mahalanobis norm q overflowed (a centre or a width driven
/// to extreme values by the paper's inflated RGD step: the triangular solve then yields inf or
/// NaN, whose true value is a huge q).
#[inline]
fn far_limit(q: f64) -> f64 {
    if q.is_finite() { (-0.5 * q).exp() } else { 0.0 }
}

/// Whether a Cholesky diagonal (or the standard deviations) keeps Σ's condition number below
/// about 1e12: a nearly singular Σ makes the triangular solves of φ_n overflow into NaN.
fn well_conditioned(diag: impl Iterator<Item = f64>) -> bool {
    let (lo, hi) = diag.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    lo > 0.0 && hi.is_finite() && lo >= 1e-6 * hi
}

fn isotropic(d: usize, v: f64, kind: CovarianceKind) -> Vec<f64> {
    match kind {
        CovarianceKind::Diagonal => vec![v; d],
        CovarianceKind::Full => {
            let mut m = vec![0.0; d * d];
            for i in 0..d {
                m[i * d + i] = v;
            }
            m
        }
    }
}

fn standard_normal<R: Rng>(rng: &mut R) -> f64 {
    // Box–Muller; initialisation only
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
