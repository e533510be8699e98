//! # makrl-kalman
//!
//! Gaussian / Kalman-filter algebra on [faer], in `f64`, for the learners of Salimibeni et al.
//! (Sensors 2022):
//!
//! * [`Gaussian`]: a Gaussian state (mean, covariance) with predict (identity-F fast path),
//!   the scalar-measurement update of MAK-TD's weights (paper Eq. 18–23, Joseph form Eq. 23 or
//!   the standard form), the general vector-measurement update, and the information quantities
//!   used for action selection (paper Eq. 39–40 and the D-optimal rule of ambiguities.md item 2 P);
//! * [`MatrixNormal`]: the exact Kronecker-structured filter for MAK-SR's successor matrix
//!   (paper Eq. Kronecker / SSpace, algorithms.md §1): Cov(vec M) = S ⊗ I_L, so one step is
//!   O(L²) instead of the O(L⁴)–O(L⁶) dense filter over vec(M);
//! * [`InstrumentalRls`]: recursive instrumental-variable least squares, the TD fixed point
//!   (recursive LSTD) as an alternative to the Kalman update's Bellman-residual solution;
//! * [`LstdPosterior`] and [`SandwichMeat`]: a posterior at the TD fixed point, the
//!   instrumental estimate with its sandwich covariance Σ = P C Pᵀ kept by rank-one updates,
//!   or built at once from the batch sums (`from_system`, `from_meat`, `from_parts`);
//! * [`DenseSrReference`]: that dense filter, H = gᵀ ⊗ I, for tests and benchmarks only.
//!
//! Hot paths write into buffers sized when the filter is built, so a step never allocates.
//! Non-finite inputs, a non-positive innovation variance or an asymmetric covariance are
//! [`KalmanError`]s, never a panic or a silent NaN.
//!
//! ```
//! use makrl_kalman::{CovarianceForm, Gaussian, ProcessNoise};
//! let mut g = Gaussian::isotropic(3, 10.0);
//! g.predict_identity(&ProcessNoise::Isotropic(1e-7)).unwrap();
//! let up = g.update_scalar(&[1.0, 0.0, 0.5], 2.0, 1.0, CovarianceForm::Joseph).unwrap();
//! let (k0, s) = (up.gain[0], up.innovation_variance);
//! assert!(s > 1.0);
//! assert!((g.mean()[0] - k0 * 2.0).abs() < 1e-12); // x = 0 + k e with e = 2
//! ```
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

mod dense_sr;
mod error;
mod gaussian;
mod instrumental;
pub mod kernels;
mod matrix_normal;
mod packed;
mod posterior;
mod validation;

pub use dense_sr::{DenseSrReference, kron_gt_identity};
pub use error::KalmanError;
pub use gaussian::{
    CovarianceForm, Gaussian, ProcessNoise, ScalarProjection, ScalarUpdate, Transition, VectorUpdate,
    gaussian_log_likelihood,
};
pub use instrumental::{InstrumentalRls, InstrumentalSr, IvSrUpdate, IvUpdate};
pub use matrix_normal::{MatrixNormal, SrProjection, SrUpdate};
pub use packed::PackedSym;
pub use posterior::{LstdPosterior, PosteriorStep, SandwichMeat, robust};

/// The largest process noise (q_θ, q_M) and SR transition scale a learner may have: 10⁶ (the
/// paper's are 10⁻⁷, 10⁻² and 1). A covariance grows by its process noise every step, and beyond
/// this it would pass makrl-core's bound on stored magnitudes within a run. The learners' checks
/// apply it when they are built and when they are loaded.
pub const MAX_PROCESS_NOISE: f64 = 1e6;

/// The per-step diagnostic a learner sets to 1 when its posterior skipped a step for a
/// non-positive denominator ([`PosteriorStep::Skipped`]).
pub const SKIPPED_STEP_DIAGNOSTIC: &str = "posterior_skipped_step";

/// Re-export of the faer version this crate is built on.
pub use faer;
