//! # makrl-sr: MAK-SR (Salimibeni et al., Sensors 2022, Algorithm 2)
//!
//! One independent learner per agent on its local observation:
//!
//! * the reward model r = φ(s,a)ᵀθ + v (Eq. reward) with θ estimated by a multiple-model bank
//!   over the unknown noise variance (Alg. 2 l.12, makrl-mmae);
//! * the successor matrix M with m(s,a) = M φ(s,a) (Eq. linear_SR) estimated by the exact
//!   Kronecker-structured Kalman filter on φ = M g + n, g = φ(s,a) − γ φ(s',a')
//!   (Eq. 11, Kronecker, SSpace; algorithms.md §1; Alg. 2 l.13), optionally with a bank over
//!   r_M (item 25 P) — or, beyond the paper, by recursive instrumental variables
//!   ([`SrEstimator::Instrumental`], the SR's TD fixed point: w = Mᵀθ is then recursive LSTD on
//!   the fitted rewards φᵀθ);
//! * Q(s,a) = θᵀ M φ(s,a) (Eq. Q_estimation);
//! * a restricted-gradient step on the RBFs on the reward loss Eq. 30 (Alg. 2 l.14).
//!
//! Presets [`MakSrParams::faithful`], [`MakSrParams::principled`] (the posterior of w = Mᵀθ at
//! the TD fixed point, posterior sampling), [`MakSrParams::principled_lstd`] (the instrumental
//! point estimate with ε-greedy) and [`MakSrParams::principled_kalman`] (the Kalman SR filter
//! with UCB), overridable through [`MakSrBuilder`].
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

mod algorithm;
mod errors;
mod hyperparams;

/// The name of the SR feature-prediction error ‖φ − M⁻g‖² / L in a step's named diagnostics.
pub const SR_FEATURE_SQ_ERROR: &str = "sr_feature_sq_error";

pub use algorithm::{
    HEAD_REFIT_DIAGNOSTIC, HEAD_REFIT_FAILED_DIAGNOSTIC, MAX_PROCESS_NOISE, MakSr, SrBackend, SuccessorQ,
    TORSO_STEP_SKIPPED_DIAGNOSTIC, TORSO_TD_LOSS_DIAGNOSTIC,
};
pub use errors::SrError;
pub use hyperparams::{M0, MakSrBuilder, MakSrParams, SrEstimator, SrTarget};
pub use makrl_core::{Terminal, Theta0};
pub use makrl_mmae::PosteriorNoise;
pub use makrl_rbf::{
    BlockFeatures, FeatureKind, FeatureMap, FourierConfig, RefitTarget, Slice, SliceKind, TorsoConfig,
};
