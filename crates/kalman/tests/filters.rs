//! Numerical checks of makrl-kalman against closed forms and the dense reference.

use faer::Mat;
use faer::linalg::solvers::Solve;
use makrl_kalman::{
    CovarianceForm, DenseSrReference, Gaussian, KalmanError, MatrixNormal, ProcessNoise, Transition,
    gaussian_log_likelihood, kron_gt_identity,
};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn rng(seed: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed)
}

fn normal(r: &mut Pcg64) -> f64 {
    // Box–Muller; plenty for test data
    let u1: f64 = r.random::<f64>().max(1e-300);
    let u2: f64 = r.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn random_vec(r: &mut Pcg64, n: usize) -> Vec<f64> {
    (0..n).map(|_| normal(r)).collect()
}

fn random_spd(r: &mut Pcg64, n: usize, ridge: f64) -> Mat<f64> {
    let a = Mat::from_fn(n, n, |_, _| normal(r));
    let mut s = Mat::<f64>::zeros(n, n);
    faer::linalg::matmul::matmul(
        s.as_mut(),
        faer::Accum::Replace,
        a.as_ref(),
        a.transpose(),
        1.0 / n as f64,
        faer::Par::Seq,
    );
    for i in 0..n {
        s[(i, i)] += ridge;
    }
    s
}

fn max_abs_diff(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
    assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()));
    let mut d = 0.0f64;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            d = d.max((a[(i, j)] - b[(i, j)]).abs());
        }
    }
    d
}

fn kron_identity(s: &Mat<f64>) -> Mat<f64> {
    let l = s.nrows();
    Mat::from_fn(l * l, l * l, |a, b| if a % l == b % l { s[(a / l, b / l)] } else { 0.0 })
}

#[test]
fn kron_vec_identity_gives_mg() {
    let mut r = rng(1);
    for l in [1, 2, 5, 7] {
        let m = Mat::from_fn(l, l, |_, _| normal(&mut r));
        let g = random_vec(&mut r, l);
        let h = kron_gt_identity(&g);
        let vec_m: Vec<f64> = (0..l * l).map(|c| m[(c % l, c / l)]).collect();
        for p in 0..l {
            let lhs: f64 = (0..l * l).map(|c| h[(p, c)] * vec_m[c]).sum();
            let rhs: f64 = (0..l).map(|i| m[(p, i)] * g[i]).sum();
            assert!((lhs - rhs).abs() < 1e-12, "L={l} row {p}: {lhs} vs {rhs}");
        }
    }
}

#[test]
fn structured_sr_filter_equals_dense_over_50_steps() {
    let l = 6;
    for form in [CovarianceForm::Standard, CovarianceForm::Joseph] {
        let mut r = rng(2);
        let m0 = Mat::from_fn(l, l, |_, _| 0.3 * normal(&mut r));
        let s0 = random_spd(&mut r, l, 1.0);
        let q_s = random_spd(&mut r, l, 0.01);
        let mut structured = MatrixNormal::new(m0.clone(), s0.clone()).unwrap();
        let mut dense = DenseSrReference::new(&m0, &s0).unwrap();
        let mut worst_mean = 0.0f64;
        let mut worst_cov = 0.0f64;
        for step in 0..50 {
            let a = if step % 2 == 0 { 1.0 } else { 0.9 };
            structured.predict(a, &ProcessNoise::Full(q_s.clone())).unwrap();
            dense.predict(a, &q_s).unwrap();
            let g = random_vec(&mut r, l);
            let phi = random_vec(&mut r, l);
            let rr = 0.1 + r.random::<f64>() * 2.0;
            let up = structured.update(&g, &phi, rr, form).unwrap();
            let (ll_s, e_s) = (up.log_likelihood, up.innovation.to_vec());
            let dup = dense.update(&g, &phi, rr, form).unwrap();
            assert!((ll_s - dup.log_likelihood).abs() < 1e-9, "log-likelihood {ll_s} vs {}", dup.log_likelihood);
            for (a, b) in e_s.iter().zip(&dup.innovation) {
                assert!((a - b).abs() < 1e-10);
            }
            worst_mean = worst_mean.max(max_abs_diff(structured.mean(), &dense.mean_matrix()));
            worst_cov = worst_cov.max(max_abs_diff(&kron_identity(&structured.row_cov().to_mat()), dense.cov()));
        }
        assert!(worst_mean <= 1e-10, "{form:?}: mean differs by {worst_mean:e}");
        assert!(worst_cov <= 1e-10, "{form:?}: covariance differs by {worst_cov:e}");
    }
}

#[test]
fn joseph_equals_standard_for_optimal_gain() {
    let n = 8;
    let mut r = rng(3);
    let p0 = random_spd(&mut r, n, 0.5);
    let mut a = Gaussian::new(random_vec(&mut r, n), p0).unwrap();
    let mut b = a.clone();
    for _ in 0..100 {
        let h = random_vec(&mut r, n);
        let y = normal(&mut r);
        let rr = 10f64.powf(r.random_range(-3.0..3.0));
        let ua = a.update_scalar(&h, y, rr, CovarianceForm::Joseph).unwrap().innovation_variance;
        let ub = b.update_scalar(&h, y, rr, CovarianceForm::Standard).unwrap().innovation_variance;
        assert!((ua - ub).abs() <= 1e-9 * ua.abs().max(1.0));
        a.predict_identity(&ProcessNoise::Isotropic(1e-3)).unwrap();
        b.predict_identity(&ProcessNoise::Isotropic(1e-3)).unwrap();
    }
    assert!(max_abs_diff(a.cov(), b.cov()) < 1e-10);
    for (x, y) in a.mean().iter().zip(b.mean()) {
        assert!((x - y).abs() < 1e-9);
    }
    // vector form: Joseph = standard too
    let mut c = Gaussian::new(vec![0.0; n], random_spd(&mut r, n, 0.5)).unwrap();
    let mut d = c.clone();
    let h = Mat::from_fn(3, n, |_, _| normal(&mut r));
    let rm = random_spd(&mut r, 3, 0.2);
    let y = random_vec(&mut r, 3);
    c.update_vector(&h, &y, &rm, CovarianceForm::Joseph).unwrap();
    d.update_vector(&h, &y, &rm, CovarianceForm::Standard).unwrap();
    assert!(max_abs_diff(c.cov(), d.cov()) < 1e-12);
}

/// Sequential scalar Kalman updates with F = I, Q = 0 are Bayesian linear regression:
/// posterior covariance (P₀⁻¹ + XᵀX/r)⁻¹ and mean Σ (P₀⁻¹ μ₀ + Xᵀy/r).
#[test]
fn scalar_kf_equals_bayesian_linear_regression() {
    let (n, k, noise) = (4, 30, 0.25_f64);
    let mut r = rng(4);
    let truth = random_vec(&mut r, n);
    let p0 = 10.0;
    let mut g = Gaussian::isotropic(n, p0);
    let mut xtx = Mat::<f64>::zeros(n, n);
    let mut xty = vec![0.0; n];
    for _ in 0..k {
        let x = random_vec(&mut r, n);
        let y: f64 = x.iter().zip(&truth).map(|(a, b)| a * b).sum::<f64>() + noise.sqrt() * normal(&mut r);
        g.update_scalar(&x, y, noise, CovarianceForm::Joseph).unwrap();
        for i in 0..n {
            xty[i] += x[i] * y / noise;
            for j in 0..n {
                xtx[(i, j)] += x[i] * x[j] / noise;
            }
        }
    }
    for i in 0..n {
        xtx[(i, i)] += 1.0 / p0;
    }
    let llt = xtx.llt(faer::Side::Lower).unwrap();
    let post_cov = llt.solve(Mat::<f64>::identity(n, n));
    let post_mean = llt.solve(Mat::from_fn(n, 1, |i, _| xty[i]));
    assert!(max_abs_diff(g.cov(), &post_cov) < 1e-12, "{:e}", max_abs_diff(g.cov(), &post_cov));
    for i in 0..n {
        assert!((g.mean()[i] - post_mean[(i, 0)]).abs() < 1e-10);
    }
}

#[test]
fn scalar_update_reports_closed_form_quantities() {
    let mut g = Gaussian::new(vec![1.0, 2.0], Mat::from_fn(2, 2, |i, j| if i == j { 2.0 } else { 0.5 })).unwrap();
    let h = [1.0, -1.0];
    // hᵀPh = 2 + 2 − 2·0.5 = 3, hᵀx = −1
    assert!((g.measurement_information(&h, 2.0).unwrap() - 1.5).abs() < 1e-15);
    assert!((g.d_optimal_gain(&h, 2.0).unwrap() - 0.5 * 2.5f64.ln()).abs() < 1e-15);
    let up = g.update_scalar(&h, 1.0, 2.0, CovarianceForm::Standard).unwrap();
    assert_eq!(up.innovation, 2.0);
    assert_eq!(up.innovation_variance, 5.0);
    let expect_ll = -0.5 * (2.0 * std::f64::consts::PI * 5.0).ln() - 4.0 / 10.0;
    assert!((up.log_likelihood - expect_ll).abs() < 1e-15);
    assert!((gaussian_log_likelihood(2.0, 5.0) - expect_ll).abs() < 1e-15);
    // u = Ph = (1.5, −1.5), k = u/5
    assert!((up.gain[0] - 0.3).abs() < 1e-15 && (up.gain[1] + 0.3).abs() < 1e-15);
    // vector update with m = 1 reports the same log-likelihood
    let mut v = Gaussian::new(vec![1.0, 2.0], Mat::from_fn(2, 2, |i, j| if i == j { 2.0 } else { 0.5 })).unwrap();
    let vu = v
        .update_vector(
            &Mat::from_fn(1, 2, |_, j| h[j]),
            &[1.0],
            &Mat::from_fn(1, 1, |_, _| 2.0),
            CovarianceForm::Joseph,
        )
        .unwrap();
    assert!((vu.log_likelihood - expect_ll).abs() < 1e-14);
    assert!(max_abs_diff(v.cov(), g.cov()) < 1e-15);
}

#[test]
fn dense_transition_predict_matches_formula() {
    let mut r = rng(5);
    let n = 5;
    let f = Mat::from_fn(n, n, |_, _| normal(&mut r));
    let p = random_spd(&mut r, n, 0.1);
    let x = random_vec(&mut r, n);
    let mut g = Gaussian::new(x.clone(), p.clone()).unwrap();
    g.predict(&Transition::Dense(f.clone()), &ProcessNoise::Diagonal(vec![0.5; n])).unwrap();
    let fp = &f * &p;
    let mut fpf = &fp * f.transpose();
    for i in 0..n {
        fpf[(i, i)] += 0.5;
    }
    assert!(max_abs_diff(g.cov(), &fpf) < 1e-12);
    for i in 0..n {
        let fx: f64 = (0..n).map(|j| f[(i, j)] * x[j]).sum();
        assert!((g.mean()[i] - fx).abs() < 1e-12);
    }
}

#[test]
fn bad_inputs_are_typed_errors_and_leave_state_unchanged() {
    let mut g = Gaussian::isotropic(3, 1.0);
    let before = (g.mean().to_vec(), g.cov().clone());
    assert!(matches!(
        g.update_scalar(&[f64::NAN, 0.0, 0.0], 1.0, 1.0, CovarianceForm::Joseph),
        Err(KalmanError::NonFinite { .. })
    ));
    assert!(matches!(
        g.update_scalar(&[1.0, 0.0, 0.0], f64::INFINITY, 1.0, CovarianceForm::Joseph),
        Err(KalmanError::NonFinite { .. })
    ));
    assert!(matches!(
        g.update_scalar(&[1.0, 0.0, 0.0], 1.0, -1.0, CovarianceForm::Joseph),
        Err(KalmanError::NegativeNoise { .. })
    ));
    assert!(matches!(
        g.update_scalar(&[1.0, 0.0], 1.0, 1.0, CovarianceForm::Joseph),
        Err(KalmanError::Dimension { .. })
    ));
    assert!(matches!(
        g.update_scalar(&[0.0, 0.0, 0.0], 1.0, 0.0, CovarianceForm::Joseph),
        Err(KalmanError::NonPositiveInnovationVariance { .. })
    ));
    assert!(matches!(g.predict_identity(&ProcessNoise::Isotropic(-1.0)), Err(KalmanError::NegativeNoise { .. })));
    assert_eq!(g.mean(), &before.0[..]);
    assert_eq!(max_abs_diff(g.cov(), &before.1), 0.0);

    let asym = Mat::from_fn(2, 2, |i, j| if i < j { 1.0 } else { 0.0 } + if i == j { 2.0 } else { 0.0 });
    assert!(matches!(Gaussian::new(vec![0.0; 2], asym.clone()), Err(KalmanError::Asymmetric { .. })));
    assert!(matches!(MatrixNormal::new(Mat::zeros(2, 2), asym), Err(KalmanError::Asymmetric { .. })));

    let mut sr = MatrixNormal::isotropic(3, 0.0, 1.0);
    let m_before = sr.mean().clone();
    assert!(matches!(
        sr.update(&[1.0, f64::NAN, 0.0], &[0.0; 3], 1.0, CovarianceForm::Joseph),
        Err(KalmanError::NonFinite { .. })
    ));
    assert!(matches!(
        sr.update(&[0.0; 3], &[0.0; 3], 0.0, CovarianceForm::Joseph),
        Err(KalmanError::NonPositiveInnovationVariance { .. })
    ));
    assert!(matches!(sr.update(&[0.0; 2], &[0.0; 3], 1.0, CovarianceForm::Joseph), Err(KalmanError::Dimension { .. })));
    assert_eq!(max_abs_diff(sr.mean(), &m_before), 0.0);

    // a non-SPD measurement noise in the vector update
    let mut v = Gaussian::isotropic(2, 1.0);
    let bad_r = Mat::from_fn(1, 1, |_, _| -5.0);
    assert!(matches!(
        v.update_vector(&Mat::from_fn(1, 2, |_, _| 1.0), &[0.0], &bad_r, CovarianceForm::Joseph),
        Err(KalmanError::NotPositiveDefinite { .. })
    ));
}

/// Var[θᵀMφ] of algorithms.md §1 against a Monte-Carlo estimate.
#[test]
fn q_variance_matches_monte_carlo() {
    let l = 4;
    let mut r = rng(6);
    let m0 = Mat::from_fn(l, l, |_, _| normal(&mut r));
    let s = random_spd(&mut r, l, 0.2);
    let sr = MatrixNormal::new(m0.clone(), s.clone()).unwrap();
    let theta = random_vec(&mut r, l);
    let p_theta = random_spd(&mut r, l, 0.1);
    let phi = random_vec(&mut r, l);
    let mut scratch = vec![0.0; l];
    let exact = sr.q_variance(&theta, &p_theta, &phi, &mut scratch);
    let chol_s = s.llt(faer::Side::Lower).unwrap().L().to_owned();
    let chol_p = p_theta.llt(faer::Side::Lower).unwrap().L().to_owned();
    let n = 200_000;
    let (mut sum, mut sum2) = (0.0, 0.0);
    for _ in 0..n {
        // θ̃ = θ + L_P z; each row of M̃ = row of M + (L_S z_p)ᵀ
        let z = random_vec(&mut r, l);
        let th: Vec<f64> = (0..l).map(|i| theta[i] + (0..l).map(|j| chol_p[(i, j)] * z[j]).sum::<f64>()).collect();
        let mut q = 0.0;
        for p in 0..l {
            let zp = random_vec(&mut r, l);
            let row: Vec<f64> =
                (0..l).map(|i| m0[(p, i)] + (0..l).map(|j| chol_s[(i, j)] * zp[j]).sum::<f64>()).collect();
            q += th[p] * row.iter().zip(&phi).map(|(a, b)| a * b).sum::<f64>();
        }
        sum += q;
        sum2 += q * q;
    }
    let mean = sum / n as f64;
    let var = sum2 / n as f64 - mean * mean;
    assert!((var - exact).abs() < 0.03 * exact, "MC {var} vs exact {exact}");
    assert!((mean - sr.q_value(&theta, &phi)).abs() < 0.03 * exact.sqrt() * 3.0);
}

#[test]
fn structured_filter_bank_primitives_compose_to_an_update() {
    // project + apply(1/s, 1/s) is the standard update
    let l = 5;
    let mut r = rng(7);
    let mut a = MatrixNormal::new(Mat::from_fn(l, l, |_, _| normal(&mut r)), random_spd(&mut r, l, 0.5)).unwrap();
    let mut b = a.clone();
    let g = random_vec(&mut r, l);
    let phi = random_vec(&mut r, l);
    let p = a.project(&g, &phi).unwrap();
    let s = p.g_s_g + 0.7;
    a.apply(1.0 / s, 1.0 / s).unwrap();
    b.update(&g, &phi, 0.7, CovarianceForm::Standard).unwrap();
    assert!(max_abs_diff(a.mean(), b.mean()) < 1e-14);
    assert!(max_abs_diff(&a.row_cov().to_mat(), &b.row_cov().to_mat()) < 1e-14);
}

/// θ̂ + L z over many standard-normal z has the posterior's mean and covariance, and a wrong
/// length is a typed error.
#[test]
fn posterior_draws_have_the_posterior_moments() {
    let mut r = rng(11);
    let n = 3;
    let cov = random_spd(&mut r, n, 0.5);
    let mean = random_vec(&mut r, n);
    let g = Gaussian::new(mean.clone(), cov.clone()).unwrap();
    let draws = 200_000;
    let (mut m1, mut m2) = (vec![0.0; n], Mat::<f64>::zeros(n, n));
    let (mut z, mut x) = (vec![0.0; n], vec![0.0; n]);
    for _ in 0..draws {
        z.iter_mut().for_each(|v| *v = normal(&mut r));
        g.draw_into(&z, &mut x).unwrap();
        for i in 0..n {
            m1[i] += x[i] / draws as f64;
            for j in 0..n {
                m2[(i, j)] += (x[i] - mean[i]) * (x[j] - mean[j]) / draws as f64;
            }
        }
    }
    let scale = (0..n).map(|i| cov[(i, i)]).fold(0.0, f64::max);
    for i in 0..n {
        assert!((m1[i] - mean[i]).abs() < 0.02 * scale.sqrt(), "mean {i}: {} vs {}", m1[i], mean[i]);
        for j in 0..n {
            assert!(
                (m2[(i, j)] - cov[(i, j)]).abs() < 0.02 * scale,
                "cov ({i},{j}): {} vs {}",
                m2[(i, j)],
                cov[(i, j)]
            );
        }
    }
    assert!(g.draw_into(&z[..2], &mut x).is_err());
}
