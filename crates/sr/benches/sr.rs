//! One MAK-SR learning step (act + learn) at the paper's sizes, L = 50 (9 RBFs), M = 8, d = 12,
//! with the Kalman SR filter; at the previous principled preset's size (25 RBFs: L = 130); and
//! at the principled preset's own size (instrumental SR filter on the additive grid, L = 485).

#[path = "../../../tests/common/learner_bench.rs"]
mod learner_bench;

use criterion::{Criterion, criterion_group, criterion_main};
use makrl_core::SeedTree;
use makrl_sr::{MakSr, MakSrParams};

fn step(c: &mut Criterion) {
    // the faithful preset (9 random full-covariance RBFs, the paper's RGD step, L = 50) with
    // the paper's action rule, as the paper protocol's `mak-sr` rows run it
    learner_bench::bench_step(
        c,
        "mak_sr_faithful_step_L50_M8_d12",
        "MAK-SR (faithful)",
        &learner_bench::ALL_RULES[2..],
        |rule| {
            let params = MakSrParams::faithful().action_rule(rule);
            MakSr::new(params.check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
        },
    );
    // the paper's size: the Kalman SR filter (with its r_M bank) on 9 random RBFs
    learner_bench::bench_step(c, "mak_sr_step_L50_M8_d12", "MAK-SR", &learner_bench::ALL_RULES, |rule| {
        let kalman = MakSrParams::principled_kalman();
        let rbf = makrl_rbf::RbfConfig { n_rbf: 9, ..kalman.current().rbf };
        MakSr::new(kalman.rbf(rbf).action_rule(rule).check().expect("params"), 5, 12, SeedTree::new(1))
            .expect("learner")
    });
    learner_bench::bench_step(
        c,
        "mak_sr_kalman_step_L130_M8_d12",
        "MAK-SR (Kalman, 25 RBFs)",
        &learner_bench::ALL_RULES,
        |rule| {
            let params = MakSrParams::principled_kalman().action_rule(rule);
            MakSr::new(params.check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
        },
    );
    // the instrumental SR filter at the paper's size (9 random RBFs, L = 50); no UCB
    learner_bench::bench_step(
        c,
        "mak_sr_instrumental_step_L50_M8_d12",
        "MAK-SR (instrumental, 9 RBFs)",
        &learner_bench::ALL_RULES[1..],
        |rule| {
            let rbf = makrl_rbf::RbfConfig { n_rbf: 9, ..MakSrParams::principled_kalman().current().rbf };
            let params = MakSrParams::principled_lstd().rbf(rbf).action_rule(rule);
            MakSr::new(params.check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
        },
    );
    // the previous principled preset; no UCB: the instrumental SR point estimate has no
    // posterior covariance
    learner_bench::bench_step(
        c,
        "mak_sr_lstd_step_L485_M8_d12",
        "MAK-SR (principled-lstd)",
        &learner_bench::ALL_RULES[1..],
        |rule| {
            let params = MakSrParams::principled_lstd().action_rule(rule);
            MakSr::new(params.check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
        },
    );
    // the principled preset (w's posterior at the TD fixed point) at the paper's size (9 random
    // RBFs, L = 50) and on its own grid (L = 485)
    let small_rbf = makrl_rbf::RbfConfig { n_rbf: 9, ..MakSrParams::principled_kalman().current().rbf };
    learner_bench::bench_step(
        c,
        "mak_sr_principled_step_L50_M8_d12",
        "MAK-SR (principled, 9 RBFs)",
        &learner_bench::POSTERIOR_RULES,
        |rule| {
            let params = MakSrParams::principled().rbf(small_rbf).action_rule(rule);
            MakSr::new(params.check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
        },
    );
    learner_bench::bench_step(
        c,
        "mak_sr_principled_step_L485_M8_d12",
        "MAK-SR (principled)",
        &learner_bench::POSTERIOR_RULES,
        |rule| {
            MakSr::new(MakSrParams::principled().action_rule(rule).check().expect("params"), 5, 12, SeedTree::new(1))
                .expect("learner")
        },
    );
}

criterion_group!(benches, step);
criterion_main!(benches);
