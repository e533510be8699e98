//! One MAK-TD learning step (act + learn) at the paper's sizes: L = 50, M = 8, d = 12, and
//! at the principled presets' own size (additive grid, L = 485), in episodes of 25 steps.

#[path = "../../../tests/common/learner_bench.rs"]
mod learner_bench;

use criterion::{Criterion, criterion_group, criterion_main};
use makrl_core::SeedTree;
use makrl_td::{Estimator, MakTd, MakTdParams};

fn step(c: &mut Criterion) {
    // the faithful preset (9 random full-covariance RBFs, the paper's RGD step, L = 50) with
    // the paper's action rule, as the paper protocol's `mak-td` rows run it
    learner_bench::bench_step(
        c,
        "mak_td_faithful_step_L50_M8_d12",
        "MAK-TD (faithful)",
        &learner_bench::ALL_RULES[2..],
        |rule| {
            let params = MakTdParams::faithful().action_rule(rule);
            MakTd::new(params.check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
        },
    );
    // the paper's size: the Kalman estimator on 9 random RBFs (the previous principled preset)
    learner_bench::bench_step(c, "mak_td_step_L50_M8_d12", "MAK-TD", &learner_bench::ALL_RULES, |rule| {
        let params = MakTdParams::principled_kalman().action_rule(rule);
        MakTd::new(params.check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
    });
    // the previous principled preset: the instrumental point estimate on the additive grid,
    // L = 5 · 97 = 485 (no UCB: the point estimate has no posterior covariance)
    learner_bench::bench_step(
        c,
        "mak_td_lstd_step_L485_M8_d12",
        "MAK-TD (principled-lstd)",
        &learner_bench::ALL_RULES[1..],
        |rule| {
            let params = MakTdParams::principled_lstd().action_rule(rule);
            MakTd::new(params.check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
        },
    );
    // the same features with the Kalman estimator
    learner_bench::bench_step(
        c,
        "mak_td_grid_kalman_step_L485_M8_d12",
        "MAK-TD (grid, Kalman)",
        &learner_bench::ALL_RULES,
        |rule| {
            let params = MakTdParams::principled_lstd().estimator(Estimator::Kalman).action_rule(rule);
            MakTd::new(params.check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
        },
    );
    // the principled preset (the posterior at the TD fixed point) at the paper's size (9 random
    // RBFs, L = 50) and on its own grid (L = 485)
    let small_rbf = MakTdParams::principled_kalman().current().rbf;
    learner_bench::bench_step(
        c,
        "mak_td_principled_step_L50_M8_d12",
        "MAK-TD (principled, 9 RBFs)",
        &learner_bench::POSTERIOR_RULES,
        |rule| {
            let params = MakTdParams::principled().rbf(small_rbf).action_rule(rule);
            MakTd::new(params.check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
        },
    );
    learner_bench::bench_step(
        c,
        "mak_td_principled_step_L485_M8_d12",
        "MAK-TD (principled)",
        &learner_bench::POSTERIOR_RULES,
        |rule| {
            MakTd::new(MakTdParams::principled().action_rule(rule).check().expect("params"), 5, 12, SeedTree::new(1))
                .expect("learner")
        },
    );
}

criterion_group!(benches, step);
criterion_main!(benches);
