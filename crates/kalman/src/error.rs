//! Typed numerical errors.

use thiserror::Error;

/// What went wrong in a filter operation. The filter state is left unchanged when an update
/// returns an error.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum KalmanError {
    /// An input had the wrong size.
    #[error("{what}: expected {expected}, got {got}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Received size.
        got: usize,
    },
    /// An input or a computed quantity was NaN or infinite.
    #[error("non-finite {what}")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
    },
    /// The innovation variance s = hᵀPh + r was not strictly positive (or not finite).
    #[error("innovation variance s = {s} is not positive")]
    NonPositiveInnovationVariance {
        /// The offending value.
        s: f64,
    },
    /// A measurement-noise variance was negative.
    #[error("measurement noise {what} = {value} is negative")]
    NegativeNoise {
        /// Which noise.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A covariance matrix is not symmetric to the tolerance.
    #[error("covariance {what} lost symmetry: |P[{row},{col}] - P[{col},{row}]| = {gap:e}")]
    Asymmetric {
        /// Which matrix.
        what: &'static str,
        /// Row of the worst pair.
        row: usize,
        /// Column of the worst pair.
        col: usize,
        /// The gap.
        gap: f64,
    },
    /// A matrix that must be positive definite is not (Cholesky failed).
    #[error("{what} is not positive definite")]
    NotPositiveDefinite {
        /// Which matrix.
        what: &'static str,
    },
    /// A linear system could not be solved: its matrix is singular to working precision (an LU
    /// pivot no larger than 2n·ε once each row is scaled to a largest entry in [1, 2)), or its
    /// inverse has an entry that is not finite or beyond ±[`makrl_core::MAX_MAGNITUDE`], the
    /// bound on stored magnitudes.
    #[error("{what} is singular to working precision")]
    Singular {
        /// Which matrix.
        what: &'static str,
    },
    /// A state assembled from parts breaks an invariant that a decoded state must meet
    /// ([`makrl_core::Validate`]); the inner error names the field.
    #[error("invalid state: {0}")]
    InvalidState(#[from] makrl_core::InvalidState),
}
