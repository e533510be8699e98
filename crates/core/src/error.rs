//! Error types shared by learners and the runner.

use thiserror::Error;

/// Why a lookahead query failed.
#[derive(Debug, Error)]
pub enum LookaheadError {
    /// The environment cannot simulate the requested step (e.g. the episode is over).
    #[error("lookahead unavailable: {0}")]
    Unavailable(String),
    /// The environment rejected the simulated step.
    #[error("lookahead step failed: {0}")]
    Step(String),
}

/// Why a learner could not act or learn.
#[derive(Debug, Error)]
pub enum LearnerError {
    /// A vector or count had the wrong size.
    #[error("{what}: expected length {expected}, got {got}")]
    Dimension {
        /// What was measured.
        what: &'static str,
        /// The size the learner was built for.
        expected: usize,
        /// The size it received.
        got: usize,
    },
    /// A non-finite number reached the learner or was produced by it.
    #[error("non-finite value{}: {what}", agent.map(|a| format!(" (agent {a})")).unwrap_or_default())]
    NonFinite {
        /// The agent concerned, if known.
        agent: Option<usize>,
        /// What was non-finite.
        what: String,
    },
    /// An action outside the agent's action space.
    #[error("invalid action: {reason}")]
    InvalidAction {
        /// Why it is invalid.
        reason: String,
    },
    /// A hyper-parameter is invalid; names the learner and the field.
    #[error(transparent)]
    Param(#[from] crate::ParamError),
    /// The learner's configuration needs something the caller did not provide.
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// A lookahead query failed.
    #[error(transparent)]
    Lookahead(#[from] LookaheadError),
    /// Numerical trouble inside a learner (e.g. a non-positive innovation variance).
    #[error("numerical failure{}: {source}", agent.map(|a| format!(" in agent {a}")).unwrap_or_default())]
    Numerical {
        /// The agent concerned, if known.
        agent: Option<usize>,
        /// The underlying error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl LearnerError {
    /// Wrap a numerical error from a lower-level crate.
    pub fn numerical(agent: Option<usize>, source: impl std::error::Error + Send + Sync + 'static) -> Self {
        LearnerError::Numerical { agent, source: Box::new(source) }
    }

    /// Attach an agent index to an error that does not have one yet.
    pub fn for_agent(self, agent: usize) -> Self {
        match self {
            LearnerError::NonFinite { agent: None, what } => LearnerError::NonFinite { agent: Some(agent), what },
            LearnerError::Numerical { agent: None, source } => LearnerError::Numerical { agent: Some(agent), source },
            other => other,
        }
    }
}
