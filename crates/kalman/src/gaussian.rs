//! A Gaussian state N(x, P) with Kalman predict and update steps.

use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, Par, Side};

use crate::KalmanError;
use crate::kernels::{all_finite, asymmetry, dot, joseph_rank2, mat_all_finite, matvec, sym_rank1_sub, symmetrize};

/// Relative tolerance for "this covariance is symmetric" checks on user-supplied matrices.
pub(crate) const SYMMETRY_TOL: f64 = 1e-10;

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Log-density of a zero-mean scalar innovation `e` with variance `s`: −½ ln(2πs) − e²/(2s).
#[inline]
pub fn gaussian_log_likelihood(e: f64, s: f64) -> f64 {
    -0.5 * (LN_2PI + s.ln() + e * e / s)
}

/// How the posterior covariance of an update is computed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum CovarianceForm {
    /// P − K S Kᵀ (scalar case: P − uuᵀ/s).
    Standard,
    /// (I − KH) P (I − KH)ᵀ + K R Kᵀ (paper Eq. 23). Equal to the standard form for the optimal
    /// gain in exact arithmetic; valid for any gain. For a scalar measurement it is evaluated in
    /// O(L²) through the rank-one structure of I − k hᵀ.
    #[default]
    Joseph,
}

/// Process noise Q added by a predict step.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ProcessNoise {
    /// Q = q·I.
    Isotropic(f64),
    /// Q = diag(q).
    Diagonal(Vec<f64>),
    /// A full symmetric Q.
    Full(#[serde(with = "makrl_snapshot::mat")] Mat<f64>),
}

impl ProcessNoise {
    pub(crate) fn check(&self, n: usize) -> Result<(), KalmanError> {
        match self {
            ProcessNoise::Isotropic(q) => {
                if !q.is_finite() {
                    return Err(KalmanError::NonFinite { what: "process noise" });
                }
                if *q < 0.0 {
                    return Err(KalmanError::NegativeNoise { what: "process noise q", value: *q });
                }
            }
            ProcessNoise::Diagonal(d) => {
                if d.len() != n {
                    return Err(KalmanError::Dimension { what: "process noise diagonal", expected: n, got: d.len() });
                }
                if !all_finite(d) {
                    return Err(KalmanError::NonFinite { what: "process noise" });
                }
                if let Some(&v) = d.iter().find(|v| **v < 0.0) {
                    return Err(KalmanError::NegativeNoise { what: "process noise diagonal", value: v });
                }
            }
            ProcessNoise::Full(q) => {
                check_square(q, n, "process noise")?;
                check_symmetric(q, "process noise Q")?;
            }
        }
        Ok(())
    }

    /// P += Q (P is n×n).
    pub(crate) fn add_to(&self, p: &mut Mat<f64>) {
        match self {
            // Q = 0 leaves P as it is: adding +0 could only turn a −0 diagonal entry into +0 (the
            // same value), and a covariance's diagonal is never −0. It saves a strided pass over
            // P's diagonal (one cache line per entry) in every step of a stationary model.
            ProcessNoise::Isotropic(q) if *q == 0.0 => {}
            ProcessNoise::Isotropic(q) => {
                for i in 0..p.nrows() {
                    p[(i, i)] += q;
                }
            }
            ProcessNoise::Diagonal(d) => {
                for (i, q) in d.iter().enumerate() {
                    p[(i, i)] += q;
                }
            }
            ProcessNoise::Full(q) => {
                for j in 0..p.ncols() {
                    for (pij, qij) in p.col_as_slice_mut(j).iter_mut().zip(q.col_as_slice(j)) {
                        *pij += qij;
                    }
                }
            }
        }
    }
}

/// The state transition F of a predict step.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Transition {
    /// F = I (MAK-TD and MAK-SR in the paper).
    Identity,
    /// F = a·I (AKF-SR's forgetting, a = 0.9).
    Scaled(f64),
    /// A general square F.
    Dense(#[serde(with = "makrl_snapshot::mat")] Mat<f64>),
}

pub(crate) fn check_square(a: &Mat<f64>, n: usize, what: &'static str) -> Result<(), KalmanError> {
    if a.nrows() != n {
        return Err(KalmanError::Dimension { what, expected: n, got: a.nrows() });
    }
    if a.ncols() != n {
        return Err(KalmanError::Dimension { what, expected: n, got: a.ncols() });
    }
    if !mat_all_finite(a) {
        return Err(KalmanError::NonFinite { what });
    }
    Ok(())
}

pub(crate) fn check_symmetric(a: &Mat<f64>, what: &'static str) -> Result<(), KalmanError> {
    let (gap, row, col) = asymmetry(a);
    if gap > SYMMETRY_TOL || gap.is_nan() {
        return Err(KalmanError::Asymmetric { what, row, col, gap });
    }
    Ok(())
}

/// The result of a scalar update: innovation e = y − hᵀx⁻, its variance s = hᵀP⁻h + r, the
/// gain k = P⁻h / s and the innovation log-likelihood −½ ln(2πs) − e²/(2s).
#[derive(Clone, Copy, Debug)]
pub struct ScalarUpdate<'a> {
    /// e = y − hᵀx⁻.
    pub innovation: f64,
    /// s = hᵀP⁻h + r.
    pub innovation_variance: f64,
    /// k = P⁻h / s.
    pub gain: &'a [f64],
    /// −½ ln(2πs) − e²/(2s).
    pub log_likelihood: f64,
}

/// What a bank of scalar filters sharing this prior needs to know about a measurement row h:
/// u = P h (kept inside the state), c = hᵀPh and the predicted measurement hᵀx.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScalarProjection {
    /// c = hᵀPh ≥ 0.
    pub h_p_h: f64,
    /// hᵀx.
    pub predicted: f64,
}

/// The result of a vector update.
#[derive(Clone, Debug)]
pub struct VectorUpdate {
    /// e = y − H x⁻.
    pub innovation: Vec<f64>,
    /// S = H P⁻ Hᵀ + R.
    pub innovation_covariance: Mat<f64>,
    /// K = P⁻ Hᵀ S⁻¹.
    pub gain: Mat<f64>,
    /// −½ (m ln 2π + ln det S + eᵀ S⁻¹ e).
    pub log_likelihood: f64,
}

/// A Gaussian state N(x, P) in `f64`, with preallocated scratch so the scalar path never
/// allocates.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Gaussian {
    mean: Vec<f64>,
    #[serde(with = "makrl_snapshot::mat")]
    cov: Mat<f64>,
    /// u = P h of the last projection.
    u: Vec<f64>,
    /// the gain of the last scalar update.
    k: Vec<f64>,
    /// scratch for a dense transition.
    #[serde(with = "makrl_snapshot::mat_option")]
    tmp: Option<Mat<f64>>,
}

impl Gaussian {
    /// A state from a mean and a symmetric covariance (checked: sizes, finiteness, symmetry).
    pub fn new(mean: Vec<f64>, cov: Mat<f64>) -> Result<Self, KalmanError> {
        let n = mean.len();
        if !all_finite(&mean) {
            return Err(KalmanError::NonFinite { what: "mean" });
        }
        check_square(&cov, n, "covariance")?;
        check_symmetric(&cov, "P")?;
        Ok(Self { mean, cov, u: vec![0.0; n], k: vec![0.0; n], tmp: None })
    }

    /// N(0, p₀ I) of dimension `n` (the paper's θ₀ = 0, P₀ = 10 I with p₀ = 10).
    pub fn isotropic(n: usize, p0: f64) -> Self {
        let mut cov = Mat::<f64>::zeros(n, n);
        for i in 0..n {
            cov[(i, i)] = p0;
        }
        Self { mean: vec![0.0; n], cov, u: vec![0.0; n], k: vec![0.0; n], tmp: None }
    }

    /// State dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// The mean x.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// The mean, mutably (e.g. to draw θ₀ from the prior).
    pub fn mean_mut(&mut self) -> &mut [f64] {
        &mut self.mean
    }

    /// The covariance P.
    pub fn cov(&self) -> &Mat<f64> {
        &self.cov
    }

    /// Replace the covariance (checked like [`Gaussian::new`]).
    pub fn set_cov(&mut self, cov: Mat<f64>) -> Result<(), KalmanError> {
        check_square(&cov, self.dim(), "covariance")?;
        check_symmetric(&cov, "P")?;
        self.cov = cov;
        Ok(())
    }

    /// Check that the state is finite and P symmetric (P's diagonal non-negative).
    pub fn validate(&self) -> Result<(), KalmanError> {
        if !all_finite(&self.mean) {
            return Err(KalmanError::NonFinite { what: "mean" });
        }
        if !mat_all_finite(&self.cov) {
            return Err(KalmanError::NonFinite { what: "covariance" });
        }
        check_symmetric(&self.cov, "P")?;
        if (0..self.dim()).any(|i| self.cov[(i, i)] < 0.0) {
            return Err(KalmanError::NotPositiveDefinite { what: "P (negative diagonal)" });
        }
        Ok(())
    }

    /// Predict with F = I: x⁻ = x, P⁻ = P + Q (paper Alg. 1 lines 11–12 with F = I).
    pub fn predict_identity(&mut self, q: &ProcessNoise) -> Result<(), KalmanError> {
        q.check(self.dim())?;
        q.add_to(&mut self.cov);
        Ok(())
    }

    /// Predict with a general transition: x⁻ = F x, P⁻ = F P Fᵀ + Q.
    pub fn predict(&mut self, f: &Transition, q: &ProcessNoise) -> Result<(), KalmanError> {
        let n = self.dim();
        q.check(n)?;
        match f {
            Transition::Identity => {}
            Transition::Scaled(a) => {
                if !a.is_finite() {
                    return Err(KalmanError::NonFinite { what: "transition scale" });
                }
                self.mean.iter_mut().for_each(|x| *x *= a);
                let a2 = a * a;
                for j in 0..n {
                    self.cov.col_as_slice_mut(j).iter_mut().for_each(|p| *p *= a2);
                }
            }
            Transition::Dense(fm) => {
                check_square(fm, n, "transition F")?;
                matvec(fm, &self.mean, &mut self.u);
                self.mean.copy_from_slice(&self.u);
                let tmp = self.tmp.get_or_insert_with(|| Mat::zeros(n, n));
                faer::linalg::matmul::matmul(
                    tmp.as_mut(),
                    Accum::Replace,
                    fm.as_ref(),
                    self.cov.as_ref(),
                    1.0,
                    Par::Seq,
                );
                faer::linalg::matmul::matmul(
                    self.cov.as_mut(),
                    Accum::Replace,
                    tmp.as_ref(),
                    fm.transpose(),
                    1.0,
                    Par::Seq,
                );
                symmetrize(&mut self.cov);
            }
        }
        q.add_to(&mut self.cov);
        Ok(())
    }

    fn check_row(&self, h: &[f64]) -> Result<(), KalmanError> {
        if h.len() != self.dim() {
            return Err(KalmanError::Dimension { what: "measurement row h", expected: self.dim(), got: h.len() });
        }
        if !all_finite(h) {
            return Err(KalmanError::NonFinite { what: "measurement row h" });
        }
        Ok(())
    }

    /// Compute u = P h (kept for [`Gaussian::apply_scalar`]) and return hᵀPh and hᵀx.
    ///
    /// This is the shared first half of every scalar update, used directly by filter banks
    /// (makrl-mmae) that combine several noise hypotheses into one rank-one correction.
    pub fn project(&mut self, h: &[f64]) -> Result<ScalarProjection, KalmanError> {
        self.check_row(h)?;
        matvec(&self.cov, h, &mut self.u);
        let h_p_h = dot(h, &self.u);
        let predicted = dot(h, &self.mean);
        if !h_p_h.is_finite() || !predicted.is_finite() || !all_finite(&self.u) {
            return Err(KalmanError::NonFinite { what: "projection P h" });
        }
        Ok(ScalarProjection { h_p_h: h_p_h.max(0.0), predicted })
    }

    /// u = P h of the last [`Gaussian::project`].
    pub fn projected(&self) -> &[f64] {
        &self.u
    }

    /// Apply x += mean_step · u and P −= cov_coeff · u uᵀ with u from the last
    /// [`Gaussian::project`]. For one filter with noise r: mean_step = e/s, cov_coeff = 1/s.
    pub fn apply_scalar(&mut self, mean_step: f64, cov_coeff: f64) -> Result<(), KalmanError> {
        if !mean_step.is_finite() || !cov_coeff.is_finite() {
            return Err(KalmanError::NonFinite { what: "rank-one update coefficient" });
        }
        for (x, &u) in self.mean.iter_mut().zip(&self.u) {
            *x += mean_step * u;
        }
        sym_rank1_sub(&mut self.cov, cov_coeff, &self.u);
        Ok(())
    }

    /// Scalar measurement update y = hᵀx + v, v ~ N(0, r) (paper Eq. 18–23).
    ///
    /// On error the state is unchanged.
    pub fn update_scalar(
        &mut self,
        h: &[f64],
        y: f64,
        r: f64,
        form: CovarianceForm,
    ) -> Result<ScalarUpdate<'_>, KalmanError> {
        if !y.is_finite() {
            return Err(KalmanError::NonFinite { what: "measurement y" });
        }
        check_noise(r)?;
        let proj = self.project(h)?;
        let s = proj.h_p_h + r;
        if !(s > 0.0 && s.is_finite()) {
            return Err(KalmanError::NonPositiveInnovationVariance { s });
        }
        let e = y - proj.predicted;
        let inv_s = 1.0 / s;
        for (k, &u) in self.k.iter_mut().zip(&self.u) {
            *k = u * inv_s;
        }
        for (x, &k) in self.mean.iter_mut().zip(&self.k) {
            *x += k * e;
        }
        match form {
            CovarianceForm::Standard => sym_rank1_sub(&mut self.cov, inv_s, &self.u),
            CovarianceForm::Joseph => joseph_rank2(&mut self.cov, &self.k, &self.u, s),
        }
        Ok(ScalarUpdate {
            innovation: e,
            innovation_variance: s,
            gain: &self.k,
            log_likelihood: gaussian_log_likelihood(e, s),
        })
    }

    /// The measurement information hᵀPh / r: the information the measurement row h would add
    /// (the scalar behind paper Eq. 39–40).
    pub fn measurement_information(&mut self, h: &[f64], r: f64) -> Result<f64, KalmanError> {
        check_noise(r)?;
        let c = self.project(h)?.h_p_h;
        if r == 0.0 {
            return Err(KalmanError::NonPositiveInnovationVariance { s: 0.0 });
        }
        Ok(c / r)
    }

    /// The D-optimal information gain ½ ln(1 + hᵀPh / r): the entropy reduction of the state
    /// from one measurement (ambiguities.md item 2 P).
    pub fn d_optimal_gain(&mut self, h: &[f64], r: f64) -> Result<f64, KalmanError> {
        Ok(0.5 * self.measurement_information(h, r)?.ln_1p())
    }

    /// A draw θ̃ = θ̂ + L z from N(θ̂, P) into `out`, with P = L Lᵀ (Cholesky) and `z` a vector
    /// of independent standard normals the caller drew (so the random stream stays theirs).
    pub fn draw_into(&self, z: &[f64], out: &mut [f64]) -> Result<(), KalmanError> {
        let n = self.dim();
        for (what, len) in [("posterior draw: standard normals", z.len()), ("posterior draw: output", out.len())] {
            if len != n {
                return Err(KalmanError::Dimension { what, expected: n, got: len });
            }
        }
        let llt =
            self.cov.llt(Side::Lower).map_err(|_| KalmanError::NotPositiveDefinite { what: "P (posterior draw)" })?;
        let l = llt.L();
        out.copy_from_slice(&self.mean);
        for j in 0..n {
            for i in j..n {
                out[i] += l[(i, j)] * z[j];
            }
        }
        Ok(())
    }

    /// hᵀPh for a row h without changing the state's scratch (allocation-free).
    pub fn quadratic_form(&self, h: &[f64]) -> Result<f64, KalmanError> {
        self.check_row(h)?;
        let mut acc = 0.0;
        for (j, &hj) in h.iter().enumerate() {
            if hj != 0.0 {
                acc += hj * dot(self.cov.col_as_slice(j), h);
            }
        }
        Ok(acc)
    }

    /// General vector measurement update y = H x + v, v ~ N(0, R), with H m×n and R m×m
    /// symmetric positive definite. Allocates (it is not on a hot path).
    pub fn update_vector(
        &mut self,
        h: &Mat<f64>,
        y: &[f64],
        r: &Mat<f64>,
        form: CovarianceForm,
    ) -> Result<VectorUpdate, KalmanError> {
        let n = self.dim();
        let m = y.len();
        if h.nrows() != m {
            return Err(KalmanError::Dimension { what: "H rows", expected: m, got: h.nrows() });
        }
        if h.ncols() != n {
            return Err(KalmanError::Dimension { what: "H columns", expected: n, got: h.ncols() });
        }
        if !mat_all_finite(h) {
            return Err(KalmanError::NonFinite { what: "H" });
        }
        if !all_finite(y) {
            return Err(KalmanError::NonFinite { what: "measurement y" });
        }
        check_square(r, m, "R")?;
        check_symmetric(r, "R")?;

        let par = Par::Seq;
        // P Hᵀ (n×m), S = H P Hᵀ + R (m×m)
        let mut pht = Mat::<f64>::zeros(n, m);
        faer::linalg::matmul::matmul(pht.as_mut(), Accum::Replace, self.cov.as_ref(), h.transpose(), 1.0, par);
        let mut s = r.clone();
        faer::linalg::matmul::matmul(s.as_mut(), Accum::Add, h.as_ref(), pht.as_ref(), 1.0, par);
        symmetrize(&mut s);
        let llt =
            s.llt(Side::Lower).map_err(|_| KalmanError::NotPositiveDefinite { what: "innovation covariance S" })?;
        // K = P Hᵀ S⁻¹ = (S⁻¹ H P)ᵀ
        let kt = llt.solve(pht.transpose().to_owned());
        let gain = kt.transpose().to_owned();
        // e = y − H x
        let mut innovation = vec![0.0; m];
        matvec(h, &self.mean, &mut innovation);
        for (e, yi) in innovation.iter_mut().zip(y) {
            *e = yi - *e;
        }
        let e_col = Mat::<f64>::from_fn(m, 1, |i, _| innovation[i]);
        let sinv_e = llt.solve(&e_col);
        let quad: f64 = (0..m).map(|i| innovation[i] * sinv_e[(i, 0)]).sum();
        let l = llt.L();
        let log_det: f64 = (0..m).map(|i| 2.0 * l[(i, i)].ln()).sum();
        let log_likelihood = -0.5 * (m as f64 * LN_2PI + log_det + quad);
        if !log_likelihood.is_finite() || !mat_all_finite(&gain) {
            return Err(KalmanError::NonFinite { what: "vector update" });
        }

        // x += K e
        let mut dx = vec![0.0; n];
        matvec(&gain, &innovation, &mut dx);
        let new_cov = match form {
            CovarianceForm::Standard => {
                // P − K (P Hᵀ)ᵀ
                let mut p = self.cov.clone();
                faer::linalg::matmul::matmul(p.as_mut(), Accum::Add, gain.as_ref(), pht.transpose(), -1.0, par);
                p
            }
            CovarianceForm::Joseph => {
                let mut a = Mat::<f64>::identity(n, n);
                faer::linalg::matmul::matmul(a.as_mut(), Accum::Add, gain.as_ref(), h.as_ref(), -1.0, par);
                let mut ap = Mat::<f64>::zeros(n, n);
                faer::linalg::matmul::matmul(ap.as_mut(), Accum::Replace, a.as_ref(), self.cov.as_ref(), 1.0, par);
                let mut p = Mat::<f64>::zeros(n, n);
                faer::linalg::matmul::matmul(p.as_mut(), Accum::Replace, ap.as_ref(), a.transpose(), 1.0, par);
                let mut kr = Mat::<f64>::zeros(n, m);
                faer::linalg::matmul::matmul(kr.as_mut(), Accum::Replace, gain.as_ref(), r.as_ref(), 1.0, par);
                faer::linalg::matmul::matmul(p.as_mut(), Accum::Add, kr.as_ref(), gain.transpose(), 1.0, par);
                p
            }
        };
        let mut new_cov = new_cov;
        symmetrize(&mut new_cov);
        if !mat_all_finite(&new_cov) {
            return Err(KalmanError::NonFinite { what: "posterior covariance" });
        }
        for (x, d) in self.mean.iter_mut().zip(&dx) {
            *x += d;
        }
        self.cov = new_cov;
        Ok(VectorUpdate { innovation, innovation_covariance: s, gain, log_likelihood })
    }
}

pub(crate) fn check_noise(r: f64) -> Result<(), KalmanError> {
    if !r.is_finite() {
        return Err(KalmanError::NonFinite { what: "measurement noise r" });
    }
    if r < 0.0 {
        return Err(KalmanError::NegativeNoise { what: "r", value: r });
    }
    Ok(())
}

/// A decoded Gaussian: P is square of the mean's length, finite, symmetric positive
/// semi-definite (makrl-core's tolerances); the scratch u, k (and a dense transition's, if
/// any) is sized for it and finite.
impl makrl_core::Validate for Gaussian {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let n = self.mean.len();
        path.check_finite("mean", &self.mean)?;
        path.check_shape("cov", (self.cov.nrows(), self.cov.ncols()), n, n)?;
        path.check_psd("cov", n, |i, j| self.cov[(i, j)])?;
        for (field, v) in [("u", &self.u), ("k", &self.k)] {
            path.check_len(field, v.len(), n)?;
            path.check_finite(field, v)?;
        }
        if let Some(tmp) = &self.tmp {
            path.check_shape("tmp", (tmp.nrows(), tmp.ncols()), n, n)?;
            crate::validation::check_mat_finite(path, "tmp", tmp)?;
        }
        Ok(())
    }
}
