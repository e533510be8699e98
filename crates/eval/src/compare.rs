//! Probability of improvement (Agarwal et al. 2021, §4.3; rliable `probability_of_improvement`).
//!
//! For algorithms `X` and `Y` on the same `M` tasks, with runs `x_{m,1…N_m}` and `y_{m,1…K_m}`:
//!
//! ```text
//! P(X > Y) = (1/M) Σ_m P(X_m > Y_m),
//! P(X_m > Y_m) = U_m / (N_m K_m) = (1/(N_m K_m)) Σ_i Σ_j S(x_{m,i}, y_{m,j}),
//! S(x, y) = 1 if x > y,  ½ if x = y,  0 if x < y,
//! ```
//!
//! where `U_m` is the Mann–Whitney U statistic of `x_m` against `y_m` (scipy's
//! `mannwhitneyu(x, y, alternative="greater").statistic`, mid-ranks for ties). As in rliable, a task
//! whose two run arrays are *identical* (same length, equal element by element) scores exactly ½
//! without computing U (which gives ½ in that case too). The pair count is `O(N_m K_m)` per task
//! and needs no allocation.

use crate::{EvalError, Scores};

/// `P(X > Y)`: the mean over tasks of the Mann–Whitney `U_m / (N_m K_m)` of `x`'s runs against
/// `y`'s (ties count ½; identical run arrays give ½), as rliable computes it. 1 when every run of
/// `x` beats every run of `y` on every task, ½ for identical arrays.
///
/// # Errors
/// [`EvalError::TaskCountMismatch`] if `x` and `y` have different task counts.
pub fn probability_of_improvement(x: &Scores, y: &Scores) -> Result<f64, EvalError> {
    if x.num_tasks() != y.num_tasks() {
        return Err(EvalError::TaskCountMismatch { left: x.num_tasks(), right: y.num_tasks() });
    }
    Ok(poi_unchecked(x, y))
}

/// [`probability_of_improvement`] for equal task counts (checked by the caller).
pub(crate) fn poi_unchecked(x: &Scores, y: &Scores) -> f64 {
    let total: f64 = x.tasks.iter().zip(&y.tasks).map(|(xm, ym)| task_poi(xm, ym)).sum();
    total / x.num_tasks() as f64
}

/// `U / (n k)` of one task, with rliable's identical-arrays shortcut.
fn task_poi(x: &[f64], y: &[f64]) -> f64 {
    if x == y {
        return 0.5;
    }
    // 2U = 2 #{x > y} + #{x = y}, an exact integer.
    let twice_u: u64 =
        x.iter().map(|&a| y.iter().map(|&b| u64::from(a > b) * 2 + u64::from(a == b)).sum::<u64>()).sum();
    twice_u as f64 / (2 * x.len() * y.len()) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: Vec<Vec<f64>>) -> Scores {
        Scores::new(v).unwrap()
    }

    #[test]
    fn disjoint_ties_and_identical() {
        let hi = s(vec![vec![5.0, 6.0, 7.0], vec![1.0, 2.0]]);
        let lo = s(vec![vec![0.0, 1.0], vec![-3.0, -2.0, -1.0, 0.0]]);
        assert_eq!(probability_of_improvement(&hi, &lo).unwrap(), 1.0);
        assert_eq!(probability_of_improvement(&lo, &hi).unwrap(), 0.0);
        let c = s(vec![vec![1.0, 1.0], vec![2.0]]);
        let d = s(vec![vec![1.0], vec![2.0, 2.0, 2.0]]);
        assert_eq!(probability_of_improvement(&c, &d).unwrap(), 0.5);
        assert_eq!(probability_of_improvement(&hi, &hi).unwrap(), 0.5);
    }

    #[test]
    fn partial_ties() {
        // x = [1, 2], y = [2, 3]: pairs (1,2)=0 (1,3)=0 (2,2)=½ (2,3)=0 → 1/8
        let x = s(vec![vec![1.0, 2.0]]);
        let y = s(vec![vec![2.0, 3.0]]);
        assert_eq!(probability_of_improvement(&x, &y).unwrap(), 0.125);
        assert_eq!(probability_of_improvement(&y, &x).unwrap(), 0.875);
    }

    #[test]
    fn mismatched_tasks() {
        let x = s(vec![vec![1.0]]);
        let y = s(vec![vec![1.0], vec![2.0]]);
        assert_eq!(probability_of_improvement(&x, &y), Err(EvalError::TaskCountMismatch { left: 1, right: 2 }));
    }
}
