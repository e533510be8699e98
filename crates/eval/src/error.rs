//! The crate's error type.

use thiserror::Error;

/// What can go wrong when building [`Scores`](crate::Scores) or computing a statistic from them.
///
/// Every function that takes user input and can fail returns this instead of panicking.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum EvalError {
    /// No task at all was given: statistics need at least one task.
    #[error("no tasks: scores need at least one task")]
    NoTasks,
    /// A task has no runs.
    #[error("task {task} has no runs")]
    EmptyTask {
        /// Index of the empty task.
        task: usize,
    },
    /// A score is NaN or infinite.
    #[error("score {value} of task {task}, run {run} is not finite")]
    NonFiniteScore {
        /// Index of the task.
        task: usize,
        /// Index of the run within the task.
        run: usize,
        /// The offending value.
        value: f64,
    },
    /// Two score sets that must describe the same tasks have different task counts.
    #[error("task counts differ: {left} tasks vs {right} tasks")]
    TaskCountMismatch {
        /// Task count of the first (`x`) score set.
        left: usize,
        /// Task count of the second (`y`) score set.
        right: usize,
    },
    /// A bootstrap was asked for zero replications.
    #[error("a bootstrap needs at least one replication (reps = 0)")]
    ZeroReps,
    /// The confidence level is not strictly between 0 and 1 (or is NaN).
    #[error("confidence level {0} is not in the open interval (0, 1)")]
    InvalidConfidence(f64),
    /// The statistic returned NaN or an infinity, on the original data (`replication` is `None`)
    /// or on a bootstrap replication.
    #[error("the statistic returned the non-finite value {value} (bootstrap replication {replication:?})")]
    NonFiniteStatistic {
        /// The value returned.
        value: f64,
        /// `None` for the original data, else the 0-based replication index.
        replication: Option<usize>,
    },
}
