//! One MAK-SR learning step (act + learn) at the paper's sizes: L = 50, M = 8, d = 12.

#[path = "../../../tests/common/learner_bench.rs"]
mod learner_bench;

use criterion::{Criterion, criterion_group, criterion_main};
use makrl_core::SeedTree;
use makrl_sr::{MakSr, MakSrParams};

fn step(c: &mut Criterion) {
    learner_bench::bench_step(c, "mak_sr_step_L50_M8_d12", "MAK-SR", |rule| {
        MakSr::new(MakSrParams::principled().action_rule(rule).check().expect("params"), 5, 12, SeedTree::new(1))
            .expect("learner")
    });
}

criterion_group!(benches, step);
criterion_main!(benches);
