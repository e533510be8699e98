//! The input type: the scores of one algorithm, task by task.

use crate::EvalError;

/// Scores of one algorithm: per task, the scores of its runs (task-major).
///
/// `tasks()[m][n]` is the score of run `n` on task `m`: the transpose of rliable's
/// `(num_runs, num_tasks)` matrix. Tasks may have different run counts (rliable needs equal
/// ones); see each estimator for how it then weighs runs and tasks. A value always holds at
/// least one task, every task at least one run, and every score is finite.
#[derive(Clone, Debug, PartialEq)]
pub struct Scores {
    pub(crate) tasks: Vec<Vec<f64>>,
}

impl Scores {
    /// Builds scores from one `Vec` of run scores per task.
    ///
    /// # Errors
    /// [`EvalError::NoTasks`] for an empty outer `Vec`, [`EvalError::EmptyTask`] for a task
    /// without runs, [`EvalError::NonFiniteScore`] for a NaN or infinite score.
    pub fn new(per_task: Vec<Vec<f64>>) -> Result<Self, EvalError> {
        if per_task.is_empty() {
            return Err(EvalError::NoTasks);
        }
        for (task, runs) in per_task.iter().enumerate() {
            if runs.is_empty() {
                return Err(EvalError::EmptyTask { task });
            }
            if let Some((run, &value)) = runs.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(EvalError::NonFiniteScore { task, run, value });
            }
        }
        Ok(Self { tasks: per_task })
    }

    /// Builds scores of a single task from its runs.
    ///
    /// # Errors
    /// As [`Scores::new`]: [`EvalError::EmptyTask`] for no runs, [`EvalError::NonFiniteScore`].
    pub fn single_task(runs: Vec<f64>) -> Result<Self, EvalError> {
        Self::new(vec![runs])
    }

    /// The run scores, one slice per task.
    pub fn tasks(&self) -> &[Vec<f64>] {
        &self.tasks
    }

    /// Number of tasks (at least 1).
    pub fn num_tasks(&self) -> usize {
        self.tasks.len()
    }

    /// Number of runs summed over all tasks (at least 1).
    pub fn total_runs(&self) -> usize {
        self.tasks.iter().map(Vec::len).sum()
    }

    /// Gives the per-task run scores back.
    pub fn into_tasks(self) -> Vec<Vec<f64>> {
        self.tasks
    }

    /// Every score, task after task.
    pub(crate) fn flat(&self) -> impl Iterator<Item = f64> + '_ {
        self.tasks.iter().flatten().copied()
    }

    /// The mean of each task's runs, in task order.
    pub(crate) fn task_means(&self) -> impl Iterator<Item = f64> + '_ {
        self.tasks.iter().map(|runs| crate::stats::mean(runs))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_input() {
        assert_eq!(Scores::new(vec![]), Err(EvalError::NoTasks));
        assert_eq!(Scores::new(vec![vec![1.0], vec![]]), Err(EvalError::EmptyTask { task: 1 }));
        assert_eq!(Scores::single_task(vec![]), Err(EvalError::EmptyTask { task: 0 }));
        assert_eq!(
            Scores::new(vec![vec![1.0], vec![2.0, f64::INFINITY]]),
            Err(EvalError::NonFiniteScore { task: 1, run: 1, value: f64::INFINITY })
        );
        let nan = Scores::single_task(vec![0.0, 1.0, f64::NAN]).unwrap_err();
        assert!(matches!(nan, EvalError::NonFiniteScore { task: 0, run: 2, value } if value.is_nan()));
        assert!(nan.to_string().contains("not finite"));
    }

    #[test]
    fn accessors() {
        let s = Scores::new(vec![vec![1.0, 2.0], vec![3.0]]).unwrap();
        assert_eq!(s.num_tasks(), 2);
        assert_eq!(s.total_runs(), 3);
        assert_eq!(s.tasks()[1], [3.0]);
        assert_eq!(Scores::single_task(vec![4.0]).unwrap().num_tasks(), 1);
        assert_eq!(s.into_tasks(), vec![vec![1.0, 2.0], vec![3.0]]);
    }
}
