//! # makrl-rbf
//!
//! The adaptive features of MAK-TD and MAK-SR (paper Eq. 28n–38, algorithms.md §7):
//!
//! * [`RbfBank`]: N_b Gaussian RBFs φ_n(s) = exp(−½ (s−μ_n)ᵀ Σ_n⁻¹ (s−μ_n)) over a
//!   d-dimensional observation (paper Eq. 29), full SPD covariances through a Cholesky factor
//!   or a diagonal option, optional per-dimension input scaling (ambiguities.md item 19);
//! * [`RbfConfig`]: random centres (the paper) or an additive grid of 2-D RBFs
//!   ([`Layout::AdditiveGrid`], an extension that lets the learners resolve the arena boundary
//!   and contact in MPE);
//! * [`Features`]: the state-action layout of Eq. 30n with a bias per action block,
//!   L = D·(N_b + 1) (paper: 5 × 10 = 50), blocks in action-index order (items 17, 18), with
//!   RBF parameters shared across actions (default) or per action (item 14), and block-sparse
//!   evaluation so that φ(s,a)ᵀθ costs O(N_b);
//! * exact gradients of the reward loss (φᵀθ − r)² and of the TD loss (r − hᵀθ)², semi- or
//!   full gradient ([`Features::reward_loss_gradient`], [`Features::td_loss_gradient`]);
//! * restricted gradient descent ([`rgd_step`]) in the paper's literal reading
//!   ([`RgdMode::Paper`], items 11 F, 12 F, 13 F) and the principled one
//!   ([`RgdMode::Principled`], items 11 P, 12 P, 13 P);
//! * [`TdBlocks`], [`BlockCache`]: the two non-zero blocks of a TD feature difference and every
//!   action's block at one observation, so learners never index blocks themselves;
//! * [`AliveTracker`]: which RBFs were non-negligible at the states an episode visited;
//! * [`FourierBasis`]: a fixed Fourier cosine basis over the observation's 2-D slices with
//!   order-1 couplings between slices (Konidaris et al. 2011), an alternative to the RBFs;
//! * [`BlockFeatures`], [`FeatureMap`]: the block layout every map shares, and the enum of the
//!   maps a learner can hold;
//! * [`TorsoFeatures`], [`TorsoTrainer`]: learnt features, a small ReLU network's last hidden
//!   layer, and its training beside the head;
//! * [`BlockGrams`]: the sums a batch refit of the LSTD head reads from stored transitions,
//!   accumulated block by block.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

mod bank;
mod blocks;
mod config;
mod features;
mod fourier;
mod grams;
mod map;
mod rgd;
mod torso;
mod usage;

pub use bank::{CovarianceKind, MAX_DIM, RbfBank, RbfError, cholesky};
pub use blocks::{BlockCache, TdBlocks};
pub use config::{FLAT_VARIANCE_FACTOR, Layout, MAX_FEATURES, MAX_GRID_RBFS, OffsetSet, RbfConfig, WidthInit};
pub use features::{Features, GradTerm, RbfGradient, Sharing, SparseFeature, td_feature_sq_norm};
pub use fourier::{
    FourierBasis, FourierConfig, FourierPairs, MAX_FOURIER_ORDER, MAX_TERM_DIMS, Slice, SliceKind, Term,
};
pub use grams::{BlockGrams, GramTransition, weighted_gram};
pub use map::{BlockFeatures, FeatureKind, FeatureMap};
pub use rgd::{MAX_RGD_RATE, PaperCoefficient, RgdMode, RgdParams, RgdReport, rgd_step};
pub use torso::{
    MAX_TORSO_GRAD_NORM, MAX_TORSO_LAYERS, MAX_TORSO_WIDTH, RefitBatch, RefitTarget, StoredTransition, TorsoConfig,
    TorsoFeatures, TorsoStep, TorsoTrainer,
};
pub use usage::AliveTracker;
