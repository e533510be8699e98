//! The faithful preset: the paper's action rule and its documented degeneracy
//! (algorithms.md §6 with g in place of h, ambiguities.md items 1, 2, 4).

#[path = "../../../tests/common/paper_rule.rs"]
mod paper_rule;

use makrl_core::SeedTree;
use makrl_sr::{MakSr, MakSrParams};

#[test]
fn paper_rule_ties_every_non_greedy_action_and_picks_the_lowest() {
    let mut learner = MakSr::new(MakSrParams::faithful().check().unwrap(), 5, 3, SeedTree::new(3)).unwrap();
    // g_a = φ(s,a) − γφ(s', a*): the greedy action (under θᵀMφ) at the common next state is worst
    paper_rule::check_degeneracy(&mut learner, |l, s| l.greedy_action(s).unwrap(), MakSr::tie_count);
}
