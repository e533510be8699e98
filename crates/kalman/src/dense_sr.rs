//! The dense Kalman filter over vec(M) with H = gᵀ ⊗ I_L: the reference the structured
//! [`crate::MatrixNormal`] filter is checked against. O(L⁴) memory, O(L⁶) time per step with
//! the Joseph form: for tests and benchmarks only (ambiguities.md item 28).

use faer::Mat;

use crate::{CovarianceForm, Gaussian, KalmanError, ProcessNoise, Transition, VectorUpdate};

/// H = gᵀ ⊗ I_L (L × L²), so that H vec(M) = M g for column-stacked vec.
pub fn kron_gt_identity(g: &[f64]) -> Mat<f64> {
    let l = g.len();
    Mat::from_fn(l, l * l, |p, col| {
        // column index col = i·L + q holds g_i in row q
        let (i, q) = (col / l, col % l);
        if p == q { g[i] } else { 0.0 }
    })
}

/// The dense SR filter: vec(M) ~ N(m, P) with P of size L² × L².
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DenseSrReference {
    l: usize,
    state: Gaussian,
}

impl DenseSrReference {
    /// Prior M₀ (L×L), P₀ = S₀ ⊗ I_L.
    pub fn new(m0: &Mat<f64>, s0: &Mat<f64>) -> Result<Self, KalmanError> {
        let l = m0.nrows();
        let mean: Vec<f64> = (0..l * l).map(|c| m0[(c % l, c / l)]).collect();
        let cov = Mat::from_fn(l * l, l * l, |a, b| {
            let (i, p) = (a / l, a % l);
            let (j, q) = (b / l, b % l);
            if p == q { s0[(i, j)] } else { 0.0 }
        });
        Ok(Self { l, state: Gaussian::new(mean, cov)? })
    }

    /// Predict: vec M ← a vec M, P ← a² P + Q_S ⊗ I_L.
    pub fn predict(&mut self, a: f64, q_s: &Mat<f64>) -> Result<(), KalmanError> {
        let l = self.l;
        let q = Mat::from_fn(l * l, l * l, |x, y| if x % l == y % l { q_s[(x / l, y / l)] } else { 0.0 });
        self.state.predict(&Transition::Scaled(a), &ProcessNoise::Full(q))
    }

    /// Update with φ = (gᵀ ⊗ I) vec(M) + n, n ~ N(0, r I_L).
    pub fn update(
        &mut self,
        g: &[f64],
        phi: &[f64],
        r: f64,
        form: CovarianceForm,
    ) -> Result<VectorUpdate, KalmanError> {
        let l = self.l;
        let h = kron_gt_identity(g);
        let rm = Mat::from_fn(l, l, |i, j| if i == j { r } else { 0.0 });
        self.state.update_vector(&h, phi, &rm, form)
    }

    /// The mean reshaped to L×L (column stacking).
    pub fn mean_matrix(&self) -> Mat<f64> {
        let l = self.l;
        Mat::from_fn(l, l, |p, i| self.state.mean()[i * l + p])
    }

    /// The full L² × L² covariance.
    pub fn cov(&self) -> &Mat<f64> {
        self.state.cov()
    }

    /// The underlying Gaussian over vec(M).
    pub fn state(&self) -> &Gaussian {
        &self.state
    }
}

/// A decoded dense SR filter: its Gaussian valid and of dimension L².
impl makrl_core::Validate for DenseSrReference {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        path.child("state", &self.state)?;
        match self.l.checked_mul(self.l) {
            Some(l2) if l2 == self.state.dim() => Ok(()),
            _ => Err(path.invalid("l", format!("{}² is not the state's dimension {}", self.l, self.state.dim()))),
        }
    }
}
