//! The faithful preset: the paper's action rule and its documented degeneracy
//! (algorithms.md §6, ambiguities.md items 1–2).

#[path = "../../../tests/common/paper_rule.rs"]
mod paper_rule;

use makrl_core::SeedTree;
use makrl_td::{BlockFeatures, MakTd, MakTdParams};

#[test]
fn paper_rule_ties_every_non_greedy_action_and_picks_the_lowest() {
    let mut learner = MakTd::new(MakTdParams::faithful().check().unwrap(), 5, 3, SeedTree::new(3)).unwrap();
    // h_a = φ(s,a) − γφ(s', a*): the greedy action at the common next state is strictly worst
    paper_rule::check_degeneracy(
        &mut learner,
        |l, s| l.features().greedy(s, l.theta().mean()).unwrap().0,
        MakTd::tie_count,
    );
}
