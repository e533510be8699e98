//! Property tests: many random updates with extreme noise keep P symmetric, PSD and finite.

use faer::Mat;
use makrl_kalman::{CovarianceForm, Gaussian, MatrixNormal, ProcessNoise};
use proptest::prelude::*;

/// Smallest eigenvalue of a symmetric matrix relative to its largest |eigenvalue|.
fn min_rel_eigenvalue(p: &Mat<f64>) -> f64 {
    let ev = p.self_adjoint_eigenvalues(faer::Side::Lower).expect("eigenvalues");
    let max = ev.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    ev.iter().fold(f64::INFINITY, |m, v| m.min(*v)) / max.max(f64::MIN_POSITIVE)
}

fn exactly_symmetric(p: &Mat<f64>) -> bool {
    (0..p.nrows()).all(|i| (0..i).all(|j| p[(i, j)] == p[(j, i)]))
}

fn check_cov(p: &Mat<f64>) -> Result<(), TestCaseError> {
    prop_assert!((0..p.ncols()).all(|j| p.col_as_slice(j).iter().all(|v| v.is_finite())), "non-finite covariance");
    prop_assert!(exactly_symmetric(p), "covariance not symmetric");
    let m = min_rel_eigenvalue(p);
    prop_assert!(m > -1e-9, "covariance lost PSD: min eigenvalue / max = {m:e}");
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 8, failure_persistence: None, ..ProptestConfig::default() })]

    /// 8 cases × 1250 updates = 10⁴ scalar updates, r log-uniform in [1e-8, 1e8].
    #[test]
    fn scalar_updates_keep_p_symmetric_psd(
        seed in any::<u64>(),
        joseph in any::<bool>(),
    ) {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let n = 10;
        let form = if joseph { CovarianceForm::Joseph } else { CovarianceForm::Standard };
        let mut g = Gaussian::isotropic(n, 10.0);
        for step in 0..1250 {
            let h: Vec<f64> = (0..n).map(|_| if rng.random::<f64>() < 0.3 { 0.0 } else { rng.random_range(-3.0..3.0) }).collect();
            let r = 10f64.powf(rng.random_range(-8.0..8.0));
            let y = rng.random_range(-100.0..100.0);
            let up = g.update_scalar(&h, y, r, form);
            prop_assert!(up.is_ok() || h.iter().all(|v| *v == 0.0), "step {step}: {:?}", up.err());
            if step % 10 == 0 {
                g.predict_identity(&ProcessNoise::Isotropic(1e-7)).unwrap();
            }
            prop_assert!(g.mean().iter().all(|v| v.is_finite()));
        }
        check_cov(g.cov())?;
    }

    #[test]
    fn sr_updates_keep_s_symmetric_psd(seed in any::<u64>(), joseph in any::<bool>()) {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let l = 8;
        let form = if joseph { CovarianceForm::Joseph } else { CovarianceForm::Standard };
        let mut sr = MatrixNormal::isotropic(l, 0.0, 10.0);
        for _ in 0..1250 {
            let g: Vec<f64> = (0..l).map(|_| rng.random_range(-2.0..2.0)).collect();
            let phi: Vec<f64> = (0..l).map(|_| rng.random_range(0.0..1.0)).collect();
            let r = 10f64.powf(rng.random_range(-8.0..8.0));
            sr.update(&g, &phi, r, form).unwrap();
            sr.predict(1.0, &ProcessNoise::Isotropic(1e-9)).unwrap();
        }
        check_cov(&sr.row_cov().to_mat())?;
        prop_assert!((0..l).all(|j| sr.mean().col_as_slice(j).iter().all(|v| v.is_finite())));
    }
}
