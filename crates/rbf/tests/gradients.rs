//! RBF features, gradients (against central finite differences) and restricted gradient descent.

use makrl_rbf::{
    BlockFeatures, CovarianceKind, Features, GradTerm, PaperCoefficient, RbfBank, RgdMode, RgdParams, Sharing, rgd_step,
};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn rng(seed: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed)
}

fn random_spd(r: &mut Pcg64, d: usize) -> Vec<f64> {
    let a: Vec<f64> = (0..d * d).map(|_| r.random_range(-0.6..0.6)).collect();
    let mut s = vec![0.0; d * d];
    for i in 0..d {
        for j in 0..d {
            s[i * d + j] = (0..d).map(|k| a[i * d + k] * a[j * d + k]).sum::<f64>() + if i == j { 0.8 } else { 0.0 };
        }
    }
    s
}

fn random_features(
    r: &mut Pcg64,
    d: usize,
    nb: usize,
    actions: usize,
    sharing: Sharing,
    kind: CovarianceKind,
) -> Features {
    let banks = (0..if sharing == Sharing::Shared { 1 } else { actions })
        .map(|_| {
            let centres = (0..nb).map(|_| (0..d).map(|_| r.random_range(-1.0..1.0)).collect()).collect();
            let covs = (0..nb)
                .map(|_| match kind {
                    CovarianceKind::Full => random_spd(r, d),
                    CovarianceKind::Diagonal => (0..d).map(|_| r.random_range(0.5..2.0)).collect(),
                })
                .collect();
            RbfBank::new(centres, covs, kind).unwrap()
        })
        .collect();
    Features::new(actions, sharing, banks).unwrap()
}

fn obs(r: &mut Pcg64, d: usize) -> Vec<f64> {
    (0..d).map(|_| r.random_range(-1.0..1.0)).collect()
}

fn reward_loss(f: &Features, s: &[f64], a: usize, theta: &[f64], rew: f64) -> f64 {
    (f.sparse(s, a).unwrap().dot(theta) - rew).powi(2)
}

fn rel_err(got: f64, want: f64) -> f64 {
    (got - want).abs() / want.abs().max(1e-4)
}

/// Central differences of `loss` in every μ and Σ entry of every RBF, compared with `analytic`.
fn check_fd(f: &Features, analytic: &[makrl_rbf::RbfGradient], loss: &dyn Fn(&Features) -> f64) -> f64 {
    let d = f.rbf_dim();
    let kind = f.banks()[0].kind();
    let h = 1e-5;
    let mut worst = 0.0f64;
    for g in analytic {
        for i in 0..d {
            let mut p = f.clone();
            let mut c = p.banks()[g.bank].centre(g.rbf).to_vec();
            c[i] += h;
            p.banks_mut()[g.bank].set_centre(g.rbf, &c).unwrap();
            let mut m = f.clone();
            let mut c = m.banks()[g.bank].centre(g.rbf).to_vec();
            c[i] -= h;
            m.banks_mut()[g.bank].set_centre(g.rbf, &c).unwrap();
            let fd = (loss(&p) - loss(&m)) / (2.0 * h);
            worst = worst.max(rel_err(g.mu[i], fd));
        }
        for i in 0..d {
            for j in i..d {
                if kind == CovarianceKind::Diagonal && i != j {
                    continue;
                }
                let perturb = |sign: f64| {
                    let mut q = f.clone();
                    let mut cov = q.banks()[g.bank].covariance(g.rbf).to_vec();
                    match kind {
                        CovarianceKind::Full => {
                            cov[i * d + j] += sign * h;
                            if i != j {
                                cov[j * d + i] += sign * h;
                            }
                        }
                        CovarianceKind::Diagonal => cov[i] += sign * h,
                    }
                    q.banks_mut()[g.bank].set_covariance(g.rbf, &cov).unwrap();
                    loss(&q)
                };
                let fd = (perturb(1.0) - perturb(-1.0)) / (2.0 * h);
                // a symmetric perturbation of (i,j) and (j,i) measures G_ij + G_ji
                let want = if i == j { g.sigma[i * d + i] } else { g.sigma[i * d + j] + g.sigma[j * d + i] };
                worst = worst.max(rel_err(want, fd));
            }
        }
    }
    worst
}

#[test]
fn layout_is_five_blocks_of_bias_plus_nine() {
    let mut r = rng(1);
    let f = random_features(&mut r, 12, 9, 5, Sharing::Shared, CovarianceKind::Full);
    assert_eq!(f.len(), 50);
    let s = obs(&mut r, 12);
    let mut dense = vec![0.0; 50];
    f.dense_into(&s, 3, &mut dense).unwrap();
    assert!(dense[..30].iter().chain(&dense[40..]).all(|v| *v == 0.0));
    assert_eq!(dense[30], 1.0, "bias first in the block");
    let theta: Vec<f64> = (0..50).map(|_| r.random_range(-1.0..1.0)).collect();
    let q_dense: f64 = dense.iter().zip(&theta).map(|(a, b)| a * b).sum();
    assert!((f.sparse(&s, 3).unwrap().dot(&theta) - q_dense).abs() < 1e-14);
    let mut q = vec![0.0; 5];
    f.all_q(&s, &theta, &mut q).unwrap();
    let (a, v) = f.greedy(&s, &theta).unwrap();
    assert_eq!(v, q.iter().cloned().fold(f64::NEG_INFINITY, f64::max));
    assert_eq!(q[a], v);
    // φ_n against the closed form for a diagonal bank
    let bank = RbfBank::new(vec![vec![0.5, -0.5]], vec![vec![2.0, 0.5]], CovarianceKind::Diagonal).unwrap();
    let mut out = [0.0];
    bank.eval(&[1.0, 0.0], &mut out);
    assert!((out[0] - (-0.5f64 * (0.25 / 2.0 + 0.25 / 0.5)).exp()).abs() < 1e-15);
    // bad inputs are errors
    assert!(f.sparse(&s[..5], 0).is_err());
    assert!(f.sparse(&s, 5).is_err());
    assert!(RbfBank::new(vec![vec![0.0, 0.0]], vec![vec![1.0, 2.0, 2.0, 1.0]], CovarianceKind::Full).is_err());
}

#[test]
fn reward_loss_gradient_matches_finite_differences() {
    for (seed, kind, sharing) in [
        (2, CovarianceKind::Full, Sharing::Shared),
        (3, CovarianceKind::Diagonal, Sharing::Shared),
        (4, CovarianceKind::Full, Sharing::PerAction),
    ] {
        let mut r = rng(seed);
        let f = random_features(&mut r, 4, 3, 3, sharing, kind);
        let s = obs(&mut r, 4);
        let theta: Vec<f64> = (0..f.len()).map(|_| r.random_range(-2.0..2.0)).collect();
        let (a, rew) = (1, 0.7);
        let g = f.reward_loss_gradient(&s, a, &theta, rew).unwrap();
        let worst = check_fd(&f, &g, &|p| reward_loss(p, &s, a, &theta, rew));
        assert!(worst <= 1e-6, "{kind:?} {sharing:?}: relative error {worst:e}");
        if sharing == Sharing::PerAction {
            // only the taken action's bank receives gradient
            assert!(g.iter().filter(|x| x.bank != a).all(|x| x.mu.iter().all(|v| *v == 0.0)));
            assert!(g.iter().filter(|x| x.bank == a).any(|x| x.mu.iter().any(|v| *v != 0.0)));
        }
    }
}

#[test]
fn td_loss_gradients_match_finite_differences() {
    let mut r = rng(5);
    let f = random_features(&mut r, 3, 4, 3, Sharing::Shared, CovarianceKind::Full);
    let (s, s2) = (obs(&mut r, 3), obs(&mut r, 3));
    let theta: Vec<f64> = (0..f.len()).map(|_| r.random_range(-2.0..2.0)).collect();
    let (a, a2, gamma, rew) = (0, 2, 0.95, -0.3);
    let full = f.td_loss_gradient(&s, a, &s2, a2, gamma, &theta, rew, true).unwrap();
    let td = |p: &Features| {
        (rew - (p.sparse(&s, a).unwrap().dot(&theta) - gamma * p.sparse(&s2, a2).unwrap().dot(&theta))).powi(2)
    };
    let worst = check_fd(&f, &full, &td);
    assert!(worst <= 1e-6, "full TD gradient: {worst:e}");
    // semi-gradient: the next-state features are held at their current values
    let frozen_next = f.sparse(&s2, a2).unwrap().dot(&theta);
    let semi = f.td_loss_gradient(&s, a, &s2, a2, gamma, &theta, rew, false).unwrap();
    let semi_loss = |p: &Features| (rew - (p.sparse(&s, a).unwrap().dot(&theta) - gamma * frozen_next)).powi(2);
    let worst = check_fd(&f, &semi, &semi_loss);
    assert!(worst <= 1e-6, "semi TD gradient: {worst:e}");
    assert_ne!(full, semi);
}

fn principled(lr: f64) -> RgdParams {
    RgdParams { mode: RgdMode::Principled { max_halvings: 8, min_variance: 0.0 }, lr_mu: lr, lr_sigma: lr }
}

#[test]
fn principled_steps_keep_sigma_spd_over_ten_thousand_steps() {
    let mut r = rng(6);
    let mut f = random_features(&mut r, 5, 4, 3, Sharing::Shared, CovarianceKind::Full);
    let mut theta: Vec<f64> = (0..f.len()).map(|_| r.random_range(-3.0..3.0)).collect();
    let mut rejected = 0;
    for _ in 0..10_000 {
        let s = obs(&mut r, 5);
        let a = r.random_range(0..3);
        let rew = r.random_range(-5.0..5.0);
        let (e, terms) = f.reward_loss_terms(&s, a, &theta, rew).unwrap();
        let q = e + rew;
        rejected += rgd_step(&mut f, &terms, &theta, q, e, &principled(0.5)).rejected_sigma_steps;
        theta.iter_mut().for_each(|t| *t += r.random_range(-0.01..0.01));
    }
    for n in 0..4 {
        let cov = f.banks()[0].covariance(n).to_vec();
        let mut l = vec![0.0; 25];
        assert!(makrl_rbf::cholesky(&cov, 5, &mut l), "Σ_{n} lost positive definiteness");
        assert!(cov.iter().all(|v| v.is_finite()));
    }
    eprintln!("SPD guard rejections: {rejected}");
}

#[test]
fn principled_step_never_increases_the_loss_for_a_small_rate() {
    let mut r = rng(7);
    let mut checked = 0;
    for trial in 0..500 {
        let kind = if trial % 2 == 0 { CovarianceKind::Full } else { CovarianceKind::Diagonal };
        let f = random_features(&mut r, 4, 3, 3, Sharing::Shared, kind);
        let (s, s2) = (obs(&mut r, 4), obs(&mut r, 4));
        let theta: Vec<f64> = (0..f.len()).map(|_| r.random_range(-2.0..2.0)).collect();
        let (a, a2, rew) = (r.random_range(0..3), r.random_range(0..3), r.random_range(-2.0..2.0));
        let before = reward_loss(&f, &s, a, &theta, rew);
        let mut g = f.clone();
        let (e, terms) = g.reward_loss_terms(&s, a, &theta, rew).unwrap();
        rgd_step(&mut g, &terms, &theta, e + rew, e, &principled(1e-4));
        let after = reward_loss(&g, &s, a, &theta, rew);
        assert!(after <= before + 1e-15, "reward loss rose {before} → {after}");
        // the full TD gradient too
        let td = |p: &Features| {
            (rew - (p.sparse(&s, a).unwrap().dot(&theta) - 0.95 * p.sparse(&s2, a2).unwrap().dot(&theta))).powi(2)
        };
        let before = td(&f);
        let mut g = f.clone();
        let (e, terms) = g.td_loss_terms(&s, a, &s2, a2, 0.95, &theta, rew, true).unwrap();
        rgd_step(&mut g, &terms, &theta, 0.0, e, &principled(1e-4));
        assert!(td(&g) <= before + 1e-15, "TD loss rose {before} → {}", td(&g));
        checked += 1;
    }
    assert_eq!(checked, 500);
}

/// algorithms.md §7 / verify_kron.py §H: the paper's coefficient |e|·Q has the wrong sign for
/// about half of the RBF updates and is far larger than the true one; the principled step
/// always points downhill.
#[test]
fn paper_mode_reproduces_the_documented_sign_and_size_flaw() {
    let mut r = rng(8);
    // the paper's setting: 9 RBFs with Σ = I over a 12-dimensional observation (item 16 F)
    let d = 12;
    let bank = RbfBank::random(9, d, (-1.0, 1.0), 1.0, CovarianceKind::Full, &mut r).unwrap();
    let base = Features::new(5, Sharing::Shared, vec![bank]).unwrap();
    let (mut wrong, mut total, mut ratios) = (0usize, 0usize, Vec::new());
    let (mut wrong_principled, mut wrong_code) = (0usize, 0usize);
    for _ in 0..400 {
        let s = obs(&mut r, d);
        let theta: Vec<f64> = (0..base.len()).map(|_| r.random_range(-1.7..1.7)).collect();
        let rew = 2.0 * r.random_range(-1.7..1.7);
        let a = r.random_range(0..5);
        let grads = base.reward_loss_gradient(&s, a, &theta, rew).unwrap();
        let (e, terms) = base.reward_loss_terms(&s, a, &theta, rew).unwrap();
        let q = e + rew;
        let block = base.sparse(&s, a).unwrap();
        let run = |mode: RgdMode| {
            let mut f = base.clone();
            let params = RgdParams { mode, lr_mu: 1e-6, lr_sigma: 1e-6 };
            rgd_step(&mut f, &terms, &theta, q, e, &params);
            f
        };
        let paper = run(RgdMode::Paper { coefficient: PaperCoefficient::SqrtLossTimesQ });
        let code = run(RgdMode::Paper { coefficient: PaperCoefficient::SignedErrorTimesQ });
        let princ = run(RgdMode::Principled { max_halvings: 0, min_variance: 0.0 });
        for (n, g) in grads.iter().enumerate() {
            let g_norm: f64 = g.mu.iter().map(|v| v * v).sum::<f64>() + g.sigma.iter().map(|v| v * v).sum::<f64>();
            if g_norm < 1e-24 {
                continue;
            }
            // the displacement of RBF n's parameters, projected on the descent direction −∇
            let along = |f: &makrl_rbf::Features| -> f64 {
                let dm: f64 = f.banks()[0]
                    .centre(n)
                    .iter()
                    .zip(base.banks()[0].centre(n))
                    .zip(&g.mu)
                    .map(|((x, y), gi)| (x - y) * -gi)
                    .sum();
                let ds: f64 = f.banks()[0]
                    .covariance(n)
                    .iter()
                    .zip(base.banks()[0].covariance(n))
                    .zip(&g.sigma)
                    .map(|((x, y), gi)| (x - y) * -gi)
                    .sum();
                dm + ds
            };
            total += 1;
            wrong += usize::from(along(&paper) < 0.0);
            wrong_code += usize::from(along(&code) < 0.0);
            wrong_principled += usize::from(along(&princ) < 0.0);
            let true_coef = theta[a * 10 + 1 + n] * block.block[1 + n];
            ratios.push(q.abs() / true_coef.abs().max(1e-300));
        }
    }
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    let (fp, fc) = (wrong as f64 / total as f64, wrong_code as f64 / total as f64);
    eprintln!(
        "wrong-sign steps: paper {fp:.3}, code {fc:.3}, principled {wrong_principled}; median inflation {median:.1}"
    );
    assert!((0.35..=0.65).contains(&fp), "paper rule wrong-sign fraction {fp}");
    assert!((0.35..=0.65).contains(&fc), "code rule wrong-sign fraction {fc}");
    assert_eq!(wrong_principled, 0);
    assert!(median > 10.0, "median |Q| / |θ_(a,n) φ_n| = {median}");
}

#[test]
fn data_initialisation_and_input_scaling() {
    let mut r = rng(9);
    // two clusters: k-means puts one centre in each
    let samples: Vec<Vec<f64>> = (0..200)
        .map(|i| {
            let c = if i % 2 == 0 { 5.0 } else { -5.0 };
            vec![c + r.random_range(-0.1..0.1), r.random_range(-0.1..0.1)]
        })
        .collect();
    let bank = RbfBank::from_data(&samples, 2, CovarianceKind::Diagonal, &mut r).unwrap();
    let mut xs: Vec<f64> = (0..2).map(|n| bank.centre(n)[0]).collect();
    xs.sort_by(f64::total_cmp);
    assert!((xs[0] + 5.0).abs() < 0.05 && (xs[1] - 5.0).abs() < 0.05, "{xs:?}");
    assert!((bank.covariance(0)[0] - 25.0).abs() < 0.5, "variance of x ≈ 25");
    // scaling by 1/2: φ at x equals the unscaled φ at x/2
    let plain = RbfBank::new(vec![vec![0.0, 0.0]], vec![vec![1.0, 1.0]], CovarianceKind::Diagonal).unwrap();
    let scaled = plain.clone().with_input_scale(vec![0.5, 0.5]).unwrap();
    let (mut a, mut b) = ([0.0], [0.0]);
    scaled.eval(&[1.0, -2.0], &mut a);
    plain.eval(&[0.5, -1.0], &mut b);
    assert_eq!(a, b);
    let _ = GradTerm { x: &[0.0], action: 0, coef: 0.0 };
}

/// A centre driven to an extreme value (as the paper's inflated RGD step can do) gives φ = 0 and
/// a zero gradient, not NaN; a width step that would make Σ nearly singular is rejected.
#[test]
fn extreme_parameters_stay_finite() {
    let mut bank = RbfBank::new(
        vec![vec![0.0, 0.0, 0.0]],
        vec![vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]],
        CovarianceKind::Full,
    )
    .unwrap();
    bank.set_centre(0, &[1e300, -1e300, 1e300]).unwrap();
    let mut out = [f64::NAN];
    bank.eval(&[0.5, 0.5, 0.5], &mut out);
    assert_eq!(out[0], 0.0);
    let f = Features::new(2, Sharing::Shared, vec![bank]).unwrap();
    let g = f.reward_loss_gradient(&[0.5, 0.5, 0.5], 1, &[1.0, 2.0, 3.0, 4.0], 0.5).unwrap();
    assert!(g.iter().all(|x| x.mu.iter().chain(&x.sigma).all(|v| *v == 0.0)));
    let mut bank = RbfBank::new(vec![vec![0.0, 0.0]], vec![vec![1.0, 0.0, 0.0, 1.0]], CovarianceKind::Full).unwrap();
    assert!(bank.set_covariance(0, &[1.0, 0.0, 0.0, 1e-14]).is_err(), "condition number 1e14 is refused");
    assert!(bank.set_covariance(0, &[1.0, 0.0, 0.0, 1e-6]).is_ok());
}
