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

/// Columns of `a` that [`transpose_matvec_rows`] and [`transpose_matvec_block`] take at once:
/// eight independent addition chains cover the adder's latency on two ports.
const LANES: usize = 8;

/// out_j = Σ_{i ∈ rows} a_ij x_i for every column j of `a`, each sum over `rows` in their
/// order from −0.0: bit for bit what `rows.iter().map(|&i| a[(i, j)] * x[i]).sum::<f64>()`
/// gives (an ordered floating-point sum cannot be vectorised along i). Eight columns go at
/// once, each with its own accumulator, so that their chains overlap instead of each waiting ≈ 4
/// cycles per entry for the one before.
pub fn transpose_matvec_rows(a: &Mat<f64>, rows: &[usize], x: &[f64], out: &mut [f64]) {
    debug_assert_eq!(a.ncols(), out.len());
    let n = a.ncols();
    let mut j = 0;
    while j + LANES <= n {
        let cols: [&[f64]; LANES] = std::array::from_fn(|k| a.col_as_slice(j + k));
        let mut acc = [-0.0f64; LANES];
        for &i in rows {
            let xi = x[i];
            for k in 0..LANES {
                acc[k] += cols[k][i] * xi;
            }
        }
        out[j..j + LANES].copy_from_slice(&acc);
        j += LANES;
    }
    for (jj, o) in out.iter_mut().enumerate().skip(j) {
        let col = a.col_as_slice(jj);
        *o = rows.iter().map(|&i| col[i] * x[i]).sum();
    }
}

/// out_j = Σ_k a_{off+k, j} x_k for every column j of `a` (an x that is zero outside rows
/// off..off + x.len()), each sum in ascending k from −0.0: bit for bit
/// `a.col(j)[off..].iter().zip(x).map(|(a, b)| a * b).sum::<f64>()`, eight columns at once
/// as in [`transpose_matvec_rows`].
pub fn transpose_matvec_block(a: &Mat<f64>, off: usize, x: &[f64], out: &mut [f64]) {
    debug_assert_eq!(a.ncols(), out.len());
    let n = a.ncols();
    let len = x.len();
    let mut j = 0;
    while j + LANES <= n {
        let cols: [&[f64]; LANES] = std::array::from_fn(|k| &a.col_as_slice(j + k)[off..off + len]);
        let mut acc = [-0.0f64; LANES];
        for (i, &xi) in x.iter().enumerate() {
            for k in 0..LANES {
                acc[k] += cols[k][i] * xi;
            }
        }
        out[j..j + LANES].copy_from_slice(&acc);
        j += LANES;
    }
    for (jj, o) in out.iter_mut().enumerate().skip(j) {
        let col = &a.col_as_slice(jj)[off..off + len];
        *o = col.iter().zip(x).map(|(c, b)| c * b).sum();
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

/// out_j = [`dot`]`(a.col(j), x)` for every column j, bit for bit, four columns at a time: each
/// column keeps `dot`'s own four accumulators and their order, and the four columns' sixteen
/// chains overlap (one `dot` at a time waits on its four).
pub fn dot_columns(a: &Mat<f64>, x: &[f64], out: &mut [f64]) {
    debug_assert_eq!(a.ncols(), out.len());
    debug_assert_eq!(a.nrows(), x.len());
    const COLS: usize = 4;
    let n = a.ncols();
    let chunks = x.len() / 4;
    let mut j = 0;
    while j + COLS <= n {
        let cols: [&[f64]; COLS] = std::array::from_fn(|k| a.col_as_slice(j + k));
        let mut acc = [[0.0f64; 4]; COLS];
        for c in 0..chunks {
            let xs = &x[4 * c..4 * c + 4];
            for (acc_k, col) in acc.iter_mut().zip(&cols) {
                let ys = &col[4 * c..4 * c + 4];
                for m in 0..4 {
                    acc_k[m] += ys[m] * xs[m];
                }
            }
        }
        for (k, col) in cols.iter().enumerate() {
            let mut tail = 0.0;
            for i in 4 * chunks..x.len() {
                tail += col[i] * x[i];
            }
            let a = &acc[k];
            out[j + k] = (a[0] + a[1]) + (a[2] + a[3]) + tail;
        }
        j += COLS;
    }
    for (jj, o) in out.iter_mut().enumerate().skip(j) {
        *o = dot(a.col_as_slice(jj), x);
    }
}

/// A += x yᵀ, then out_j = [`dot`]`(a.col(j), theta)` for every column j of the updated A: bit
/// for bit [`rank1_add`] followed by [`dot_columns`], in one pass over A instead of two. Four
/// columns go at once: each entry is updated, stored and multiplied into its column's four
/// accumulators while it is in a register, so A is read once and written once. A column with
/// y_j = 0 is left as it is (as [`rank1_add`] leaves it).
pub fn rank1_add_dot_columns(a: &mut Mat<f64>, x: &[f64], y: &[f64], theta: &[f64], out: &mut [f64]) {
    const COLS: usize = 4;
    let (rows, n) = (a.nrows(), a.ncols());
    debug_assert!(x.len() == rows && theta.len() == rows && y.len() == n && out.len() == n);
    let (x, theta) = (&x[..rows], &theta[..rows]);
    let mut columns =
        a.col_iter_mut().map(|c| c.try_as_col_major_mut().expect("a Mat's columns are contiguous").as_slice_mut());
    let mut j = 0;
    while j + COLS <= n {
        let mut block: [&mut [f64]; COLS] = std::array::from_fn(|_| columns.next().expect("n columns"));
        let ys: [f64; COLS] = std::array::from_fn(|k| y[j + k]);
        let dots = if ys.iter().all(|&v| v != 0.0) {
            update_and_dot_four::<true>(&mut block, &ys, x, theta)
        } else {
            // some coefficients are zero (early on, while P is still block-sparse): their
            // columns stay as they are, and the four products are taken after the updates
            for (col, &yk) in block.iter_mut().zip(&ys) {
                if yk != 0.0 {
                    axpy(yk, x, col);
                }
            }
            update_and_dot_four::<false>(&mut block, &ys, x, theta)
        };
        out[j..j + COLS].copy_from_slice(&dots);
        j += COLS;
    }
    for (col, (&yj, o)) in columns.zip(y[j..].iter().zip(&mut out[j..])) {
        if yj != 0.0 {
            axpy(yj, x, col);
        }
        *o = dot(col, theta);
    }
}

/// Rows that [`update_and_dot_four`] updates in each of its four columns before it takes their
/// products: four tiles of 1 KiB stay in L1 between the two.
const TILE: usize = 128;

/// [`dot`]`(col_k, theta)` of four columns, their sixteen accumulators interleaved as in
/// [`dot_columns`]; with `UPDATE`, each column first becomes col_k + y_k x (as [`axpy`]
/// computes it), tile by tile, so that each tile is still in L1 when it is multiplied and A
/// crosses the memory bus once. (The update and the product fused per entry, in registers,
/// measured no faster.)
#[inline(always)]
fn update_and_dot_four<const UPDATE: bool>(
    block: &mut [&mut [f64]; 4],
    ys: &[f64; 4],
    x: &[f64],
    theta: &[f64],
) -> [f64; 4] {
    let rows = theta.len();
    let chunks = rows / 4;
    let mut acc = [[0.0f64; 4]; 4];
    let mut start = 0;
    while start < 4 * chunks {
        let end = (start + TILE).min(4 * chunks);
        if UPDATE {
            for (col, &yk) in block.iter_mut().zip(ys) {
                axpy(yk, &x[start..end], &mut col[start..end]);
            }
        }
        for c in start / 4..end / 4 {
            let ts = &theta[4 * c..4 * c + 4];
            for (acc_k, col) in acc.iter_mut().zip(block.iter()) {
                let vs = &col[4 * c..4 * c + 4];
                for m in 0..4 {
                    acc_k[m] += vs[m] * ts[m];
                }
            }
        }
        start = end;
    }
    std::array::from_fn(|k| {
        let col = &mut block[k];
        let mut tail = 0.0;
        for i in 4 * chunks..rows {
            if UPDATE {
                col[i] += ys[k] * x[i];
            }
            tail += col[i] * theta[i];
        }
        let a = &acc[k];
        (a[0] + a[1]) + (a[2] + a[3]) + tail
    })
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Entries with zeros and negative zeros among them, so that the sign of a zero sum counts.
    fn entry(rng: &mut rand_pcg::Pcg64) -> f64 {
        match rng.random_range(0..6) {
            0 => 0.0,
            1 => -0.0,
            _ => rng.random_range(-1.0..1.0),
        }
    }

    #[test]
    fn interleaved_transpose_products_equal_the_column_loop_bit_for_bit() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(17);
        for (rows, cols) in [(37, 29), (8, 8), (5, 3), (485, 485), (1, 17)] {
            let a = Mat::from_fn(rows, cols, |_, _| entry(&mut rng));
            let x: Vec<f64> = (0..rows).map(|_| entry(&mut rng)).collect();
            let nz: Vec<usize> = (0..rows).filter(|_| rng.random_range(0..3) > 0).collect();
            let mut got = vec![f64::NAN; cols];
            transpose_matvec_rows(&a, &nz, &x, &mut got);
            for (j, g) in got.iter().enumerate() {
                let col = a.col_as_slice(j);
                let want: f64 = nz.iter().map(|&i| col[i] * x[i]).sum();
                assert_eq!(g.to_bits(), want.to_bits(), "rows: {rows} × {cols}, column {j}");
            }
            let off = rows / 3;
            let block = &x[off..rows - rows / 4];
            transpose_matvec_block(&a, off, block, &mut got);
            for (j, g) in got.iter().enumerate() {
                let col = &a.col_as_slice(j)[off..off + block.len()];
                let want: f64 = col.iter().zip(block).map(|(c, b)| c * b).sum();
                assert_eq!(g.to_bits(), want.to_bits(), "block: {rows} × {cols}, column {j}");
            }
        }
        for (rows, cols) in [(37, 29), (485, 485), (3, 5), (4, 4)] {
            let a = Mat::from_fn(rows, cols, |_, _| entry(&mut rng));
            let x: Vec<f64> = (0..rows).map(|_| entry(&mut rng)).collect();
            let mut got = vec![f64::NAN; cols];
            dot_columns(&a, &x, &mut got);
            for (j, g) in got.iter().enumerate() {
                assert_eq!(
                    g.to_bits(),
                    dot(a.col_as_slice(j), &x).to_bits(),
                    "dot_columns: {rows} × {cols}, column {j}"
                );
            }
        }
        // the fused update-and-product against the two passes, with zero coefficients among y
        for (rows, cols) in [(37, 29), (485, 485), (3, 5), (4, 4), (9, 13)] {
            let a = Mat::from_fn(rows, cols, |_, _| entry(&mut rng));
            let x: Vec<f64> = (0..rows).map(|_| entry(&mut rng)).collect();
            let y: Vec<f64> = (0..cols).map(|_| entry(&mut rng)).collect();
            let theta: Vec<f64> = (0..rows).map(|_| entry(&mut rng)).collect();
            let (mut want_a, mut got_a) = (a.clone(), a);
            rank1_add(&mut want_a, &x, &y);
            let mut want = vec![f64::NAN; cols];
            dot_columns(&want_a, &theta, &mut want);
            let mut got = vec![f64::NAN; cols];
            rank1_add_dot_columns(&mut got_a, &x, &y, &theta, &mut got);
            for j in 0..cols {
                assert_eq!(got[j].to_bits(), want[j].to_bits(), "fused product: {rows} × {cols}, column {j}");
                for (g, w) in got_a.col_as_slice(j).iter().zip(want_a.col_as_slice(j)) {
                    assert_eq!(g.to_bits(), w.to_bits(), "fused update: {rows} × {cols}, column {j}");
                }
            }
        }
        // an empty row set gives the empty sum, −0.0, as the iterator does
        let a = Mat::from_fn(4, 9, |i, j| (i + j) as f64);
        let mut out = vec![1.0; 9];
        transpose_matvec_rows(&a, &[], &[0.0; 4], &mut out);
        assert!(out.iter().all(|v| v.to_bits() == (-0.0f64).to_bits()));
    }
}
