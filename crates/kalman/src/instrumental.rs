//! Recursive instrumental-variable least squares: the TD fixed point (recursive LSTD).

use faer::Mat;

use crate::KalmanError;
use crate::gaussian::check_noise;

/// Recursive instrumental-variable estimation of θ in y = hᵀθ + v with instrument z:
///
/// θ ← θ + P z (y − hᵀθ) / (r + hᵀPz),   P ← P − P z hᵀP / (r + hᵀPz)   (+ q I between steps).
///
/// With q = 0, after N steps θ solves (P₀⁻¹ + Σ z hᵀ/r) θ = P₀⁻¹θ₀ + Σ z y/r exactly — with
/// z = φ(s,a) and h = φ(s,a) − γφ(s′,a*) that is recursive LSTD (Bradtke & Barto 1996), whose
/// fixed point is the TD solution. The Kalman update with h as regressor (z = h, P symmetric)
/// instead minimises the Bellman residual, which is biased towards flat values when the
/// features cannot represent the value exactly (docs/algorithms.md). P is not a covariance
/// (it is not symmetric), so this estimator offers no posterior uncertainty.
#[derive(Clone, Debug)]
pub struct InstrumentalRls {
    mean: Vec<f64>,
    p: Mat<f64>,
    // scratch, sized once: P z, Pᵀh, and the non-zero indices of z and h
    pz: Vec<f64>,
    pth: Vec<f64>,
    nz_z: Vec<usize>,
    nz_h: Vec<usize>,
}

/// What one [`InstrumentalRls::update`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IvUpdate {
    /// y − hᵀθ before the update.
    pub innovation: f64,
    /// r + hᵀPz, the denominator of the gain.
    pub denominator: f64,
}

impl InstrumentalRls {
    /// θ = 0, P = p₀ I of dimension `n`.
    pub fn isotropic(n: usize, p0: f64) -> Self {
        let mut p = Mat::<f64>::zeros(n, n);
        for i in 0..n {
            p[(i, i)] = p0;
        }
        Self {
            mean: vec![0.0; n],
            p,
            pz: vec![0.0; n],
            pth: vec![0.0; n],
            nz_z: Vec::with_capacity(n),
            nz_h: Vec::with_capacity(n),
        }
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// θ̂.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// θ̂, mutably (e.g. to set θ₀).
    pub fn mean_mut(&mut self) -> &mut [f64] {
        &mut self.mean
    }

    /// The gain matrix P (not symmetric in general).
    pub fn gain_matrix(&self) -> &Mat<f64> {
        &self.p
    }

    /// P ← P + q I (forgetting, the analogue of F = I, Q = q I).
    pub fn predict_identity(&mut self, q: f64) -> Result<(), KalmanError> {
        if !(q.is_finite() && q >= 0.0) {
            return Err(KalmanError::NegativeNoise { what: "q", value: q });
        }
        for i in 0..self.dim() {
            self.p[(i, i)] += q;
        }
        Ok(())
    }

    /// One update with instrument `z`, regressor `h`, measurement `y` and noise `r`. The zero
    /// entries of z and h are skipped, so a block-sparse pair costs O(L · nnz) plus the O(L²)
    /// rank-one correction. On error (sizes, non-finite input, r + hᵀPz ≤ 0) nothing changes.
    pub fn update(&mut self, z: &[f64], h: &[f64], y: f64, r: f64) -> Result<IvUpdate, KalmanError> {
        let n = self.dim();
        for (what, v) in [("instrument z", z), ("regressor h", h)] {
            if v.len() != n {
                return Err(KalmanError::Dimension { what, expected: n, got: v.len() });
            }
            if !v.iter().all(|x| x.is_finite()) {
                return Err(KalmanError::NonFinite { what });
            }
        }
        if !y.is_finite() {
            return Err(KalmanError::NonFinite { what: "measurement y" });
        }
        check_noise(r)?;
        self.nz_z.clear();
        self.nz_z.extend((0..n).filter(|&i| z[i] != 0.0));
        self.nz_h.clear();
        self.nz_h.extend((0..n).filter(|&i| h[i] != 0.0));
        // P z from the columns of the non-zero z entries
        self.pz.fill(0.0);
        for &j in &self.nz_z {
            let (col, zj) = (self.p.col_as_slice(j), z[j]);
            for (o, c) in self.pz.iter_mut().zip(col) {
                *o += c * zj;
            }
        }
        // Pᵀh: entry j is column j of P against h's non-zero entries
        for j in 0..n {
            let col = self.p.col_as_slice(j);
            self.pth[j] = self.nz_h.iter().map(|&i| col[i] * h[i]).sum();
        }
        let denominator = r + self.nz_h.iter().map(|&i| h[i] * self.pz[i]).sum::<f64>();
        if !(denominator > 0.0 && denominator.is_finite()) {
            return Err(KalmanError::NonPositiveInnovationVariance { s: denominator });
        }
        let innovation = y - self.nz_h.iter().map(|&i| h[i] * self.mean[i]).sum::<f64>();
        let step = innovation / denominator;
        for (m, k) in self.mean.iter_mut().zip(&self.pz) {
            *m += k * step;
        }
        let inv = 1.0 / denominator;
        for j in 0..n {
            let c = self.pth[j] * inv;
            if c != 0.0 {
                for (pij, u) in self.p.col_as_slice_mut(j).iter_mut().zip(&self.pz) {
                    *pij -= u * c;
                }
            }
        }
        Ok(IvUpdate { innovation, denominator })
    }

    /// Every entry of θ̂ and P finite.
    pub fn validate(&self) -> Result<(), KalmanError> {
        if !self.mean.iter().all(|x| x.is_finite()) {
            return Err(KalmanError::NonFinite { what: "mean" });
        }
        for j in 0..self.dim() {
            if !self.p.col_as_slice(j).iter().all(|x| x.is_finite()) {
                return Err(KalmanError::NonFinite { what: "gain matrix P" });
            }
        }
        Ok(())
    }

    /// Bytes held (θ̂, P and the scratch).
    pub fn memory_bytes(&self) -> usize {
        let n = self.dim();
        (n * n + 3 * n) * 8 + 2 * n * std::mem::size_of::<usize>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Solve A x = b by Gaussian elimination with partial pivoting (test reference).
    #[allow(clippy::needless_range_loop)]
    fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
        let n = b.len();
        for c in 0..n {
            let piv = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs())).unwrap();
            a.swap(c, piv);
            b.swap(c, piv);
            for r in c + 1..n {
                let f = a[r][c] / a[c][c];
                for k in c..n {
                    a[r][k] -= f * a[c][k];
                }
                b[r] -= f * b[c];
            }
        }
        let mut x = vec![0.0; n];
        for r in (0..n).rev() {
            x[r] = (b[r] - (r + 1..n).map(|k| a[r][k] * x[k]).sum::<f64>()) / a[r][r];
        }
        x
    }

    /// After N updates with q = 0, θ̂ equals the batch solution of
    /// (P₀⁻¹ + Σ z hᵀ/r) θ = Σ z y / r, and P its inverse, for block-sparse LSTD-like pairs.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn recursion_equals_the_batch_instrumental_solution() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let (n, block, p0, r, gamma) = (12, 4, 10.0, 2.0, 0.9);
        let mut iv = InstrumentalRls::isotropic(n, p0);
        let mut a: Vec<Vec<f64>> =
            (0..n).map(|i| (0..n).map(|j| if i == j { 1.0 / p0 } else { 0.0 }).collect()).collect();
        let mut b = vec![0.0; n];
        for _ in 0..200 {
            let (act, act_next) = (rng.random_range(0..3), rng.random_range(0..3));
            let mut z = vec![0.0; n];
            let mut h = vec![0.0; n];
            for k in 0..block {
                z[act * block + k] = rng.random_range(-1.0..1.0);
                h[act * block + k] += z[act * block + k];
                h[act_next * block + k] -= gamma * rng.random_range(-1.0..1.0);
            }
            let y = rng.random_range(-3.0..3.0);
            iv.update(&z, &h, y, r).unwrap();
            for i in 0..n {
                for j in 0..n {
                    a[i][j] += z[i] * h[j] / r;
                }
                b[i] += z[i] * y / r;
            }
        }
        let want = solve(a.clone(), b);
        for (got, w) in iv.mean().iter().zip(&want) {
            assert!((got - w).abs() < 1e-9 * (1.0 + w.abs()), "{got} vs {w}");
        }
        // P = A⁻¹: A P e_j = e_j
        for j in 0..n {
            for i in 0..n {
                let v: f64 = (0..n).map(|k| a[i][k] * iv.gain_matrix()[(k, j)]).sum();
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-9, "(A P)[{i},{j}] = {v}");
            }
        }
    }

    #[test]
    fn bad_input_is_a_typed_error_and_changes_nothing() {
        let mut iv = InstrumentalRls::isotropic(3, 1.0);
        let before = (iv.mean().to_vec(), iv.gain_matrix().clone());
        let z = [1.0, 0.0, 0.0];
        assert!(matches!(iv.update(&z, &[1.0, 0.0], 1.0, 1.0), Err(KalmanError::Dimension { .. })));
        assert!(matches!(iv.update(&z, &[f64::NAN, 0.0, 0.0], 1.0, 1.0), Err(KalmanError::NonFinite { .. })));
        assert!(matches!(iv.update(&z, &z, 1.0, -1.0), Err(KalmanError::NegativeNoise { .. })));
        // r + hᵀPz = 0.5 − 1 < 0
        let err = iv.update(&z, &[-1.0, 0.0, 0.0], 1.0, 0.5).unwrap_err();
        assert!(matches!(err, KalmanError::NonPositiveInnovationVariance { .. }));
        assert_eq!((iv.mean().to_vec(), iv.gain_matrix().clone()), before);
        assert!(iv.predict_identity(-1.0).is_err());
    }
}
