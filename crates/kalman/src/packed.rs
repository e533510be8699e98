//! Packed symmetric matrices: the lower triangle only, row by row (n(n+1)/2 entries), so a
//! symmetric covariance takes half the memory of a dense one and stays exactly symmetric.

use faer::Mat;

use crate::KalmanError;
use crate::gaussian::ProcessNoise;

/// Offset of row i of a packed lower triangle.
#[inline]
fn tri(i: usize) -> usize {
    i * (i + 1) / 2
}

/// A symmetric n×n matrix stored as its packed lower triangle.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PackedSym {
    n: usize,
    data: Vec<f64>,
}

impl PackedSym {
    /// c·I.
    pub fn scaled_identity(n: usize, c: f64) -> Self {
        let mut data = vec![0.0; tri(n)];
        for i in 0..n {
            data[tri(i) + i] = c;
        }
        Self { n, data }
    }

    /// The lower triangle of a square matrix (the caller checks symmetry).
    pub fn from_lower(a: &Mat<f64>) -> Self {
        let n = a.nrows();
        let mut data = Vec::with_capacity(tri(n));
        for i in 0..n {
            for j in 0..=i {
                data.push(a[(i, j)]);
            }
        }
        Self { n, data }
    }

    /// The dense matrix (allocates; for inspection and tests).
    pub fn to_mat(&self) -> Mat<f64> {
        Mat::from_fn(self.n, self.n, |i, j| self.get(i, j))
    }

    /// Dimension n.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Entry (i, j) = (j, i).
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        self.data[tri(i) + j]
    }

    /// The packed entries (row i holds (i, 0..=i)).
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    /// Every entry finite.
    pub fn is_finite(&self) -> bool {
        self.data.iter().all(|v| v.is_finite())
    }

    /// out = A x, skipping the zero entries of x (RBF features are block-sparse).
    pub fn matvec(&self, x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for i in 0..self.n {
            let row = &self.data[tri(i)..tri(i) + i + 1];
            let xi = x[i];
            // (i, j) for j < i also contributes to out[j] as (j, i)
            let mut acc = row[i] * xi;
            for (j, &aij) in row[..i].iter().enumerate() {
                acc += aij * x[j];
                if xi != 0.0 {
                    out[j] += aij * xi;
                }
            }
            out[i] += acc;
        }
    }

    /// xᵀ A x, skipping the zero entries of x.
    pub fn quadratic_form(&self, x: &[f64]) -> f64 {
        let mut acc = 0.0;
        for i in 0..self.n {
            if x[i] == 0.0 {
                continue;
            }
            let row = &self.data[tri(i)..tri(i) + i + 1];
            let off: f64 = row[..i].iter().zip(x).map(|(a, b)| a * b).sum();
            acc += x[i] * (2.0 * off + row[i] * x[i]);
        }
        acc
    }

    /// A ← a·A (a = a² of a transition scale).
    pub fn scale(&mut self, a: f64) {
        self.data.iter_mut().for_each(|v| *v *= a);
    }

    /// A ← A + Q.
    pub fn add_noise(&mut self, q: &ProcessNoise) -> Result<(), KalmanError> {
        match q {
            ProcessNoise::Isotropic(v) => (0..self.n).for_each(|i| self.data[tri(i) + i] += v),
            ProcessNoise::Diagonal(d) => d.iter().enumerate().for_each(|(i, v)| self.data[tri(i) + i] += v),
            ProcessNoise::Full(m) => {
                for i in 0..self.n {
                    for j in 0..=i {
                        self.data[tri(i) + j] += m[(i, j)];
                    }
                }
            }
        }
        Ok(())
    }

    /// A ← A − α u uᵀ.
    pub fn rank1_sub(&mut self, alpha: f64, u: &[f64]) {
        for i in 0..self.n {
            let ui = u[i];
            if ui == 0.0 {
                continue;
            }
            for (aij, &uj) in self.data[tri(i)..tri(i) + i + 1].iter_mut().zip(u) {
                *aij -= (ui * uj) * alpha;
            }
        }
    }

    /// A ← A − k uᵀ − u kᵀ + s k kᵀ: the Joseph update (I − k hᵀ) A (I − k hᵀ)ᵀ + r k kᵀ with
    /// u = A h and s = hᵀAh + r.
    pub fn joseph_rank2(&mut self, k: &[f64], u: &[f64], s: f64) {
        for i in 0..self.n {
            let (ki, ui) = (k[i], u[i]);
            for (j, aij) in self.data[tri(i)..tri(i) + i + 1].iter_mut().enumerate() {
                *aij = (*aij - (ki * u[j] + ui * k[j])) + (ki * k[j]) * s;
            }
        }
    }

    /// Bytes of the entries.
    pub fn memory_bytes(&self) -> usize {
        self.data.len() * std::mem::size_of::<f64>()
    }
}

/// A decoded packed matrix: n(n+1)/2 entries, finite, the matrix positive semi-definite (it
/// is symmetric by construction; makrl-core's tolerance).
impl makrl_core::Validate for PackedSym {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let want = if self.n <= makrl_snapshot::MAX_MATRIX_SIDE { Some(tri(self.n)) } else { None };
        match want {
            Some(len) => path.check_len("data", self.data.len(), len)?,
            None => {
                return Err(path.invalid("n", format!("{} is more than {}", self.n, makrl_snapshot::MAX_MATRIX_SIDE)));
            }
        }
        path.check_finite("data", &self.data)?;
        path.check_psd("data", self.n, |i, j| self.get(i, j))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sym(n: usize) -> Mat<f64> {
        Mat::from_fn(n, n, |i, j| {
            let (a, b) = (i.max(j) as f64, i.min(j) as f64);
            (a * 0.37 + b * 1.3).sin() + if i == j { 3.0 } else { 0.0 }
        })
    }

    #[test]
    fn packed_operations_match_the_dense_ones() {
        let n = 9;
        let a = sym(n);
        let p = PackedSym::from_lower(&a);
        assert_eq!(p.to_mat(), a);
        let x: Vec<f64> = (0..n).map(|i| if i % 3 == 1 { 0.0 } else { (i as f64 * 0.7).cos() }).collect();
        let mut y = vec![0.0; n];
        p.matvec(&x, &mut y);
        for i in 0..n {
            let want: f64 = (0..n).map(|j| a[(i, j)] * x[j]).sum();
            assert!((y[i] - want).abs() < 1e-13);
        }
        let q: f64 = (0..n).map(|i| x[i] * y[i]).sum();
        assert!((p.quadratic_form(&x) - q).abs() < 1e-12);
        let (k, u, s) = (x.clone(), y.clone(), 1.7);
        let mut pj = p.clone();
        pj.joseph_rank2(&k, &u, s);
        let mut pr = p.clone();
        pr.rank1_sub(0.3, &u);
        let mut pn = p.clone();
        pn.scale(0.81);
        pn.add_noise(&ProcessNoise::Isotropic(0.5)).unwrap();
        for i in 0..n {
            for j in 0..n {
                let jos = a[(i, j)] - (k[i] * u[j] + u[i] * k[j]) + k[i] * k[j] * s;
                assert!((pj.get(i, j) - jos).abs() < 1e-13);
                assert!((pr.get(i, j) - (a[(i, j)] - 0.3 * u[i] * u[j])).abs() < 1e-13);
                let noise = if i == j { 0.5 } else { 0.0 };
                assert!((pn.get(i, j) - (0.81 * a[(i, j)] + noise)).abs() < 1e-13);
            }
        }
    }
}
