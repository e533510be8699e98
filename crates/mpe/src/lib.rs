//! # makrl-mpe
//!
//! The Multi-Agent Particle Environments (Lowe et al. 2017; Mordatch & Abbeel 2018) in Rust:
//!
//! * bit-faithful to **mpe2 1.1.1 / PettingZoo 1.24.3** ([`Core::Modern`]) and to the
//!   **original openai core** with the guided tag scenarios the MAK-TD / MAK-SR paper ran
//!   ([`Core::Legacy`]): same operation order, contact force for every colliding pair every
//!   step, f64 state, f32 observations at the boundary;
//! * **seed parity**: `reset(Some(seed))` reproduces the reference package's initial state bit
//!   for bit (numpy SeedSequence → PCG64, or the legacy MT19937);
//! * the PettingZoo Parallel shape: names, observation sizes, `reset`, `step`, `max_cycles`
//!   truncation, `state()`, exact state setting, cheap `Clone` for one-step lookahead;
//! * no allocation per step; SVG rendering of a state or an episode.
//!
//! ```
//! use makrl_mpe::{Env, EnvConfig, MpeAction, Scenario};
//! let mut env = Env::new(EnvConfig::mpe2(Scenario::simple_spread(3))).unwrap();
//! env.reset(Some(0));
//! let out = env.step(&[MpeAction::Discrete(1), MpeAction::Discrete(2), MpeAction::Discrete(0)]).unwrap();
//! assert_eq!(out.observations[0].len(), 18);
//! ```
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

mod env;
pub mod render;
pub mod rng;
mod scenario;
mod vec_env;
mod world;

pub use env::{
    ActionSpace, BoxAction, Core, DoneRule, Env, EnvConfig, EnvState, MAX_ACTION_DIM, MpeAction, MpeError, StepOutput,
};
pub use scenario::{BenchmarkData, GuidedVariant, MAX_ENTITIES, ObsPart, ObsSegment, RewardVariant, Scenario};
pub use vec_env::{
    DEFAULT_KEEP_AWAKE, MAX_ENVS, MAX_THREADS, PARALLEL_MIN_ENVS, VecActions, VecEnv, VecEnvError, VecEnvState,
};
pub use world::{AgentBody, EntityState, Integrator, LandmarkBody, Physics, World, WorldState, dist};
