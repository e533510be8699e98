//! One MAK-SR learning step (act + learn) at the paper's sizes, L = 50 (9 RBFs), M = 8, d = 12,
//! and at the principled preset's own size (25 RBFs: L = 130).

#[path = "../../../tests/common/learner_bench.rs"]
mod learner_bench;

use criterion::{Criterion, criterion_group, criterion_main};
use makrl_core::SeedTree;
use makrl_sr::{MakSr, MakSrParams};

fn step(c: &mut Criterion) {
    learner_bench::bench_step(c, "mak_sr_step_L50_M8_d12", "MAK-SR", &learner_bench::ALL_RULES, |rule| {
        let principled = MakSrParams::principled();
        let rbf = makrl_rbf::RbfConfig { n_rbf: 9, ..principled.current().rbf };
        MakSr::new(principled.rbf(rbf).action_rule(rule).check().expect("params"), 5, 12, SeedTree::new(1))
            .expect("learner")
    });
    learner_bench::bench_step(
        c,
        "mak_sr_step_principled_L130_M8_d12",
        "MAK-SR (25 RBFs)",
        &learner_bench::ALL_RULES,
        |rule| {
            MakSr::new(MakSrParams::principled().action_rule(rule).check().expect("params"), 5, 12, SeedTree::new(1))
                .expect("learner")
        },
    );
}

criterion_group!(benches, step);
criterion_main!(benches);
