//! # makrl-baselines
//!
//! The deep-RL baselines the paper compares MAK-TD / MAK-SR with, on makrl-nn's small MLP
//! written on faer ([`mlp`]) and its replay memory ([`replay`]): for now **DQN** ([`Dqn`]),
//! independent per agent, with the `paper-lineage` preset, and **DDPG** ([`Ddpg`]), independent
//! per agent, over real action vectors with OU or Gaussian noise, and **MADDPG** ([`Maddpg`])
//! with centralised critics and tanh or Gumbel-softmax actors. Presets, for all three: `paper_lineage()` (the code the paper's
//! baselines came from) and `openai_maddpg()` (the MADDPG paper's defaults).
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

mod actor_critic;
mod ddpg;
mod dqn;
mod maddpg;
pub mod noise;

/// The network and the replay memory the learners are built on, from makrl-nn (re-exported so
/// that `makrl_baselines::mlp` and `makrl_baselines::replay` name them here too).
pub use makrl_nn::{mlp, replay};

/// The name of the actor loss in a step's named diagnostics (DDPG, MADDPG).
pub const ACTOR_LOSS: &str = "actor_loss";

pub use ddpg::{Ddpg, DdpgParams};
pub use dqn::{Dqn, DqnParams, TdLossKind};
pub use maddpg::{ActorOutput, Maddpg, MaddpgParams};
pub use noise::{Noise, NoiseKind};
