//! A posterior at the TD fixed point: the sandwich covariance of an instrumental (LSTD) estimate.
//!
//! The instrumental estimators of [`crate::instrumental`] solve
//!
//! A θ̂ = b,   A = A₀ + Σₜ zₜ hₜᵀ / r,   b = A₀θ₀ + Σₜ zₜ yₜ / r,   A₀ = I / p₀,
//!
//! and keep P = A⁻¹. If yₜ = hₜᵀθ* + vₜ with a noise vₜ that has mean zero given the instrument
//! (in TD, vₜ is a martingale difference along the trajectory), and θ* ~ N(θ₀, p₀ I) a priori,
//! then θ* − θ̂ = A⁻¹ (A₀(θ* − θ₀) − Σₜ zₜ vₜ / r), whose covariance is the *sandwich*
//!
//! Σ = P C Pᵀ,   C = A₀ + Σₜ wₜ zₜ zₜᵀ,   wₜ = vₜ² / r².
//!
//! With z = h (ordinary regression) and wₜ = 1/r this is exactly the Bayesian posterior
//! covariance P of the Kalman update, so Σ generalises it to the instrumental (TD fixed point)
//! case. Unknown vₜ² is replaced by the squared innovation eₜ² = (yₜ − hₜᵀθ̂ₜ₋₁)², the
//! heteroscedasticity-robust (Eicker–Huber–White) form built from recursive residuals, each a
//! prediction from the data before it (like the jackknife's HC3, it errs wide when few data
//! are in; the a-posteriori residual (yₜ − hₜᵀθ̂ₜ)² errs narrow, which is worse for
//! exploration). A pooled estimate (one noise variance for every step, e.g. an MMAE bank's)
//! gives the homoscedastic posterior instead, which is what exploration wants with few data
//! (makrl-runner's tests/posterior_bandit.rs). On a policy-evaluation chain the 95 % intervals
//! cover the true values for 96.6 % (robust) and 97.4 % (pooled) of 2048 (state, seed) pairs
//! (tests/calibration.rs).
//!
//! [`SandwichMeat`] keeps C as a lower Cholesky factor R (C = s · R Rᵀ with a scalar s) under
//! rank-one updates, so nothing is ever factorised from scratch: a step costs O((L − k)²) for
//! an instrument whose first non-zero entry is k (O(L²) at most), a draw θ̃ = θ̂ + P R ξ costs
//! O(L²), and a variance xᵀΣx = s‖Rᵀ(Pᵀx)‖² costs O(L · nnz(x) + L²). Forgetting is a true
//! factor on the whole system, A ← βA and C ← βC (so P ← P/β), applied to the scalar s in O(1)
//! and to P in one O(L²) pass.
//!
//! [`LstdPosterior`] joins the pieces for a weight vector (MAK-TD's θ): the recursive LSTD mean
//! of [`InstrumentalRls`] with this covariance. A step whose denominator r + hᵀPz is not
//! positive is skipped and counted ([`PosteriorStep::Skipped`]), never an error.
//!
//! The same state can be built from the batch sums instead (e.g. to refit the posterior on
//! data whose features have changed): with forgetting β before each of the steps t = 1…N,
//! datum t weighs ωₜ = β^{N−t} and the prior β^N,
//!
//! A = β^N A₀ + Σₜ ωₜ zₜhₜᵀ/r,   b = β^N A₀θ₀ + Σₜ ωₜ zₜyₜ/r,   C = β^N A₀ + Σₜ ωₜ (v̂ₜ²/r²) zₜzₜᵀ,
//!
//! and [`InstrumentalRls::from_system`] (P = A⁻¹, θ̂ = P b), [`SandwichMeat::from_meat`]
//! (R = chol(C), s = 1) and [`LstdPosterior::from_parts`] give the θ̂, P, C and Σ = P C Pᵀ the
//! recursion holds, to rounding. O(L³) instead of the recursion's O(N L²).

use faer::{Mat, Side};

use crate::KalmanError;
use crate::gaussian::{check_square, check_symmetric};
use crate::instrumental::{InstrumentalRls, IvUpdate, check_pair};
use crate::kernels::{all_finite, mat_all_finite, matvec};

/// The meat C = A₀ + Σ wₜ zₜ zₜᵀ of the sandwich Σ = P C Pᵀ, as C = s · R Rᵀ with R lower
/// triangular (see the module docs).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SandwichMeat {
    #[serde(with = "makrl_snapshot::mat")]
    factor: Mat<f64>,
    scale: f64,
    // scratch: the rank-one update's working vector, Pᵀx and R ξ
    work: Vec<f64>,
    pt_x: Vec<f64>,
    r_xi: Vec<f64>,
}

impl SandwichMeat {
    /// C = I / p₀ (the prior precision A₀) of dimension `n`.
    pub fn prior(n: usize, p0: f64) -> Self {
        let mut factor = Mat::<f64>::zeros(n, n);
        let d = (1.0 / p0).sqrt();
        for i in 0..n {
            factor[(i, i)] = d;
        }
        Self { factor, scale: 1.0, work: vec![0.0; n], pt_x: vec![0.0; n], r_xi: vec![0.0; n] }
    }

    /// The meat of a given C: C = R Rᵀ with R = chol(C) (lower, positive diagonal) and s = 1,
    /// O(n³). This is the state [`SandwichMeat::prior`] reaches by `forget(β)` and
    /// `add(zₜ, wₜ)` at steps t = 1…N when C = β^N A₀ + Σₜ β^{N−t} wₜ zₜzₜᵀ (the meat's scale s
    /// and the split of C between s and R differ, C does not).
    ///
    /// C must be square, finite, symmetric to a relative 1e-10 ([`KalmanError::Dimension`],
    /// [`KalmanError::NonFinite`], [`KalmanError::Asymmetric`]) and positive definite with a
    /// factor whose diagonal is at least 1e-100 (the rank-one updates divide by it), else
    /// [`KalmanError::NotPositiveDefinite`]. Only C's lower triangle is factorised.
    pub fn from_meat(c: &Mat<f64>) -> Result<Self, KalmanError> {
        const WHAT: &str = "sandwich meat C";
        let n = c.nrows();
        check_square(c, n, WHAT)?;
        check_symmetric(c, WHAT)?;
        let llt = c.llt(Side::Lower).map_err(|_| KalmanError::NotPositiveDefinite { what: WHAT })?;
        // faer's L is zero above the diagonal, as a stored factor must be
        let factor = llt.L().to_owned();
        if (0..n).any(|k| !(factor[(k, k)].is_finite() && factor[(k, k)] >= 1.0 / makrl_core::MAX_MAGNITUDE)) {
            return Err(KalmanError::NotPositiveDefinite { what: WHAT });
        }
        Ok(Self { factor, scale: 1.0, work: vec![0.0; n], pt_x: vec![0.0; n], r_xi: vec![0.0; n] })
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.work.len()
    }

    /// C += w z zᵀ (w ≥ 0), by a rank-one Cholesky update that starts at z's first non-zero.
    pub fn add(&mut self, z: &[f64], weight: f64) -> Result<(), KalmanError> {
        let n = self.dim();
        if z.len() != n {
            return Err(KalmanError::Dimension { what: "instrument z", expected: n, got: z.len() });
        }
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(KalmanError::NegativeNoise { what: "meat weight", value: weight });
        }
        if !all_finite(z) {
            return Err(KalmanError::NonFinite { what: "instrument z" });
        }
        if weight == 0.0 {
            return Ok(());
        }
        let Some(first) = z.iter().position(|&x| x != 0.0) else { return Ok(()) };
        let c = (weight / self.scale).sqrt();
        self.work.iter_mut().zip(z).for_each(|(w, &x)| *w = c * x);
        for k in first..n {
            let xk = self.work[k];
            if xk == 0.0 {
                continue; // a Givens rotation by angle 0
            }
            let rkk = self.factor[(k, k)];
            let rho = rkk.hypot(xk);
            if !(rho.is_finite() && rho > 0.0) {
                // only by overflow (the inputs are finite): R is left part-updated, and says so
                // through validate()
                return Err(KalmanError::NonFinite { what: "sandwich factor R" });
            }
            // the rotation (c, s) = (ρ, x_k)/R_kk, applied as multiplications (no division in
            // the O(L) loop)
            let (cos, sin, inv_cos) = (rho / rkk, xk / rkk, rkk / rho);
            let col = self.factor.col_as_slice_mut(k);
            col[k] = rho;
            for (rik, xi) in col[k + 1..].iter_mut().zip(&mut self.work[k + 1..]) {
                *rik = (*rik + sin * *xi) * inv_cos;
                *xi = cos * *xi - sin * *rik;
            }
        }
        Ok(())
    }

    /// C ← β C (forgetting; 0 < β ≤ 1), in O(1).
    pub fn forget(&mut self, beta: f64) {
        self.scale *= beta;
        if self.scale < 1e-150 {
            // fold the scalar into R before it underflows
            let root = self.scale.sqrt();
            for j in 0..self.dim() {
                self.factor.col_as_slice_mut(j).iter_mut().for_each(|x| *x *= root);
            }
            self.scale = 1.0;
        }
    }

    /// C as a dense matrix (tests and diagnostics; allocates).
    pub fn meat(&self) -> Mat<f64> {
        &self.factor * self.factor.transpose() * faer::Scale(self.scale)
    }

    /// Σ = P C Pᵀ as a dense matrix (tests and diagnostics; allocates).
    pub fn covariance(&self, p: &Mat<f64>) -> Mat<f64> {
        p * self.meat() * p.transpose()
    }

    /// out = mean + scale · P R ξ √s: a draw from N(mean, scale² Σ) given standard normals ξ.
    pub fn draw_into(
        &mut self,
        p: &Mat<f64>,
        mean: &[f64],
        normals: &[f64],
        scale: f64,
        out: &mut [f64],
    ) -> Result<(), KalmanError> {
        let n = self.dim();
        for (what, len) in [("mean", mean.len()), ("normals", normals.len()), ("draw", out.len())] {
            if len != n {
                return Err(KalmanError::Dimension { what, expected: n, got: len });
            }
        }
        // R ξ for lower-triangular R, column by column
        self.r_xi.fill(0.0);
        for (k, &xk) in normals.iter().enumerate() {
            if xk != 0.0 {
                let col = &self.factor.col_as_slice(k)[k..];
                for (o, r) in self.r_xi[k..].iter_mut().zip(col) {
                    *o += r * xk;
                }
            }
        }
        matvec(p, &self.r_xi, out);
        let c = scale * self.scale.sqrt();
        for (o, m) in out.iter_mut().zip(mean) {
            *o = m + c * *o;
        }
        if all_finite(out) { Ok(()) } else { Err(KalmanError::NonFinite { what: "posterior draw" }) }
    }

    /// xᵀΣx = s ‖Rᵀ(Pᵀx)‖² for an x that is zero outside `block` at offset `off`.
    pub fn block_variance(&mut self, p: &Mat<f64>, off: usize, block: &[f64]) -> f64 {
        crate::kernels::transpose_matvec_block(p, off, block, &mut self.pt_x);
        self.factor_quadratic()
    }

    /// xᵀΣx = s ‖Rᵀ(Pᵀx)‖² for a dense x (its zero entries are skipped).
    pub fn variance(&mut self, p: &Mat<f64>, x: &[f64]) -> f64 {
        for (j, u) in self.pt_x.iter_mut().enumerate() {
            let col = p.col_as_slice(j);
            *u = x.iter().zip(col).filter(|(xi, _)| **xi != 0.0).map(|(xi, c)| xi * c).sum();
        }
        self.factor_quadratic()
    }

    /// s ‖Rᵀ u‖² for the u in `pt_x`.
    fn factor_quadratic(&self) -> f64 {
        let mut acc = 0.0;
        for k in 0..self.dim() {
            let col = &self.factor.col_as_slice(k)[k..];
            let v: f64 = col.iter().zip(&self.pt_x[k..]).map(|(r, u)| r * u).sum();
            acc += v * v;
        }
        self.scale * acc
    }

    /// Every entry of R finite.
    pub fn validate(&self) -> Result<(), KalmanError> {
        if mat_all_finite(&self.factor) && self.scale.is_finite() {
            Ok(())
        } else {
            Err(KalmanError::NonFinite { what: "sandwich factor R" })
        }
    }

    /// Bytes held (R and the scratch).
    pub fn memory_bytes(&self) -> usize {
        let n = self.dim();
        (n * n + 3 * n + 1) * 8
    }
}

/// What one [`LstdPosterior::update`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PosteriorStep {
    /// The step was applied.
    Applied(IvUpdate),
    /// r + hᵀPz was not positive (or not finite): the step changed nothing but the forgetting
    /// and was counted.
    Skipped {
        /// The offending denominator.
        denominator: f64,
    },
}

/// The posterior N(θ̂, Σ) of a weight vector at the TD fixed point: θ̂ the recursive LSTD
/// solution ([`InstrumentalRls`] with one noise `r`), Σ = P C Pᵀ its sandwich covariance
/// (module docs), with forgetting factor β.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct LstdPosterior {
    estimate: InstrumentalRls,
    meat: SandwichMeat,
    r: f64,
    forgetting: f64,
    skipped: u64,
}

impl LstdPosterior {
    /// θ̂ = 0, P = p₀ I and C = I/p₀ of dimension `n`, noise `r` > 0 and forgetting
    /// 0 < β ≤ 1 (1: none).
    pub fn isotropic(n: usize, p0: f64, r: f64, forgetting: f64) -> Result<Self, KalmanError> {
        check_forgetting(forgetting)?;
        crate::gaussian::check_noise(r)?;
        if !(p0.is_finite() && p0 > 0.0) {
            return Err(KalmanError::NegativeNoise { what: "p0", value: p0 });
        }
        Ok(Self {
            estimate: InstrumentalRls::isotropic(n, p0),
            meat: SandwichMeat::prior(n, p0),
            r,
            forgetting,
            skipped: 0,
        })
    }

    /// The posterior of its parts: the estimate (θ̂, P), the meat C, the noise r and forgetting
    /// β its later steps use, and the count of steps skipped so far.
    ///
    /// With the batch forms of the module docs, `estimate` = [`InstrumentalRls::from_system`]
    /// of A = β^N A₀ + Σ ωₜ zₜhₜᵀ/r and b = β^N A₀θ₀ + Σ ωₜ zₜyₜ/r, and `meat` =
    /// [`SandwichMeat::from_meat`] of C = β^N A₀ + Σ ωₜ (v̂ₜ²/r²) zₜzₜᵀ (ωₜ = β^{N−t}), this is
    /// the posterior that [`LstdPosterior::isotropic`]`(n, p₀, r, β)` holds after
    /// [`LstdPosterior::update`] on those N steps (a skipped step is in none of the sums), so
    /// Σ = P C Pᵀ is the batch sandwich A⁻¹ C A⁻ᵀ.
    ///
    /// The parts are checked as a decoded state is ([`makrl_core::validate_state`]): one
    /// dimension, r > 0, 0 < β ≤ 1, the counter at most [`makrl_core::MAX_COUNTER`], the
    /// estimate and meat valid; a failure is [`KalmanError::InvalidState`] naming the field.
    pub fn from_parts(
        estimate: InstrumentalRls,
        meat: SandwichMeat,
        r: f64,
        forgetting: f64,
        skipped: u64,
    ) -> Result<Self, KalmanError> {
        let posterior = Self { estimate, meat, r, forgetting, skipped };
        makrl_core::validate_state(&posterior)?;
        Ok(posterior)
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.estimate.dim()
    }

    /// θ̂.
    pub fn mean(&self) -> &[f64] {
        self.estimate.mean()
    }

    /// θ̂, mutably (e.g. to set θ₀).
    pub fn mean_mut(&mut self) -> &mut [f64] {
        self.estimate.mean_mut()
    }

    /// P = A⁻¹.
    pub fn gain_matrix(&self) -> &Mat<f64> {
        self.estimate.gain_matrix()
    }

    /// The meat of the sandwich.
    pub fn meat(&self) -> &SandwichMeat {
        &self.meat
    }

    /// Steps skipped for a non-positive denominator.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Forget (β), then the LSTD step with instrument `z`, regressor `h` and target `y`, then
    /// C += (v̂²/r²) z zᵀ with v̂² = `noise(e)` the noise variance estimated at the innovation
    /// e = y − hᵀθ̂: [`robust`] (v̂² = e², module docs), or a pooled estimate such as an MMAE
    /// bank's (then Σ is the Bayesian posterior of regression when z = h and v̂² = r). Bad
    /// input (sizes, non-finite values) is an error that changes nothing.
    pub fn update(
        &mut self,
        z: &[f64],
        h: &[f64],
        y: f64,
        noise: impl FnOnce(f64) -> f64,
    ) -> Result<PosteriorStep, KalmanError> {
        if self.forgetting != 1.0 {
            // bad input must leave everything unchanged, so it is refused before forgetting
            // (without forgetting, the estimator's own checks come first)
            check_pair(self.dim(), z, h)?;
            if !y.is_finite() {
                return Err(KalmanError::NonFinite { what: "measurement y" });
            }
            self.estimate.forget(self.forgetting)?;
            self.meat.forget(self.forgetting);
        }
        match self.estimate.update(z, h, y, self.r) {
            Ok(step) => {
                self.meat.add(z, noise(step.innovation) / (self.r * self.r))?;
                Ok(PosteriorStep::Applied(step))
            }
            Err(KalmanError::NonPositiveInnovationVariance { s }) => {
                self.skipped += 1;
                Ok(PosteriorStep::Skipped { denominator: s })
            }
            Err(e) => Err(e),
        }
    }

    /// out = θ̂ + scale · P R ξ: a draw from N(θ̂, scale² Σ) given standard normals ξ.
    pub fn draw_into(&mut self, normals: &[f64], scale: f64, out: &mut [f64]) -> Result<(), KalmanError> {
        self.meat.draw_into(self.estimate.gain_matrix(), self.estimate.mean(), normals, scale, out)
    }

    /// xᵀΣx for x zero outside `block` at `off` (e.g. φ(s, a) of block features).
    pub fn block_variance(&mut self, off: usize, block: &[f64]) -> f64 {
        self.meat.block_variance(self.estimate.gain_matrix(), off, block)
    }

    /// xᵀΣx for a dense x.
    pub fn variance(&mut self, x: &[f64]) -> f64 {
        self.meat.variance(self.estimate.gain_matrix(), x)
    }

    /// Σ = P C Pᵀ as a dense matrix (tests and diagnostics; allocates).
    pub fn covariance(&self) -> Mat<f64> {
        self.meat.covariance(self.estimate.gain_matrix())
    }

    /// Every entry finite.
    pub fn validate(&self) -> Result<(), KalmanError> {
        self.estimate.validate()?;
        self.meat.validate()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.estimate.memory_bytes() + self.meat.memory_bytes()
    }
}

/// The robust noise estimate of [`LstdPosterior::update`]: the squared innovation.
pub fn robust(innovation: f64) -> f64 {
    innovation * innovation
}

/// 0 < β ≤ 1.
pub(crate) fn check_forgetting(beta: f64) -> Result<(), KalmanError> {
    if beta > 0.0 && beta <= 1.0 {
        Ok(())
    } else {
        Err(KalmanError::NegativeNoise { what: "forgetting factor β (0 < β ≤ 1)", value: beta })
    }
}

/// A decoded meat: R square, a lower Cholesky factor (zero above the diagonal, a positive
/// diagonal), the scale s in (0, 1] (it starts at 1 and forgetting only shrinks it until it is
/// folded into R), the scratch sized for R and finite.
impl makrl_core::Validate for SandwichMeat {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let n = self.work.len();
        path.check_shape("factor", (self.factor.nrows(), self.factor.ncols()), n, n)?;
        path.check_lower_cholesky("factor", n, |i, j| self.factor[(i, j)])?;
        if !(self.scale > 0.0 && self.scale <= 1.0) {
            return Err(path.invalid("scale", format!("{} is outside (0, 1]", self.scale)));
        }
        for (field, v) in [("work", &self.work), ("pt_x", &self.pt_x), ("r_xi", &self.r_xi)] {
            path.check_len(field, v.len(), n)?;
            path.check_finite(field, v)?;
        }
        Ok(())
    }
}

/// A decoded LSTD posterior: the estimate and the meat valid and of one dimension, r > 0,
/// 0 < β ≤ 1, the skip counter in range.
impl makrl_core::Validate for LstdPosterior {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        path.child("estimate", &self.estimate)?;
        path.child("meat", &self.meat)?;
        path.check_eq("meat.factor (dimension)", self.meat.dim(), self.estimate.dim())?;
        path.check_positive("r", self.r)?;
        if !(self.forgetting > 0.0 && self.forgetting <= 1.0) {
            return Err(path.invalid("forgetting", format!("{} is outside (0, 1]", self.forgetting)));
        }
        path.check_counter("skipped", self.skipped)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::instrumental::tests::{lstd_pair, solve};
    use rand::{RngExt, SeedableRng};

    fn dense(n: usize, f: impl Fn(usize, usize) -> f64) -> Vec<Vec<f64>> {
        (0..n).map(|i| (0..n).map(|j| f(i, j)).collect()).collect()
    }

    fn assert_close(got: f64, want: f64, tol: f64, what: &str) {
        assert!((got - want).abs() <= tol * (1.0 + want.abs()), "{what}: {got} vs {want}");
    }

    /// With forgetting β, after N steps θ̂ solves the exponentially weighted batch system
    /// (β^N A₀ + Σ β^{N−t} z hᵀ/r) θ = Σ β^{N−t} z y/r, and R Rᵀ s equals the batch meat
    /// β^N A₀ + Σ β^{N−t} (eₜ/r)² z zᵀ with the recorded innovations; Σ = P C Pᵀ follows.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn recursion_equals_the_batch_posterior_with_forgetting() {
        for beta in [1.0, 0.97] {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
            let (n, block, p0, r, gamma) = (12, 4, 10.0, 2.0, 0.9);
            let mut post = LstdPosterior::isotropic(n, p0, r, beta).unwrap();
            let mut a = dense(n, |i, j| if i == j { 1.0 / p0 } else { 0.0 });
            let mut c = a.clone();
            let mut b = vec![0.0; n];
            for _ in 0..150 {
                let (z, h) = lstd_pair(&mut rng, n, block, gamma);
                let y = rng.random_range(-3.0..3.0);
                let PosteriorStep::Applied(step) = post.update(&z, &h, y, robust).unwrap() else { panic!("skipped") };
                let w = (step.innovation / r).powi(2);
                for i in 0..n {
                    for j in 0..n {
                        a[i][j] = beta * a[i][j] + z[i] * h[j] / r;
                        c[i][j] = beta * c[i][j] + w * z[i] * z[j];
                    }
                    b[i] = beta * b[i] + z[i] * y / r;
                }
            }
            let want = solve(a.clone(), b);
            for (got, w) in post.mean().iter().zip(&want) {
                assert_close(*got, *w, 1e-8, "θ̂");
            }
            let meat = post.meat().meat();
            for i in 0..n {
                for j in 0..n {
                    assert_close(meat[(i, j)], c[i][j], 1e-10, "C");
                }
            }
            // Σ against P C Pᵀ with P = A⁻¹ solved column by column
            let p_cols: Vec<Vec<f64>> =
                (0..n).map(|j| solve(a.clone(), (0..n).map(|i| if i == j { 1.0 } else { 0.0 }).collect())).collect();
            let sigma = post.covariance();
            for i in 0..n {
                for j in 0..n {
                    let want: f64 =
                        (0..n).map(|k| (0..n).map(|l| p_cols[k][i] * c[k][l] * p_cols[l][j]).sum::<f64>()).sum();
                    assert_close(sigma[(i, j)], want, 1e-8, "Σ");
                }
            }
        }
    }

    /// The largest |got − want| over the largest |want|: the error relative to the largest entry.
    pub(crate) fn relative_gap(got: &Mat<f64>, want: &Mat<f64>) -> f64 {
        assert_eq!((got.nrows(), got.ncols()), (want.nrows(), want.ncols()));
        let (mut gap, mut largest) = (0.0_f64, 0.0_f64);
        for j in 0..want.ncols() {
            for i in 0..want.nrows() {
                gap = gap.max((got[(i, j)] - want[(i, j)]).abs());
                largest = largest.max(want[(i, j)].abs());
            }
        }
        gap / largest
    }

    /// [`relative_gap`] of two vectors.
    pub(crate) fn relative_gap_vec(got: &[f64], want: &[f64]) -> f64 {
        let column = |v: &[f64]| Mat::from_fn(v.len(), 1, |i, _| v[i]);
        relative_gap(&column(got), &column(want))
    }

    /// R1 (docs/design/learned-features.md §2.3): the batch forms rebuild the recursion's
    /// state. On a block-sparse stream with a constant meat weight (a pooled v̂²), for β = 1 and
    /// β = 0.97, A, b and C are summed densely with each datum's weight written out (datum t of
    /// N: β^{N−t}; the prior A₀ = I/p₀: β^N), and `from_system`, `from_meat` and `from_parts`
    /// give θ̂, P, C and Σ = P C Pᵀ equal to the recursion's to 1e-9 of each one's largest
    /// entry. A step the recursion skipped (r + hᵀPz ≤ 0) is in none of the sums but still
    /// counts in N, as its forgetting does. The rebuilt posterior is a valid state and its next
    /// steps are the recursion's.
    #[test]
    fn the_batch_forms_equal_the_recursion() {
        let (n, block, p0, r, gamma, steps, pooled) = (12, 4, 10.0, 2.0, 0.9, 150, 1.7);
        for beta in [1.0, 0.97] {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(23);
            let mut post = LstdPosterior::isotropic(n, p0, r, beta).unwrap();
            let mut stream = Vec::with_capacity(steps);
            for _ in 0..steps {
                let (z, h) = lstd_pair(&mut rng, n, block, gamma);
                let y = rng.random_range(-3.0..3.0);
                let applied = matches!(post.update(&z, &h, y, |_| pooled).unwrap(), PosteriorStep::Applied(_));
                stream.push((z, h, y, applied));
            }
            let skipped = stream.iter().filter(|s| !s.3).count();
            assert_eq!(post.skipped(), skipped as u64);
            let horizon = steps as i32;
            let prior = beta.powi(horizon) / p0;
            let mut a = Mat::from_fn(n, n, |i, j| if i == j { prior } else { 0.0 });
            let mut c = a.clone();
            let mut b = vec![0.0; n];
            let meat_weight = pooled / (r * r);
            for (t, (z, h, y, _)) in stream.iter().enumerate().filter(|(_, s)| s.3) {
                let omega = beta.powi(horizon - 1 - t as i32);
                for j in 0..n {
                    for i in 0..n {
                        a[(i, j)] += omega * z[i] * h[j] / r;
                        c[(i, j)] += omega * meat_weight * z[i] * z[j];
                    }
                    b[j] += omega * z[j] * y / r;
                }
            }
            let estimate = InstrumentalRls::from_system(&a, &b).unwrap();
            let meat = SandwichMeat::from_meat(&c).unwrap();
            let mut rebuilt = LstdPosterior::from_parts(estimate, meat, r, beta, post.skipped()).unwrap();
            makrl_core::validate_state(&rebuilt).unwrap();
            let gaps = [
                ("θ̂", relative_gap_vec(rebuilt.mean(), post.mean())),
                ("P", relative_gap(rebuilt.gain_matrix(), post.gain_matrix())),
                ("C", relative_gap(&rebuilt.meat().meat(), &post.meat().meat())),
                ("Σ", relative_gap(&rebuilt.covariance(), &post.covariance())),
            ];
            eprintln!("β = {beta}, {skipped} of {steps} steps skipped: {gaps:?}");
            for (what, gap) in gaps {
                assert!(gap < 1e-9, "β = {beta}: {what} is {gap:e} (of its largest entry) off the recursion");
            }
            // both continue alike: the rebuilt state is a working posterior, not a snapshot
            for _ in 0..20 {
                let (z, h) = lstd_pair(&mut rng, n, block, gamma);
                let y = rng.random_range(-3.0..3.0);
                post.update(&z, &h, y, |_| pooled).unwrap();
                rebuilt.update(&z, &h, y, |_| pooled).unwrap();
            }
            let gap = relative_gap_vec(rebuilt.mean(), post.mean());
            assert!(gap < 1e-9, "β = {beta}: θ̂ {gap:e} apart 20 steps on");
            let gap = relative_gap(&rebuilt.covariance(), &post.covariance());
            assert!(gap < 1e-9, "β = {beta}: Σ {gap:e} apart 20 steps on");
        }
    }

    /// `from_meat` refuses a meat that is not square, finite, symmetric or positive definite,
    /// and factorises one that is (R lower with a positive diagonal, R Rᵀ = C); `from_parts`
    /// refuses parts a decoded state could not hold, naming the field.
    #[test]
    fn bad_parts_are_typed_errors() {
        let c = Mat::from_fn(3, 3, |i, j| if i == j { 2.0 } else { 0.5 });
        let meat = SandwichMeat::from_meat(&c).unwrap();
        assert!(relative_gap(&meat.meat(), &c) < 1e-15);
        makrl_core::validate_state(&meat).unwrap();
        let e = SandwichMeat::from_meat(&Mat::zeros(3, 2));
        assert!(matches!(e, Err(KalmanError::Dimension { .. })), "{e:?}");
        let mut bad = c.clone();
        bad[(2, 1)] = f64::NAN;
        assert!(matches!(SandwichMeat::from_meat(&bad), Err(KalmanError::NonFinite { .. })));
        bad[(2, 1)] = 0.7;
        assert!(matches!(SandwichMeat::from_meat(&bad), Err(KalmanError::Asymmetric { .. })));
        // eigenvalues 1 ± 2: indefinite
        let indefinite = Mat::from_fn(2, 2, |i, j| if i == j { 1.0 } else { 2.0 });
        assert!(matches!(SandwichMeat::from_meat(&indefinite), Err(KalmanError::NotPositiveDefinite { .. })));
        assert!(matches!(SandwichMeat::from_meat(&Mat::zeros(2, 2)), Err(KalmanError::NotPositiveDefinite { .. })));

        let estimate = InstrumentalRls::isotropic(3, 1.0);
        let ok = LstdPosterior::from_parts(estimate.clone(), meat.clone(), 2.0, 0.9, 4).unwrap();
        assert_eq!((ok.skipped(), ok.mean()), (4, &[0.0; 3][..]));
        let field = |e: Result<LstdPosterior, KalmanError>| match e {
            Err(KalmanError::InvalidState(invalid)) => invalid.path,
            other => panic!("{other:?}"),
        };
        let short = SandwichMeat::prior(2, 1.0);
        assert_eq!(field(LstdPosterior::from_parts(estimate.clone(), short, 2.0, 0.9, 0)), "meat.factor (dimension)");
        assert_eq!(field(LstdPosterior::from_parts(estimate.clone(), meat.clone(), 0.0, 0.9, 0)), "r");
        assert_eq!(field(LstdPosterior::from_parts(estimate.clone(), meat.clone(), 2.0, 1.5, 0)), "forgetting");
        let e = LstdPosterior::from_parts(estimate, meat, 2.0, 1.0, makrl_core::MAX_COUNTER + 1);
        assert_eq!(field(e), "skipped");
    }

    /// Regression (z = h) with weights 1/r in place of (e/r)²: the sandwich collapses to the
    /// Kalman posterior P, checked through the meat's algebra: P (A₀ + Σ h hᵀ/r) Pᵀ = P.
    #[test]
    fn with_z_equal_h_the_sandwich_is_the_kalman_posterior() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let (n, p0, r) = (6, 3.0, 0.5);
        let mut iv = InstrumentalRls::isotropic(n, p0);
        let mut meat = SandwichMeat::prior(n, p0);
        for _ in 0..40 {
            let h: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            iv.update(&h, &h, rng.random_range(-1.0..1.0), r).unwrap();
            meat.add(&h, 1.0 / r).unwrap();
        }
        let sigma = meat.covariance(iv.gain_matrix());
        for i in 0..n {
            for j in 0..n {
                assert_close(sigma[(i, j)], iv.gain_matrix()[(i, j)], 1e-9, "Σ = P");
            }
        }
    }

    /// Draws with unit normals eₖ are the columns of P R √s, so Σₖ (θ̃ₖ − θ̂)(θ̃ₖ − θ̂)ᵀ = Σ;
    /// the block and dense variances equal xᵀΣx.
    #[test]
    fn draws_and_variances_match_the_dense_covariance() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(8);
        let (n, block) = (10, 5);
        let mut post = LstdPosterior::isotropic(n, 2.0, 1.5, 0.99).unwrap();
        for _ in 0..60 {
            let (z, h) = lstd_pair(&mut rng, n, block, 0.8);
            post.update(&z, &h, rng.random_range(-2.0..2.0), robust).unwrap();
        }
        let sigma = post.covariance();
        let mut outer = Mat::<f64>::zeros(n, n);
        let mut draw = vec![0.0; n];
        for k in 0..n {
            let e: Vec<f64> = (0..n).map(|i| if i == k { 1.0 } else { 0.0 }).collect();
            post.draw_into(&e, 2.0, &mut draw).unwrap();
            let d: Vec<f64> = draw.iter().zip(post.mean()).map(|(a, b)| (a - b) / 2.0).collect();
            for i in 0..n {
                for j in 0..n {
                    outer[(i, j)] += d[i] * d[j];
                }
            }
        }
        let x: Vec<f64> = (0..n).map(|i| if i >= block { rng.random_range(-1.0..1.0) } else { 0.0 }).collect();
        let want: f64 = (0..n).map(|i| (0..n).map(|j| x[i] * sigma[(i, j)] * x[j]).sum::<f64>()).sum();
        for i in 0..n {
            for j in 0..n {
                assert_close(outer[(i, j)], sigma[(i, j)], 1e-9, "draw outer products");
            }
        }
        assert_close(post.variance(&x), want, 1e-9, "dense variance");
        assert_close(post.block_variance(block, &x[block..]), want, 1e-9, "block variance");
    }

    /// A step whose denominator r + hᵀPz is not positive is skipped and counted, and changes
    /// neither θ̂ nor Σ; bad input is a typed error that changes nothing.
    #[test]
    fn a_non_positive_denominator_is_skipped_and_counted() {
        let n = 2;
        let mut post = LstdPosterior::isotropic(n, 1.0, 0.5, 1.0).unwrap();
        let before = (post.mean().to_vec(), post.covariance());
        // hᵀPz = −1 for P = I: 0.5 − 1 < 0
        let step = post.update(&[1.0, 0.0], &[-1.0, 0.0], 1.0, robust).unwrap();
        assert!(matches!(step, PosteriorStep::Skipped { denominator } if denominator < 0.0), "{step:?}");
        assert_eq!(post.skipped(), 1);
        assert_eq!(post.mean(), &before.0[..]);
        assert_eq!(post.covariance(), before.1);
        assert!(post.update(&[1.0], &[1.0, 0.0], 1.0, robust).is_err());
        assert!(post.update(&[f64::NAN, 0.0], &[1.0, 0.0], 1.0, robust).is_err());
        assert!(post.update(&[1.0, 0.0], &[1.0, 0.0], f64::INFINITY, robust).is_err());
        assert_eq!(post.mean(), &before.0[..]);
        assert!(LstdPosterior::isotropic(2, 1.0, 1.0, 0.0).is_err());
        assert!(LstdPosterior::isotropic(2, 1.0, 1.0, 1.5).is_err());
        assert!(post.meat.add(&[1.0, 0.0], -1.0).is_err());
    }
}
