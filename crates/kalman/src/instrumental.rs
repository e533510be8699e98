//! Recursive instrumental-variable least squares: the TD fixed point (recursive LSTD).

use faer::Mat;

use crate::KalmanError;
use crate::gaussian::{check_noise, check_square};
use crate::kernels::{all_finite, matvec};

/// The gain recursion both instrumental estimators share: P, and the scratch one step needs.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct IvGain {
    #[serde(with = "makrl_snapshot::mat")]
    p: Mat<f64>,
    // scratch, sized once: P z, Pᵀh, and the non-zero indices of z and h
    pz: Vec<f64>,
    pth: Vec<f64>,
    nz_z: Vec<usize>,
    nz_h: Vec<usize>,
}

impl IvGain {
    fn isotropic(n: usize, p0: f64) -> Self {
        let mut p = Mat::<f64>::zeros(n, n);
        for i in 0..n {
            p[(i, i)] = p0;
        }
        Self::with_gain(p)
    }

    /// P = A⁻¹ of a system matrix A ([`invert_system`]).
    fn from_system(a: &Mat<f64>) -> Result<Self, KalmanError> {
        invert_system(a).map(Self::with_gain)
    }

    /// A given square P, with the scratch sized for it.
    fn with_gain(p: Mat<f64>) -> Self {
        let n = p.nrows();
        Self { p, pz: vec![0.0; n], pth: vec![0.0; n], nz_z: Vec::with_capacity(n), nz_h: Vec::with_capacity(n) }
    }

    fn dim(&self) -> usize {
        self.pz.len()
    }

    /// P ← a² P + q I.
    fn predict(&mut self, a: f64, q: f64) -> Result<(), KalmanError> {
        if !a.is_finite() {
            return Err(KalmanError::NonFinite { what: "transition scale a" });
        }
        if !(q.is_finite() && q >= 0.0) {
            return Err(KalmanError::NegativeNoise { what: "q", value: q });
        }
        if a != 1.0 {
            let a2 = a * a;
            for j in 0..self.dim() {
                self.p.col_as_slice_mut(j).iter_mut().for_each(|x| *x *= a2);
            }
        }
        // q = 0 leaves P as it is, without a strided pass over its diagonal: adding +0 could only
        // turn a −0 entry into +0, the same value (P is not a covariance, and its diagonal may be
        // negative, but −0 needs an underflow in the `a²` scaling above)
        if q != 0.0 {
            for i in 0..self.dim() {
                self.p[(i, i)] += q;
            }
        }
        Ok(())
    }

    /// Check z and h, compute P z and Pᵀh (skipping the zero entries of z and h) and return
    /// r + hᵀPz. Changes nothing but the scratch.
    fn prepare(&mut self, z: &[f64], h: &[f64], r: f64) -> Result<f64, KalmanError> {
        let n = self.dim();
        check_pair(n, z, h)?;
        check_noise(r)?;
        self.nz_z.clear();
        self.nz_z.extend((0..n).filter(|&i| z[i] != 0.0));
        self.nz_h.clear();
        self.nz_h.extend((0..n).filter(|&i| h[i] != 0.0));
        // P z from the columns of the non-zero z entries
        self.pz.fill(0.0);
        for &j in &self.nz_z {
            let (col, zj) = (self.p.col_as_slice(j), z[j]);
            for (o, c) in self.pz.iter_mut().zip(col) {
                *o += c * zj;
            }
        }
        // Pᵀh: entry j is column j of P against h's non-zero entries
        crate::kernels::transpose_matvec_rows(&self.p, &self.nz_h, h, &mut self.pth);
        let denominator = r + self.nz_h.iter().map(|&i| h[i] * self.pz[i]).sum::<f64>();
        if !(denominator > 0.0 && denominator.is_finite()) {
            return Err(KalmanError::NonPositiveInnovationVariance { s: denominator });
        }
        Ok(denominator)
    }

    /// hᵀx over the non-zero entries of the prepared h.
    fn h_dot(&self, h: &[f64], x: &[f64]) -> f64 {
        self.nz_h.iter().map(|&i| h[i] * x[i]).sum()
    }

    /// P ← P − P z hᵀP / denominator, with the prepared P z and Pᵀh.
    fn commit(&mut self, denominator: f64) {
        let inv = 1.0 / denominator;
        for j in 0..self.dim() {
            let c = self.pth[j] * inv;
            if c != 0.0 {
                for (pij, u) in self.p.col_as_slice_mut(j).iter_mut().zip(&self.pz) {
                    *pij -= u * c;
                }
            }
        }
    }

    /// P ← P / β: forgetting as a true factor on A = P⁻¹ (A ← βA).
    fn forget(&mut self, beta: f64) -> Result<(), KalmanError> {
        crate::posterior::check_forgetting(beta)?;
        if beta != 1.0 {
            let c = 1.0 / beta;
            for j in 0..self.dim() {
                self.p.col_as_slice_mut(j).iter_mut().for_each(|x| *x *= c);
            }
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), KalmanError> {
        if (0..self.dim()).all(|j| self.p.col_as_slice(j).iter().all(|x| x.is_finite())) {
            Ok(())
        } else {
            Err(KalmanError::NonFinite { what: "gain matrix P" })
        }
    }

    fn memory_bytes(&self) -> usize {
        let n = self.dim();
        (n * n + 2 * n) * 8 + 2 * n * std::mem::size_of::<usize>()
    }
}

/// The name the errors of [`invert_system`] give A.
const SYSTEM_MATRIX: &str = "system matrix A";

/// A value a stored state may hold: finite and at most [`makrl_core::MAX_MAGNITUDE`] in
/// magnitude (the bound of the crate's `Validate` impls).
fn storable(x: f64) -> bool {
    x.is_finite() && x.abs() <= makrl_core::MAX_MAGNITUDE
}

/// P = A⁻¹ for a square A with finite entries, by LU with partial pivoting (faer), O(n³).
///
/// The rows of A are first scaled by powers of two so that each row's largest entry lies in
/// [1, 2) (exact in floating point: P is A⁻¹ with its columns scaled back). A is then refused
/// as [`KalmanError::Singular`] when a pivot |u_kk| of the scaled matrix is at most 2n·ε: a
/// zero pivot, or one of the size rounding alone leaves in a singular matrix, whose P would be
/// rounding noise. Measured against each row's own scale, a direction that only a small term
/// holds (the prior β^N A₀ of a block the data never reached) is not mistaken for a singular
/// one. A P with an entry that is not finite or beyond ±[`makrl_core::MAX_MAGNITUDE`], which no
/// stored state may hold, is [`KalmanError::Singular`] too.
pub(crate) fn invert_system(a: &Mat<f64>) -> Result<Mat<f64>, KalmanError> {
    use faer::linalg::solvers::DenseSolveCore;
    let singular = Err(KalmanError::Singular { what: SYSTEM_MATRIX });
    let n = a.nrows();
    check_square(a, n, SYSTEM_MATRIX)?;
    let mut row_scale = vec![0.0_f64; n];
    for j in 0..n {
        for (s, x) in row_scale.iter_mut().zip(a.col_as_slice(j)) {
            *s = s.max(x.abs());
        }
    }
    for s in &mut row_scale {
        if *s == 0.0 {
            return singular;
        }
        // 2^−e for the binary exponent e (in [−1074, 1023]) of the row's largest entry; a row
        // so small that 2^−e overflows leaves a non-finite scale
        *s = 2.0_f64.powi(-(s.log2().floor() as i32));
        if !s.is_finite() {
            return singular;
        }
    }
    let scaled = Mat::from_fn(n, n, |i, j| row_scale[i] * a[(i, j)]);
    let tiny = 2.0 * n as f64 * f64::EPSILON;
    let lu = scaled.partial_piv_lu();
    let u = lu.U();
    if (0..n).any(|k| !(u[(k, k)].is_finite() && u[(k, k)].abs() > tiny)) {
        return singular;
    }
    // (D A)⁻¹ = A⁻¹ D⁻¹, so A⁻¹ = (D A)⁻¹ D: column j times D_jj
    let mut p = lu.inverse();
    for (j, s) in row_scale.iter().enumerate() {
        p.col_as_slice_mut(j).iter_mut().for_each(|x| *x *= s);
    }
    if (0..n).all(|j| p.col_as_slice(j).iter().all(|&x| storable(x))) { Ok(p) } else { singular }
}

/// z and h of length `n` with finite entries.
pub(crate) fn check_pair(n: usize, z: &[f64], h: &[f64]) -> Result<(), KalmanError> {
    for (what, v) in [("instrument z", z), ("regressor h", h)] {
        if v.len() != n {
            return Err(KalmanError::Dimension { what, expected: n, got: v.len() });
        }
        if !v.iter().all(|x| x.is_finite()) {
            return Err(KalmanError::NonFinite { what });
        }
    }
    Ok(())
}

/// Recursive instrumental-variable estimation of θ in y = hᵀθ + v with instrument z:
///
/// θ ← θ + P z (y − hᵀθ) / (r + hᵀPz),   P ← P − P z hᵀP / (r + hᵀPz)   (+ q I between steps).
///
/// With q = 0, after N steps θ solves (P₀⁻¹ + Σ z hᵀ/r) θ = P₀⁻¹θ₀ + Σ z y/r exactly — with
/// z = φ(s,a) and h = φ(s,a) − γφ(s′,a*) that is recursive LSTD (Bradtke & Barto 1996), whose
/// fixed point is the TD solution. The Kalman update with h as regressor (z = h, P symmetric)
/// instead minimises the Bellman residual, which is biased towards flat values when the
/// features cannot represent the value exactly (docs/algorithms.md). P is not a covariance
/// (it is not symmetric), so this estimator offers no posterior uncertainty.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct InstrumentalRls {
    mean: Vec<f64>,
    gain: IvGain,
}

/// What one [`InstrumentalRls::update`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IvUpdate {
    /// y − hᵀθ before the update.
    pub innovation: f64,
    /// r + hᵀPz, the denominator of the gain.
    pub denominator: f64,
}

impl InstrumentalRls {
    /// θ = 0, P = p₀ I of dimension `n`.
    pub fn isotropic(n: usize, p0: f64) -> Self {
        Self { mean: vec![0.0; n], gain: IvGain::isotropic(n, p0) }
    }

    /// The estimate of the batch system A θ = b: P = A⁻¹ and θ̂ = P b.
    ///
    /// This is the state the recursion holds after steps t = 1…N from θ₀ and P₀ = p₀I, with
    /// q = 0 and `forget(β)` before each step (the order of [`crate::LstdPosterior::update`]),
    /// when A and b are its batch sums:
    ///
    /// A = β^N A₀ + Σₜ ωₜ zₜhₜᵀ / rₜ,   b = β^N A₀θ₀ + Σₜ ωₜ zₜyₜ / rₜ,   A₀ = I / p₀,   ωₜ = β^{N−t}.
    ///
    /// Each datum is divided by its noise rₜ, the prior is not; forgetting divides P by β
    /// (A ← βA, b ← βb with θ̂ unchanged), so the prior has been forgotten N times, datum t
    /// N − t times and the last datum not at all. Without forgetting (β = 1) A and b are the
    /// plain sums. A step's q > 0 ([`InstrumentalRls::predict_identity`]) adds to P, not to A,
    /// and has no such batch form.
    ///
    /// A is inverted by LU with partial pivoting, O(n³), its rows scaled to a largest entry in
    /// [1, 2) first. A singular A (a pivot of the scaled A at most 2n·ε, or an entry of P not
    /// finite or beyond ±1e100) is
    /// [`KalmanError::Singular`]; a non-square A, a b of another length or a non-finite entry
    /// is a [`KalmanError::Dimension`] or [`KalmanError::NonFinite`], as is a θ̂ beyond ±1e100.
    pub fn from_system(a: &Mat<f64>, b: &[f64]) -> Result<Self, KalmanError> {
        let n = a.nrows();
        check_square(a, n, SYSTEM_MATRIX)?;
        if b.len() != n {
            return Err(KalmanError::Dimension { what: "right-hand side b", expected: n, got: b.len() });
        }
        if !all_finite(b) {
            return Err(KalmanError::NonFinite { what: "right-hand side b" });
        }
        let gain = IvGain::from_system(a)?;
        let mut mean = vec![0.0; n];
        matvec(&gain.p, b, &mut mean);
        if !mean.iter().all(|&x| storable(x)) {
            return Err(KalmanError::NonFinite { what: "solution θ̂ = P b" });
        }
        Ok(Self { mean, gain })
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// θ̂.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// θ̂, mutably (e.g. to set θ₀).
    pub fn mean_mut(&mut self) -> &mut [f64] {
        &mut self.mean
    }

    /// The gain matrix P (not symmetric in general).
    pub fn gain_matrix(&self) -> &Mat<f64> {
        &self.gain.p
    }

    /// P ← P + q I (forgetting, the analogue of F = I, Q = q I).
    pub fn predict_identity(&mut self, q: f64) -> Result<(), KalmanError> {
        self.gain.predict(1.0, q)
    }

    /// P ← P / β (0 < β ≤ 1): exponential forgetting of every past step, A ← βA.
    pub fn forget(&mut self, beta: f64) -> Result<(), KalmanError> {
        self.gain.forget(beta)
    }

    /// One update with instrument `z`, regressor `h`, measurement `y` and noise `r`. The zero
    /// entries of z and h are skipped, so a block-sparse pair costs O(L · nnz) plus the O(L²)
    /// rank-one correction. On error (sizes, non-finite input, r + hᵀPz ≤ 0) nothing changes.
    pub fn update(&mut self, z: &[f64], h: &[f64], y: f64, r: f64) -> Result<IvUpdate, KalmanError> {
        if !y.is_finite() {
            return Err(KalmanError::NonFinite { what: "measurement y" });
        }
        let denominator = self.gain.prepare(z, h, r)?;
        let innovation = y - self.gain.h_dot(h, &self.mean);
        let step = innovation / denominator;
        for (m, k) in self.mean.iter_mut().zip(&self.gain.pz) {
            *m += k * step;
        }
        self.gain.commit(denominator);
        Ok(IvUpdate { innovation, denominator })
    }

    /// Every entry of θ̂ and P finite.
    pub fn validate(&self) -> Result<(), KalmanError> {
        if !self.mean.iter().all(|x| x.is_finite()) {
            return Err(KalmanError::NonFinite { what: "mean" });
        }
        self.gain.validate()
    }

    /// Bytes held (θ̂, P and the scratch).
    pub fn memory_bytes(&self) -> usize {
        self.dim() * 8 + self.gain.memory_bytes()
    }
}

/// Recursive instrumental-variable estimation of the successor matrix M in φ = M g + n, with
/// g = φ(s,a) − γφ(s′,a′) and instrument z = φ(s,a): every row of M is an [`InstrumentalRls`]
/// with the same regressor and instrument, so the rows share one gain matrix P and a step is
///
/// e = φ − M g,   M ← M + e (P z)ᵀ / (r + gᵀPz),   P ← P − P z gᵀP / (r + gᵀPz),
///
/// O(L²) like the Kalman [`crate::MatrixNormal`]. With q = 0, Mᵀ solves
/// (P₀⁻¹ + Σ z gᵀ/r) Mᵀ = P₀⁻¹M₀ᵀ + Σ z φᵀ/r. So for any reward weights θ, w = Mᵀθ (with
/// M₀ = 0) is exactly the LSTD solution for the fitted rewards φᵀθ: the successor-feature
/// decomposition of recursive LSTD (docs/algorithms.md). M is a point estimate: P is not a
/// covariance.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct InstrumentalSr {
    #[serde(with = "makrl_snapshot::mat")]
    m: Mat<f64>,
    gain: IvGain,
    // scratch: e = φ − M g and the gain column P z / (r + gᵀPz)
    e: Vec<f64>,
    k: Vec<f64>,
}

/// What one [`InstrumentalSr::update`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IvSrUpdate {
    /// ‖φ − M g‖² before the update.
    pub innovation_sq_norm: f64,
    /// r + gᵀPz, the denominator of the gain.
    pub denominator: f64,
}

impl InstrumentalSr {
    /// M = m_diag · I and P = p₀ I, both L×L.
    pub fn isotropic(l: usize, m_diag: f64, p0: f64) -> Self {
        let mut m = Mat::<f64>::zeros(l, l);
        for i in 0..l {
            m[(i, i)] = m_diag;
        }
        Self { m, gain: IvGain::isotropic(l, p0), e: vec![0.0; l], k: vec![0.0; l] }
    }

    /// The estimate of the batch system A M̂ᵀ = Bᵀ: P = A⁻¹ and M̂ᵀ = P Bᵀ (stored, like the
    /// recursion's, as M̂: row i of M̂ is column i of P Bᵀ).
    ///
    /// Each row of M is an instrumental estimate with the common regressor g, so M̂ Aᵀ = B,
    /// i.e. A M̂ᵀ = Bᵀ with `bt` = Bᵀ. This is the state the recursion holds after steps
    /// t = 1…N from M₀ and P₀ = p₀I, with `predict(a, 0)` then `forget(β)` before each step
    /// (MAK-SR's order), when A and Bᵀ are its batch sums:
    ///
    /// A = κ^N A₀ + Σₜ κ^{N−t} zₜgₜᵀ / rₜ,   Bᵀ = λ^N A₀M₀ᵀ + Σₜ λ^{N−t} zₜφₜᵀ / rₜ,   A₀ = I / p₀,
    ///
    /// κ = β/a², λ = β/a: `predict(a, 0)` scales P by a² and M by a, `forget(β)` divides P by
    /// β. With a = 1 (which the posterior estimator requires) both are β: datum t weighs
    /// β^{N−t}, the prior β^N, as in [`InstrumentalRls::from_system`]. With M₀ = 0 and the SR
    /// case φ = z, Bᵀ = Σ ω z zᵀ / r is symmetric. A step's q > 0 has no batch form.
    ///
    /// Cost: O(L³) for the LU and the inverse, O(L · nnz(Bᵀ)) for P Bᵀ (its zero entries are
    /// skipped: O(L²m) for a block-diagonal Bᵀ of m × m blocks). Errors as in
    /// [`InstrumentalRls::from_system`]: a singular A is [`KalmanError::Singular`]; a Bᵀ of
    /// another shape, a non-finite entry or an M̂ beyond ±1e100 is a [`KalmanError::Dimension`]
    /// or [`KalmanError::NonFinite`].
    pub fn from_system(a: &Mat<f64>, bt: &Mat<f64>) -> Result<Self, KalmanError> {
        let l = a.nrows();
        check_square(a, l, SYSTEM_MATRIX)?;
        check_square(bt, l, "right-hand side Bᵀ")?;
        let gain = IvGain::from_system(a)?;
        let mut m = Mat::<f64>::zeros(l, l);
        let mut column = vec![0.0; l];
        for c in 0..l {
            // column c of M̂ᵀ = P Bᵀ is row c of M̂
            matvec(&gain.p, bt.col_as_slice(c), &mut column);
            if !column.iter().all(|&x| storable(x)) {
                return Err(KalmanError::NonFinite { what: "successor matrix M = B Pᵀ" });
            }
            for (i, &x) in column.iter().enumerate() {
                m[(c, i)] = x;
            }
        }
        Ok(Self { m, gain, e: vec![0.0; l], k: vec![0.0; l] })
    }

    /// L.
    pub fn dim(&self) -> usize {
        self.e.len()
    }

    /// M̂.
    pub fn mean(&self) -> &Mat<f64> {
        &self.m
    }

    /// The shared gain matrix P (not symmetric in general).
    pub fn gain_matrix(&self) -> &Mat<f64> {
        &self.gain.p
    }

    /// M ← a M, P ← a² P + q I (the SR transition and forgetting of the Kalman filter's predict).
    pub fn predict(&mut self, a: f64, q: f64) -> Result<(), KalmanError> {
        self.gain.predict(a, q)?;
        if a != 1.0 {
            for j in 0..self.dim() {
                self.m.col_as_slice_mut(j).iter_mut().for_each(|x| *x *= a);
            }
        }
        Ok(())
    }

    /// P ← P / β (0 < β ≤ 1): exponential forgetting of every past step, A ← βA.
    pub fn forget(&mut self, beta: f64) -> Result<(), KalmanError> {
        self.gain.forget(beta)
    }

    /// One update with instrument `z`, regressor `g`, target `phi` and noise `r`; zero entries
    /// of z and g are skipped. On error (sizes, non-finite input, r + gᵀPz ≤ 0) nothing changes.
    pub fn update(&mut self, z: &[f64], g: &[f64], phi: &[f64], r: f64) -> Result<IvSrUpdate, KalmanError> {
        self.update_with(z, g, phi, r, None)
    }

    /// [`InstrumentalSr::update`], then w = M̂ᵀθ into `out` from the updated M̂ in the same pass
    /// over it: bit for bit `update` followed by [`InstrumentalSr::transpose_times`]. On error
    /// nothing changes, `out` included.
    pub fn update_and_transpose_times(
        &mut self,
        z: &[f64],
        g: &[f64],
        phi: &[f64],
        r: f64,
        theta: &[f64],
        out: &mut [f64],
    ) -> Result<IvSrUpdate, KalmanError> {
        let l = self.dim();
        for (what, len) in [("weights θ", theta.len()), ("output w", out.len())] {
            if len != l {
                return Err(KalmanError::Dimension { what, expected: l, got: len });
            }
        }
        self.update_with(z, g, phi, r, Some((theta, out)))
    }

    fn update_with(
        &mut self,
        z: &[f64],
        g: &[f64],
        phi: &[f64],
        r: f64,
        product: Option<(&[f64], &mut [f64])>,
    ) -> Result<IvSrUpdate, KalmanError> {
        let l = self.dim();
        if phi.len() != l {
            return Err(KalmanError::Dimension { what: "feature φ", expected: l, got: phi.len() });
        }
        if !phi.iter().all(|x| x.is_finite()) {
            return Err(KalmanError::NonFinite { what: "feature φ" });
        }
        let denominator = self.gain.prepare(z, g, r)?;
        // e = φ − M g from the columns of the non-zero g entries
        self.e.copy_from_slice(phi);
        for &j in &self.gain.nz_h {
            let (col, gj) = (self.m.col_as_slice(j), g[j]);
            for (e, c) in self.e.iter_mut().zip(col) {
                *e -= c * gj;
            }
        }
        let innovation_sq_norm: f64 = self.e.iter().map(|x| x * x).sum();
        if !innovation_sq_norm.is_finite() {
            return Err(KalmanError::NonFinite { what: "SR innovation φ − M g" });
        }
        let inv = 1.0 / denominator;
        for (k, p) in self.k.iter_mut().zip(&self.gain.pz) {
            *k = p * inv;
        }
        match product {
            Some((theta, out)) => crate::kernels::rank1_add_dot_columns(&mut self.m, &self.e, &self.k, theta, out),
            None => crate::kernels::rank1_add(&mut self.m, &self.e, &self.k),
        }
        self.gain.commit(denominator);
        Ok(IvSrUpdate { innovation_sq_norm, denominator })
    }

    /// w = M̂ᵀθ into `out` (Q(s,a) = θᵀM̂φ(s,a) = wᵀφ(s,a)).
    pub fn transpose_times(&self, theta: &[f64], out: &mut [f64]) {
        crate::kernels::dot_columns(&self.m, theta, out);
    }

    /// Every entry of M̂ and P finite.
    pub fn validate(&self) -> Result<(), KalmanError> {
        if !crate::kernels::mat_all_finite(&self.m) {
            return Err(KalmanError::NonFinite { what: "successor matrix M" });
        }
        self.gain.validate()
    }

    /// Bytes held (M̂, P and the scratch).
    pub fn memory_bytes(&self) -> usize {
        let l = self.dim();
        (l * l + 2 * l) * 8 + self.gain.memory_bytes()
    }
}

/// A decoded gain: P square of the scratch's length and finite (P is not a covariance: no
/// symmetry is asked), the scratch sized for it and finite, the index scratch no longer than
/// P's side and inside it.
impl makrl_core::Validate for IvGain {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let n = self.pz.len();
        path.check_shape("p", (self.p.nrows(), self.p.ncols()), n, n)?;
        crate::validation::check_mat_finite(path, "p", &self.p)?;
        path.check_len("pth", self.pth.len(), n)?;
        path.check_finite("pz", &self.pz)?;
        path.check_finite("pth", &self.pth)?;
        for (field, v) in [("nz_z", &self.nz_z), ("nz_h", &self.nz_h)] {
            path.check_len_at_most(field, v.len(), n)?;
            if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| **x >= n) {
                return Err(path.invalid(&format!("{field}[{i}]"), format!("{x} is not below {n}")));
            }
        }
        Ok(())
    }
}

/// A decoded instrumental estimate: θ̂ finite, of the gain's dimension.
impl makrl_core::Validate for InstrumentalRls {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        path.child("gain", &self.gain)?;
        path.check_len("mean", self.mean.len(), self.gain.dim())?;
        path.check_finite("mean", &self.mean)
    }
}

/// A decoded instrumental SR estimate: M̂ L×L and finite, the gain and scratch of dimension L.
impl makrl_core::Validate for InstrumentalSr {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let l = self.e.len();
        path.child("gain", &self.gain)?;
        path.check_eq("gain (dimension)", self.gain.dim(), l)?;
        path.check_shape("m", (self.m.nrows(), self.m.ncols()), l, l)?;
        crate::validation::check_mat_finite(path, "m", &self.m)?;
        path.check_len("k", self.k.len(), l)?;
        path.check_finite("e", &self.e)?;
        path.check_finite("k", &self.k)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Solve A x = b by Gaussian elimination with partial pivoting (test reference).
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
        let n = b.len();
        for c in 0..n {
            let piv = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs())).unwrap();
            a.swap(c, piv);
            b.swap(c, piv);
            for r in c + 1..n {
                let f = a[r][c] / a[c][c];
                for k in c..n {
                    a[r][k] -= f * a[c][k];
                }
                b[r] -= f * b[c];
            }
        }
        let mut x = vec![0.0; n];
        for r in (0..n).rev() {
            x[r] = (b[r] - (r + 1..n).map(|k| a[r][k] * x[k]).sum::<f64>()) / a[r][r];
        }
        x
    }

    /// After N updates with q = 0, θ̂ equals the batch solution of
    /// (P₀⁻¹ + Σ z hᵀ/r) θ = Σ z y / r, and P its inverse, for block-sparse LSTD-like pairs.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn recursion_equals_the_batch_instrumental_solution() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let (n, block, p0, r, gamma) = (12, 4, 10.0, 2.0, 0.9);
        let mut iv = InstrumentalRls::isotropic(n, p0);
        let mut a: Vec<Vec<f64>> =
            (0..n).map(|i| (0..n).map(|j| if i == j { 1.0 / p0 } else { 0.0 }).collect()).collect();
        let mut b = vec![0.0; n];
        for _ in 0..200 {
            let (z, h) = lstd_pair(&mut rng, n, block, gamma);
            let y = rng.random_range(-3.0..3.0);
            iv.update(&z, &h, y, r).unwrap();
            for i in 0..n {
                for j in 0..n {
                    a[i][j] += z[i] * h[j] / r;
                }
                b[i] += z[i] * y / r;
            }
        }
        let want = solve(a.clone(), b);
        for (got, w) in iv.mean().iter().zip(&want) {
            assert!((got - w).abs() < 1e-9 * (1.0 + w.abs()), "{got} vs {w}");
        }
        // P = A⁻¹: A P e_j = e_j
        for j in 0..n {
            for i in 0..n {
                let v: f64 = (0..n).map(|k| a[i][k] * iv.gain_matrix()[(k, j)]).sum();
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-9, "(A P)[{i},{j}] = {v}");
            }
        }
    }

    /// A block-sparse LSTD-like pair (z = φ(s,a), g = φ(s,a) − γφ(s′,a′)) over `block`-sized blocks.
    pub(crate) fn lstd_pair(rng: &mut rand_pcg::Pcg64, n: usize, block: usize, gamma: f64) -> (Vec<f64>, Vec<f64>) {
        let (act, act_next) = (rng.random_range(0..n / block), rng.random_range(0..n / block));
        let mut z = vec![0.0; n];
        let mut g = vec![0.0; n];
        for k in 0..block {
            z[act * block + k] = rng.random_range(-1.0..1.0);
            g[act * block + k] += z[act * block + k];
            g[act_next * block + k] -= gamma * rng.random_range(-1.0..1.0);
        }
        (z, g)
    }

    /// With q = 0, after N updates Mᵀ solves (P₀⁻¹ + Σ z gᵀ/r) Mᵀ = P₀⁻¹M₀ᵀ + Σ z φᵀ/r,
    /// column by column, here with M₀ = I and φ = z (the SR case).
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn sr_recursion_equals_the_batch_instrumental_solution() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let (n, block, p0, r, gamma) = (12, 4, 10.0, 2.0, 0.9);
        let mut iv = InstrumentalSr::isotropic(n, 1.0, p0);
        let mut a: Vec<Vec<f64>> =
            (0..n).map(|i| (0..n).map(|j| if i == j { 1.0 / p0 } else { 0.0 }).collect()).collect();
        // right-hand sides: column c of P₀⁻¹M₀ᵀ + Σ z φᵀ/r
        let mut rhs: Vec<Vec<f64>> =
            (0..n).map(|c| (0..n).map(|i| if i == c { 1.0 / p0 } else { 0.0 }).collect()).collect();
        for _ in 0..200 {
            let (z, g) = lstd_pair(&mut rng, n, block, gamma);
            iv.update(&z, &g, &z, r).unwrap();
            for i in 0..n {
                for j in 0..n {
                    a[i][j] += z[i] * g[j] / r;
                }
                for c in 0..n {
                    rhs[c][i] += z[i] * z[c] / r;
                }
            }
        }
        for c in 0..n {
            // column c of Mᵀ is row c of M
            let want = solve(a.clone(), rhs[c].clone());
            for (i, w) in want.iter().enumerate() {
                let got = iv.mean()[(c, i)];
                assert!((got - w).abs() < 1e-9 * (1.0 + w.abs()), "M[{c},{i}] = {got} vs {w}");
            }
        }
    }

    /// Forgetting as a true factor on the SR system, in MAK-SR's order (`predict(a, 0)`, then
    /// `forget(β)`, then the update): after T steps Mᵀ solves the discounted batch system
    /// (κ^T A₀ + Σₜ κ^{T−t} z gᵀ/r) Mᵀ = λ^T A₀M₀ᵀ + Σₜ λ^{T−t} z φᵀ/r (t = 1…T) with κ = β/a²
    /// and λ = β/a, because P ← a²P/β scales A = P⁻¹ by κ and M ← aM then scales A Mᵀ by λ;
    /// and P = A⁻¹. With a = 1 (every preset) both are β: datum t weighs β^{T−t}, the prior β^T.
    /// The undiscounted batch solution is far from the result, so the weights are what is checked.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn sr_forgetting_equals_the_batch_solution_with_discounted_data() {
        let (n, block, p0, r, gamma, steps) = (6, 3, 10.0, 2.0, 0.9, 48);
        for (a_sr, beta) in [(1.0, 0.97), (0.98, 0.97)] {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(13);
            // M₀ = I and φ = z (the SR case)
            let mut iv = InstrumentalSr::isotropic(n, 1.0, p0);
            let mut stream = Vec::with_capacity(steps);
            for _ in 0..steps {
                let (z, g) = lstd_pair(&mut rng, n, block, gamma);
                iv.predict(a_sr, 0.0).unwrap();
                iv.forget(beta).unwrap();
                iv.update(&z, &g, &z, r).unwrap();
                stream.push((z, g));
            }
            // the batch system with the prior weighed κ^T in A and λ^T on the right, datum t
            // weighed κ^{T−t} and λ^{T−t}; rhs[c] is column c of the right-hand side
            let batch = |kappa: f64, lambda: f64| {
                let horizon = stream.len() as i32;
                let mut a: Vec<Vec<f64>> = (0..n)
                    .map(|i| (0..n).map(|j| if i == j { kappa.powi(horizon) / p0 } else { 0.0 }).collect())
                    .collect();
                let mut rhs: Vec<Vec<f64>> = (0..n)
                    .map(|c| (0..n).map(|i| if i == c { lambda.powi(horizon) / p0 } else { 0.0 }).collect())
                    .collect();
                for (index, (z, g)) in stream.iter().enumerate() {
                    let age = horizon - 1 - index as i32;
                    let (in_a, in_rhs) = (kappa.powi(age) / r, lambda.powi(age) / r);
                    for i in 0..n {
                        for j in 0..n {
                            a[i][j] += in_a * z[i] * g[j];
                        }
                        for c in 0..n {
                            rhs[c][i] += in_rhs * z[i] * z[c];
                        }
                    }
                }
                // Mᵀ = A⁻¹ rhs (row c of M is column c of Mᵀ) and P = A⁻¹, column by column
                let unit = |j: usize| (0..n).map(|i| if i == j { 1.0 } else { 0.0 }).collect::<Vec<_>>();
                let m_rows: Vec<Vec<f64>> = rhs.iter().map(|col| solve(a.clone(), col.clone())).collect();
                let p_cols: Vec<Vec<f64>> = (0..n).map(|j| solve(a.clone(), unit(j))).collect();
                (m_rows, p_cols)
            };
            let (m_want, p_want) = batch(beta / (a_sr * a_sr), beta / a_sr);
            for c in 0..n {
                for i in 0..n {
                    let (got, want) = (iv.mean()[(c, i)], m_want[c][i]);
                    assert!((got - want).abs() < 1e-9 * (1.0 + want.abs()), "a = {a_sr}: M[{c},{i}] = {got} vs {want}");
                    let (got, want) = (iv.gain_matrix()[(i, c)], p_want[c][i]);
                    assert!((got - want).abs() < 1e-9 * (1.0 + want.abs()), "a = {a_sr}: P[{i},{c}] = {got} vs {want}");
                }
            }
            // without the factor (every datum and the prior weighed 1) the solution is another one
            let (m_flat, p_flat) = batch(1.0, 1.0);
            let (mut m_gap, mut p_gap) = (0.0_f64, 0.0_f64);
            for c in 0..n {
                for i in 0..n {
                    m_gap = m_gap.max((iv.mean()[(c, i)] - m_flat[c][i]).abs());
                    p_gap = p_gap.max((iv.gain_matrix()[(i, c)] - p_flat[c][i]).abs());
                }
            }
            assert!(m_gap > 1e-2, "a = {a_sr}: M̂ is within {m_gap:e} of the undiscounted solution");
            assert!(p_gap > 1e-2, "a = {a_sr}: P is within {p_gap:e} of the undiscounted inverse");
        }
    }

    /// R1 for M (docs/design/learned-features.md §2.3): on a block-sparse SR stream
    /// (φ = z) in MAK-SR's order (`predict(a, 0)`, `forget(β)`, `update`), A and Bᵀ summed
    /// densely with each weight written out (datum t of N: κ^{N−t} in A and λ^{N−t} in Bᵀ,
    /// the prior κ^N A₀ and λ^N A₀M₀ᵀ; κ = β/a², λ = β/a) give, through `from_system`, the P
    /// and M̂ the recursion holds to 1e-9 of their largest entry, for M₀ = 0 and M₀ = I, with
    /// and without forgetting, and with a ≠ 1. A meat C_w kept beside it with a constant weight
    /// (w's posterior in MAK-SR) rebuilt by `from_meat` gives the recursion's Σ_w = P C_w Pᵀ.
    /// A step refused for r + gᵀPz ≤ 0 is in none of the sums (MAK-SR adds it to neither A
    /// nor C_w) but counts in N, as its transition and forgetting do.
    #[test]
    fn the_sr_batch_form_equals_the_recursion() {
        use crate::SandwichMeat;
        use crate::posterior::tests::relative_gap;
        let (n, block, p0, r, gamma, steps, meat_weight) = (12, 4, 10.0, 2.0, 0.9, 150, 0.3);
        for (a_sr, beta, m_diag) in [(1.0, 1.0, 0.0), (1.0, 0.97, 0.0), (1.0, 0.97, 1.0), (0.98, 0.97, 1.0)] {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(29);
            let mut iv = InstrumentalSr::isotropic(n, m_diag, p0);
            let mut meat = SandwichMeat::prior(n, p0);
            let mut stream = Vec::with_capacity(steps);
            for _ in 0..steps {
                let (z, g) = lstd_pair(&mut rng, n, block, gamma);
                iv.predict(a_sr, 0.0).unwrap();
                iv.forget(beta).unwrap();
                meat.forget(beta);
                let applied = match iv.update(&z, &g, &z, r) {
                    Ok(_) => true,
                    Err(KalmanError::NonPositiveInnovationVariance { .. }) => false,
                    Err(e) => panic!("{e:?}"),
                };
                if applied {
                    meat.add(&z, meat_weight).unwrap();
                }
                stream.push((z, g, applied));
            }
            let skipped = stream.iter().filter(|s| !s.2).count();
            let (kappa, lambda, horizon) = (beta / (a_sr * a_sr), beta / a_sr, steps as i32);
            let mut a = Mat::from_fn(n, n, |i, j| if i == j { kappa.powi(horizon) / p0 } else { 0.0 });
            let mut bt = Mat::from_fn(n, n, |i, j| if i == j { lambda.powi(horizon) * m_diag / p0 } else { 0.0 });
            let mut c = Mat::from_fn(n, n, |i, j| if i == j { beta.powi(horizon) / p0 } else { 0.0 });
            for (t, (z, g, _)) in stream.iter().enumerate().filter(|(_, s)| s.2) {
                let age = horizon - 1 - t as i32;
                let (in_a, in_bt, in_c) = (kappa.powi(age) / r, lambda.powi(age) / r, beta.powi(age) * meat_weight);
                for j in 0..n {
                    for i in 0..n {
                        a[(i, j)] += in_a * z[i] * g[j];
                        bt[(i, j)] += in_bt * z[i] * z[j];
                        c[(i, j)] += in_c * z[i] * z[j];
                    }
                }
            }
            let rebuilt = InstrumentalSr::from_system(&a, &bt).unwrap();
            makrl_core::validate_state(&rebuilt).unwrap();
            let rebuilt_meat = SandwichMeat::from_meat(&c).unwrap();
            let gaps = [
                ("P", relative_gap(rebuilt.gain_matrix(), iv.gain_matrix())),
                ("M̂", relative_gap(rebuilt.mean(), iv.mean())),
                ("C_w", relative_gap(&rebuilt_meat.meat(), &meat.meat())),
                (
                    "Σ_w",
                    relative_gap(&rebuilt_meat.covariance(rebuilt.gain_matrix()), &meat.covariance(iv.gain_matrix())),
                ),
            ];
            eprintln!("a = {a_sr}, β = {beta}, M₀ = {m_diag}·I, {skipped} of {steps} steps skipped: {gaps:?}");
            for (what, gap) in gaps {
                assert!(gap < 1e-9, "a = {a_sr}, β = {beta}, M₀ = {m_diag}·I: {what} is {gap:e} off the recursion");
            }
        }
    }

    /// A singular A is `KalmanError::Singular`, for both estimators: a zero row, an exactly
    /// rank-one 2 × 2, a random rank-2 6 × 6 (whose pivots rounding leaves near 1e-16, not 0),
    /// and an A whose inverse would exceed the bound on stored magnitudes. A regular A with a
    /// block held by a tiny diagonal alone is not refused, and its P is exact. Bad shapes and
    /// non-finite entries are the usual typed errors; a regular A gives P with A P = I.
    #[test]
    fn a_singular_system_is_a_typed_error() {
        let singular = |a: &Mat<f64>| {
            let n = a.nrows();
            let rls = InstrumentalRls::from_system(a, &vec![1.0; n]);
            assert!(matches!(rls, Err(KalmanError::Singular { what: "system matrix A" })), "{rls:?}");
            let sr = InstrumentalSr::from_system(a, &Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 }));
            assert!(matches!(sr, Err(KalmanError::Singular { .. })), "{sr:?}");
        };
        let mut zero_row = Mat::from_fn(4, 4, |i, j| if i == j { 1.0 } else { 0.0 });
        for j in 0..4 {
            zero_row[(2, j)] = 0.0;
        }
        singular(&zero_row);
        singular(&Mat::from_fn(2, 2, |i, j| [[1.0, 2.0], [2.0, 4.0]][i][j]));
        singular(&Mat::zeros(3, 3));
        let mut rng = rand_pcg::Pcg64::seed_from_u64(31);
        let mut vector = |_| -> Vec<f64> { (0..6).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let (u1, v1, u2, v2) = (vector(0), vector(1), vector(2), vector(3));
        singular(&Mat::from_fn(6, 6, |i, j| u1[i] * v1[j] + u2[i] * v2[j]));
        singular(&Mat::from_fn(2, 2, |i, j| if i == j { 1e-120 } else { 0.0 }));

        // not singular: A = [[B, K], [0, εI]], a block held only by a tiny ε (as the prior
        // β^N A₀ holds a block the data never reached), with A⁻¹ = [[B⁻¹, −B⁻¹K/ε], [0, I/ε]]
        let eps = 1e-20;
        let (b, k) = (
            Mat::from_fn(2, 2, |i, j| [[2.0, 0.5], [-1.0, 3.0]][i][j]),
            Mat::from_fn(2, 2, |i, j| [[0.3, -0.7], [1.1, 0.2]][i][j]),
        );
        let a = Mat::from_fn(4, 4, |i, j| match (i < 2, j < 2) {
            (true, true) => b[(i, j)],
            (true, false) => k[(i, j - 2)],
            (false, true) => 0.0,
            (false, false) => {
                if i == j {
                    eps
                } else {
                    0.0
                }
            }
        });
        let b_inv = Mat::from_fn(2, 2, |i, j| [[3.0, -0.5], [1.0, 2.0]][i][j] * (1.0 / 6.5));
        let corner = &b_inv * &k * faer::Scale(-1.0 / eps);
        let want = Mat::from_fn(4, 4, |i, j| match (i < 2, j < 2) {
            (true, true) => b_inv[(i, j)],
            (true, false) => corner[(i, j - 2)],
            (false, true) => 0.0,
            (false, false) => {
                if i == j {
                    1.0 / eps
                } else {
                    0.0
                }
            }
        });
        let iv = InstrumentalRls::from_system(&a, &[0.0; 4]).unwrap();
        let gap = crate::posterior::tests::relative_gap(iv.gain_matrix(), &want);
        assert!(gap < 1e-15, "P is {gap:e} off A⁻¹");
        let gap = crate::posterior::tests::relative_gap(&Mat::from_fn(2, 2, |i, j| iv.gain_matrix()[(i, j)]), &b_inv);
        assert!(gap < 1e-15, "P's regular block is {gap:e} off B⁻¹");

        let e = InstrumentalRls::from_system(&Mat::zeros(3, 2), &[0.0; 3]);
        assert!(matches!(e, Err(KalmanError::Dimension { .. })), "{e:?}");
        let regular = Mat::from_fn(3, 3, |i, j| if i == j { 2.0 } else { 0.5 });
        let e = InstrumentalRls::from_system(&regular, &[0.0; 2]);
        assert!(matches!(e, Err(KalmanError::Dimension { what: "right-hand side b", .. })), "{e:?}");
        let e = InstrumentalRls::from_system(&regular, &[0.0, f64::NAN, 0.0]);
        assert!(matches!(e, Err(KalmanError::NonFinite { .. })), "{e:?}");
        let mut bad = regular.clone();
        bad[(0, 1)] = f64::INFINITY;
        assert!(matches!(InstrumentalRls::from_system(&bad, &[0.0; 3]), Err(KalmanError::NonFinite { .. })));
        let e = InstrumentalSr::from_system(&regular, &Mat::zeros(3, 2));
        assert!(matches!(e, Err(KalmanError::Dimension { .. })), "{e:?}");

        let iv = InstrumentalRls::from_system(&regular, &[1.0, 2.0, 3.0]).unwrap();
        makrl_core::validate_state(&iv).unwrap();
        let identity = &regular * iv.gain_matrix();
        for j in 0..3 {
            for i in 0..3 {
                assert!((identity[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14, "(A P)[{i},{j}]");
            }
            let row: f64 = (0..3).map(|k| regular[(j, k)] * iv.mean()[k]).sum();
            assert!((row - [1.0, 2.0, 3.0][j]).abs() < 1e-14, "(A θ̂)[{j}] = {row}");
        }
    }

    /// The successor-feature decomposition of LSTD: for any θ, M₀ = 0 and the same (z, g, r, q)
    /// stream, Mᵀθ equals the instrumental estimate on the fitted rewards y = φᵀθ, step by step,
    /// with forgetting (q > 0) too.
    #[test]
    fn sr_times_theta_is_lstd_on_fitted_rewards() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(8);
        let (n, block, p0, r, q, gamma) = (15, 5, 10.0, 3.0, 1e-3, 0.95);
        let theta: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
        let mut sr = InstrumentalSr::isotropic(n, 0.0, p0);
        let mut td = InstrumentalRls::isotropic(n, p0);
        let mut w = vec![0.0; n];
        for _ in 0..300 {
            let (z, g) = lstd_pair(&mut rng, n, block, gamma);
            sr.predict(1.0, q).unwrap();
            td.predict_identity(q).unwrap();
            sr.update(&z, &g, &z, r).unwrap();
            let fitted: f64 = z.iter().zip(&theta).map(|(a, b)| a * b).sum();
            td.update(&z, &g, fitted, r).unwrap();
        }
        sr.transpose_times(&theta, &mut w);
        for (got, want) in w.iter().zip(td.mean()) {
            assert!((got - want).abs() < 1e-9 * (1.0 + want.abs()), "{got} vs {want}");
        }
        assert!(td.mean().iter().any(|x| x.abs() > 0.1), "a non-trivial solution");
    }

    /// The fused step, `update_and_transpose_times`, gives `update` then `transpose_times` bit
    /// for bit (M̂, P and w) over a block-sparse stream with θ changing every step; a wrong θ
    /// or output length is a typed error that changes nothing.
    #[test]
    fn the_fused_update_and_product_equal_the_two_calls_bit_for_bit() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(21);
        let (n, block, p0, r, gamma) = (30, 6, 10.0, 2.0, 0.9);
        let mut two = InstrumentalSr::isotropic(n, 0.0, p0);
        let mut fused = two.clone();
        let (mut w_two, mut w_fused) = (vec![0.0; n], vec![0.0; n]);
        for _ in 0..100 {
            let (z, g) = lstd_pair(&mut rng, n, block, gamma);
            let theta: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
            let a = two.update(&z, &g, &z, r).unwrap();
            two.transpose_times(&theta, &mut w_two);
            let b = fused.update_and_transpose_times(&z, &g, &z, r, &theta, &mut w_fused).unwrap();
            assert_eq!(a, b);
            assert!(w_two.iter().zip(&w_fused).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
        let bits = |m: &Mat<f64>| (0..n).flat_map(|j| m.col_as_slice(j).to_vec()).map(f64::to_bits).collect::<Vec<_>>();
        assert_eq!(bits(two.mean()), bits(fused.mean()));
        assert_eq!(bits(two.gain_matrix()), bits(fused.gain_matrix()));
        assert!(w_two.iter().any(|x| x.abs() > 0.1), "a non-trivial product");
        let (z, g) = lstd_pair(&mut rng, n, block, gamma);
        for (theta_len, out_len, what) in [(n - 1, n, "weights θ"), (n, n + 1, "output w")] {
            let mut wrong = vec![7.0; out_len];
            let e = fused.update_and_transpose_times(&z, &g, &z, r, &vec![1.0; theta_len], &mut wrong);
            assert!(matches!(e, Err(KalmanError::Dimension { what: w, .. }) if w == what), "{e:?}");
            assert!(wrong.iter().all(|&v| v == 7.0));
        }
        let mut out = vec![7.0; n];
        assert!(fused.update_and_transpose_times(&z, &g, &z, -r, &vec![1.0; n], &mut out).is_err());
        assert!(out.iter().all(|&v| v == 7.0));
        assert_eq!(bits(two.mean()), bits(fused.mean()));
    }

    #[test]
    fn sr_bad_input_is_a_typed_error_and_changes_nothing() {
        let mut iv = InstrumentalSr::isotropic(3, 1.0, 1.0);
        let before = (iv.mean().clone(), iv.gain_matrix().clone());
        let z = [1.0, 0.0, 0.0];
        assert!(matches!(iv.update(&z, &z, &[1.0], 1.0), Err(KalmanError::Dimension { what: "feature φ", .. })));
        assert!(matches!(iv.update(&z, &[0.0, f64::NAN, 0.0], &z, 1.0), Err(KalmanError::NonFinite { .. })));
        assert!(matches!(
            iv.update(&z, &[-1.0, 0.0, 0.0], &z, 0.5),
            Err(KalmanError::NonPositiveInnovationVariance { .. })
        ));
        assert!(iv.predict(f64::INFINITY, 0.0).is_err());
        assert!(iv.predict(1.0, -1.0).is_err());
        assert_eq!((iv.mean().clone(), iv.gain_matrix().clone()), before);
        iv.predict(0.5, 0.0).unwrap();
        assert_eq!(iv.mean()[(0, 0)], 0.5);
        assert_eq!(iv.gain_matrix()[(0, 0)], 0.25);
    }

    #[test]
    fn bad_input_is_a_typed_error_and_changes_nothing() {
        let mut iv = InstrumentalRls::isotropic(3, 1.0);
        let before = (iv.mean().to_vec(), iv.gain_matrix().clone());
        let z = [1.0, 0.0, 0.0];
        assert!(matches!(iv.update(&z, &[1.0, 0.0], 1.0, 1.0), Err(KalmanError::Dimension { .. })));
        assert!(matches!(iv.update(&z, &[f64::NAN, 0.0, 0.0], 1.0, 1.0), Err(KalmanError::NonFinite { .. })));
        assert!(matches!(iv.update(&z, &z, 1.0, -1.0), Err(KalmanError::NegativeNoise { .. })));
        // r + hᵀPz = 0.5 − 1 < 0
        let err = iv.update(&z, &[-1.0, 0.0, 0.0], 1.0, 0.5).unwrap_err();
        assert!(matches!(err, KalmanError::NonPositiveInnovationVariance { .. }));
        assert_eq!((iv.mean().to_vec(), iv.gain_matrix().clone()), before);
        assert!(iv.predict_identity(-1.0).is_err());
    }
}
