//! Performance profiles (Agarwal et al. 2021, §4.1; rliable `create_performance_profile`).
//!
//! * **Run-score distribution** (rliable's default, `use_score_distribution=True`, its
//!   `run_score_deviation`): the fraction of runs scoring above `τ`, each task weighing `1/M`:
//!   `F̂(τ) = (1/M) Σ_m (1/N_m) Σ_n 1[x_{m,n} > τ]`. With rliable's equal run counts this is
//!   `mean(scores > τ)` over the whole matrix.
//! * **Mean-score distribution** (`use_score_distribution=False`, `mean_score_deviation`): the
//!   fraction of tasks whose mean score is above `τ`: `(1/M) Σ_m 1[x̄_m > τ]`.
//!
//! Both use a strict `>`: a score equal to `τ` does not count. A NaN `τ` gives 0.

use crate::Scores;

/// The run-score distribution at each threshold: `(1/M) Σ_m (1/N_m) #{n : x_{m,n} > τ}`
/// (rliable's `score_distributions` / default performance profile).
pub fn performance_profile(s: &Scores, taus: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; taus.len()];
    run_score_into(s, taus, &mut out);
    out
}

/// The mean-score distribution at each threshold: the fraction of tasks whose mean score
/// exceeds `τ` (rliable's `average_score_distributions`, `use_score_distribution=False`).
pub fn performance_profile_mean_scores(s: &Scores, taus: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; taus.len()];
    mean_score_into(s, taus, &mut out);
    out
}

/// [`performance_profile`] into `out` (`out.len() == taus.len()`), without allocating.
pub(crate) fn run_score_into(s: &Scores, taus: &[f64], out: &mut [f64]) {
    let m = s.num_tasks() as f64;
    for (o, &tau) in out.iter_mut().zip(taus) {
        let sum: f64 =
            s.tasks.iter().map(|runs| runs.iter().filter(|&&x| x > tau).count() as f64 / runs.len() as f64).sum();
        *o = sum / m;
    }
}

/// [`performance_profile_mean_scores`] into `out`, without allocating.
pub(crate) fn mean_score_into(s: &Scores, taus: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    for mean in s.task_means() {
        for (o, &tau) in out.iter_mut().zip(taus) {
            if mean > tau {
                *o += 1.0;
            }
        }
    }
    let m = s.num_tasks() as f64;
    out.iter_mut().for_each(|o| *o /= m);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles() {
        let x = Scores::new(vec![vec![0.0, 1.0, 2.0, 3.0], vec![5.0, 5.0]]).unwrap();
        let taus = [-1.0, 0.0, 1.5, 5.0, f64::NAN];
        // task 0: 4/4, 3/4, 2/4, 0, 0; task 1: 1, 1, 1, 0, 0
        assert_eq!(performance_profile(&x, &taus), [1.0, 0.875, 0.75, 0.0, 0.0]);
        // means 1.5 and 5
        assert_eq!(performance_profile_mean_scores(&x, &taus), [1.0, 1.0, 0.5, 0.0, 0.0]);
        assert!(performance_profile(&x, &[]).is_empty());
    }
}
