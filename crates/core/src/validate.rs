//! Checks of a decoded learner state against the invariants its code relies on.
//!
//! A saved learner is decoded field by field by serde, which checks types but not what the
//! values mean together: that a gain vector is as long as the weights it multiplies, that a
//! covariance is positive semi-definite, that a replay ring's cursor lies inside it. Every
//! crate implements [`Validate`] for the state types it owns, from the facts it knows, and
//! calls it on the parts it holds from crates below it; a loader runs [`validate`] on the
//! whole state right after decoding it. A failure is an [`InvalidState`] naming the field's
//! path in the state, e.g. `agents[1].q.theta.posterior.gain.pth: length 12, expected 24`.
//!
//! Tolerances, shared by every crate:
//!
//! * symmetry: |aᵢⱼ − aⱼᵢ| ≤ [`SYMMETRY_TOL`] · max(1, maxᵢⱼ |aᵢⱼ|);
//! * positive semi-definiteness: a Cholesky factorisation of A + τI succeeds with
//!   τ = [`PSD_TOL`] · maxᵢ aᵢᵢ (so an eigenvalue may be below zero by that much, the size of
//!   the rounding a long run of rank-one updates leaves);
//! * probability vectors: entries in [0, 1], their sum within [`WEIGHT_SUM_TOL`] of 1;
//! * counters: at most [`MAX_COUNTER`];
//! * magnitudes: a stored `f64` that must be finite must also be at most [`MAX_MAGNITUDE`] in
//!   magnitude ([`FieldPath::check_finite`], [`FieldPath::check_psd`]).

use std::fmt;

/// Relative tolerance of the symmetry check of [`FieldPath::check_psd`].
pub const SYMMETRY_TOL: f64 = 1e-8;

/// Relative tolerance of the positive semi-definiteness check of [`FieldPath::check_psd`].
pub const PSD_TOL: f64 = 1e-9;

/// How far the entries of a probability vector may sum from 1.
pub const WEIGHT_SUM_TOL: f64 = 1e-9;

/// The largest step or decision counter a state may hold: 2⁵³, the counts an `f64` holds
/// exactly (counters enter formulas such as ε-decay as `f64`), far beyond any run, and far
/// enough from `u64::MAX` that counting on never overflows.
pub const MAX_COUNTER: u64 = 1 << 53;

/// The largest magnitude of a stored `f64` that must be finite: 10¹⁰⁰. Training never comes
/// near it (a learner whose weights or covariances grew so large would already be failing
/// with overflow), and below it the products of the few factors a step multiplies stay
/// finite, so that a file cannot hold a finite number that turns into ±∞ at the next step.
pub const MAX_MAGNITUDE: f64 = 1e100;

/// Why a decoded state was refused: the field's path in the state and what is wrong with it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{path}: {problem}")]
pub struct InvalidState {
    /// Where in the state, e.g. `agents[0].q.theta.posterior.gain.pth`.
    pub path: String,
    /// What is wrong, e.g. `length 12, expected 24`.
    pub problem: String,
}

impl InvalidState {
    /// The same error with `prefix` put before its path (e.g. the name of the file's part).
    pub fn within(mut self, prefix: &str) -> Self {
        self.path = if self.path.is_empty() { prefix.to_string() } else { format!("{prefix}.{}", self.path) };
        self
    }
}

/// One step of a [`FieldPath`].
#[derive(Clone, Debug)]
enum Segment {
    Field(String),
    Index(usize),
}

/// Where a check is in the state being validated: the fields and indices walked from its root.
/// The `check_*` helpers name a field of the current position in their errors.
#[derive(Clone, Debug, Default)]
pub struct FieldPath {
    segments: Vec<Segment>,
}

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (k, s) in self.segments.iter().enumerate() {
            match s {
                Segment::Field(name) if k == 0 => write!(f, "{name}")?,
                Segment::Field(name) => write!(f, ".{name}")?,
                Segment::Index(i) => write!(f, "[{i}]")?,
            }
        }
        Ok(())
    }
}

/// A state type whose decoded values can be checked against the invariants its code relies on.
pub trait Validate {
    /// Check `self`, found at `path` in the state; an error names the offending field.
    fn validate_state(&self, path: &mut FieldPath) -> Result<(), InvalidState>;
}

impl<T: Validate> Validate for Box<T> {
    fn validate_state(&self, path: &mut FieldPath) -> Result<(), InvalidState> {
        (**self).validate_state(path)
    }
}

/// Validate a whole state from its root.
pub fn validate<T: Validate + ?Sized>(state: &T) -> Result<(), InvalidState> {
    state.validate_state(&mut FieldPath::default())
}

fn finite_f64(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_MAGNITUDE
}

impl FieldPath {
    /// The path of `field` below the current position, as text.
    pub fn name(&self, field: &str) -> String {
        let here = self.to_string();
        match (here.is_empty(), field.is_empty()) {
            (_, true) => here,
            (true, false) => field.to_string(),
            (false, false) => format!("{here}.{field}"),
        }
    }

    /// The error "`field` (below the current position): `problem`".
    pub fn invalid(&self, field: &str, problem: impl fmt::Display) -> InvalidState {
        InvalidState { path: self.name(field), problem: problem.to_string() }
    }

    /// Run `check` one field further down, at `field`.
    pub fn at<R>(
        &mut self,
        field: &str,
        check: impl FnOnce(&mut Self) -> Result<R, InvalidState>,
    ) -> Result<R, InvalidState> {
        self.segments.push(Segment::Field(field.to_string()));
        let out = check(self);
        self.segments.pop();
        out
    }

    /// Run `check` at entry `index` of the current position (a list).
    pub fn index<R>(
        &mut self,
        index: usize,
        check: impl FnOnce(&mut Self) -> Result<R, InvalidState>,
    ) -> Result<R, InvalidState> {
        self.segments.push(Segment::Index(index));
        let out = check(self);
        self.segments.pop();
        out
    }

    /// Validate `value`, found at `field`.
    pub fn child<T: Validate + ?Sized>(&mut self, field: &str, value: &T) -> Result<(), InvalidState> {
        self.at(field, |p| value.validate_state(p))
    }

    /// Validate every entry of `values`, found at `field`.
    pub fn children<T: Validate>(&mut self, field: &str, values: &[T]) -> Result<(), InvalidState> {
        self.at(field, |p| {
            for (i, v) in values.iter().enumerate() {
                p.index(i, |p| v.validate_state(p))?;
            }
            Ok(())
        })
    }

    /// `field` has `expected` entries.
    pub fn check_len(&self, field: &str, got: usize, expected: usize) -> Result<(), InvalidState> {
        if got == expected { Ok(()) } else { Err(self.invalid(field, format!("length {got}, expected {expected}"))) }
    }

    /// `field` has at most `max` entries.
    pub fn check_len_at_most(&self, field: &str, got: usize, max: usize) -> Result<(), InvalidState> {
        if got <= max { Ok(()) } else { Err(self.invalid(field, format!("length {got}, at most {max} expected"))) }
    }

    /// `field` (a matrix) is `rows` × `cols`.
    pub fn check_shape(&self, field: &str, got: (usize, usize), rows: usize, cols: usize) -> Result<(), InvalidState> {
        if got == (rows, cols) {
            Ok(())
        } else {
            Err(self.invalid(field, format!("a {} × {} matrix, expected {rows} × {cols}", got.0, got.1)))
        }
    }

    /// A size-like `field` equals what the rest of the state says it is.
    pub fn check_eq(&self, field: &str, got: usize, expected: usize) -> Result<(), InvalidState> {
        if got == expected { Ok(()) } else { Err(self.invalid(field, format!("{got}, expected {expected}"))) }
    }

    /// Every entry of `field` is finite, and at most [`MAX_MAGNITUDE`] in magnitude.
    pub fn check_finite(&self, field: &str, values: &[f64]) -> Result<(), InvalidState> {
        self.check_all(field, values.iter().copied(), finite_f64, "not finite (or beyond ±1e100)")
    }

    /// Every entry of `field` (single precision) is finite.
    pub fn check_finite_f32(&self, field: &str, values: &[f32]) -> Result<(), InvalidState> {
        self.check_all(field, values.iter().map(|v| f64::from(*v)), finite_f64, "not finite")
    }

    /// Every value of `field` passes `ok`; the first that does not is named by its index and
    /// value, with `want` saying what it should be.
    pub fn check_all(
        &self,
        field: &str,
        values: impl IntoIterator<Item = f64>,
        ok: impl Fn(f64) -> bool,
        want: &str,
    ) -> Result<(), InvalidState> {
        match values.into_iter().enumerate().find(|(_, v)| !ok(*v)) {
            None => Ok(()),
            Some((i, v)) => Err(self.invalid(&format!("{field}[{i}]"), format!("{v} is {want}"))),
        }
    }

    /// The scalar `field` is finite, and at most [`MAX_MAGNITUDE`] in magnitude.
    pub fn check_finite_value(&self, field: &str, v: f64) -> Result<(), InvalidState> {
        if finite_f64(v) { Ok(()) } else { Err(self.invalid(field, format!("{v} is not finite (or beyond ±1e100)"))) }
    }

    /// The scalar `field` is finite and positive.
    pub fn check_positive(&self, field: &str, v: f64) -> Result<(), InvalidState> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(field, format!("{v} is not a positive number")))
        }
    }

    /// The scalar `field` is finite and not negative.
    pub fn check_non_negative(&self, field: &str, v: f64) -> Result<(), InvalidState> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.invalid(field, format!("{v} is not a non-negative number")))
        }
    }

    /// The scalar `field` lies in [lo, hi].
    pub fn check_in(&self, field: &str, v: f64, lo: f64, hi: f64) -> Result<(), InvalidState> {
        if (lo..=hi).contains(&v) { Ok(()) } else { Err(self.invalid(field, format!("{v} is outside [{lo}, {hi}]"))) }
    }

    /// A counter `field` is at most [`MAX_COUNTER`].
    pub fn check_counter(&self, field: &str, v: u64) -> Result<(), InvalidState> {
        if v <= MAX_COUNTER { Ok(()) } else { Err(self.invalid(field, format!("{v} is more than {MAX_COUNTER}"))) }
    }

    /// An index `field` is below `bound`.
    pub fn check_index(&self, field: &str, v: usize, bound: usize) -> Result<(), InvalidState> {
        if v < bound { Ok(()) } else { Err(self.invalid(field, format!("{v} is not below {bound}"))) }
    }

    /// A count `field` is at least `min`.
    pub fn check_at_least(&self, field: &str, v: usize, min: usize) -> Result<(), InvalidState> {
        if v >= min { Ok(()) } else { Err(self.invalid(field, format!("{v} is less than {min}"))) }
    }

    /// `field` is a probability vector: at least one entry, each in [0, 1], summing to 1
    /// within [`WEIGHT_SUM_TOL`].
    pub fn check_weights(&self, field: &str, w: &[f64]) -> Result<(), InvalidState> {
        if w.is_empty() {
            return Err(self.invalid(field, "no weights"));
        }
        self.check_all(field, w.iter().copied(), |v| (0.0..=1.0).contains(&v), "not a probability in [0, 1]")?;
        let sum: f64 = w.iter().sum();
        if (sum - 1.0).abs() <= WEIGHT_SUM_TOL * w.len() as f64 {
            Ok(())
        } else {
            Err(self.invalid(field, format!("the weights sum to {sum}, not 1")))
        }
    }

    /// `field`, the `n` × `n` matrix with entries `a(i, j)`, is finite (at most
    /// [`MAX_MAGNITUDE`] in magnitude), symmetric and positive semi-definite within the
    /// module's tolerances. O(n³).
    pub fn check_psd(&self, field: &str, n: usize, a: impl Fn(usize, usize) -> f64) -> Result<(), InvalidState> {
        let mut scale: f64 = 0.0;
        let mut max_diag: f64 = 0.0;
        for j in 0..n {
            for i in 0..n {
                let v = a(i, j);
                if !finite_f64(v) {
                    return Err(self.invalid(field, format!("entry ({i}, {j}) = {v} is not finite (or beyond ±1e100)")));
                }
                scale = scale.max(v.abs());
            }
            max_diag = max_diag.max(a(j, j));
        }
        let sym_tol = SYMMETRY_TOL * scale.max(1.0);
        for j in 0..n {
            for i in j + 1..n {
                let gap = (a(i, j) - a(j, i)).abs();
                if gap > sym_tol {
                    return Err(self.invalid(field, format!("not symmetric: |a({i}, {j}) − a({j}, {i})| = {gap:e}")));
                }
            }
        }
        let tau = PSD_TOL * max_diag;
        for i in 0..n {
            if a(i, i) < -tau {
                return Err(self.invalid(field, format!("diagonal entry ({i}, {i}) = {} is negative", a(i, i))));
            }
        }
        if max_diag == 0.0 {
            // a PSD matrix with a zero diagonal is zero
            return match (0..n).flat_map(|j| (0..n).map(move |i| (i, j))).find(|&(i, j)| a(i, j) != 0.0) {
                None => Ok(()),
                Some((i, j)) => Err(self.invalid(field, format!("zero diagonal but entry ({i}, {j}) ≠ 0"))),
            };
        }
        // Cholesky of the lower triangle of A + τI (symmetrised), row by row
        let mut l = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..=i {
                let aij = 0.5 * (a(i, j) + a(j, i)) + if i == j { tau } else { 0.0 };
                let sum = aij - (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum::<f64>();
                if i == j {
                    if !(sum > 0.0 && sum.is_finite()) {
                        return Err(self.invalid(
                            field,
                            format!("not positive semi-definite (an eigenvalue below −{tau:e}, pivot {i})"),
                        ));
                    }
                    l[i * n + i] = sum.sqrt();
                } else {
                    l[i * n + j] = sum / l[j * n + j];
                }
            }
        }
        Ok(())
    }

    /// `field`, the `n` × `n` matrix with entries `a(i, j)`, is a lower-triangular Cholesky
    /// factor: zero above the diagonal, its diagonal in [1/[`MAX_MAGNITUDE`], [`MAX_MAGNITUDE`]]
    /// (updates divide by it), finite below it (at most [`MAX_MAGNITUDE`] in magnitude).
    pub fn check_lower_cholesky(
        &self,
        field: &str,
        n: usize,
        a: impl Fn(usize, usize) -> f64,
    ) -> Result<(), InvalidState> {
        for j in 0..n {
            for i in 0..n {
                let v = a(i, j);
                let ok = match i.cmp(&j) {
                    std::cmp::Ordering::Less => v == 0.0,
                    // the rotations of a rank-one update divide by the diagonal
                    std::cmp::Ordering::Equal => finite_f64(v) && v >= 1.0 / MAX_MAGNITUDE,
                    std::cmp::Ordering::Greater => finite_f64(v),
                };
                if !ok {
                    let want = match i.cmp(&j) {
                        std::cmp::Ordering::Less => "zero (above the diagonal)",
                        std::cmp::Ordering::Equal => "a diagonal entry in [1e-100, 1e100]",
                        std::cmp::Ordering::Greater => "finite (at most ±1e100)",
                    };
                    return Err(self.invalid(field, format!("entry ({i}, {j}) = {v} is not {want}")));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Inner {
        v: Vec<f64>,
    }

    impl Validate for Inner {
        fn validate_state(&self, path: &mut FieldPath) -> Result<(), InvalidState> {
            path.check_len("v", self.v.len(), 2)?;
            path.check_finite("v", &self.v)
        }
    }

    struct Outer {
        items: Vec<Inner>,
    }

    impl Validate for Outer {
        fn validate_state(&self, path: &mut FieldPath) -> Result<(), InvalidState> {
            path.children("items", &self.items)
        }
    }

    #[test]
    fn errors_name_the_path() {
        let ok = Outer { items: vec![Inner { v: vec![1.0, 2.0] }] };
        assert!(validate(&ok).is_ok());
        let short = Outer { items: vec![Inner { v: vec![1.0, 2.0] }, Inner { v: vec![1.0] }] };
        assert_eq!(validate(&short).unwrap_err().to_string(), "items[1].v: length 1, expected 2");
        let nan = Outer { items: vec![Inner { v: vec![1.0, f64::NAN] }] };
        assert_eq!(validate(&nan).unwrap_err().to_string(), "items[0].v[1]: NaN is not finite (or beyond ±1e100)");
        assert!(validate(&Outer { items: vec![Inner { v: vec![1.0, 1e300] }] }).is_err());
        assert_eq!(validate(&nan).unwrap_err().within("agents").path, "agents.items[0].v[1]");
    }

    #[test]
    fn psd_weights_and_factors() {
        let p = FieldPath::default();
        let m = [[4.0, 1.0], [1.0, 3.0]];
        assert!(p.check_psd("p", 2, |i, j| m[i][j]).is_ok());
        let indefinite = [[1.0, 2.0], [2.0, 1.0]];
        assert!(p.check_psd("p", 2, |i, j| indefinite[i][j]).unwrap_err().problem.contains("semi-definite"));
        let asym = [[1.0, 0.5], [0.0, 1.0]];
        assert!(p.check_psd("p", 2, |i, j| asym[i][j]).unwrap_err().problem.contains("symmetric"));
        // singular but PSD
        let rank_one = [[1.0, 1.0], [1.0, 1.0]];
        assert!(p.check_psd("p", 2, |i, j| rank_one[i][j]).is_ok());
        assert!(p.check_psd("p", 2, |_, _| 0.0).is_ok());
        assert!(p.check_psd("p", 2, |i, j| if i == j { 0.0 } else { 1.0 }).is_err());
        assert!(p.check_weights("w", &[0.25, 0.75]).is_ok());
        assert!(p.check_weights("w", &[0.5, 0.75]).is_err());
        assert!(p.check_weights("w", &[-0.5, 1.5]).is_err());
        assert!(p.check_weights("w", &[]).is_err());
        assert!(p.check_lower_cholesky("r", 2, |i, j| if i >= j { 1.0 } else { 0.0 }).is_ok());
        assert!(p.check_lower_cholesky("r", 2, |_, _| 1.0).is_err());
        assert!(p.check_lower_cholesky("r", 2, |i, j| if i > j { 1.0 } else { 0.0 }).is_err());
    }
}
