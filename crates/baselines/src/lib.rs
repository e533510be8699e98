//! # makrl-baselines
//!
//! The deep-RL baselines the paper compares MAK-TD / MAK-SR with, on a small MLP written on
//! faer ([`mlp`]): for now **DQN** ([`Dqn`]), independent per agent, with the `paper-lineage`
//! preset. DDPG and MADDPG are still to come (see the project's issues).
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

mod dqn;
pub mod mlp;
pub mod replay;

pub use dqn::{Dqn, DqnParams, TdLossKind};
