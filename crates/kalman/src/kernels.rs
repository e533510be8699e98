//! Small dense kernels on column-major storage, used in the O(L²) hot paths.
//!
//! At the sizes of this project (L ≤ 100) a plain column-axpy loop that the compiler
//! vectorises beats a general matmul call (see docs/benchmarks.md for the measured ratio), and
//! it skips zero entries of the input vector for free, which matters because the RBF
//! state-action features are block-sparse.

use faer::Mat;

/// out = A x for a column-major `A` (any shape); zero entries of `x` are skipped.
#[inline]
pub fn matvec(a: &Mat<f64>, x: &[f64], out: &mut [f64]) {
    debug_assert_eq!(a.ncols(), x.len());
    debug_assert_eq!(a.nrows(), out.len());
    out.fill(0.0);
    for (j, &xj) in x.iter().enumerate() {
        if xj != 0.0 {
            axpy(xj, a.col_as_slice(j), out);
        }
    }
}

/// y += alpha x.
#[inline]
pub fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, &xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// xᵀy.
#[inline]
pub fn dot(x: &[f64], y: &[f64]) -> f64 {
    // Four accumulators let the compiler keep several FMA chains in flight.
    let mut acc = [0.0f64; 4];
    let chunks = x.len() / 4;
    for c in 0..chunks {
        for k in 0..4 {
            acc[k] += x[4 * c + k] * y[4 * c + k];
        }
    }
    let mut tail = 0.0;
    for i in 4 * chunks..x.len() {
        tail += x[i] * y[i];
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// A -= alpha u uᵀ (exactly symmetric in floating point if A is).
#[inline]
pub fn sym_rank1_sub(a: &mut Mat<f64>, alpha: f64, u: &[f64]) {
    // (u_i u_j) α, not u_i (u_j α): the product is commutative, so (i, j) and (j, i) match.
    for (j, &uj) in u.iter().enumerate() {
        if uj != 0.0 {
            let col = a.col_as_slice_mut(j);
            for (aij, &ui) in col.iter_mut().zip(u) {
                *aij -= (ui * uj) * alpha;
            }
        }
    }
}

/// A += x yᵀ (general rank-1).
#[inline]
pub fn rank1_add(a: &mut Mat<f64>, x: &[f64], y: &[f64]) {
    for (j, &yj) in y.iter().enumerate() {
        if yj != 0.0 {
            axpy(yj, x, a.col_as_slice_mut(j));
        }
    }
}

/// A ← A − k uᵀ − u kᵀ + s k kᵀ: the Joseph update (I − k hᵀ) A (I − k hᵀ)ᵀ + r k kᵀ written
/// with u = A h and s = hᵀAh + r, valid for any gain k. Every entry is evaluated so that
/// (i, j) and (j, i) get bit-identical values.
#[inline]
pub fn joseph_rank2(a: &mut Mat<f64>, k: &[f64], u: &[f64], s: f64) {
    for j in 0..k.len() {
        let (kj, uj) = (k[j], u[j]);
        let col = a.col_as_slice_mut(j);
        for i in 0..col.len() {
            col[i] = (col[i] - (k[i] * uj + u[i] * kj)) + (k[i] * kj) * s;
        }
    }
}

/// Replace A by (A + Aᵀ)/2.
pub fn symmetrize(a: &mut Mat<f64>) {
    let n = a.nrows();
    for j in 0..n {
        for i in (j + 1)..n {
            let v = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = v;
            a[(j, i)] = v;
        }
    }
}

/// The largest `|A(i,j) − A(j,i)|` relative to `max(1, max |A|)`, with its position.
pub fn asymmetry(a: &Mat<f64>) -> (f64, usize, usize) {
    let n = a.nrows();
    let mut scale = 1.0f64;
    for j in 0..a.ncols() {
        for &v in a.col_as_slice(j) {
            scale = scale.max(v.abs());
        }
    }
    let mut worst = (0.0, 0, 0);
    for j in 0..n {
        for i in (j + 1)..n {
            let gap = (a[(i, j)] - a[(j, i)]).abs() / scale;
            if gap > worst.0 || gap.is_nan() {
                worst = (gap, i, j);
            }
        }
    }
    worst
}

/// True if every entry is finite.
pub fn all_finite(x: &[f64]) -> bool {
    x.iter().all(|v| v.is_finite())
}

/// True if every entry of the matrix is finite.
pub fn mat_all_finite(a: &Mat<f64>) -> bool {
    (0..a.ncols()).all(|j| all_finite(a.col_as_slice(j)))
}
