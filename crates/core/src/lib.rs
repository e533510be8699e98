//! # makrl-core
//!
//! The small vocabulary that every makrl learner and the experiment runner share:
//!
//! * [`Action`], [`ActionSpace`] and [`AgentSpec`]: what an agent can do and see;
//! * [`JointTransition`] / [`AgentTransition`]: one environment step seen by all agents or one;
//! * [`MultiAgentLearner`]: the interface the runner drives (act on every agent's local
//!   observation, learn from a joint transition, train vs test [`Mode`]);
//! * [`AgentLearner`] + [`Independent`]: independent per-agent learners (MAK-TD, MAK-SR, DQN,
//!   DDPG) become a [`MultiAgentLearner`] without extra code, while a joint learner with
//!   centralised critics (MADDPG) implements [`MultiAgentLearner`] directly;
//! * [`Lookahead`]: a one-step "what if" query on the environment, which the paper-faithful
//!   action rule of MAK-TD / MAK-SR needs (docs/ambiguities.md item 1), without the learner ever
//!   seeing the simulator type;
//! * [`ActionRule`] + [`Explorer`]: the training-action rules, written once over the
//!   [`ValueModel`] a learner implements;
//! * [`ParamError`], [`builder_setters!`], [`Terminal`], [`Theta0`]: what learners'
//!   hyper-parameters share;
//! * [`SeedTree`]: independent, reproducible RNG streams derived from
//!   (seed, repeat, agent, purpose) or any other path of labels;
//! * [`Validate`]: the checks a loader runs on a decoded learner state, with their shared
//!   helpers on [`FieldPath`] and the typed [`InvalidState`] naming the offending field.
//!
//! The crate has no numeric dependencies; it is meant to stay small.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

mod action;
mod error;
mod exploration;
mod learner;
mod seed;
mod support;
mod transition;
mod validate;

pub use action::{Action, ActionSpace, AgentSpec, ContinuousAction, MAX_CONTINUOUS_DIM};
pub use error::{LearnerError, LookaheadError};
pub use exploration::{ActionRule, Capabilities, Explorer, ValueModel, argmax_with_tie};
pub use learner::{
    ActContext, AgentLearner, FeatureUsage, Independent, Lookahead, Mode, MultiAgentLearner, NamedScalars, Peek,
    StepDiagnostics,
};
pub use seed::{MakrlRng, Purpose, SeedTree, standard_normal, stream_rng};
pub use support::{ParamCheck, ParamError, Terminal, Theta0, discrete_action};
pub use transition::{AgentTransition, JointTransition};
pub use validate::{
    FieldPath, InvalidState, MAX_COUNTER, MAX_MAGNITUDE, PSD_TOL, SYMMETRY_TOL, Validate, WEIGHT_SUM_TOL,
    validate as validate_state,
};
