//! Aggregate point estimates over tasks and runs (Agarwal et al. 2021, §4; rliable `metrics`).
//!
//! For `M` tasks where task `m` has runs `x_{m,1} … x_{m,N_m}` and per-task mean
//! `x̄_m = (1/N_m) Σ_n x_{m,n}`:
//!
//! * **mean** `= (1/M) Σ_m x̄_m` (rliable `aggregate_mean`);
//! * **median** `= median(x̄_1, …, x̄_M)` (rliable `aggregate_median`);
//! * **IQM** `= trim_mean({x_{m,n}}, 0.25)`, the interquartile mean of *all* runs pooled
//!   (rliable `aggregate_iqm` = `scipy.stats.trim_mean(scores, 0.25, axis=None)`, cutting
//!   `⌊N/4⌋` of the `N = Σ_m N_m` pooled scores from each end, see [`crate::stats`]);
//! * **optimality gap** at threshold `γ` `= γ − (1/M) Σ_m (1/N_m) Σ_n min(x_{m,n}, γ)`.
//!
//! rliable takes a `(runs × tasks)` matrix, so there `N_m = N` for every task and the optimality
//! gap `γ − mean(min(scores, γ))` over the whole matrix equals the task-weighted form above. With
//! unequal run counts makrl keeps *each task's weight at 1/M* for the mean, median, optimality
//! gap and the performance profiles, as in the paper's definitions; the IQM alone pools runs, so
//! a task's weight there is proportional to its run count (there is no per-task form of it).

use crate::{Scores, stats};

/// Mean over tasks of the per-task mean score (rliable `aggregate_mean`).
pub fn aggregate_mean(s: &Scores) -> f64 {
    s.task_means().sum::<f64>() / s.num_tasks() as f64
}

/// Median over tasks of the per-task mean score (rliable `aggregate_median`; the mean of the two
/// middle task means for an even task count).
pub fn aggregate_median(s: &Scores) -> f64 {
    stats::with_scratch(|buf| buf.extend(s.task_means()), stats::median_in_place)
}

/// Interquartile mean of all run scores pooled over tasks: `scipy.stats.trim_mean(all, 0.25)`,
/// which cuts `⌊N/4⌋` of the `N` pooled scores from each end (rliable `aggregate_iqm`).
pub fn aggregate_iqm(s: &Scores) -> f64 {
    stats::with_scratch(|buf| buf.extend(s.flat()), stats::iqm_in_place)
}

/// Optimality gap `γ − (1/M) Σ_m mean_n min(x_{m,n}, γ)`: how far, on average, the scores fall
/// short of the target `γ` (scores above `γ` count as `γ`). Equals rliable's
/// `aggregate_optimality_gap(scores, gamma)` (`γ − mean(min(scores, γ))` over the whole run ×
/// task matrix) when every task has the same run count; with unequal counts each task weighs
/// `1/M`. rliable's default `γ` is 1 (for human-normalised scores). A NaN `gamma` gives NaN.
pub fn optimality_gap(s: &Scores, gamma: f64) -> f64 {
    let clipped: f64 =
        s.tasks.iter().map(|runs| runs.iter().map(|&x| x.min(gamma)).sum::<f64>() / runs.len() as f64).sum();
    gamma - clipped / s.num_tasks() as f64
}

/// Min–max score normalisation `(score − random) / (best − random)`: 0 for the random policy's
/// score, 1 for the reference (best, e.g. human or expert) score; the usual
/// "human-normalised score" of Atari when `best` is the human score. Not clipped (scores beyond
/// the reference exceed 1, worse than random fall below 0). `best == random` divides by zero and
/// gives a non-finite value, which [`Scores::new`] then rejects.
pub fn score_normalise(score: f64, random: f64, best: f64) -> f64 {
    (score - random) / (best - random)
}

/// A scalar aggregate of [`Scores`], as a value (for tables and bootstrap loops).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Aggregate {
    /// [`aggregate_mean`].
    Mean,
    /// [`aggregate_median`].
    Median,
    /// [`aggregate_iqm`].
    Iqm,
    /// [`optimality_gap`] at threshold `gamma` (lower is better).
    OptimalityGap {
        /// The target score (rliable's default: 1).
        gamma: f64,
    },
}

impl Aggregate {
    /// rliable's four aggregates, with the optimality gap at its default `γ = 1`.
    pub const RLIABLE: [Aggregate; 4] =
        [Aggregate::Median, Aggregate::Iqm, Aggregate::Mean, Aggregate::OptimalityGap { gamma: 1.0 }];

    /// Computes the aggregate.
    pub fn compute(self, s: &Scores) -> f64 {
        match self {
            Aggregate::Mean => aggregate_mean(s),
            Aggregate::Median => aggregate_median(s),
            Aggregate::Iqm => aggregate_iqm(s),
            Aggregate::OptimalityGap { gamma } => optimality_gap(s, gamma),
        }
    }

    /// A short name: `"mean"`, `"median"`, `"iqm"` or `"optimality_gap"`.
    pub fn name(self) -> &'static str {
        match self {
            Aggregate::Mean => "mean",
            Aggregate::Median => "median",
            Aggregate::Iqm => "iqm",
            Aggregate::OptimalityGap { .. } => "optimality_gap",
        }
    }

    /// Whether a larger value is better (false only for the optimality gap).
    pub fn higher_is_better(self) -> bool {
        !matches!(self, Aggregate::OptimalityGap { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: Vec<Vec<f64>>) -> Scores {
        Scores::new(v).unwrap()
    }

    #[test]
    fn task_weighting_with_unequal_runs() {
        let x = s(vec![vec![0.0, 0.0, 0.0, 3.0], vec![1.0]]);
        assert_eq!(aggregate_mean(&x), (0.75 + 1.0) / 2.0);
        assert_eq!(aggregate_median(&x), (0.75 + 1.0) / 2.0);
        // pooled: [0, 0, 0, 3, 1], ⌊5/4⌋ = 1 cut each end → mean(0, 0, 1)
        assert_eq!(aggregate_iqm(&x), 1.0 / 3.0);
        // clipped at 1: task means 0.25 and 1 → gap 1 − 0.625
        assert_eq!(optimality_gap(&x, 1.0), 0.375);
    }

    #[test]
    fn median_of_task_means() {
        let x = s(vec![vec![1.0, 3.0], vec![10.0], vec![-4.0, 0.0], vec![5.0]]);
        // task means 2, 10, −2, 5 → median (2 + 5)/2
        assert_eq!(aggregate_median(&x), 3.5);
        assert_eq!(Aggregate::Median.compute(&x), 3.5);
    }

    #[test]
    fn optimality_gap_closed_form() {
        let x = s(vec![vec![2.0, 0.5], vec![-1.0, 1.0]]);
        // clipped: [1, 0.5], [−1, 1] → means 0.75, 0 → 1 − 0.375
        assert_eq!(optimality_gap(&x, 1.0), 0.625);
        assert_eq!(optimality_gap(&x, 10.0), 10.0 - 0.625);
        assert!(optimality_gap(&x, f64::NAN).is_nan());
    }

    #[test]
    fn normalise() {
        assert_eq!(score_normalise(5.0, 0.0, 10.0), 0.5);
        assert_eq!(score_normalise(-10.0, -10.0, 30.0), 0.0);
        assert_eq!(score_normalise(50.0, -10.0, 30.0), 1.5);
        assert!(!score_normalise(1.0, 2.0, 2.0).is_finite());
    }

    #[test]
    fn names() {
        let names: Vec<_> = Aggregate::RLIABLE.iter().map(|a| a.name()).collect();
        assert_eq!(names, ["median", "iqm", "mean", "optimality_gap"]);
        assert!(!Aggregate::OptimalityGap { gamma: 1.0 }.higher_is_better());
        assert!(Aggregate::Iqm.higher_is_better());
    }
}
