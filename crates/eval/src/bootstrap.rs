//! Stratified-bootstrap percentile confidence intervals (Agarwal et al. 2021, §3; rliable
//! `StratifiedBootstrap`, `StratifiedIndependentBootstrap`, `get_interval_estimates`).
//!
//! **Resampling.** One bootstrap replication of [`Scores`] with tasks `1…M` and `N_m` runs on task
//! `m` redraws, *independently within each task*, `N_m` runs with replacement from that task's
//! runs (the stratified bootstrap: the task set is fixed, the runs are the random part). With
//! [`Bootstrap::task_bootstrap`] the tasks are resampled too: each of the `M` task slots first
//! draws a task uniformly with replacement, then `N` runs of that task with replacement
//! (rliable's `task_bootstrap=True`, which estimates the variability over a population of tasks).
//! For two algorithms ([`Bootstrap::interval_pair`], used for the probability of improvement) `x`
//! and `y` are resampled independently of each other, each stratified by task (rliable's
//! `StratifiedIndependentBootstrap`); with `task_bootstrap` one task draw is shared by `x` and `y`
//! (a paired task resample, which rliable does not offer).
//!
//! **Interval.** With `B = reps` replications `θ*₁ … θ*_B` of the statistic and confidence `c`,
//! the percentile interval is `[Q(α), Q(1 − α)]` with `α = (1 − c)/2` and `Q` numpy's linear
//! percentile of the replications (arch's `conf_int(method="percentile")`, which rliable calls);
//! the point estimate is the statistic on the original data.
//!
//! **Defaults** (rliable 1.2.0): `B = 50 000` for aggregate intervals
//! ([`Bootstrap::aggregates`], `get_interval_estimates(reps=50000)`), `B = 2 000` for
//! performance-profile bands (`create_performance_profile(reps=2000)`) and, following rliable's
//! examples, the probability of improvement ([`Bootstrap::comparisons`]); `c = 0.95`, no task
//! bootstrap.
//!
//! **Randomness.** A [`rand_pcg::Pcg64`] seeded with `seed_from_u64(seed)`; the draw order is:
//! per replication, the `M` task draws (if `task_bootstrap`), then the run draws task by task
//! (for a pair: `x`'s, then `y`'s). The results are therefore deterministic for a seed, but the
//! numbers differ from rliable's numpy stream: only the Monte-Carlo error separates the two.
//! The loop allocates nothing per replication: the resample buffers and the replication matrix
//! are allocated once, and the built-in statistics use a reused per-thread scratch buffer.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

use crate::{EvalError, Scores, compare, profile, stats};

/// A point estimate with its confidence interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// The statistic on the original data.
    pub point: f64,
    /// Lower end: the `(1 − c)/2` percentile of the bootstrap distribution.
    pub lower: f64,
    /// Upper end: the `(1 + c)/2` percentile of the bootstrap distribution.
    pub upper: f64,
}

impl Interval {
    /// `upper − lower`.
    pub fn width(&self) -> f64 {
        self.upper - self.lower
    }

    /// Whether `lower ≤ value ≤ upper`.
    pub fn contains(&self, value: f64) -> bool {
        self.lower <= value && value <= self.upper
    }
}

/// Settings of a stratified percentile bootstrap (see the [module docs](self) for the maths).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bootstrap {
    /// Number of bootstrap replications `B` (at least 1).
    pub reps: usize,
    /// Confidence level `c`, strictly between 0 and 1 (0.95 for 95 % intervals).
    pub confidence: f64,
    /// Seed of the `Pcg64` stream.
    pub seed: u64,
    /// Also resample tasks (with replacement), not only runs within each task.
    pub task_bootstrap: bool,
}

impl Bootstrap {
    /// rliable's default replication count for aggregate intervals (`get_interval_estimates`).
    pub const AGGREGATE_REPS: usize = 50_000;
    /// rliable's replication count for performance-profile bands (`create_performance_profile`)
    /// and, in its examples, probability-of-improvement intervals.
    pub const PROFILE_REPS: usize = 2_000;
    /// rliable's default confidence level.
    pub const CONFIDENCE: f64 = 0.95;

    /// rliable's aggregate-interval defaults: 50 000 replications, 95 %, runs only.
    pub fn aggregates(seed: u64) -> Self {
        Self { reps: Self::AGGREGATE_REPS, confidence: Self::CONFIDENCE, seed, task_bootstrap: false }
    }

    /// rliable's defaults for probability of improvement and profiles: 2 000 replications, 95 %.
    pub fn comparisons(seed: u64) -> Self {
        Self { reps: Self::PROFILE_REPS, confidence: Self::CONFIDENCE, seed, task_bootstrap: false }
    }

    /// The same settings with [`Bootstrap::task_bootstrap`] set to `on`.
    pub fn with_task_bootstrap(self, on: bool) -> Self {
        Self { task_bootstrap: on, ..self }
    }

    /// Percentile interval of a scalar statistic of one algorithm's scores, stratified by task
    /// (and over tasks too if `task_bootstrap`).
    ///
    /// # Errors
    /// [`EvalError::ZeroReps`], [`EvalError::InvalidConfidence`], or
    /// [`EvalError::NonFiniteStatistic`] if `stat` returns NaN or an infinity.
    pub fn interval(&self, s: &Scores, mut stat: impl FnMut(&Scores) -> f64) -> Result<Interval, EvalError> {
        let out = self.interval_vec(s, 1, |r, out| out[0] = stat(r))?;
        Ok(out[0])
    }

    /// Percentile intervals of a vector-valued statistic: `stat(scores, out)` writes `len` values
    /// into `out`; one interval per component, from the same replications.
    ///
    /// # Errors
    /// As [`Bootstrap::interval`].
    pub fn interval_vec(
        &self,
        s: &Scores,
        len: usize,
        mut stat: impl FnMut(&Scores, &mut [f64]),
    ) -> Result<Vec<Interval>, EvalError> {
        self.validate()?;
        let mut point = vec![0.0; len];
        stat(s, &mut point);
        let mut buf = buffer_like(s, self.task_bootstrap);
        let mut choice = vec![0; s.num_tasks()];
        let task_bootstrap = self.task_bootstrap;
        self.percentile_intervals(point, |rng, out| {
            let tasks = task_bootstrap.then(|| {
                draw_tasks(rng, s.num_tasks(), &mut choice);
                &choice[..]
            });
            resample(rng, s, tasks, &mut buf);
            stat(&buf, out);
        })
    }

    /// Percentile interval of a statistic of two algorithms' scores, `x` and `y` resampled
    /// independently, each stratified by task (rliable's `StratifiedIndependentBootstrap`). With
    /// `task_bootstrap` the tasks are resampled too, with one task draw shared by `x` and `y`.
    ///
    /// # Errors
    /// As [`Bootstrap::interval`]; [`EvalError::TaskCountMismatch`] if `task_bootstrap` is set and
    /// `x` and `y` have different task counts.
    pub fn interval_pair(
        &self,
        x: &Scores,
        y: &Scores,
        mut stat: impl FnMut(&Scores, &Scores) -> f64,
    ) -> Result<Interval, EvalError> {
        self.validate()?;
        if self.task_bootstrap && x.num_tasks() != y.num_tasks() {
            return Err(EvalError::TaskCountMismatch { left: x.num_tasks(), right: y.num_tasks() });
        }
        let point = vec![stat(x, y)];
        let mut bx = buffer_like(x, self.task_bootstrap);
        let mut by = buffer_like(y, self.task_bootstrap);
        let mut choice = vec![0; x.num_tasks()];
        let task_bootstrap = self.task_bootstrap;
        let out = self.percentile_intervals(point, |rng, out| {
            let tasks = task_bootstrap.then(|| {
                draw_tasks(rng, x.num_tasks(), &mut choice);
                &choice[..]
            });
            resample(rng, x, tasks, &mut bx);
            resample(rng, y, tasks, &mut by);
            out[0] = stat(&bx, &by);
        })?;
        Ok(out[0])
    }

    /// Interval of the [probability of improvement](crate::probability_of_improvement) `P(X > Y)`
    /// (independent stratified resampling of `x` and `y`, as [`Bootstrap::interval_pair`]).
    ///
    /// # Errors
    /// [`EvalError::TaskCountMismatch`] for different task counts; as [`Bootstrap::interval`].
    pub fn probability_of_improvement(&self, x: &Scores, y: &Scores) -> Result<Interval, EvalError> {
        if x.num_tasks() != y.num_tasks() {
            return Err(EvalError::TaskCountMismatch { left: x.num_tasks(), right: y.num_tasks() });
        }
        self.interval_pair(x, y, compare::poi_unchecked)
    }

    /// Pointwise bands of the run-score [performance profile](crate::performance_profile) at each
    /// `τ` (rliable's `create_performance_profile` default).
    ///
    /// # Errors
    /// As [`Bootstrap::interval`] ([`EvalError::ZeroReps`], [`EvalError::InvalidConfidence`]).
    pub fn profile_band(&self, s: &Scores, taus: &[f64]) -> Result<Vec<Interval>, EvalError> {
        self.interval_vec(s, taus.len(), |r, out| profile::run_score_into(r, taus, out))
    }

    /// Pointwise bands of the [mean-score profile](crate::performance_profile_mean_scores)
    /// (rliable's `use_score_distribution=False`).
    ///
    /// # Errors
    /// As [`Bootstrap::profile_band`].
    pub fn profile_band_mean_scores(&self, s: &Scores, taus: &[f64]) -> Result<Vec<Interval>, EvalError> {
        self.interval_vec(s, taus.len(), |r, out| profile::mean_score_into(r, taus, out))
    }

    fn validate(&self) -> Result<(), EvalError> {
        if self.reps == 0 {
            return Err(EvalError::ZeroReps);
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(EvalError::InvalidConfidence(self.confidence));
        }
        Ok(())
    }

    /// Runs `self.reps` replications of `one` (which fills a row of `point.len()` values) and
    /// turns each column into a percentile interval around the matching `point` value.
    fn percentile_intervals(
        &self,
        point: Vec<f64>,
        mut one: impl FnMut(&mut Pcg64, &mut [f64]),
    ) -> Result<Vec<Interval>, EvalError> {
        if let Some(&value) = point.iter().find(|v| !v.is_finite()) {
            return Err(EvalError::NonFiniteStatistic { value, replication: None });
        }
        let (k, reps) = (point.len(), self.reps);
        let mut rng = Pcg64::seed_from_u64(self.seed);
        let mut row = vec![0.0; k];
        let mut columns = vec![0.0; k * reps]; // column-major: columns[j * reps + r]
        for r in 0..reps {
            one(&mut rng, &mut row);
            for (j, &value) in row.iter().enumerate() {
                if !value.is_finite() {
                    return Err(EvalError::NonFiniteStatistic { value, replication: Some(r) });
                }
                columns[j * reps + r] = value;
            }
        }
        // arch: alpha = (1 − size)/2, percentiles 100·alpha and 100·(1 − alpha); numpy divides by 100.
        let alpha = (1.0 - self.confidence) / 2.0;
        let (q_lo, q_hi) = ((100.0 * alpha) / 100.0, (100.0 * (1.0 - alpha)) / 100.0);
        let intervals = point
            .iter()
            .zip(columns.chunks_exact_mut(reps.max(1)))
            .map(|(&point, col)| {
                col.sort_unstable_by(f64::total_cmp);
                Interval { point, lower: stats::quantile_sorted(col, q_lo), upper: stats::quantile_sorted(col, q_hi) }
            })
            .collect();
        Ok(intervals)
    }
}

/// A resample buffer shaped like `s`, each task with room for the longest task's runs when tasks
/// are resampled (so later pushes never reallocate).
fn buffer_like(s: &Scores, task_bootstrap: bool) -> Scores {
    let longest = s.tasks.iter().map(Vec::len).max().unwrap_or(0);
    let tasks =
        s.tasks.iter().map(|runs| Vec::with_capacity(if task_bootstrap { longest } else { runs.len() })).collect();
    Scores { tasks }
}

/// Draws `choice.len()` task indices uniformly from `0..m`, with replacement.
fn draw_tasks(rng: &mut Pcg64, m: usize, choice: &mut [usize]) {
    for c in choice {
        *c = rng.random_range(0..m);
    }
}

/// One stratified resample of `src` into `dst`: slot `j` takes task `tasks[j]` (or `j`) and
/// redraws that task's runs with replacement.
fn resample(rng: &mut Pcg64, src: &Scores, tasks: Option<&[usize]>, dst: &mut Scores) {
    for (j, out) in dst.tasks.iter_mut().enumerate() {
        let runs = &src.tasks[tasks.map_or(j, |t| t[j])];
        out.clear();
        out.extend((0..runs.len()).map(|_| runs[rng.random_range(0..runs.len())]));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Aggregate, aggregate_iqm, aggregate_mean, performance_profile};

    fn scores() -> Scores {
        Scores::new(vec![
            vec![0.1, 0.5, 0.3, 0.9, -0.2, 0.4, 0.7],
            vec![1.2, 0.8, 1.5, 0.9],
            vec![2.0, -1.0, 0.0, 0.5, 0.5, 0.25, 3.0, 1.0, 0.75, 0.1],
        ])
        .unwrap()
    }

    #[test]
    fn deterministic_for_a_seed() {
        let s = scores();
        for tb in [false, true] {
            let b = Bootstrap { reps: 500, ..Bootstrap::aggregates(42) }.with_task_bootstrap(tb);
            let i1 = b.interval(&s, aggregate_iqm).unwrap();
            let i2 = b.interval(&s, aggregate_iqm).unwrap();
            assert_eq!(i1, i2);
            let other = Bootstrap { seed: 43, ..b }.interval(&s, aggregate_iqm).unwrap();
            assert_ne!(i1, other);
            assert_eq!(i1.point, aggregate_iqm(&s));
            assert!(i1.lower <= i1.upper);
        }
    }

    #[test]
    fn interval_brackets_and_shrinks_with_confidence() {
        let s = scores();
        let b = Bootstrap { reps: 2_000, ..Bootstrap::aggregates(7) };
        let wide = b.interval(&s, aggregate_mean).unwrap();
        let narrow = Bootstrap { confidence: 0.5, ..b }.interval(&s, aggregate_mean).unwrap();
        assert!(wide.contains(wide.point));
        assert!(narrow.lower >= wide.lower && narrow.upper <= wide.upper);
        assert!(narrow.width() < wide.width());
    }

    #[test]
    fn constant_scores_give_degenerate_intervals() {
        let s = Scores::new(vec![vec![2.0; 5], vec![4.0; 3]]).unwrap();
        let i = Bootstrap::comparisons(1).interval(&s, |r| Aggregate::Mean.compute(r)).unwrap();
        assert_eq!(i, Interval { point: 3.0, lower: 3.0, upper: 3.0 });
        // with task resampling the mean moves between 2, 3 and 4
        let t = Bootstrap::comparisons(1).with_task_bootstrap(true).interval(&s, aggregate_mean).unwrap();
        assert_eq!((t.lower, t.upper), (2.0, 4.0));
    }

    #[test]
    fn profile_band_points_match_profile() {
        let s = scores();
        let taus = [-2.0, 0.0, 0.5, 1.0, 5.0];
        let band = Bootstrap::comparisons(3).profile_band(&s, &taus).unwrap();
        let prof = performance_profile(&s, &taus);
        for (i, p) in band.iter().zip(prof) {
            assert_eq!(i.point, p);
            assert!(i.lower <= i.upper);
        }
        assert_eq!((band[0].lower, band[0].upper), (1.0, 1.0));
        assert_eq!((band[4].lower, band[4].upper), (0.0, 0.0));
    }

    #[test]
    fn pair_intervals() {
        let x = scores();
        let y = Scores::new(vec![vec![10.0, 11.0], vec![12.0], vec![13.0, 14.0, 15.0]]).unwrap();
        let b = Bootstrap::comparisons(5);
        let i = b.probability_of_improvement(&y, &x).unwrap();
        assert_eq!(i, Interval { point: 1.0, lower: 1.0, upper: 1.0 });
        let j = b.with_task_bootstrap(true).probability_of_improvement(&x, &y).unwrap();
        assert_eq!(j, Interval { point: 0.0, lower: 0.0, upper: 0.0 });
        let one = Scores::single_task(vec![1.0]).unwrap();
        assert_eq!(b.probability_of_improvement(&x, &one), Err(EvalError::TaskCountMismatch { left: 3, right: 1 }));
        assert_eq!(
            b.with_task_bootstrap(true).interval_pair(&x, &one, |_, _| 0.0),
            Err(EvalError::TaskCountMismatch { left: 3, right: 1 })
        );
        // without task resampling a general pair statistic may mix task counts
        let d = b.interval_pair(&x, &one, |a, c| aggregate_mean(a) - aggregate_mean(c)).unwrap();
        assert!(d.lower <= d.point && d.point <= d.upper + 1.0);
    }

    #[test]
    fn bad_settings_and_statistics() {
        let s = scores();
        let zero = Bootstrap { reps: 0, ..Bootstrap::comparisons(0) };
        assert_eq!(zero.interval(&s, aggregate_mean), Err(EvalError::ZeroReps));
        for c in [0.0, 1.0, -0.5, 1.5, f64::NAN] {
            let b = Bootstrap { confidence: c, ..Bootstrap::comparisons(0) };
            assert!(matches!(b.interval(&s, aggregate_mean), Err(EvalError::InvalidConfidence(_))));
            assert!(matches!(b.profile_band(&s, &[0.0]), Err(EvalError::InvalidConfidence(_))));
        }
        let b = Bootstrap::comparisons(0);
        assert!(matches!(b.interval(&s, |_| f64::NAN), Err(EvalError::NonFiniteStatistic { replication: None, .. })));
        let mut calls = 0;
        let r = b.interval(&s, |_| {
            calls += 1;
            if calls > 3 { f64::INFINITY } else { 0.0 }
        });
        assert_eq!(r, Err(EvalError::NonFiniteStatistic { value: f64::INFINITY, replication: Some(2) }));
    }

    #[test]
    fn single_rep_and_empty_taus() {
        let s = scores();
        let b = Bootstrap { reps: 1, ..Bootstrap::comparisons(9) };
        let i = b.interval(&s, aggregate_mean).unwrap();
        assert_eq!(i.lower, i.upper);
        assert!(b.profile_band(&s, &[]).unwrap().is_empty());
    }
}
