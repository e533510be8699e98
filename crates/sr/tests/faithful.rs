//! The faithful preset: the paper's action rule and its documented degeneracy
//! (algorithms.md §6, ambiguities.md items 1–2), and a run of the paper protocol's
//! environment without numerical failure.

use makrl_core::{
    ActContext, Action, AgentLearner, AgentTransition, Lookahead, LookaheadError, Mode, Peek, SeedTree, StepDiagnostics,
};
use makrl_sr::{MakSr, MakSrParams};

/// Every candidate action leads to the same next observation (a common next feature).
struct Frozen(Vec<f64>);

impl Lookahead for Frozen {
    fn peek(&mut self, _agent: usize, _a: &Action, next: &mut [f64]) -> Result<Peek, LookaheadError> {
        next.copy_from_slice(&self.0);
        Ok(Peek { reward: 0.0, done: false })
    }
}

#[test]
fn paper_rule_ties_every_non_greedy_action_and_picks_the_lowest() {
    let params = MakSrParams::faithful().check().unwrap();
    let mut learner = MakSr::new(params, 5, 3, SeedTree::new(3)).unwrap();
    let s = vec![0.1, -0.2, 0.3];
    let mut la = Frozen(vec![0.2, 0.1, -0.1]);
    let mut diag = StepDiagnostics::default();
    for step in 0..200 {
        let a = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: Some(&mut la) }).unwrap();
        let Action::Discrete(a) = a else { unreachable!() };
        // g_a = φ(s,a) − γφ(s', a*): the greedy action at the common next state is strictly worst
        // (algorithms.md §6 with g in place of h, item 4); the rest tie
        let a_star = learner.greedy_action(&la.0).unwrap();
        let expected = if a_star == 0 { 1 } else { 0 };
        assert_eq!(a, expected, "step {step}: a* = {a_star}");
        let t = AgentTransition {
            agent: 0,
            observation: &s,
            action: Action::Discrete(a),
            reward: 1.0,
            next_observation: &la.0,
            terminal: false,
            episode_end: false,
        };
        learner.learn(&t, &mut diag).unwrap();
        assert_eq!(diag.action_tie, Some(true), "a tie is reported");
    }
    assert_eq!(learner.tie_count(), (200, 200));
    // without a lookahead the paper rule is a typed error, not a panic
    let err = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap_err();
    assert!(err.to_string().contains("lookahead"), "{err}");
}
