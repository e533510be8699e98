//! # makrl-mmae
//!
//! Multiple-model adaptive estimation (paper Eq. 24–28): M Kalman filters that share one prior
//! and differ only in the measurement-noise variance R_j, merged every step by moment matching.
//!
//! * [`ScalarBank`]: MAK-TD's bank for θ with a scalar measurement r = hᵀθ + v. The default
//!   [`Implementation::Collapsed`] is the exact single rank-one update of algorithms.md §4
//!   (θ̄ = θ⁻ + E_w[1/s]·P⁻h·e, P = P⁻ − (E_w[1/s] − e²V_w[1/s])·P⁻hhᵀP⁻), O(L²) instead of
//!   O(M·L²); [`Implementation::Explicit`] runs the M Joseph-form filters and mixes them.
//! * [`NoiseBank`]: the weights over the candidates alone, from innovations (the bank's
//!   estimate of the noise level, e.g. for the noise scale of a posterior's draws).
//! * [`WeightRule`]: the paper's Eq. 25 (no Gaussian normaliser; item 20 F), the per-step full
//!   likelihood, or recursive weights with a floor and IMM-style stickiness (item 21 P), all in
//!   the log domain with log-sum-exp.
//! * [`SrMergedBank`] / [`SrStaticBank`]: the successor-matrix variants on makrl-kalman's
//!   matrix-normal filter (algorithms.md §2, §3a with the Kronecker projection S′, §3b).
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

mod noise;
mod scalar;
mod sr;
mod weights;

/// The name under which a learner reports its bank's current weights
/// (makrl-core's `AgentLearner::named_vector`; the runner records them per episode).
pub const WEIGHTS_DIAGNOSTIC: &str = "mmae_weights";

pub use noise::{NoiseBank, NoiseEstimate, PosteriorNoise};
pub use scalar::{Implementation, MmaeError, MmaeUpdate, ScalarBank};
pub use sr::{SrMergedBank, SrMmaeUpdate, SrStaticBank};
pub use weights::{PAPER_R_CANDIDATES, WeightRule, Weights};
