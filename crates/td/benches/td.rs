//! One MAK-TD learning step (act + learn) at the paper's sizes: L = 50, M = 8, d = 12, and
//! with the additive-grid features of the guided-tag test (L = 485).

#[path = "../../../tests/common/learner_bench.rs"]
mod learner_bench;

use criterion::{Criterion, criterion_group, criterion_main};
use makrl_core::SeedTree;
use makrl_rbf::{Layout, RbfConfig};
use makrl_td::{MakTd, MakTdParams};

fn step(c: &mut Criterion) {
    learner_bench::bench_step(c, "mak_td_step_L50_M8_d12", "MAK-TD", |rule| {
        MakTd::new(MakTdParams::principled().action_rule(rule).check().expect("params"), 5, 12, SeedTree::new(1))
            .expect("learner")
    });
    // the additive grid of the guided-tag 2v1 test: 6 pairs × 16 RBFs, L = 5 · 97 = 485
    learner_bench::bench_step(c, "mak_td_grid_step_L485_M8_d12", "MAK-TD (grid)", |rule| {
        let b = MakTdParams::principled().action_rule(rule);
        let rbf = RbfConfig {
            layout: Layout::AdditiveGrid { group: 2, per_axis: 4, range: 0.75, width: 1.0 },
            ..b.current().rbf
        };
        MakTd::new(b.rbf(rbf).check().expect("params"), 5, 12, SeedTree::new(1)).expect("learner")
    });
}

criterion_group!(benches, step);
criterion_main!(benches);
