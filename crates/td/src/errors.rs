//! Errors of MAK-TD.

use thiserror::Error;

/// A parameter of MAK-TD is invalid, or a numerical step failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TdError {
    /// A hyper-parameter is out of range; the message names it.
    #[error(transparent)]
    Param(#[from] makrl_core::ParamError),
    /// The RBF features could not be built or evaluated.
    #[error(transparent)]
    Rbf(#[from] makrl_rbf::RbfError),
    /// The weight filter failed (non-finite input, non-positive innovation variance, ...).
    #[error(transparent)]
    Mmae(#[from] makrl_mmae::MmaeError),
    /// The weight filter failed.
    #[error(transparent)]
    Kalman(#[from] makrl_kalman::KalmanError),
}
