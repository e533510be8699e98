//! The exact Kronecker-structured Kalman filter for the MAK-SR successor matrix.
//!
//! Model (paper Eq. Kronecker and SSpace, algorithms.md §0–§1):
//!
//! * measurement φ_k = (g_kᵀ ⊗ I_L) vec(M_k) + n_k = M_k g_k + n_k, n_k ~ N(0, r I_L);
//! * state vec(M_{k+1}) = a vec(M_k) + u_k, u_k ~ N(0, Q_S ⊗ I_L);
//! * prior Cov(vec M₀) = S₀ ⊗ I_L, vec = column stacking.
//!
//! Under these assumptions P_k = S_k ⊗ I_L for all k (the closure theorem, algorithms.md §1), so
//! the filter carries M (L×L) and S (L×L) and one step costs O(L²):
//!
//! ```text
//! M⁻ = a M            S⁻ = a² S + Q_S
//! u  = S⁻ g           s  = gᵀu + r          (scalar innovation variance)
//! e  = φ − M⁻ g                             (SR feature-prediction error)
//! M  = M⁻ + e (u/s)ᵀ                        (rank one)
//! S  = S⁻ − u uᵀ / s   or Joseph: (I − k gᵀ) S⁻ (I − k gᵀ)ᵀ + r k kᵀ, k = u/s
//! ```
//!
//! The posterior is matrix-normal MN(M, I_L, S): the L rows of M are independent Bayesian
//! linear regressions on the shared regressor g with one shared covariance S.

use faer::Mat;

use crate::gaussian::{ProcessNoise, check_noise, check_square, check_symmetric};
use crate::kernels::{all_finite, dot, matvec, rank1_add};
use crate::{CovarianceForm, KalmanError, PackedSym};

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// The result of one structured SR update.
#[derive(Clone, Copy, Debug)]
pub struct SrUpdate<'a> {
    /// e = φ − M⁻g, the SR feature-prediction error (length L).
    pub innovation: &'a [f64],
    /// ‖e‖².
    pub innovation_sq_norm: f64,
    /// The scalar s with Cov(e) = s I_L: s = gᵀS⁻g + r.
    pub innovation_variance: f64,
    /// log N(e; 0, s I_L) = −(L/2) ln(2πs) − ‖e‖²/(2s) (algorithms.md §2).
    pub log_likelihood: f64,
}

/// What a bank of SR filters sharing this prior needs: c = gᵀS⁻g and ‖e‖², with u = S⁻g and
/// e = φ − M⁻g kept inside the filter for [`MatrixNormal::apply`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SrProjection {
    /// c = gᵀS⁻g ≥ 0.
    pub g_s_g: f64,
    /// ‖φ − M⁻g‖².
    pub innovation_sq_norm: f64,
}

/// Matrix-normal state MN(M, I_L, S) of an L×L successor matrix, i.e. vec(M) ~ N(vec M, S ⊗ I_L).
/// S is stored packed (its lower triangle): exactly symmetric, half the memory.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct MatrixNormal {
    #[serde(with = "makrl_snapshot::mat")]
    m: Mat<f64>,
    s: PackedSym,
    u: Vec<f64>,
    e: Vec<f64>,
    k: Vec<f64>,
}

impl MatrixNormal {
    /// A state from M₀ and S₀ (checked: square L×L, finite, S₀ symmetric).
    pub fn new(m0: Mat<f64>, s0: Mat<f64>) -> Result<Self, KalmanError> {
        let l = m0.nrows();
        check_square(&m0, l, "successor matrix M")?;
        check_square(&s0, l, "row covariance S")?;
        check_symmetric(&s0, "S")?;
        Ok(Self { m: m0, s: PackedSym::from_lower(&s0), u: vec![0.0; l], e: vec![0.0; l], k: vec![0.0; l] })
    }

    /// M₀ = m_diag · I (0 for the paper's M̂₀ = 0, 1 for the SR prior M̂₀ = I) and S₀ = p₀ I
    /// (the paper's P_M,0 = p₀ I_{L²} = (p₀ I_L) ⊗ I_L).
    pub fn isotropic(l: usize, m_diag: f64, p0: f64) -> Self {
        let mut m = Mat::<f64>::zeros(l, l);
        for i in 0..l {
            m[(i, i)] = m_diag;
        }
        Self { m, s: PackedSym::scaled_identity(l, p0), u: vec![0.0; l], e: vec![0.0; l], k: vec![0.0; l] }
    }

    /// L, the feature length.
    pub fn dim(&self) -> usize {
        self.m.nrows()
    }

    /// The mean successor matrix M.
    pub fn mean(&self) -> &Mat<f64> {
        &self.m
    }

    /// The row covariance S (Cov(vec M) = S ⊗ I_L), packed.
    pub fn row_cov(&self) -> &PackedSym {
        &self.s
    }

    /// Predict: M ← a M, S ← a² S + Q_S (paper: a = 1; AKF-SR: a = 0.9).
    pub fn predict(&mut self, a: f64, q_s: &ProcessNoise) -> Result<(), KalmanError> {
        if !a.is_finite() {
            return Err(KalmanError::NonFinite { what: "transition scale a" });
        }
        q_s.check(self.dim())?;
        if a != 1.0 {
            let a2 = a * a;
            for j in 0..self.dim() {
                self.m.col_as_slice_mut(j).iter_mut().for_each(|x| *x *= a);
            }
            self.s.scale(a2);
        }
        self.s.add_noise(q_s)
    }

    fn check_vec(&self, v: &[f64], what: &'static str) -> Result<(), KalmanError> {
        if v.len() != self.dim() {
            return Err(KalmanError::Dimension { what, expected: self.dim(), got: v.len() });
        }
        if !all_finite(v) {
            return Err(KalmanError::NonFinite { what });
        }
        Ok(())
    }

    /// Compute u = S g and e = φ − M g (kept for [`MatrixNormal::apply`]); return gᵀSg, ‖e‖².
    pub fn project(&mut self, g: &[f64], phi: &[f64]) -> Result<SrProjection, KalmanError> {
        self.check_vec(g, "TD feature g")?;
        self.check_vec(phi, "feature φ")?;
        self.s.matvec(g, &mut self.u);
        matvec(&self.m, g, &mut self.e);
        for (e, &p) in self.e.iter_mut().zip(phi) {
            *e = p - *e;
        }
        let g_s_g = dot(g, &self.u);
        let innovation_sq_norm = dot(&self.e, &self.e);
        if !g_s_g.is_finite() || !innovation_sq_norm.is_finite() || !all_finite(&self.u) {
            return Err(KalmanError::NonFinite { what: "SR projection" });
        }
        Ok(SrProjection { g_s_g: g_s_g.max(0.0), innovation_sq_norm })
    }

    /// u = S g of the last [`MatrixNormal::project`].
    pub fn projected(&self) -> &[f64] {
        &self.u
    }

    /// e = φ − M g of the last [`MatrixNormal::project`].
    pub fn innovation(&self) -> &[f64] {
        &self.e
    }

    /// Apply M += mean_coeff · e uᵀ and S −= cov_coeff · u uᵀ, with u and e from the last
    /// [`MatrixNormal::project`]. One filter: mean_coeff = cov_coeff = 1/s. A merged bank
    /// (algorithms.md §3a): mean_coeff = E_w[1/s], cov_coeff = E_w[1/s] − (‖e‖²/L) V_w[1/s].
    pub fn apply(&mut self, mean_coeff: f64, cov_coeff: f64) -> Result<(), KalmanError> {
        if !mean_coeff.is_finite() || !cov_coeff.is_finite() {
            return Err(KalmanError::NonFinite { what: "rank-one update coefficient" });
        }
        for (k, &u) in self.k.iter_mut().zip(&self.u) {
            *k = mean_coeff * u;
        }
        rank1_add(&mut self.m, &self.e, &self.k);
        self.s.rank1_sub(cov_coeff, &self.u);
        Ok(())
    }

    /// One measurement update with φ = M g + n, n ~ N(0, r I_L). On error the state is unchanged.
    pub fn update(
        &mut self,
        g: &[f64],
        phi: &[f64],
        r: f64,
        form: CovarianceForm,
    ) -> Result<SrUpdate<'_>, KalmanError> {
        check_noise(r)?;
        let proj = self.project(g, phi)?;
        let s = proj.g_s_g + r;
        if !(s > 0.0 && s.is_finite()) {
            return Err(KalmanError::NonPositiveInnovationVariance { s });
        }
        let inv_s = 1.0 / s;
        for (k, &u) in self.k.iter_mut().zip(&self.u) {
            *k = u * inv_s;
        }
        rank1_add(&mut self.m, &self.e, &self.k);
        match form {
            CovarianceForm::Standard => self.s.rank1_sub(inv_s, &self.u),
            CovarianceForm::Joseph => self.s.joseph_rank2(&self.k, &self.u, s),
        }
        let l = self.dim() as f64;
        Ok(SrUpdate {
            innovation: &self.e,
            innovation_sq_norm: proj.innovation_sq_norm,
            innovation_variance: s,
            log_likelihood: -0.5 * l * (LN_2PI + s.ln()) - proj.innovation_sq_norm / (2.0 * s),
        })
    }

    /// m(s,a) = M φ written into `out`.
    pub fn predict_features(&self, phi: &[f64], out: &mut [f64]) {
        matvec(&self.m, phi, out);
    }

    /// Q(s,a) = θᵀ M φ.
    pub fn q_value(&self, theta: &[f64], phi: &[f64]) -> f64 {
        let mut acc = 0.0;
        for (j, &pj) in phi.iter().enumerate() {
            if pj != 0.0 {
                acc += pj * dot(theta, self.m.col_as_slice(j));
            }
        }
        acc
    }

    /// The exact predictive variance of Q = θᵀMφ for θ ~ N(θ̂, P_θ) independent of
    /// M ~ MN(M̂, I, S) (algorithms.md §1, by-product):
    /// `Var(Q) = (M̂φ)ᵀ P_θ (M̂φ) + (φᵀSφ)(‖θ̂‖² + tr P_θ)`.
    ///
    /// `scratch` must have length L.
    pub fn q_variance(&self, theta_mean: &[f64], theta_cov: &Mat<f64>, phi: &[f64], scratch: &mut [f64]) -> f64 {
        matvec(&self.m, phi, scratch);
        let mut quad = 0.0;
        for (j, &yj) in scratch.iter().enumerate() {
            if yj != 0.0 {
                quad += yj * dot(theta_cov.col_as_slice(j), scratch);
            }
        }
        let phi_s_phi = self.s.quadratic_form(phi);
        let trace: f64 = (0..theta_cov.nrows()).map(|i| theta_cov[(i, i)]).sum();
        quad + phi_s_phi * (dot(theta_mean, theta_mean) + trace)
    }

    /// Bytes held by M, the packed S and the scratch vectors.
    pub fn memory_bytes(&self) -> usize {
        let l = self.dim();
        (l * l + 3 * l) * std::mem::size_of::<f64>() + self.s.memory_bytes()
    }
}

/// A decoded matrix-normal state: M square (L×L) and finite, S valid and L×L, the scratch of
/// length L and finite.
impl makrl_core::Validate for MatrixNormal {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let l = self.m.nrows();
        path.check_shape("m", (self.m.nrows(), self.m.ncols()), l, l)?;
        crate::validation::check_mat_finite(path, "m", &self.m)?;
        path.child("s", &self.s)?;
        path.check_eq("s.n", self.s.dim(), l)?;
        for (field, v) in [("u", &self.u), ("e", &self.e), ("k", &self.k)] {
            path.check_len(field, v.len(), l)?;
            path.check_finite(field, v)?;
        }
        Ok(())
    }
}
