//! The additive-grid layout: its size, its centres, that each RBF depends on its group only
//! (to the stated tolerance), against a closed-form 2-D Gaussian, and its typed errors.

use makrl_rbf::{BlockFeatures, CovarianceKind, Layout, RbfConfig, RbfError};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn grid(per_axis: usize, kind: CovarianceKind) -> RbfConfig {
    RbfConfig {
        layout: Layout::AdditiveGrid { group: 2, per_axis, range: 1.5, width: 1.0 },
        kind,
        ..RbfConfig::default()
    }
}

#[test]
fn sizes_follow_the_groups() {
    let c = grid(4, CovarianceKind::Diagonal);
    // 12 components = 6 pairs × 16; 5 components = 2 pairs × 16 + a single × 4
    assert_eq!(c.rbf_count(12), 96);
    assert_eq!(c.rbf_count(5), 36);
    let f = c.build(5, 12, &mut Pcg64::seed_from_u64(1)).unwrap();
    assert_eq!((f.n_rbf(), f.len()), (96, 5 * 97));
    let f = c.build(5, 5, &mut Pcg64::seed_from_u64(1)).unwrap();
    assert_eq!(f.n_rbf(), 36);
    // the paper's layout keeps n_rbf
    assert_eq!(RbfConfig::default().rbf_count(12), 9);
}

/// Every RBF equals the closed-form 2-D Gaussian of its own group, exp(−½‖x_g − μ_g‖²/σ²)
/// with σ = width × spacing = 1, to within 1e−5 for observations inside the grid's range, in
/// both covariance kinds; and the grid is the same whatever the seed.
#[test]
fn each_rbf_depends_on_its_group_only() {
    let mut r = Pcg64::seed_from_u64(7);
    for kind in [CovarianceKind::Diagonal, CovarianceKind::Full] {
        let c = grid(4, kind);
        let f = c.build(5, 8, &mut Pcg64::seed_from_u64(1)).unwrap();
        assert_eq!(f, c.build(5, 8, &mut Pcg64::seed_from_u64(99)).unwrap());
        let bank = &f.banks()[0];
        let spacing = 1.0; // 2 · 1.5 / (4 − 1)
        for _ in 0..50 {
            let x: Vec<f64> = (0..8).map(|_| r.random_range(-1.5..1.5)).collect();
            let mut phi = vec![0.0; bank.len()];
            bank.eval(&x, &mut phi);
            for (n, value) in phi.iter().enumerate() {
                let (g, cell) = (n / 16, n % 16);
                let mu = [-1.5 + spacing * (cell % 4) as f64, -1.5 + spacing * (cell / 4) as f64];
                assert_eq!(&bank.centre(n)[2 * g..2 * g + 2], &mu);
                let sq = (x[2 * g] - mu[0]).powi(2) + (x[2 * g + 1] - mu[1]).powi(2);
                let want = (-0.5 * sq).exp();
                assert!((value - want).abs() < 1e-5, "{kind:?} rbf {n}: {value} vs {want}");
            }
        }
    }
}

#[test]
fn bad_grids_are_typed_errors() {
    let with = |layout| RbfConfig { layout, ..RbfConfig::default() };
    let cases = [
        (Layout::AdditiveGrid { group: 0, per_axis: 4, range: 1.5, width: 1.0 }, "per group"),
        (Layout::AdditiveGrid { group: 2, per_axis: 1, range: 1.5, width: 1.0 }, "2 centres per axis"),
        (Layout::AdditiveGrid { group: 2, per_axis: 4, range: 0.0, width: 1.0 }, "range"),
        (Layout::AdditiveGrid { group: 2, per_axis: 4, range: 1.5, width: f64::NAN }, "width"),
    ];
    for (layout, fragment) in cases {
        let err = with(layout).validate().unwrap_err();
        assert!(matches!(err, RbfError::Shape { what: "layout", .. }), "{err:?}");
        assert!(err.to_string().contains(fragment), "{err} lacks {fragment}");
    }
    // 6 components in one group of 4⁶ = 4096 RBFs: refused, not built
    let big = with(Layout::AdditiveGrid { group: 6, per_axis: 4, range: 1.5, width: 1.0 });
    let err = big.build(5, 6, &mut Pcg64::seed_from_u64(1)).unwrap_err();
    assert!(err.to_string().contains("4096 RBFs"), "{err}");
    // 10⁵ actions × (9 RBFs + 1): a million features, whose L × L matrices would be 8 TB
    let err = RbfConfig::default().build(100_000, 4, &mut Pcg64::seed_from_u64(1)).unwrap_err();
    assert!(matches!(err, RbfError::Shape { what: "features", .. }), "{err:?}");
    assert!(RbfConfig::default().build(800, 4, &mut Pcg64::seed_from_u64(1)).is_ok(), "8000 features are allowed");
}
