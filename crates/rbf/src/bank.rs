//! A bank of Gaussian RBFs with cached Cholesky factors.

use rand::{Rng, RngExt};
use thiserror::Error;

/// Largest dimension of a bank's input space, the observation's or its augmentation with
/// stopping points (RBFs evaluate with stack buffers of this size).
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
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

/// The dimension n + 2(⌊n/2⌋ − 1) of an `n`-component observation augmented with stopping
/// points ([`RbfBank::with_stopping_points`]).
pub(crate) fn stopping_point_dim(n: usize) -> usize {
    (n + 2 * (n / 2)).saturating_sub(2)
}

/// The observation dimension n, n ≥ 4, whose [`stopping_point_dim`] is `d`; `None` if there
/// is none.
fn observation_dim(d: usize) -> Option<usize> {
    // n = 2m gives d = 4m − 2, n = 2m + 1 gives d = 4m − 1; no n gives d ≡ 0, 1 (mod 4)
    let n = match d % 4 {
        2 => (d + 2) / 2,
        3 => (d + 3) / 2,
        _ => return None,
    };
    debug_assert!(n < 4 || stopping_point_dim(n) == d);
    (n >= 4).then_some(n)
}

/// Offset of row i in a packed row-major lower triangle.
#[inline]
fn tri(i: usize) -> usize {
    i * (i + 1) / 2
}

/// A bank of N_b Gaussian RBFs over ℝ^d.
///
/// Only the Cholesky factors are stored (Σ_n = L_n L_nᵀ): packed lower triangles with their
/// reciprocal diagonals, so an evaluation never divides and a bank of 9 RBFs in 12 dimensions
/// holds 6.5 KB instead of 21 KB. Restricted-gradient steps shrink Σ_n by rank-one terms and
/// are applied to L_n by rank-one downdates in O(d²) (no refactorisation).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "StoredBank")]
pub struct RbfBank {
    d: usize,
    kind: CovarianceKind,
    /// centres, n_b × d row-major
    mu: Vec<f64>,
    /// Cholesky factors: n_b packed lower triangles of d(d+1)/2 (full), or n_b × d standard
    /// deviations (diagonal)
    chol: Vec<f64>,
    /// reciprocals of the factors' diagonals (n_b × d)
    inv_diag: Vec<f64>,
    /// per-dimension input scale (item 19) of the observation; empty means none
    scale: Vec<f64>,
    /// the coasting coefficient c of the stopping-point inputs, if the bank has them
    /// ([`RbfBank::with_stopping_points`]); the RBFs then live on the augmented input
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stopping_point: Option<f64>,
    /// the observation components at which the 2-D vectors that get a stop start
    /// ([`RbfBank::with_stopping_points_at`]); `None` with a coefficient: every 2-D vector
    /// after the first
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stop_offsets: Option<Vec<usize>>,
    /// the one of `stop_offsets` at which the own absolute position starts, whose stop is
    /// x + c·x₀ ([`RbfBank::with_own_position_stop`])
    #[serde(default, skip_serializing_if = "Option::is_none")]
    own_position_stop: Option<usize>,
    /// scratch for a factorisation (d²) and a saved factor (d(d+1)/2), so updates never allocate
    scratch: Vec<f64>,
}

/// [`RbfBank`] as a saved file holds it, checked before it becomes a bank: a damaged or
/// hand-made file is a typed error, not a panic at the first evaluation.
#[derive(serde::Deserialize)]
struct StoredBank {
    d: usize,
    kind: CovarianceKind,
    mu: Vec<f64>,
    chol: Vec<f64>,
    inv_diag: Vec<f64>,
    scale: Vec<f64>,
    #[serde(default)]
    stopping_point: Option<f64>,
    #[serde(default)]
    stop_offsets: Option<Vec<usize>>,
    #[serde(default)]
    own_position_stop: Option<usize>,
    /// kept as saved, so that a loaded bank writes the bytes it was read from
    scratch: Vec<f64>,
}

impl TryFrom<StoredBank> for RbfBank {
    type Error = String;

    fn try_from(b: StoredBank) -> Result<Self, String> {
        let d = b.d;
        if !(1..=MAX_DIM).contains(&d) || b.mu.is_empty() || b.mu.len() % d != 0 {
            return Err(format!("RBF bank: {} centre values do not make RBFs of dimension {d}", b.mu.len()));
        }
        let n_b = b.mu.len() / d;
        let stored = match b.kind {
            CovarianceKind::Full => tri(d),
            CovarianceKind::Diagonal => d,
        };
        if b.chol.len() != n_b * stored || b.inv_diag.len() != n_b * d {
            return Err(format!("RBF bank: factors of the wrong size for {n_b} RBFs of dimension {d}"));
        }
        let mut bank = RbfBank {
            d,
            kind: b.kind,
            mu: b.mu,
            chol: b.chol,
            inv_diag: b.inv_diag,
            scale: Vec::new(),
            stopping_point: None,
            stop_offsets: None,
            own_position_stop: None,
            scratch: if b.scratch.len() == d * d + tri(d) { b.scratch } else { vec![0.0; d * d + tri(d)] },
        };
        bank = match (b.stopping_point, b.stop_offsets) {
            (None, None) => bank,
            (Some(c), None) => bank.with_stopping_points(c).map_err(|e| format!("RBF bank: {e}"))?,
            (Some(c), Some(offsets)) => {
                bank.with_stopping_points_at(c, offsets).map_err(|e| format!("RBF bank: {e}"))?
            }
            (None, Some(_)) => return Err("RBF bank: stop offsets without a coefficient".into()),
        };
        if let Some(o) = b.own_position_stop {
            bank = bank.with_own_position_stop(o).map_err(|e| format!("RBF bank: {e}"))?;
        }
        if b.scale.is_empty() { Ok(bank) } else { bank.with_input_scale(b.scale).map_err(|e| format!("RBF bank: {e}")) }
    }
}

/// Equal parameters and factors (the scratch does not count).
impl PartialEq for RbfBank {
    fn eq(&self, other: &Self) -> bool {
        (self.d, self.kind, &self.mu, &self.chol, &self.inv_diag, &self.scale)
            == (other.d, other.kind, &other.mu, &other.chol, &other.inv_diag, &other.scale)
            && (self.stopping_point, &self.stop_offsets, self.own_position_stop)
                == (other.stopping_point, &other.stop_offsets, other.own_position_stop)
    }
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
                what: "input dimension",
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
        for (c, s) in centres.iter().zip(&covariances) {
            if c.len() != d || s.len() != per {
                return Err(RbfError::Shape {
                    what: "centre or covariance",
                    message: format!("expected {d} and {per} entries"),
                });
            }
            mu.extend_from_slice(c);
        }
        if !mu.iter().chain(covariances.iter().flatten()).all(|v| v.is_finite()) {
            return Err(RbfError::NonFinite { what: "RBF parameter" });
        }
        let stored = match kind {
            CovarianceKind::Full => tri(d),
            CovarianceKind::Diagonal => d,
        };
        let mut bank = Self {
            d,
            kind,
            mu,
            chol: vec![0.0; n_b * stored],
            inv_diag: vec![0.0; n_b * d],
            scale: Vec::new(),
            stopping_point: None,
            stop_offsets: None,
            own_position_stop: None,
            scratch: vec![0.0; d * d + tri(d)],
        };
        for (n, cov) in covariances.iter().enumerate() {
            if !bank.factor_into(n, cov) {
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

    /// Scale every input dimension before the RBFs: x̃_i = x_i · scale_i (item 19 P). With
    /// stopping points, `scale` has one entry per observation component, and the stopping
    /// points are formed from the scaled observation.
    pub fn with_input_scale(mut self, scale: Vec<f64>) -> Result<Self, RbfError> {
        if scale.len() != self.input_dim() {
            return Err(RbfError::Shape {
                what: "input scale",
                message: format!("expected {} entries, got {}", self.input_dim(), scale.len()),
            });
        }
        if !scale.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(RbfError::NonFinite { what: "input scale (must be positive)" });
        }
        self.scale = scale;
        Ok(self)
    }

    /// A finite coefficient, on a bank that has neither stopping points nor an input scale yet.
    fn check_stopping_points_settable(&self, coefficient: f64) -> Result<(), RbfError> {
        if !coefficient.is_finite() {
            return Err(RbfError::NonFinite { what: "stopping-point coefficient" });
        }
        if self.stopping_point.is_some() || !self.scale.is_empty() {
            return Err(RbfError::Shape {
                what: "stopping points",
                message: "must be set once, before any input scale".into(),
            });
        }
        Ok(())
    }

    /// Put this bank's RBFs on the observation augmented with stopping points, an extension
    /// beyond the paper. An MPE observation x = (x₀, x₁, …) of n components starts with the
    /// agent's own velocity x₀ and continues with 2-D vectors (positions, relative positions,
    /// …); with m = ⌊n/2⌋ of them, the augmented input is
    ///
    /// x̃ = (x₁ − c·x₀, …, x_{m−1} − c·x₀, x),
    ///
    /// of n + 2(m − 1) components: the stopping points first, so that a grid of 2-D groups
    /// pairs them as it pairs x. For a relative position r, r − c·v is where the other body
    /// would be, relative to the agent, once the agent has coasted to a stop; under MPE's
    /// damping (v ← 0.75·v each step of dt = 0.1, the position moved with the velocity before
    /// damping, as mpe2 does) the coasting distance is c·v with c = Σₖ 0.75ᵏ·0.1 = 0.4 (0.3
    /// on the original core, which damps first). A 2-D grid on it couples velocity with
    /// distance, which braking needs and a sum of 2-D terms on x alone cannot express. Every
    /// 2-D slot after the first gets its stop, whatever it holds: for a slot that is not a
    /// relative position (the own absolute position, another body's velocity, communication,
    /// or a pair that straddles a 3-component colour) the stop is a linear mix of it and the
    /// velocity without that meaning. The bank must already have the
    /// augmented dimension (m ≥ 2) and no input scale yet; it then takes observations of n
    /// components.
    pub fn with_stopping_points(mut self, coefficient: f64) -> Result<Self, RbfError> {
        self.check_stopping_points_settable(coefficient)?;
        match observation_dim(self.d) {
            Some(_) => {
                self.stopping_point = Some(coefficient);
                Ok(self)
            }
            None => Err(RbfError::Shape {
                what: "stopping points",
                message: format!(
                    "{} dimensions are not n + 2(⌊n/2⌋ − 1) for an observation of n ≥ 4 components",
                    self.d
                ),
            }),
        }
    }

    /// Stopping points on chosen 2-D vectors only: [`RbfBank::with_stopping_points`] with a
    /// stop for the vector at components `offsets[k]`, `offsets[k] + 1` of the observation,
    /// for each k, and for no other. The augmented input is
    ///
    /// x̃ = (x_{o₁} − c·x₀, …, x_{o_s} − c·x₀, x),
    ///
    /// of n + 2s components for s offsets, the stops first in the order given. This is the
    /// principled form: the caller names the relative positions (for an MPE scenario,
    /// `makrl_mpe::Env::observation_layout`), and no stop is formed from a velocity, a colour
    /// or a message. An absolute position gets a stop only as the agent's own, made its rest
    /// point x + c·x₀ by [`RbfBank::with_own_position_stop`]. The offsets must be increasing, at least 2
    /// (the velocity is x₀ = (x₀, x₁)) and inside the observation; the bank must already
    /// have the augmented dimension and no input scale yet.
    pub fn with_stopping_points_at(mut self, coefficient: f64, offsets: Vec<usize>) -> Result<Self, RbfError> {
        self.check_stopping_points_settable(coefficient)?;
        let n = self.d.checked_sub(2 * offsets.len()).filter(|n| *n >= 4);
        let Some(n) = n else {
            return Err(RbfError::Shape {
                what: "stopping points",
                message: format!(
                    "{} dimensions leave no observation of at least 4 components beside {} stops",
                    self.d,
                    offsets.len()
                ),
            });
        };
        // each vector takes two components, so the next starts at least two further on
        let increasing = offsets.windows(2).all(|w| w[0] + 2 <= w[1]);
        if offsets.is_empty() || !increasing || offsets[0] < 2 || offsets[offsets.len() - 1] + 2 > n {
            return Err(RbfError::Shape {
                what: "stopping-point offsets",
                message: format!(
                    "{offsets:?} must be one or more offsets in 2..={}, each at least 2 past the one before, of a {n}-component observation",
                    n - 2
                ),
            });
        }
        self.stopping_point = Some(coefficient);
        self.stop_offsets = Some(offsets);
        Ok(self)
    }

    /// Make the stop at observation offset `offset`, one of those given to
    /// [`RbfBank::with_stopping_points_at`], the stop of the agent's own absolute position p:
    /// p + c·x₀, the point where the agent comes to rest if it coasts (every other stop is
    /// x − c·x₀, where another body would be relative to the agent at rest). Its grid then
    /// sees how close the agent's rest point is to an arena's edge, which the position alone
    /// cannot tell apart from the speed it is moving there at.
    pub fn with_own_position_stop(mut self, offset: usize) -> Result<Self, RbfError> {
        if !self.stop_offsets.as_ref().is_some_and(|offsets| offsets.contains(&offset)) {
            return Err(RbfError::Shape {
                what: "own-position stop",
                message: format!(
                    "offset {offset} is not among the bank's chosen stopping-point offsets {:?}",
                    self.stop_offsets.as_deref().unwrap_or(&[])
                ),
            });
        }
        self.own_position_stop = Some(offset);
        Ok(self)
    }

    /// Where the stop of the own absolute position starts in the observation, if the bank
    /// has one ([`RbfBank::with_own_position_stop`]).
    pub fn own_position_stop(&self) -> Option<usize> {
        self.own_position_stop
    }

    /// The coasting coefficient of the stopping-point inputs, if any.
    pub fn stopping_point(&self) -> Option<f64> {
        self.stopping_point
    }

    /// Where the 2-D vectors that get a stop start in the observation, if the bank has
    /// stopping points: those given to [`RbfBank::with_stopping_points_at`], or every 2-D
    /// vector after the first.
    pub fn stop_offsets(&self) -> Option<Vec<usize>> {
        self.stopping_point?;
        Some(match &self.stop_offsets {
            Some(offsets) => offsets.clone(),
            None => (1..self.input_dim() / 2).map(|k| 2 * k).collect(),
        })
    }

    /// The observation dimension this bank takes: [`RbfBank::dim`], or with stopping points
    /// the n components from which its inputs are formed (n + 2(⌊n/2⌋ − 1) of them with a
    /// stop on every vector, n + 2s with s chosen ones).
    pub fn input_dim(&self) -> usize {
        match (self.stopping_point, &self.stop_offsets) {
            (None, _) => self.d,
            (Some(_), Some(offsets)) => self.d - 2 * offsets.len(),
            (Some(_), None) => observation_dim(self.d).unwrap_or(self.d),
        }
    }

    /// Number of RBFs N_b.
    pub fn len(&self) -> usize {
        self.mu.len() / self.d
    }

    /// Always false (a bank has at least one RBF).
    pub fn is_empty(&self) -> bool {
        self.mu.is_empty()
    }

    /// Dimension d of the RBFs' input space (the observation's, unless the bank has
    /// stopping points: [`RbfBank::input_dim`]).
    pub fn dim(&self) -> usize {
        self.d
    }

    /// Covariance kind.
    pub fn kind(&self) -> CovarianceKind {
        self.kind
    }

    /// Entries of one stored factor.
    fn stored(&self) -> usize {
        match self.kind {
            CovarianceKind::Full => tri(self.d),
            CovarianceKind::Diagonal => self.d,
        }
    }

    /// Centre μ_n.
    pub fn centre(&self, n: usize) -> &[f64] {
        &self.mu[n * self.d..(n + 1) * self.d]
    }

    /// Covariance Σ_n = L_n L_nᵀ (row-major d×d, or its diagonal), computed from the stored
    /// factor (allocates; for inspection).
    pub fn covariance(&self, n: usize) -> Vec<f64> {
        let d = self.d;
        let l = &self.chol[n * self.stored()..(n + 1) * self.stored()];
        match self.kind {
            CovarianceKind::Diagonal => l.iter().map(|v| v * v).collect(),
            CovarianceKind::Full => {
                let mut out = vec![0.0; d * d];
                for i in 0..d {
                    for j in 0..=i {
                        let v: f64 =
                            l[tri(i)..tri(i) + j + 1].iter().zip(&l[tri(j)..tri(j) + j + 1]).map(|(a, b)| a * b).sum();
                        out[i * d + j] = v;
                        out[j * d + i] = v;
                    }
                }
                out
            }
        }
    }

    /// The variances diag(Σ_n), written into `out[..d]` (the squared row norms of L_n).
    fn variances(&self, n: usize, out: &mut [f64]) {
        let d = self.d;
        let l = &self.chol[n * self.stored()..(n + 1) * self.stored()];
        match self.kind {
            CovarianceKind::Diagonal => out[..d].iter_mut().zip(l).for_each(|(o, v)| *o = v * v),
            CovarianceKind::Full => {
                for (i, o) in out[..d].iter_mut().enumerate() {
                    *o = l[tri(i)..tri(i) + i + 1].iter().map(|v| v * v).sum();
                }
            }
        }
    }

    /// Set centre μ_n.
    pub fn set_centre(&mut self, n: usize, centre: &[f64]) -> Result<(), RbfError> {
        if centre.len() != self.d || !centre.iter().all(|v| v.is_finite()) {
            return Err(RbfError::Shape { what: "centre", message: format!("need {} finite values", self.d) });
        }
        self.mu[n * self.d..(n + 1) * self.d].copy_from_slice(centre);
        Ok(())
    }

    /// Set covariance Σ_n (row-major d×d, or the diagonal); rejected (Σ_n unchanged) unless
    /// symmetric positive definite with a condition number below about 1e12.
    pub fn set_covariance(&mut self, n: usize, cov: &[f64]) -> Result<(), RbfError> {
        let p = match self.kind {
            CovarianceKind::Full => self.d * self.d,
            CovarianceKind::Diagonal => self.d,
        };
        if cov.len() != p {
            return Err(RbfError::Shape { what: "covariance", message: format!("need {p} values") });
        }
        if !cov.iter().all(|v| v.is_finite()) {
            return Err(RbfError::NonFinite { what: "covariance" });
        }
        if self.factor_into(n, cov) { Ok(()) } else { Err(RbfError::NotSpd { index: n }) }
    }

    /// Factor `cov` into RBF n's slot; false (slot unchanged) unless it is SPD and well
    /// conditioned.
    fn factor_into(&mut self, n: usize, cov: &[f64]) -> bool {
        let d = self.d;
        let st = self.stored();
        match self.kind {
            CovarianceKind::Full => {
                for i in 0..d {
                    for j in 0..i {
                        if (cov[i * d + j] - cov[j * d + i]).abs() > 1e-12 * (1.0 + cov[i * d + j].abs()) {
                            return false;
                        }
                    }
                }
                let tmp = &mut self.scratch[..d * d];
                if !cholesky(cov, d, tmp) || !well_conditioned((0..d).map(|i| tmp[i * d + i])) {
                    return false;
                }
                let l = &mut self.chol[n * st..(n + 1) * st];
                for i in 0..d {
                    l[tri(i)..tri(i) + i + 1].copy_from_slice(&tmp[i * d..i * d + i + 1]);
                    self.inv_diag[n * d + i] = 1.0 / tmp[i * d + i];
                }
                true
            }
            CovarianceKind::Diagonal => {
                if !(cov.iter().all(|v| *v > 0.0) && well_conditioned(cov.iter().map(|v| v.sqrt()))) {
                    return false;
                }
                for (i, v) in cov.iter().enumerate() {
                    let sd = v.sqrt();
                    self.chol[n * st + i] = sd;
                    self.inv_diag[n * d + i] = 1.0 / sd;
                }
                true
            }
        }
    }

    /// The scaled input x̃ (with its stopping points, if any) written into `out[..d]`.
    #[inline]
    pub(crate) fn scaled_input(&self, s: &[f64], out: &mut [f64]) {
        let n = self.input_dim();
        let (stops, x) = out[..self.d].split_at_mut(self.d - n);
        if self.scale.is_empty() {
            x.copy_from_slice(&s[..n]);
        } else {
            for i in 0..n {
                x[i] = s[i] * self.scale[i];
            }
        }
        if let Some(c) = self.stopping_point {
            match &self.stop_offsets {
                None => {
                    for (stop, vector) in stops.chunks_exact_mut(2).zip(x[2..].chunks_exact(2)) {
                        stop[0] = vector[0] - c * x[0];
                        stop[1] = vector[1] - c * x[1];
                    }
                }
                Some(offsets) => {
                    for (stop, &o) in stops.chunks_exact_mut(2).zip(offsets) {
                        // the own position's rest point is ahead of it; another body's
                        // position relative to the agent at rest is behind
                        let c = if self.own_position_stop == Some(o) { -c } else { c };
                        stop[0] = x[o] - c * x[0];
                        stop[1] = x[o + 1] - c * x[1];
                    }
                }
            }
        }
    }

    /// φ_n(x̃) and, if `sinv_d` is given, Σ_n⁻¹(x̃ − μ_n) written into it. `x` is already scaled.
    #[inline]
    pub(crate) fn eval_one(&self, n: usize, x: &[f64], sinv_d: Option<&mut [f64]>) -> f64 {
        let d = self.d;
        let mu = &self.mu[n * d..(n + 1) * d];
        let inv = &self.inv_diag[n * d..(n + 1) * d];
        let mut z = [0.0; MAX_DIM];
        match self.kind {
            CovarianceKind::Full => {
                let l = &self.chol[n * tri(d)..(n + 1) * tri(d)];
                // forward substitution L z = (x − μ)
                for i in 0..d {
                    let row = &l[tri(i)..tri(i) + i];
                    let mut v = x[i] - mu[i];
                    for (lk, zk) in row.iter().zip(&z[..i]) {
                        v -= lk * zk;
                    }
                    z[i] = v * inv[i];
                }
                let q: f64 = z[..d].iter().map(|v| v * v).sum();
                let phi = far_limit(q);
                if let Some(out) = sinv_d {
                    if phi == 0.0 {
                        // φ_n Σ⁻¹d → 0 as φ_n underflows; the solve itself may have overflowed
                        out[..d].fill(0.0);
                    } else {
                        // backward substitution Lᵀ w = z, w = Σ⁻¹(x − μ), row by row of L
                        out[..d].copy_from_slice(&z[..d]);
                        for i in (0..d).rev() {
                            out[i] *= inv[i];
                            let wi = out[i];
                            for (o, lk) in out[..i].iter_mut().zip(&l[tri(i)..tri(i) + i]) {
                                *o -= lk * wi;
                            }
                        }
                    }
                }
                phi
            }
            CovarianceKind::Diagonal => {
                let mut q = 0.0;
                for i in 0..d {
                    z[i] = (x[i] - mu[i]) * inv[i];
                    q += z[i] * z[i];
                }
                let phi = far_limit(q);
                if let Some(out) = sinv_d {
                    for i in 0..d {
                        out[i] = if phi == 0.0 { 0.0 } else { z[i] * inv[i] };
                    }
                }
                phi
            }
        }
    }

    /// φ_1(s) … φ_{N_b}(s) written into `out` (paper Eq. 28n, 29). `s` has length
    /// [`RbfBank::input_dim`].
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

    /// Try Σ_n ← Σ_n − step · Σ_k w_k v_k v_kᵀ (w_k ≥ 0; `vs` holds the v_k, d each) by
    /// rank-one downdates of L_n, O(d²) per term. Keeps Σ_n and returns false if a weight is
    /// negative, if the result is not SPD or not well conditioned, or if a variance would fall
    /// below `min_variance`. For a diagonal bank only the diagonal of the update is applied.
    pub(crate) fn try_shrink(&mut self, n: usize, vs: &[f64], ws: &[f64], step: f64, min_variance: f64) -> bool {
        let d = self.d;
        let st = self.stored();
        if !(step >= 0.0 && step.is_finite() && ws.iter().all(|w| *w >= 0.0 && w.is_finite())) {
            return false;
        }
        self.scratch[..st].copy_from_slice(&self.chol[n * st..(n + 1) * st]);
        let l = &mut self.chol[n * st..(n + 1) * st];
        let ok = match self.kind {
            CovarianceKind::Full => {
                let mut ok = true;
                'terms: for (v, w) in vs.chunks_exact(d).zip(ws) {
                    let scale = (step * w).sqrt();
                    let mut x = [0.0; MAX_DIM];
                    x[..d].iter_mut().zip(v).for_each(|(xi, vi)| *xi = scale * vi);
                    // L'L'ᵀ = LLᵀ − xxᵀ, one hyperbolic rotation per column
                    for k in 0..d {
                        let lkk = l[tri(k) + k];
                        let r2 = (lkk - x[k]) * (lkk + x[k]);
                        if !(r2 > 0.0 && r2.is_finite()) {
                            ok = false;
                            break 'terms;
                        }
                        let r = r2.sqrt();
                        let inv_lkk = 1.0 / lkk;
                        let (c, s, inv_c) = (r * inv_lkk, x[k] * inv_lkk, lkk / r);
                        l[tri(k) + k] = r;
                        for i in k + 1..d {
                            let lik = (l[tri(i) + k] - s * x[i]) * inv_c;
                            l[tri(i) + k] = lik;
                            x[i] = c * x[i] - s * lik;
                        }
                    }
                }
                ok && well_conditioned((0..d).map(|i| l[tri(i) + i]))
                    && (0..d).all(|i| l[tri(i)..tri(i) + i + 1].iter().map(|v| v * v).sum::<f64>() >= min_variance)
            }
            CovarianceKind::Diagonal => {
                let mut ok = true;
                for i in 0..d {
                    let shrink: f64 = vs.chunks_exact(d).zip(ws).map(|(v, w)| w * v[i] * v[i]).sum();
                    let var = l[i] * l[i] - step * shrink;
                    if !(var > 0.0 && var.is_finite() && var >= min_variance) {
                        ok = false;
                        break;
                    }
                    l[i] = var.sqrt();
                }
                ok && well_conditioned(l.iter().copied())
            }
        };
        if ok {
            for i in 0..d {
                let diag = match self.kind {
                    CovarianceKind::Full => l[tri(i) + i],
                    CovarianceKind::Diagonal => l[i],
                };
                self.inv_diag[n * d + i] = 1.0 / diag;
            }
        } else {
            l.copy_from_slice(&self.scratch[..st]);
        }
        ok
    }

    /// The smallest variance of Σ_n.
    pub fn min_variance(&self, n: usize) -> f64 {
        let mut v = [0.0; MAX_DIM];
        self.variances(n, &mut v);
        v[..self.d].iter().copied().fold(f64::INFINITY, f64::min)
    }

    /// Bytes held by the parameters, factors and scratch.
    pub fn memory_bytes(&self) -> usize {
        (self.mu.len() + self.chol.len() + self.inv_diag.len() + self.scale.len() + self.scratch.len())
            * std::mem::size_of::<f64>()
    }
}

/// Mahalanobis norms beyond which exp(−q/2) is 0 in f64: e^−746 ≈ 1.1e−324 is below half the
/// smallest subnormal (4.9e−324), so it rounds to 0. Returning 0 there is what `exp` returns,
/// without the library's slow underflow path.
const UNDERFLOW_NORM: f64 = 1492.0;

/// exp(−q/2), with the limit 0 when the Mahalanobis norm q overflowed (a centre or a width driven
/// to extreme values by the paper's inflated RGD step: the triangular solve then yields inf or
/// NaN, whose true value is a huge q).
#[inline]
fn far_limit(q: f64) -> f64 {
    if q <= UNDERFLOW_NORM { (-0.5 * q).exp() } else { 0.0 }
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

/// A decoded bank (its shapes were checked when it was decoded): centres finite; every
/// Cholesky factor with a positive finite diagonal and finite entries, and its stored
/// reciprocal diagonal the reciprocal of that diagonal; the scratch finite.
impl makrl_core::Validate for RbfBank {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let d = self.d;
        path.check_finite("mu", &self.mu)?;
        path.check_finite("chol", &self.chol)?;
        path.check_len("chol", self.chol.len(), self.len() * self.stored())?;
        path.check_len("inv_diag", self.inv_diag.len(), self.len() * d)?;
        for n in 0..self.len() {
            for i in 0..d {
                let diag = match self.kind {
                    CovarianceKind::Full => self.chol[n * self.stored() + tri(i) + i],
                    CovarianceKind::Diagonal => self.chol[n * d + i],
                };
                if !(diag.is_finite() && diag > 0.0) {
                    return Err(path.invalid("chol", format!("RBF {n}: diagonal entry {i} = {diag} is not positive")));
                }
                let inv = self.inv_diag[n * d + i];
                if (inv - 1.0 / diag).abs() > 1e-12 * (1.0 / diag) || inv.is_nan() {
                    return Err(path.invalid(
                        &format!("inv_diag[{}]", n * d + i),
                        format!("{inv} is not the reciprocal of the factor's diagonal entry {diag}"),
                    ));
                }
            }
        }
        path.check_all("scale", self.scale.iter().copied(), |v| v.is_finite() && v > 0.0, "not a positive number")?;
        if let Some(c) = self.stopping_point {
            path.check_finite_value("stopping_point", c)?;
        }
        path.check_finite("scratch", &self.scratch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A random SPD matrix A Aᵀ + I (row-major d×d).
    fn spd(d: usize, rng: &mut rand_pcg::Pcg64Mcg) -> Vec<f64> {
        let a: Vec<f64> = (0..d * d).map(|_| standard_normal(rng)).collect();
        let mut s = vec![0.0; d * d];
        for i in 0..d {
            for j in 0..d {
                s[i * d + j] =
                    (0..d).map(|k| a[i * d + k] * a[j * d + k]).sum::<f64>() + if i == j { 1.0 } else { 0.0 };
            }
        }
        s
    }

    /// exp(−q/2) is 0 past the cut-off, so returning 0 there without `exp` changes nothing.
    #[test]
    fn the_underflow_shortcut_returns_what_exp_returns() {
        // on both sides of the cut-off, and where exp's result becomes subnormal and then 0
        for k in 0..=40_000 {
            let q = 1410.0 + k as f64 * 0.0025;
            assert_eq!(far_limit(q).to_bits(), (-0.5 * q).exp().to_bits(), "q = {q}");
        }
        assert!((-0.5 * UNDERFLOW_NORM).exp() == 0.0);
        assert!((-0.5 * 1490.0f64).exp() > 0.0, "the cut-off is not far past the last subnormal");
        for q in [f64::INFINITY, f64::NAN, 1e300] {
            assert_eq!(far_limit(q), 0.0);
        }
    }

    /// The rank-one downdates of the factor give the covariance Σ − step·Σ c_k v_k v_kᵀ computed
    /// densely (≤ 1e-12 relative), and a refused step leaves the factor bit for bit unchanged.
    #[test]
    fn downdated_factor_matches_the_dense_update() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let d = 12;
        for trial in 0..200 {
            let sigma = spd(d, &mut rng);
            let mut bank = RbfBank::new(vec![vec![0.0; d]], vec![sigma.clone()], CovarianceKind::Full).unwrap();
            let terms = 1 + trial % 3;
            let vs: Vec<f64> = (0..terms * d).map(|_| 0.3 * standard_normal(&mut rng)).collect();
            let cs: Vec<f64> = (0..terms).map(|_| rng.random::<f64>()).collect();
            let step = 0.5 * rng.random::<f64>();
            let mut dense = sigma.clone();
            for (v, c) in vs.chunks_exact(d).zip(&cs) {
                for i in 0..d {
                    for j in 0..d {
                        dense[i * d + j] -= step * c * v[i] * v[j];
                    }
                }
            }
            let spd_after = cholesky(&dense, d, &mut vec![0.0; d * d]);
            let before = bank.clone();
            let ok = bank.try_shrink(0, &vs, &cs, step, 0.0);
            assert_eq!(ok, spd_after, "trial {trial}");
            if ok {
                let got = bank.covariance(0);
                let scale = dense.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let err = got.iter().zip(&dense).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                assert!(err <= 1e-12 * scale, "trial {trial}: {err:e}");
                // the evaluation uses the new factor: φ at a point matches exp(−½ dᵀΣ'⁻¹d)
                let x: Vec<f64> = (0..d).map(|_| 0.5 * standard_normal(&mut rng)).collect();
                let mut w = vec![0.0; d];
                let phi = bank.eval_one(0, &x, Some(&mut w));
                let mut l = vec![0.0; d * d];
                assert!(cholesky(&dense, d, &mut l));
                let mut z = vec![0.0; d];
                for i in 0..d {
                    z[i] = (x[i] - (0..i).map(|k| l[i * d + k] * z[k]).sum::<f64>()) / l[i * d + i];
                }
                let want = (-0.5 * z.iter().map(|v| v * v).sum::<f64>()).exp();
                assert!((phi - want).abs() <= 1e-12 * want.max(1e-300), "trial {trial}");
                // and Σ'w = x
                for i in 0..d {
                    let back: f64 = (0..d).map(|j| dense[i * d + j] * w[j]).sum();
                    assert!((back - x[i]).abs() <= 1e-9 * (1.0 + x[i].abs()), "trial {trial}");
                }
            } else {
                assert_eq!(bank, before, "trial {trial}: a refused step must not change the bank");
            }
        }
    }

    #[test]
    fn shrink_refuses_negative_weights_and_variances_below_the_floor() {
        let d = 3;
        let mut bank =
            RbfBank::new(vec![vec![0.0; d]], vec![isotropic(d, 1.0, CovarianceKind::Full)], CovarianceKind::Full)
                .unwrap();
        let before = bank.clone();
        assert!(!bank.try_shrink(0, &[1.0, 0.0, 0.0], &[-1.0], 0.1, 0.0));
        // 1 − 0.5 = 0.5 < 0.6: refused; ≥ 0.4: accepted
        assert!(!bank.try_shrink(0, &[1.0, 0.0, 0.0], &[1.0], 0.5, 0.6));
        assert_eq!(bank, before);
        assert!(bank.try_shrink(0, &[1.0, 0.0, 0.0], &[1.0], 0.5, 0.4));
        assert!((bank.min_variance(0) - 0.5).abs() < 1e-15);
        let mut diag = RbfBank::new(vec![vec![0.0; d]], vec![vec![1.0; d]], CovarianceKind::Diagonal).unwrap();
        assert!(diag.try_shrink(0, &[1.0, 1.0, 0.0], &[1.0], 0.75, 0.0));
        let c = diag.covariance(0);
        assert!((c[0] - 0.25).abs() < 1e-15 && (c[1] - 0.25).abs() < 1e-15 && c[2] == 1.0);
    }
}
