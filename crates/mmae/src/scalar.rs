//! MAK-TD's bank over the reward-measurement noise (paper Eq. 18–28, algorithms.md §4).

use makrl_kalman::faer::Mat;
use makrl_kalman::{CovarianceForm, Gaussian, KalmanError};
use thiserror::Error;

use crate::noise::NoiseBank;
use crate::weights::{WeightRule, inverse_variance_moments};

/// Errors of a bank.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MmaeError {
    /// The bank's configuration is invalid.
    #[error("invalid MMAE bank: {0}")]
    Config(String),
    /// A filter operation failed.
    #[error(transparent)]
    Kalman(#[from] KalmanError),
}

/// How the merged posterior is computed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Implementation {
    /// The exact single rank-one update (default; O(L²)).
    #[default]
    Collapsed,
    /// M Joseph-form filters, then the moment-matched mixture (Eq. 26–28; O(M·L²) and an
    /// allocation per step). Kept as the debug / reference path (item 22).
    Explicit,
}

/// What one bank update reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MmaeUpdate {
    /// e = y − hᵀθ⁻.
    pub innovation: f64,
    /// hᵀP⁻h.
    pub h_p_h: f64,
    /// E_w[1/s].
    pub mean_inv_s: f64,
    /// V_w[1/s].
    pub var_inv_s: f64,
    /// The mixture log-likelihood log Σ_j w⁻_j N(e; 0, s_j) with the prior weights.
    pub log_likelihood: f64,
}

/// A bank of M scalar-measurement filters sharing one prior, merged every step.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ScalarBank {
    noise: NoiseBank,
    implementation: Implementation,
}

impl ScalarBank {
    /// A bank over the candidate variances `candidates` (each > 0).
    pub fn new(candidates: Vec<f64>, rule: WeightRule, implementation: Implementation) -> Result<Self, MmaeError> {
        Ok(Self { noise: NoiseBank::new(candidates, rule)?, implementation })
    }

    /// The candidate variances R_j.
    pub fn candidates(&self) -> &[f64] {
        self.noise.candidates()
    }

    /// The weight rule.
    pub fn rule(&self) -> WeightRule {
        self.noise.rule()
    }

    /// The current weights.
    pub fn weights(&self) -> &[f64] {
        self.noise.weights()
    }

    /// R̄ = (Σ w_j / R_j)⁻¹, the bank's effective noise for information rules (item 31 P).
    pub fn effective_noise(&self) -> f64 {
        self.noise.effective_noise()
    }

    /// One merged update of `state` (the shared prior θ⁻, P⁻ after predict) with y = hᵀθ + v.
    /// On error `state` and the weights are unchanged.
    pub fn update(&mut self, state: &mut Gaussian, h: &[f64], y: f64) -> Result<MmaeUpdate, MmaeError> {
        if !y.is_finite() {
            return Err(KalmanError::NonFinite { what: "measurement y" }.into());
        }
        match self.implementation {
            Implementation::Collapsed => {
                let proj = state.project(h)?;
                let (c, e) = (proj.h_p_h, y - proj.predicted);
                let saved = self.noise.clone();
                let log_likelihood = self.noise.weigh(e, c);
                let (mean_inv_s, var_inv_s) = inverse_variance_moments(self.weights(), self.candidates(), c);
                if let Err(err) = state.apply_scalar(mean_inv_s * e, mean_inv_s - e * e * var_inv_s) {
                    self.noise = saved;
                    return Err(err.into());
                }
                Ok(MmaeUpdate { innovation: e, h_p_h: c, mean_inv_s, var_inv_s, log_likelihood })
            }
            Implementation::Explicit => {
                let mut filters = Vec::with_capacity(self.candidates().len());
                let mut e = 0.0;
                let mut c = 0.0;
                for &r in self.noise.candidates() {
                    let mut f = state.clone();
                    let up = f.update_scalar(h, y, r, CovarianceForm::Joseph)?;
                    e = up.innovation;
                    c = up.innovation_variance - r;
                    filters.push(f);
                }
                let log_likelihood = self.noise.weigh(e, c);
                let w = self.weights().to_vec();
                let n = state.dim();
                let mut mean = vec![0.0; n];
                for (wj, f) in w.iter().zip(&filters) {
                    for (m, x) in mean.iter_mut().zip(f.mean()) {
                        *m += wj * x;
                    }
                }
                let mut cov = Mat::<f64>::zeros(n, n);
                for (wj, f) in w.iter().zip(&filters) {
                    let dm: Vec<f64> = f.mean().iter().zip(&mean).map(|(a, b)| a - b).collect();
                    for j in 0..n {
                        for i in 0..n {
                            cov[(i, j)] += wj * (f.cov()[(i, j)] + dm[i] * dm[j]);
                        }
                    }
                }
                makrl_kalman::kernels::symmetrize(&mut cov);
                state.set_cov(cov)?;
                state.mean_mut().copy_from_slice(&mean);
                let (mean_inv_s, var_inv_s) = inverse_variance_moments(&w, self.candidates(), c);
                Ok(MmaeUpdate { innovation: e, h_p_h: c, mean_inv_s, var_inv_s, log_likelihood })
            }
        }
    }
}

/// A decoded bank: its noise bank valid (either implementation reads it the same way).
impl makrl_core::Validate for ScalarBank {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        path.child("noise", &self.noise)
    }
}
