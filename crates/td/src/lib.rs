//! # makrl-td: MAK-TD (Salimibeni et al., Sensors 2022, Algorithm 1)
//!
//! One independent learner per agent on its local observation:
//!
//! * the action value Q(s,a) = φ(s,a)ᵀθ (Eq. 7) on the adaptive RBF features of makrl-rbf
//!   (Eq. 28n–30n);
//! * θ is the state of a Kalman filter with F = I (Alg. 1 l.11–12) and the TD measurement model
//!   r = hᵀθ + v, h = φ(s,a) − γ φ(s', a*) (Eq. 11–12n, item 6), the unknown noise variance R
//!   handled by a multiple-model bank over candidate R_j (Eq. 18–28; the exact collapsed form of
//!   makrl-mmae, item 22);
//! * after each update the RBF centres and widths take a restricted-gradient step (Eq. 30–38);
//! * the training action comes from the rule of [`makrl_core::ActionRule`]; the test action is
//!   greedy (Alg. 1 testing phase).
//!
//! Four complete presets, each overridable field by field through [`MakTdBuilder`]:
//! [`MakTdParams::faithful`] (every paper-faithful choice of ambiguities.md),
//! [`MakTdParams::principled`] (the posterior at the TD fixed point, posterior sampling),
//! [`MakTdParams::principled_lstd`] (its point estimate, recursive LSTD, with ε-greedy) and
//! [`MakTdParams::principled_kalman`] (the paper's Kalman filter with the principled choices). `docs/algorithms.md` maps every equation to the code.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

mod algorithm;
mod errors;
mod hyperparams;

pub use algorithm::{
    HEAD_REFIT_DIAGNOSTIC, HEAD_REFIT_FAILED_DIAGNOSTIC, MAX_PROCESS_NOISE, MakTd, QFunction,
    TORSO_STEP_SKIPPED_DIAGNOSTIC, TORSO_TD_LOSS_DIAGNOSTIC, ThetaEstimate,
};
pub use errors::TdError;
pub use hyperparams::{Estimator, MakTdBuilder, MakTdParams, TdLoss};
pub use makrl_core::{Terminal, Theta0};
pub use makrl_mmae::PosteriorNoise;
pub use makrl_rbf::{
    BlockFeatures, FeatureKind, FeatureMap, FourierConfig, RefitTarget, Slice, SliceKind, TorsoConfig,
};
