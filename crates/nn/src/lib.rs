//! # makrl-nn
//!
//! The neural-network pieces of makrl's learners, below every learner crate: a small
//! multi-layer perceptron with hand-written backpropagation and Adam on faer ([`mlp`]), generic
//! over f32 and f64 and gradient-checked against central finite differences, and the
//! fixed-capacity replay memory with seeded uniform sampling ([`replay`]), with the parameter
//! checks the replay learners share. Both save and load through makrl-snapshot and check a
//! decoded state with [`makrl_core::Validate`].
//!
//! The network learners (DQN, DDPG, MADDPG) are in makrl-baselines, which re-exports both
//! modules under its own name.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod mlp;
pub mod replay;
