//! Plain-slice statistics with numpy / scipy semantics: mean, median, interquartile mean and
//! linearly interpolated percentiles.
//!
//! * `mean(x) = (1/n) Σ xᵢ`.
//! * `median(x)`: the middle order statistic for odd `n`, the mean of the two middle ones for even
//!   `n` (`numpy.median`).
//! * `iqm(x)`: the 25 % trimmed mean of `scipy.stats.trim_mean(x, 0.25)`: with `g = ⌊n/4⌋`
//!   (scipy's `int(0.25 · n)`), the mean of the order statistics `x₍g₎ … x₍n−g−1₎` (0-based), i.e.
//!   `⌊n/4⌋` values are cut from each end. For `n` divisible by 4 that is exactly the middle half;
//!   otherwise slightly more than half is kept (10 values: 2 cut from each end, 6 kept).
//! * `percentile(x, q)`: numpy's default `method="linear"`: with the sorted values `x₍₀₎ ≤ … ≤
//!   x₍ₙ₋₁₎`, the virtual index `h = (n − 1) · q/100`, `j = ⌊h⌋`, `γ = h − j`, the value is
//!   `x₍ⱼ₎ + γ (x₍ⱼ₊₁₎ − x₍ⱼ₎)` (evaluated as `x₍ⱼ₊₁₎ − (1 − γ)(x₍ⱼ₊₁₎ − x₍ⱼ₎)` when `γ ≥ ½`,
//!   as numpy does).
//!
//! The public functions return NaN for an empty slice or a slice holding a NaN (numpy's answer),
//! never panic, and copy into a reused per-thread buffer rather than allocating per call.

use std::cell::RefCell;

thread_local! {
    static SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

/// Runs `f` on a per-thread scratch buffer that `fill` has filled (cleared first). Falls back to
/// a fresh buffer if the scratch is already borrowed (a statistic called from inside another).
pub(crate) fn with_scratch<R>(fill: impl FnOnce(&mut Vec<f64>), f: impl FnOnce(&mut [f64]) -> R) -> R {
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buf) => {
            buf.clear();
            fill(&mut buf);
            f(&mut buf)
        }
        Err(_) => {
            let mut buf = Vec::new();
            fill(&mut buf);
            f(&mut buf)
        }
    })
}

/// Arithmetic mean `(1/n) Σ xᵢ`; NaN for an empty slice.
pub fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Median (`numpy.median`): mean of the two middle values for an even count; NaN for an empty
/// slice or one holding a NaN.
pub fn median(xs: &[f64]) -> f64 {
    if xs.is_empty() || xs.iter().any(|x| x.is_nan()) {
        return f64::NAN;
    }
    with_scratch(|buf| buf.extend_from_slice(xs), median_in_place)
}

/// Interquartile mean: `scipy.stats.trim_mean(xs, 0.25)`, the mean after cutting `⌊n/4⌋` values
/// from each end of the sorted sample (see the [module docs](self)); NaN for an empty slice or one
/// holding a NaN.
pub fn iqm(xs: &[f64]) -> f64 {
    if xs.is_empty() || xs.iter().any(|x| x.is_nan()) {
        return f64::NAN;
    }
    with_scratch(|buf| buf.extend_from_slice(xs), iqm_in_place)
}

/// The `q`-th percentile (`0 ≤ q ≤ 100`) with numpy's default linear interpolation
/// (`numpy.percentile(xs, q)`); NaN for an empty slice, a NaN in it, or `q` outside `[0, 100]`.
pub fn percentile(xs: &[f64], q: f64) -> f64 {
    if xs.is_empty() || xs.iter().any(|x| x.is_nan()) || !(0.0..=100.0).contains(&q) {
        return f64::NAN;
    }
    with_scratch(
        |buf| buf.extend_from_slice(xs),
        |buf| {
            buf.sort_unstable_by(f64::total_cmp);
            quantile_sorted(buf, q / 100.0)
        },
    )
}

/// Median of a non-empty, NaN-free buffer, reordering it.
pub(crate) fn median_in_place(buf: &mut [f64]) -> f64 {
    let n = buf.len();
    let (left, &mut mid, _) = buf.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        mid
    } else {
        // The largest value left of the upper middle is the lower middle.
        let lower = left.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lower + mid) / 2.0
    }
}

/// scipy's 25 % trimmed mean of a non-empty, NaN-free buffer, reordering it.
pub(crate) fn iqm_in_place(buf: &mut [f64]) -> f64 {
    let n = buf.len();
    let cut = n / 4; // scipy: int(0.25 * n), exact for any realistic n
    let keep = n - 2 * cut;
    let kept: &mut [f64] = if cut == 0 {
        buf
    } else {
        let (_, _, above) = buf.select_nth_unstable_by(cut - 1, f64::total_cmp);
        // `above` holds the n − cut largest values; keep its `keep` smallest.
        if keep < above.len() {
            above.select_nth_unstable_by(keep, f64::total_cmp);
        }
        &mut above[..keep]
    };
    mean(kept)
}

/// numpy's linear quantile (`0 ≤ q ≤ 1`) of an ascending, non-empty slice.
pub(crate) fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    let h = (n - 1) as f64 * q;
    let j = h.floor();
    let gamma = h - j;
    let lo = (j as usize).min(n - 1);
    let hi = (lo + 1).min(n - 1);
    let (a, b) = (sorted[lo], sorted[hi]);
    let diff = b - a;
    if gamma >= 0.5 { b - diff * (1.0 - gamma) } else { a + diff * gamma }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_forms() {
        let x: Vec<f64> = (0..=8).map(f64::from).collect();
        // 9 values: ⌊9/4⌋ = 2 cut from each end, mean of 2..=6.
        assert_eq!(iqm(&x), 4.0);
        assert_eq!(median(&x), 4.0);
        assert_eq!(mean(&x), 4.0);
        assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), 2.5);
        // 10 values 0..9: cut 2 each end → mean(2..=7) = 4.5.
        let y: Vec<f64> = (0..10).map(f64::from).collect();
        assert_eq!(iqm(&y), 4.5);
        // 7 values with an outlier: cut 1 each end → mean(1, 2, 3, 4, 5).
        assert_eq!(iqm(&[100.0, 3.0, 1.0, 0.0, 2.0, 5.0, 4.0]), 3.0);
        // fewer than 4 values: nothing is cut.
        assert_eq!(iqm(&[1.0, 2.0, 9.0]), 4.0);
        assert_eq!(iqm(&[7.0]), 7.0);
        // 4 values: one cut from each end.
        assert_eq!(iqm(&[4.0, 1.0, 3.0, 2.0]), 2.5);
    }

    #[test]
    fn percentile_linear() {
        let x = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile(&x, 0.0), 1.0);
        assert_eq!(percentile(&x, 100.0), 4.0);
        assert_eq!(percentile(&x, 50.0), 2.5);
        assert!((percentile(&x, 25.0) - 1.75).abs() < 1e-15);
        assert_eq!(percentile(&[5.0], 97.5), 5.0);
        assert!(percentile(&x, 101.0).is_nan());
        assert!(percentile(&x, f64::NAN).is_nan());
    }

    #[test]
    fn empty_and_nan_are_nan() {
        assert!(mean(&[]).is_nan());
        assert!(median(&[]).is_nan());
        assert!(iqm(&[]).is_nan());
        assert!(percentile(&[], 50.0).is_nan());
        assert!(median(&[1.0, f64::NAN]).is_nan());
        assert!(iqm(&[1.0, f64::NAN, 2.0, 3.0]).is_nan());
    }

    #[test]
    fn nested_scratch_use_falls_back() {
        let v = with_scratch(|b| b.extend_from_slice(&[1.0, 2.0, 3.0]), |outer| iqm(&[5.0, 6.0]) + outer[2]);
        assert_eq!(v, 8.5);
    }
}
