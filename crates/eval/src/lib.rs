//! # makrl-eval: rliable-grade evaluation statistics
//!
//! Point estimates and confidence intervals for comparing reinforcement-learning algorithms
//! over a few runs on a few tasks, following Agarwal, Schwarzer, Castro, Courville & Bellemare,
//! *Deep Reinforcement Learning at the Edge of the Statistical Precipice* (NeurIPS 2021), and
//! matching their library **rliable 1.2.0** number for number (`tests/rliable_golden.rs` checks
//! every point estimate against rliable to 1e-9). The crate stands alone: it depends on `rand`,
//! `rand_pcg` and `thiserror` only.
//!
//! ## Data
//!
//! [`Scores`] holds one algorithm's scores task-major: `tasks()[m][n]` is run `n` on task `m`
//! (`M ≥ 1` tasks, task `m` with `N_m ≥ 1` runs, all finite; rliable's `(runs × tasks)` matrix
//! transposed). Scores from different tasks are usually first put on one scale with
//! [`score_normalise`] `(s − random)/(best − random)`. Run counts may differ between tasks;
//! rliable requires them equal, and then every estimator here is exactly rliable's.
//!
//! ## Estimators (with `x̄_m` the mean of task `m`'s runs)
//!
//! | function | definition | rliable |
//! |---|---|---|
//! | [`aggregate_mean`] | `(1/M) Σ_m x̄_m` | `metrics.aggregate_mean` |
//! | [`aggregate_median`] | `median_m x̄_m` | `metrics.aggregate_median` |
//! | [`aggregate_iqm`] | interquartile mean of all pooled runs: `⌊N/4⌋` cut from each end (`N = Σ N_m`) | `metrics.aggregate_iqm` (`scipy.stats.trim_mean(·, 0.25)`) |
//! | [`optimality_gap`] | `γ − (1/M) Σ_m mean_n min(x_{m,n}, γ)` | `metrics.aggregate_optimality_gap` (default `γ = 1`) |
//! | [`probability_of_improvement`] | `(1/M) Σ_m U_m/(N_m K_m)`, Mann–Whitney `U`, ties ½, identical arrays ½ | `metrics.probability_of_improvement` |
//! | [`performance_profile`] | run-score distribution `(1/M) Σ_m (1/N_m) #{x_{m,n} > τ}` | `library.score_distributions` |
//! | [`performance_profile_mean_scores`] | `(1/M) #{m : x̄_m > τ}` | `library.average_score_distributions` |
//!
//! The IQM is the paper's recommended aggregate: robust to outlier runs and tasks like the median,
//! yet using half of all runs and so far less variable. The optimality gap measures how far the
//! scores fall short of a target `γ` (lower is better). The probability of improvement is the
//! chance that a random run of `X` beats a random run of `Y` on a random task. A performance
//! profile is the tail `P(score > τ)`: one curve replaces a table of aggregates. The module docs
//! of [`aggregate`], [`compare`], [`profile`] and [`stats`] give the formulas in full, including
//! how tasks with unequal run counts are weighed (each task `1/M`, except the pooled IQM).
//!
//! ## Interval estimates
//!
//! [`Bootstrap`] computes **stratified bootstrap** percentile intervals: each replication redraws
//! every task's runs with replacement, within the task (optionally also the tasks themselves,
//! [`Bootstrap::task_bootstrap`]); the interval is the `(1 − c)/2` and `(1 + c)/2` percentiles
//! (numpy's linear interpolation) of the statistic over the replications, around the statistic
//! on the original data. Defaults as rliable: 50 000 replications for aggregates
//! ([`Bootstrap::aggregates`]), 2 000 for the probability of improvement and profile bands
//! ([`Bootstrap::comparisons`]), 95 % confidence. The stream is a seeded `Pcg64`, so results are
//! reproducible, but they differ from rliable's numpy stream by Monte-Carlo error only; see
//! [`bootstrap`] for the resampling scheme and its draw order.
//!
//! ```
//! use makrl_eval::{Aggregate, Bootstrap, Scores, aggregate_iqm, probability_of_improvement};
//!
//! let x = Scores::new(vec![vec![0.9, 1.1, 0.7, 1.3], vec![0.2, 0.4, 0.3, 0.1]])?;
//! let y = Scores::new(vec![vec![0.5, 0.6, 0.8, 0.4], vec![0.1, 0.0, 0.2, 0.3]])?;
//! assert_eq!(aggregate_iqm(&x), Aggregate::Iqm.compute(&x));
//! let iqm = Bootstrap::aggregates(0).interval(&x, aggregate_iqm)?;
//! assert!(iqm.lower <= iqm.point && iqm.point <= iqm.upper);
//! let poi = Bootstrap::comparisons(0).probability_of_improvement(&x, &y)?;
//! assert_eq!(poi.point, probability_of_improvement(&x, &y)?);
//! # Ok::<(), makrl_eval::EvalError>(())
//! ```
//!
//! ## Errors
//!
//! Nothing here panics on user input: bad input returns an [`EvalError`] (no tasks, a task without
//! runs, a NaN or infinite score, different task counts where tasks are paired, `reps == 0`, a
//! confidence outside `(0, 1)`, a statistic returning a non-finite value). The plain-slice helpers
//! [`mean`], [`median`], [`iqm`] and [`percentile`] return NaN for an empty slice, as numpy does.

pub mod aggregate;
pub mod bootstrap;
pub mod compare;
mod error;
pub mod profile;
mod scores;
pub mod stats;

pub use aggregate::{Aggregate, aggregate_iqm, aggregate_mean, aggregate_median, optimality_gap, score_normalise};
pub use bootstrap::{Bootstrap, Interval};
pub use compare::probability_of_improvement;
pub use error::EvalError;
pub use profile::{performance_profile, performance_profile_mean_scores};
pub use scores::Scores;
pub use stats::{iqm, mean, median, percentile};
