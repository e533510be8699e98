//! makrl-eval against rliable 1.2.0 (`tests/golden/rliable.json`, written by
//! `tests/golden/record_rliable.py`; no Python needed here).
//!
//! * Point estimates (the four aggregates, probability of improvement, both performance
//!   profiles, numpy's percentile): within 1e-9 absolute of rliable.
//! * Bootstrap interval endpoints: ours and rliable's are two Monte-Carlo estimates, from
//!   different random streams, of the same quantile of the same (ideal) bootstrap distribution.
//!   For a smooth bootstrap distribution with spread `σ`, the standard error of the 2.5 % order
//!   statistic from `B` replications is `√(α(1−α)/B) / f(q_α)`; for a normal, `f(q_α) = φ(1.96)/σ`
//!   and the 95 % interval is `3.92 σ` wide, so the SE is `0.0031 · width` at `B = 50 000` and
//!   `0.0153 · width` at `B = 2 000`, and the difference of two independent estimates has
//!   `√2` times that: `0.0043 · width` and `0.022 · width`. The tolerance `0.1 · width` is therefore
//!   over 20 SE for aggregates and 4.6 SE for the 2 000-replication intervals (about 200
//!   endpoints are compared, so a false failure has probability of order 1e-3 at most; and the
//!   streams are fixed, so the test is deterministic). Profiles, the probability of improvement
//!   and aggregates of integer scores are *discrete* statistics (the run-score profile moves in
//!   steps of `1/N` for `N` pooled runs, the mean-score profile in steps of `1/M`): where the
//!   2.5 % point falls on an atom, two streams may pick neighbouring atoms, so one lattice step is
//!   added to the tolerance there. Measured (`cargo test -- --nocapture` prints them): the largest
//!   deviation is 0.019 · width over the continuous aggregate intervals (median of a 0.1-grid set:
//!   one atom), 0.0625 · width on the integer set `g` (one lattice step), 0.035 · width for the
//!   probability of improvement, 0.25 · width on profile bands (one lattice step).

use std::collections::BTreeMap;

use makrl_eval::{
    Aggregate, Bootstrap, Interval, Scores, aggregate_iqm, aggregate_mean, aggregate_median, optimality_gap,
    percentile, performance_profile, performance_profile_mean_scores, probability_of_improvement,
};
use serde::Deserialize;

#[derive(Deserialize)]
struct Golden {
    versions: BTreeMap<String, String>,
    gamma: f64,
    aggregate_reps: usize,
    profile_reps: usize,
    confidence: f64,
    sets: BTreeMap<String, Vec<Vec<f64>>>,
    aggregates: BTreeMap<String, BTreeMap<String, f64>>,
    poi: Vec<Poi>,
    taus: Vec<f64>,
    profiles: BTreeMap<String, Profiles>,
    percentile: Percentile,
    intervals: Vec<AggInterval>,
    poi_intervals: Vec<PoiInterval>,
    profile_bands: Vec<Band>,
}

#[derive(Deserialize)]
struct Poi {
    x: String,
    y: String,
    value: f64,
}

#[derive(Deserialize)]
struct Profiles {
    run_score: Vec<f64>,
    mean_score: Vec<f64>,
}

#[derive(Deserialize)]
struct Percentile {
    data: Vec<f64>,
    q: Vec<f64>,
    values: Vec<f64>,
}

#[derive(Deserialize)]
struct AggInterval {
    set: String,
    aggregate: String,
    task_bootstrap: bool,
    reps: usize,
    point: f64,
    lower: f64,
    upper: f64,
}

#[derive(Deserialize)]
struct PoiInterval {
    x: String,
    y: String,
    reps: usize,
    point: f64,
    lower: f64,
    upper: f64,
}

#[derive(Deserialize)]
struct Band {
    set: String,
    kind: String,
    reps: usize,
    point: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

const POINT_TOL: f64 = 1e-9;

fn golden() -> Golden {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/rliable.json");
    let text = std::fs::read_to_string(path).expect("golden file");
    serde_json::from_str(&text).expect("golden JSON")
}

fn sets(g: &Golden) -> BTreeMap<String, Scores> {
    g.sets.iter().map(|(k, v)| (k.clone(), Scores::new(v.clone()).unwrap())).collect()
}

fn aggregate(name: &str, gamma: f64) -> Aggregate {
    match name {
        "mean" => Aggregate::Mean,
        "median" => Aggregate::Median,
        "iqm" => Aggregate::Iqm,
        "optimality_gap" => Aggregate::OptimalityGap { gamma },
        other => panic!("unknown aggregate {other}"),
    }
}

fn close(ours: f64, theirs: f64, what: &str) {
    assert!((ours - theirs).abs() <= POINT_TOL, "{what}: ours {ours} vs rliable {theirs}");
}

/// Checks an interval endpoint pair; returns the worst |difference| / width seen.
fn endpoints(ours: Interval, lower: f64, upper: f64, lattice: f64, what: &str) -> f64 {
    let width = upper - lower;
    let tol = 0.1 * width + lattice + POINT_TOL;
    for (o, t, end) in [(ours.lower, lower, "lower"), (ours.upper, upper, "upper")] {
        assert!((o - t).abs() <= tol, "{what} {end}: ours {o} vs rliable {t} (width {width}, tol {tol})");
    }
    if width > 0.0 { (ours.lower - lower).abs().max((ours.upper - upper).abs()) / width } else { 0.0 }
}

#[test]
fn recorded_with_pinned_versions() {
    let g = golden();
    assert_eq!(g.versions["rliable"], "1.2.0");
    assert_eq!(g.aggregate_reps, Bootstrap::AGGREGATE_REPS);
    assert_eq!(g.profile_reps, Bootstrap::PROFILE_REPS);
    assert_eq!(g.confidence, Bootstrap::CONFIDENCE);
}

#[test]
fn aggregates_match_rliable() {
    let g = golden();
    let sets = sets(&g);
    for (key, expected) in &g.aggregates {
        let s = &sets[key];
        close(aggregate_mean(s), expected["mean"], &format!("{key} mean"));
        close(aggregate_median(s), expected["median"], &format!("{key} median"));
        close(aggregate_iqm(s), expected["iqm"], &format!("{key} iqm"));
        close(optimality_gap(s, g.gamma), expected["optimality_gap"], &format!("{key} optimality gap"));
        for (name, &value) in expected {
            close(aggregate(name, g.gamma).compute(s), value, &format!("{key} {name} via Aggregate"));
        }
    }
}

#[test]
fn probability_of_improvement_matches_rliable() {
    let g = golden();
    let sets = sets(&g);
    assert!(g.poi.iter().any(|p| p.value == 0.5 && p.x != p.y), "identical-arrays case recorded");
    for p in &g.poi {
        let ours = probability_of_improvement(&sets[&p.x], &sets[&p.y]).unwrap();
        close(ours, p.value, &format!("PoI({}, {})", p.x, p.y));
    }
}

#[test]
fn profiles_match_rliable() {
    let g = golden();
    let sets = sets(&g);
    for (key, expected) in &g.profiles {
        let run = performance_profile(&sets[key], &g.taus);
        let mean = performance_profile_mean_scores(&sets[key], &g.taus);
        for (i, tau) in g.taus.iter().enumerate() {
            close(run[i], expected.run_score[i], &format!("{key} run-score profile at {tau}"));
            close(mean[i], expected.mean_score[i], &format!("{key} mean-score profile at {tau}"));
        }
    }
}

#[test]
fn percentile_matches_numpy() {
    let g = golden();
    let p = &g.percentile;
    for (&q, &value) in p.q.iter().zip(&p.values) {
        close(percentile(&p.data, q), value, &format!("percentile {q}"));
    }
}

#[test]
fn aggregate_intervals_match_rliable() {
    let g = golden();
    let sets = sets(&g);
    let mut worst = 0.0f64;
    for (i, r) in g.intervals.iter().enumerate() {
        let agg = aggregate(&r.aggregate, g.gamma);
        let b =
            Bootstrap { reps: r.reps, ..Bootstrap::aggregates(1000 + i as u64) }.with_task_bootstrap(r.task_bootstrap);
        let ours = b.interval(&sets[&r.set], |s| agg.compute(s)).unwrap();
        let what = format!("{} {} (task bootstrap {})", r.set, r.aggregate, r.task_bootstrap);
        close(ours.point, r.point, &what);
        // Set `g` holds integers: its mean moves in steps of 1/N (N pooled runs), its IQM in steps
        // of 1/kept ≤ 2/N, the median of its two task means in steps of 1/N; one step of 2/N.
        let s = &sets[&r.set];
        let integer = s.tasks().iter().flatten().all(|x| x.fract() == 0.0);
        let lattice = if integer { 2.0 / s.total_runs() as f64 } else { 0.0 };
        let dev = endpoints(ours, r.lower, r.upper, lattice, &what);
        println!("{what}: {dev:.4} ours [{}, {}] theirs [{}, {}]", ours.lower, ours.upper, r.lower, r.upper);
        worst = worst.max(dev);
    }
    println!("aggregate intervals: worst endpoint deviation {worst:.4} x width");
}

#[test]
fn poi_intervals_match_rliable() {
    let g = golden();
    let sets = sets(&g);
    let mut worst = 0.0f64;
    for (i, r) in g.poi_intervals.iter().enumerate() {
        let b = Bootstrap { reps: r.reps, ..Bootstrap::comparisons(2000 + i as u64) };
        let (x, y) = (&sets[&r.x], &sets[&r.y]);
        let ours = b.probability_of_improvement(x, y).unwrap();
        let what = format!("PoI({}, {})", r.x, r.y);
        close(ours.point, r.point, &what);
        // per-task U/(N K) moves in steps of 1/(2 N K); the mean over M tasks in 1/(2 M N K)
        let lattice = 1.0 / (2 * x.num_tasks() * x.tasks()[0].len() * y.tasks()[0].len()) as f64;
        worst = worst.max(endpoints(ours, r.lower, r.upper, lattice, &what));
        let generic = b.interval_pair(x, y, |a, c| probability_of_improvement(a, c).unwrap()).unwrap();
        assert_eq!(generic, ours, "{what}: interval_pair and probability_of_improvement agree");
    }
    println!("PoI intervals: worst endpoint deviation {worst:.4} x width");
}

#[test]
fn profile_bands_match_rliable() {
    let g = golden();
    let sets = sets(&g);
    let mut worst = 0.0f64;
    for (i, r) in g.profile_bands.iter().enumerate() {
        let s = &sets[&r.set];
        let b = Bootstrap { reps: r.reps, ..Bootstrap::comparisons(3000 + i as u64) };
        let (band, lattice) = match r.kind.as_str() {
            "run_score" => (b.profile_band(s, &g.taus).unwrap(), 1.0 / s.total_runs() as f64),
            "mean_score" => (b.profile_band_mean_scores(s, &g.taus).unwrap(), 1.0 / s.num_tasks() as f64),
            other => panic!("unknown profile kind {other}"),
        };
        for (j, tau) in g.taus.iter().enumerate() {
            let what = format!("{} {} band at tau {tau}", r.set, r.kind);
            close(band[j].point, r.point[j], &what);
            worst = worst.max(endpoints(band[j], r.lower[j], r.upper[j], lattice, &what));
        }
    }
    println!("profile bands: worst endpoint deviation {worst:.4} x width");
}
