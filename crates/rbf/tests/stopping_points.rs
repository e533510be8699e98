//! Stopping-point inputs: a feature map with them is exactly the additive grid on the
//! observation augmented by hand (features, gradients and an RGD step, with and without an input
//! scale, with a stop on every vector, on chosen vectors, and with the own position's stop
//! ahead of it), its input dimension is the observation's, and bad settings are typed errors.

use makrl_rbf::{
    BlockFeatures, CovarianceKind, Features, GradTerm, Layout, RbfConfig, RbfError, RgdParams, Sharing, rgd_step,
};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

const COAST: f64 = 0.4;

fn config(stopping_points: Option<f64>, input_scale: f64) -> RbfConfig {
    RbfConfig {
        layout: Layout::AdditiveGrid { group: 2, per_axis: 3, range: 1.5, width: 1.0 },
        kind: CovarianceKind::Diagonal,
        sharing: Sharing::Shared,
        input_scale,
        stopping_points,
        ..RbfConfig::default()
    }
}

/// x = (x₀, …, x_{m−1}[, a trailing component]) → (x₁ − c·x₀, …, x_{m−1} − c·x₀, x).
fn augmented(s: &[f64]) -> Vec<f64> {
    let mut out = Vec::new();
    for k in 1..s.len() / 2 {
        out.push(s[2 * k] - COAST * s[0]);
        out.push(s[2 * k + 1] - COAST * s[1]);
    }
    out.extend_from_slice(s);
    out
}

/// Feature maps on `n`-component observations: with stopping points, and the plain grid on
/// the augmented observation.
fn maps(n: usize, input_scale: f64) -> (Features, Features) {
    let mut rng = Pcg64::seed_from_u64(1);
    let with = config(Some(COAST), input_scale).build(5, n, &mut rng).unwrap();
    let by_hand = config(None, input_scale).build(5, n + 2 * (n / 2) - 2, &mut rng).unwrap();
    (with, by_hand)
}

#[test]
fn stopping_points_are_the_grid_on_the_augmented_observation() {
    let mut rng = Pcg64::seed_from_u64(7);
    // 3 vectors: 2 stopping points, 5 groups of 3 × 3; 7 components: the same and a trailing
    // single component (3 more RBFs). The scale 0.5 is a power of two, so scaling before or
    // after forming the stops rounds alike and the comparisons can be exact.
    for (n, scale, rbfs) in [(6, 1.0, 45), (6, 0.5, 45), (7, 1.0, 48)] {
        let (mut with, mut by_hand) = maps(n, scale);
        assert_eq!((with.obs_dim(), with.rbf_dim(), by_hand.obs_dim()), (n, n + 4, n + 4));
        assert_eq!((with.n_rbf(), with.len()), (rbfs, 5 * (rbfs + 1)));
        let block = rbfs + 1;
        assert!(with.block_into(&vec![0.0; n + 4], 0, &mut vec![0.0; block]).is_err(), "takes {n} components");
        let theta: Vec<f64> = (0..with.len()).map(|_| rng.random_range(-1.0..1.0)).collect();
        for _ in 0..20 {
            let s: Vec<f64> = (0..n).map(|_| rng.random_range(-1.5..1.5)).collect();
            let s_next: Vec<f64> = (0..n).map(|_| rng.random_range(-1.5..1.5)).collect();
            let (a, b) = (augmented(&s), augmented(&s_next));
            for action in 0..5 {
                let (mut x, mut y) = (vec![0.0; block], vec![0.0; block]);
                with.block_into(&s, action, &mut x).unwrap();
                by_hand.block_into(&a, action, &mut y).unwrap();
                assert_eq!(x, y);
            }
            let terms = [GradTerm { x: &s, action: 1, coef: 0.7 }, GradTerm { x: &s_next, action: 3, coef: -0.3 }];
            let hand_terms = [GradTerm { x: &a, action: 1, coef: 0.7 }, GradTerm { x: &b, action: 3, coef: -0.3 }];
            assert_eq!(with.gradient(&terms, &theta), by_hand.gradient(&hand_terms, &theta));
            let params = RgdParams::principled(1e-2);
            let r = rgd_step(&mut with, &terms, &theta, 1.0, 0.5, &params);
            assert_eq!(r, rgd_step(&mut by_hand, &hand_terms, &theta, 1.0, 0.5, &params));
            assert!(r.mu_steps > 0, "the step moved centres: {r:?}");
            for n in 0..with.n_rbf() {
                assert_eq!(with.banks()[0].centre(n), by_hand.banks()[0].centre(n));
                assert_eq!(with.banks()[0].covariance(n), by_hand.banks()[0].covariance(n));
            }
        }
    }
}

#[test]
fn a_bank_keeps_its_stopping_points_through_serde() {
    let (with, _) = maps(6, 0.5);
    let bank = &with.banks()[0];
    let back: makrl_rbf::RbfBank = serde_json::from_str(&serde_json::to_string(bank).unwrap()).unwrap();
    assert_eq!((&back, back.stopping_point(), back.input_dim()), (bank, Some(COAST), 6));
    // a bank without them serialises as before: no new key
    let (_, plain) = maps(6, 1.0);
    assert!(!serde_json::to_string(&plain.banks()[0]).unwrap().contains("stopping_point"));
}

#[test]
fn bad_stopping_points_are_typed_errors() {
    let mut rng = Pcg64::seed_from_u64(3);
    let layout_error = |r: Result<Features, RbfError>| match r {
        Err(RbfError::Shape { what: "stopping_points", message }) => message,
        other => panic!("expected a stopping_points error, got {other:?}"),
    };
    // one 2-D vector only, a non-finite coefficient, a random layout
    assert!(layout_error(config(Some(COAST), 1.0).build(5, 3, &mut rng)).contains("two 2-D vectors"));
    assert!(layout_error(config(Some(COAST), 1.0).build(5, 2, &mut rng)).contains("two 2-D vectors"));
    assert!(layout_error(config(Some(f64::NAN), 1.0).build(5, 6, &mut rng)).contains("finite"));
    let random = RbfConfig { stopping_points: Some(COAST), ..RbfConfig::default() };
    assert!(layout_error(random.build(5, 6, &mut rng)).contains("additive grid"));
    // on a bank: twice, or on a dimension that is no n + 2(⌊n/2⌋ − 1) (those are 6, 7, 10, 11, …)
    let (with, by_hand) = maps(6, 1.0);
    assert!(with.banks()[0].clone().with_stopping_points(COAST).is_err());
    let grid8 = config(None, 1.0).build(5, 8, &mut rng).unwrap();
    assert!(matches!(
        grid8.banks()[0].clone().with_stopping_points(COAST),
        Err(RbfError::Shape { what: "stopping points", .. })
    ));
    assert_eq!(by_hand.banks()[0].clone().with_stopping_points(COAST).unwrap().input_dim(), 6);
}

/// x → (x_{o₁} − c·x₀, …, x_{o_s} − c·x₀, x).
fn augmented_at(s: &[f64], offsets: &[usize]) -> Vec<f64> {
    let mut out = Vec::new();
    for &o in offsets {
        out.push(s[o] - COAST * s[0]);
        out.push(s[o + 1] - COAST * s[1]);
    }
    out.extend_from_slice(s);
    out
}

#[test]
fn stops_on_chosen_vectors_are_the_grid_on_that_augmented_observation() {
    // simple_push's good agent: [vel, goal − pos, colour (3), 2 landmarks − pos, 2 colours (6),
    // other − pos], 19 components whose relative positions start at 2, 7, 9 and 17
    let (n, offsets) = (19, [2, 7, 9, 17]);
    let mut rng = Pcg64::seed_from_u64(11);
    let set = makrl_rbf::OffsetSet::new(&offsets).unwrap();
    let with = RbfConfig { stopping_point_offsets: Some(set), ..config(Some(COAST), 1.0) };
    let mut with = with.build(5, n, &mut rng).unwrap();
    let mut by_hand = config(None, 1.0).build(5, n + 8, &mut rng).unwrap();
    assert_eq!((with.obs_dim(), with.rbf_dim(), with.n_rbf()), (n, n + 8, 13 * 9 + 3));
    assert_eq!(with.banks()[0].stop_offsets(), Some(offsets.to_vec()));
    let theta: Vec<f64> = (0..with.len()).map(|_| rng.random_range(-1.0..1.0)).collect();
    let block = with.block_len();
    for _ in 0..20 {
        let s: Vec<f64> = (0..n).map(|_| rng.random_range(-1.5..1.5)).collect();
        let a = augmented_at(&s, &offsets);
        for action in 0..5 {
            let (mut x, mut y) = (vec![0.0; block], vec![0.0; block]);
            with.block_into(&s, action, &mut x).unwrap();
            by_hand.block_into(&a, action, &mut y).unwrap();
            assert_eq!(x, y);
        }
        let terms = [GradTerm { x: &s, action: 2, coef: 0.9 }];
        let hand_terms = [GradTerm { x: &a, action: 2, coef: 0.9 }];
        assert_eq!(with.gradient(&terms, &theta), by_hand.gradient(&hand_terms, &theta));
        let params = RgdParams::principled(1e-2);
        assert_eq!(
            rgd_step(&mut with, &terms, &theta, 1.0, 0.5, &params),
            rgd_step(&mut by_hand, &hand_terms, &theta, 1.0, 0.5, &params)
        );
    }
    // through serde, and the every-vector form's offsets
    let bank = &with.banks()[0];
    let back: makrl_rbf::RbfBank = serde_json::from_str(&serde_json::to_string(bank).unwrap()).unwrap();
    assert_eq!((&back, back.input_dim()), (bank, n));
    let (every, _) = maps(7, 1.0);
    assert_eq!(every.banks()[0].stop_offsets(), Some(vec![2, 4]));
    let cfg: RbfConfig = serde_json::from_str(&serde_json::to_string(&with_cfg(set)).unwrap()).unwrap();
    assert_eq!(cfg.stopping_point_offsets.map(|o| o.iter().collect::<Vec<_>>()), Some(offsets.to_vec()));
}

fn with_cfg(set: makrl_rbf::OffsetSet) -> RbfConfig {
    RbfConfig { stopping_point_offsets: Some(set), ..config(Some(COAST), 1.0) }
}

#[test]
fn the_own_position_stop_is_the_rest_point_ahead_of_it() {
    // guided tag 2v1's predator: [vel, pos, 2 prey − pos, 2 prey velocities], 12 components;
    // the own position at 2 gets p + c·v, the relative positions at 4 and 6 get r − c·v
    let (n, offsets, own) = (12, [2, 4, 6], 2);
    let mut rng = Pcg64::seed_from_u64(13);
    let set = makrl_rbf::OffsetSet::new(&offsets).unwrap();
    let cfg = RbfConfig { own_position_stop: Some(own), ..with_cfg(set) };
    let mut with = cfg.build(5, n, &mut rng).unwrap();
    let mut by_hand = config(None, 1.0).build(5, n + 6, &mut rng).unwrap();
    assert_eq!(
        (with.banks()[0].own_position_stop(), with.banks()[0].stop_offsets()),
        (Some(own), Some(offsets.to_vec()))
    );
    let augmented = |s: &[f64]| {
        let mut out = Vec::new();
        out.extend([s[2] + COAST * s[0], s[3] + COAST * s[1]]);
        out.extend([s[4] - COAST * s[0], s[5] - COAST * s[1], s[6] - COAST * s[0], s[7] - COAST * s[1]]);
        out.extend_from_slice(s);
        out
    };
    let theta: Vec<f64> = (0..with.len()).map(|_| rng.random_range(-1.0..1.0)).collect();
    let block = with.block_len();
    let mut differs_from_the_behind_form = false;
    for _ in 0..20 {
        let s: Vec<f64> = (0..n).map(|_| rng.random_range(-1.5..1.5)).collect();
        let a = augmented(&s);
        let behind = augmented_at(&s, &offsets);
        for action in 0..5 {
            let (mut x, mut y, mut z) = (vec![0.0; block], vec![0.0; block], vec![0.0; block]);
            with.block_into(&s, action, &mut x).unwrap();
            by_hand.block_into(&a, action, &mut y).unwrap();
            by_hand.block_into(&behind, action, &mut z).unwrap();
            assert_eq!(x, y);
            differs_from_the_behind_form |= x != z;
        }
        let terms = [GradTerm { x: &s, action: 4, coef: -0.6 }];
        let hand_terms = [GradTerm { x: &a, action: 4, coef: -0.6 }];
        assert_eq!(with.gradient(&terms, &theta), by_hand.gradient(&hand_terms, &theta));
        let params = RgdParams::principled(1e-2);
        assert_eq!(
            rgd_step(&mut with, &terms, &theta, 1.0, 0.5, &params),
            rgd_step(&mut by_hand, &hand_terms, &theta, 1.0, 0.5, &params)
        );
    }
    assert!(differs_from_the_behind_form, "the sign of the own position's stop is seen");
    // through serde (the config and the bank), and a bank without it writes no new key
    let bank = &with.banks()[0];
    let back: makrl_rbf::RbfBank = serde_json::from_str(&serde_json::to_string(bank).unwrap()).unwrap();
    assert_eq!((&back, back.own_position_stop()), (bank, Some(own)));
    let cfg_back: RbfConfig = serde_json::from_str(&serde_json::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(cfg_back.own_position_stop, Some(own));
    let plain = with_cfg(set).build(5, n, &mut rng).unwrap();
    assert_ne!(&plain.banks()[0], bank, "the own-position stop is part of a bank's identity");
    assert!(!serde_json::to_string(&plain.banks()[0]).unwrap().contains("own_position_stop"));
    assert!(!serde_json::to_string(&with_cfg(set)).unwrap().contains("own_position_stop"));
    // an own position that is not one of the stops, or without chosen stops, is a typed error
    let own_error = |r: Result<Features, RbfError>| match r {
        Err(RbfError::Shape { what: "own_position_stop", message }) => message,
        other => panic!("expected an own_position_stop error, got {other:?}"),
    };
    let off_the_list = RbfConfig { own_position_stop: Some(8), ..with_cfg(set) };
    assert!(own_error(off_the_list.build(5, n, &mut rng)).contains("offset 8 is not among"));
    let every_vector = RbfConfig { own_position_stop: Some(2), ..config(Some(COAST), 1.0) };
    assert!(own_error(every_vector.build(5, n, &mut rng)).contains("not among"));
    assert!(matches!(
        plain.banks()[0].clone().with_own_position_stop(3),
        Err(RbfError::Shape { what: "own-position stop", .. })
    ));
    // a saved bank whose own-position stop is not one of its stops, or that has a stop on every
    // vector (no chosen offsets), is refused on load
    let mut json: serde_json::Value = serde_json::to_value(bank).unwrap();
    json["own_position_stop"] = serde_json::json!(8);
    assert!(serde_json::from_value::<makrl_rbf::RbfBank>(json).unwrap_err().to_string().contains("RBF bank"));
    let (every, _) = maps(6, 1.0);
    let mut json: serde_json::Value = serde_json::to_value(&every.banks()[0]).unwrap();
    json["own_position_stop"] = serde_json::json!(2);
    assert!(serde_json::from_value::<makrl_rbf::RbfBank>(json).unwrap_err().to_string().contains("RBF bank"));
}

#[test]
fn bad_stop_offsets_are_typed_errors() {
    let mut rng = Pcg64::seed_from_u64(5);
    let build = |offsets: &[usize], n: usize| {
        let set = makrl_rbf::OffsetSet::new(offsets)?;
        RbfConfig { stopping_point_offsets: Some(set), ..config(Some(COAST), 1.0) }.build(
            5,
            n,
            &mut Pcg64::seed_from_u64(1),
        )
    };
    let offsets_error = |r: Result<Features, RbfError>| match r {
        Err(RbfError::Shape { what: "stopping-point offsets" | "stopping_point_offsets", message }) => message,
        other => panic!("expected an offsets error, got {other:?}"),
    };
    // on the velocity, past the observation's end, none, and past MAX_DIM
    assert!(offsets_error(build(&[0, 4], 8)).contains("2..=6"));
    assert!(offsets_error(build(&[2, 7], 8)).contains("2..=6"));
    assert!(offsets_error(build(&[], 8)).contains("one or more"));
    assert!(offsets_error(build(&[64], 80)).contains("not below 64"));
    // offsets without a coefficient
    let no_coefficient =
        RbfConfig { stopping_point_offsets: Some(makrl_rbf::OffsetSet::new(&[2]).unwrap()), ..config(None, 1.0) };
    assert!(offsets_error(no_coefficient.build(5, 8, &mut rng)).contains("coasting coefficient"));
    assert!(build(&[2, 4], 8).is_ok());
}

#[test]
fn a_damaged_saved_bank_is_an_error_not_a_panic() {
    let (with, _) = maps(6, 1.0);
    let json: serde_json::Value = serde_json::to_value(&with.banks()[0]).unwrap();
    type Edit = dyn Fn(&mut serde_json::Value);
    let load = |edit: &Edit| {
        let mut v = json.clone();
        edit(&mut v);
        serde_json::from_value::<makrl_rbf::RbfBank>(v)
    };
    assert!(load(&|_| {}).is_ok());
    let bad: [(&str, &Edit); 5] = [
        ("an offset past the observation", &|v| v["stop_offsets"] = serde_json::json!([2, 9])),
        ("more offsets than the dimension holds", &|v| v["stop_offsets"] = serde_json::json!([2, 4, 6, 8, 10, 12])),
        ("offsets without a coefficient", &|v| {
            v["stop_offsets"] = serde_json::json!([2]);
            v.as_object_mut().unwrap().remove("stopping_point");
        }),
        ("a centre cut short", &|v| v["mu"].as_array_mut().unwrap().truncate(5)),
        ("an input scale of the wrong length", &|v| v["scale"] = serde_json::json!([1.0, 1.0])),
    ];
    for (what, edit) in bad {
        assert!(load(edit).unwrap_err().to_string().contains("RBF bank"), "{what}");
    }
}
