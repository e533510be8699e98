//! MMAE banks: collapsed = explicit, weight rules, and the successor-matrix variants against
//! dense references.

use makrl_kalman::faer::Mat;
use makrl_kalman::{CovarianceForm, DenseSrReference, Gaussian, MatrixNormal, ProcessNoise};
use makrl_mmae::{Implementation, PAPER_R_CANDIDATES, ScalarBank, SrMergedBank, SrStaticBank, WeightRule};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn normal(r: &mut Pcg64) -> f64 {
    let u1: f64 = r.random::<f64>().max(1e-300);
    let u2: f64 = r.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn rules() -> [WeightRule; 4] {
    [
        WeightRule::PaperEq25,
        WeightRule::PerStepLikelihood,
        WeightRule::Recursive { stickiness: 1.0, floor: 0.0 },
        WeightRule::principled(),
    ]
}

#[test]
fn collapsed_equals_explicit_over_200_steps_for_every_rule() {
    let l = 12;
    for rule in rules() {
        let mut r = Pcg64::seed_from_u64(1);
        let mut a = Gaussian::isotropic(l, 10.0);
        let mut b = a.clone();
        let mut ca = ScalarBank::new(PAPER_R_CANDIDATES.to_vec(), rule, Implementation::Collapsed).unwrap();
        let mut cb = ScalarBank::new(PAPER_R_CANDIDATES.to_vec(), rule, Implementation::Explicit).unwrap();
        let mut worst = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..200 {
            a.predict_identity(&ProcessNoise::Isotropic(1e-3)).unwrap();
            b.predict_identity(&ProcessNoise::Isotropic(1e-3)).unwrap();
            let h: Vec<f64> = (0..l).map(|_| if r.random::<f64>() < 0.5 { 0.0 } else { normal(&mut r) }).collect();
            let y = 3.0 * normal(&mut r);
            let ua = ca.update(&mut a, &h, y).unwrap();
            let ub = cb.update(&mut b, &h, y).unwrap();
            assert!((ua.innovation - ub.innovation).abs() < 1e-9);
            for (x, y) in a.mean().iter().zip(b.mean()) {
                worst.0 = worst.0.max((x - y).abs());
            }
            for j in 0..l {
                for i in 0..l {
                    worst.1 = worst.1.max((a.cov()[(i, j)] - b.cov()[(i, j)]).abs());
                }
            }
            for (x, y) in ca.weights().iter().zip(cb.weights()) {
                worst.2 = worst.2.max((x - y).abs());
            }
        }
        assert!(worst.0 <= 1e-12 && worst.1 <= 1e-12 && worst.2 <= 1e-12, "{rule:?}: {worst:?}");
    }
}

#[test]
fn recursive_weights_concentrate_on_the_true_noise() {
    for (true_index, seed) in [(4usize, 2u64), (1, 3), (6, 4)] {
        let r_true = PAPER_R_CANDIDATES[true_index];
        let l = 6;
        let mut r = Pcg64::seed_from_u64(seed);
        let theta_true: Vec<f64> = (0..l).map(|_| normal(&mut r)).collect();
        let mut state = Gaussian::isotropic(l, 10.0);
        let mut sticky_state = Gaussian::isotropic(l, 10.0);
        let pure = WeightRule::Recursive { stickiness: 1.0, floor: 1e-4 };
        let mut bank = ScalarBank::new(PAPER_R_CANDIDATES.to_vec(), pure, Implementation::Collapsed).unwrap();
        let mut sticky =
            ScalarBank::new(PAPER_R_CANDIDATES.to_vec(), WeightRule::principled(), Implementation::Collapsed).unwrap();
        for _ in 0..3000 {
            state.predict_identity(&ProcessNoise::Isotropic(1e-7)).unwrap();
            sticky_state.predict_identity(&ProcessNoise::Isotropic(1e-7)).unwrap();
            let h: Vec<f64> = (0..l).map(|_| normal(&mut r)).collect();
            let y = h.iter().zip(&theta_true).map(|(a, b)| a * b).sum::<f64>() + r_true.sqrt() * normal(&mut r);
            bank.update(&mut state, &h, y).unwrap();
            sticky.update(&mut sticky_state, &h, y).unwrap();
        }
        let w = bank.weights();
        assert!(w[true_index] > 0.95, "R = {r_true}: weights {w:?}");
        // with IMM stickiness 0.97 the weights stay adaptive (a ~33-step memory), yet they
        // rule out every candidate more than a factor 10 away from the true R
        let ws = sticky.weights();
        let far: f64 = ws
            .iter()
            .zip(PAPER_R_CANDIDATES)
            .filter(|(_, c)| *c > 10.0 * r_true || *c < r_true / 10.0)
            .map(|(w, _)| w)
            .sum();
        assert!(far < 0.05, "sticky weights {ws:?}");
        // and per-step Eq. 25 weights cannot do this: they favour the largest R
        let mut paper =
            ScalarBank::new(PAPER_R_CANDIDATES.to_vec(), WeightRule::PaperEq25, Implementation::Collapsed).unwrap();
        let mut s2 = Gaussian::isotropic(l, 10.0);
        let h: Vec<f64> = (0..l).map(|_| normal(&mut r)).collect();
        paper.update(&mut s2, &h, 0.1).unwrap();
        let pw = paper.weights();
        assert!(pw[7] >= pw[0]);
    }
}

#[test]
fn eq25_weights_are_monotone_in_r_for_every_innovation() {
    let mut r = Pcg64::seed_from_u64(5);
    for _ in 0..500 {
        let l = 4;
        let mut state = Gaussian::isotropic(l, r.random_range(0.01..10.0));
        let mut bank =
            ScalarBank::new(PAPER_R_CANDIDATES.to_vec(), WeightRule::PaperEq25, Implementation::Collapsed).unwrap();
        let h: Vec<f64> = (0..l).map(|_| normal(&mut r)).collect();
        let y = 10f64.powf(r.random_range(-3.0..3.0)) * normal(&mut r);
        bank.update(&mut state, &h, y).unwrap();
        let w = bank.weights();
        assert!(w.windows(2).all(|p| p[1] >= p[0]), "Eq. 25 weights not monotone: {w:?}");
        // the full likelihood is not monotone for a small innovation
        let mut full =
            ScalarBank::new(PAPER_R_CANDIDATES.to_vec(), WeightRule::PerStepLikelihood, Implementation::Collapsed)
                .unwrap();
        let mut s = Gaussian::isotropic(l, 1e-3);
        full.update(&mut s, &[1.0, 0.0, 0.0, 0.0], 0.0).unwrap();
        assert!(full.weights()[0] > full.weights()[7]);
    }
}

#[test]
fn underflowing_likelihoods_still_give_normalised_weights() {
    for rule in rules() {
        let mut state = Gaussian::isotropic(3, 1e-6);
        let mut bank = ScalarBank::new(vec![1e-8, 1e-6, 1e-4], rule, Implementation::Collapsed).unwrap();
        // e = 1e12: every likelihood underflows in the linear domain
        bank.update(&mut state, &[1.0, 0.0, 0.0], 1e12).unwrap();
        let w = bank.weights();
        assert!(w.iter().all(|x| x.is_finite() && *x >= 0.0), "{rule:?}: {w:?}");
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(state.mean().iter().all(|v| v.is_finite()));
    }
    assert!(ScalarBank::new(vec![], WeightRule::PaperEq25, Implementation::Collapsed).is_err());
    assert!(ScalarBank::new(vec![1.0, -0.1], WeightRule::PaperEq25, Implementation::Collapsed).is_err());
    assert!(
        ScalarBank::new(vec![1.0], WeightRule::Recursive { stickiness: 1.5, floor: 0.0 }, Implementation::Collapsed)
            .is_err()
    );
}

/// §3a: the merged SR bank's S′ is the partial trace of the exact moment-matched mixture
/// covariance, its M̄ the exact mixture mean, and S′ stays positive definite.
#[test]
fn merged_sr_projection_equals_partial_trace_and_stays_spd() {
    let l = 4;
    let cands = vec![0.1, 1.0, 10.0];
    let mut r = Pcg64::seed_from_u64(6);
    let mut state = MatrixNormal::isotropic(l, 0.0, 2.0);
    let mut bank = SrMergedBank::new(cands.clone(), WeightRule::PerStepLikelihood).unwrap();
    for step in 0..30 {
        state.predict(1.0, &ProcessNoise::Isotropic(1e-2)).unwrap();
        let g: Vec<f64> = (0..l).map(|_| normal(&mut r)).collect();
        let phi: Vec<f64> = (0..l).map(|_| 2.0 * normal(&mut r)).collect();
        // the explicit bank from the shared prior
        let filters: Vec<MatrixNormal> = cands
            .iter()
            .map(|&rj| {
                let mut f = state.clone();
                f.update(&g, &phi, rj, CovarianceForm::Standard).unwrap();
                f
            })
            .collect();
        bank.update(&mut state, &g, &phi).unwrap();
        let w = bank.weights().to_vec();
        // exact mixture mean and covariance over vec(M) (L² × L²)
        let n = l * l;
        let vec_of = |m: &Mat<f64>| -> Vec<f64> { (0..n).map(|c| m[(c % l, c / l)]).collect() };
        let mut mean = vec![0.0; n];
        for (wj, f) in w.iter().zip(&filters) {
            for (a, b) in mean.iter_mut().zip(vec_of(f.mean())) {
                *a += wj * b;
            }
        }
        let mut cov = vec![0.0; n * n];
        for (wj, f) in w.iter().zip(&filters) {
            let d: Vec<f64> = vec_of(f.mean()).iter().zip(&mean).map(|(a, b)| a - b).collect();
            for x in 0..n {
                for y in 0..n {
                    let kron = if x % l == y % l { f.row_cov().get(x / l, y / l) } else { 0.0 };
                    cov[x * n + y] += wj * (kron + d[x] * d[y]);
                }
            }
        }
        for (a, b) in vec_of(state.mean()).iter().zip(&mean) {
            assert!((a - b).abs() < 1e-12, "step {step}: mixture mean");
        }
        // partial trace over the row index p: X_ij = (1/L) Σ_p Cov[(i,p),(j,p)]
        for i in 0..l {
            for j in 0..l {
                let x: f64 = (0..l).map(|p| cov[(i * l + p) * n + (j * l + p)]).sum::<f64>() / l as f64;
                assert!((state.row_cov().get(i, j) - x).abs() < 1e-12, "step {step}: partial trace ({i},{j})");
            }
        }
        assert!(state.row_cov().to_mat().llt(makrl_kalman::faer::Side::Lower).is_ok(), "S′ lost positive definiteness");
    }
}

/// §3b: the static structured bank equals a bank of dense filters over vec(M).
#[test]
fn static_sr_bank_equals_dense_bank() {
    let l = 4;
    let cands = vec![0.3, 1.0, 3.0];
    let mut r = Pcg64::seed_from_u64(7);
    let prior = MatrixNormal::isotropic(l, 0.0, 5.0);
    let mut bank = SrStaticBank::new(&prior, cands.clone()).unwrap();
    let m0 = Mat::<f64>::zeros(l, l);
    let s0 = Mat::from_fn(l, l, |i, j| if i == j { 5.0 } else { 0.0 });
    let mut dense: Vec<DenseSrReference> = cands.iter().map(|_| DenseSrReference::new(&m0, &s0).unwrap()).collect();
    let mut log_w = [(1.0 / 3.0f64).ln(); 3];
    let truth = Mat::from_fn(l, l, |i, j| if i == j { 1.0 } else { 0.1 * (i as f64 - j as f64) });
    for _ in 0..50 {
        let g: Vec<f64> = (0..l).map(|_| normal(&mut r)).collect();
        let phi: Vec<f64> =
            (0..l).map(|p| (0..l).map(|i| truth[(p, i)] * g[i]).sum::<f64>() + normal(&mut r)).collect();
        bank.update(&g, &phi, CovarianceForm::Joseph).unwrap();
        for (j, d) in dense.iter_mut().enumerate() {
            log_w[j] += d.update(&g, &phi, cands[j], CovarianceForm::Joseph).unwrap().log_likelihood;
        }
        let z = log_w.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let s: f64 = log_w.iter().map(|v| (v - z).exp()).sum();
        let wd: Vec<f64> = log_w.iter().map(|v| (v - z).exp() / s).collect();
        for (a, b) in bank.weights().iter().zip(&wd) {
            assert!((a - b).abs() < 1e-12, "weights {a} vs {b}");
        }
        let mean = bank.mean();
        for p in 0..l {
            for i in 0..l {
                let want: f64 = wd.iter().zip(&dense).map(|(w, d)| w * d.mean_matrix()[(p, i)]).sum();
                assert!((mean[(p, i)] - want).abs() < 1e-12);
            }
        }
    }
    // the true r = 1 takes the weight
    assert!(bank.weights()[1] > 0.9, "{:?}", bank.weights());
}
