//! The paper action rule's documented degeneracy (algorithms.md §6), checked the same way for
//! MAK-TD and MAK-SR (included with `#[path]`): when every candidate leads to the same next
//! observation, all non-greedy actions tie, the greedy one is strictly worst, the lowest index
//! wins and every decision is reported as a tie.

use makrl_core::{
    ActContext, Action, AgentLearner, AgentTransition, Lookahead, LookaheadError, Mode, Peek, StepDiagnostics,
};

/// Every candidate action leads to the same next observation (a common next feature).
struct Frozen(Vec<f64>);

impl Lookahead for Frozen {
    fn peek(&mut self, _agent: usize, _a: &Action, next: &mut [f64]) -> Result<Peek, LookaheadError> {
        next.copy_from_slice(&self.0);
        Ok(Peek { reward: 0.0, done: false })
    }
}

/// Run 200 decisions of `learner` (3-dimensional observations); `greedy` is its greedy action
/// at a state, `ties` its (decisions, ties) counter.
pub fn check_degeneracy<L: AgentLearner>(
    learner: &mut L,
    greedy: impl Fn(&L, &[f64]) -> usize,
    ties: impl Fn(&L) -> (u64, u64),
) {
    let s = vec![0.1, -0.2, 0.3];
    let mut la = Frozen(vec![0.2, 0.1, -0.1]);
    let mut diag = StepDiagnostics::default();
    for step in 0..200 {
        let a = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: Some(&mut la) }).unwrap();
        let Action::Discrete(a) = a else { unreachable!() };
        let a_star = greedy(learner, &la.0);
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
    assert_eq!(ties(learner), (200, 200));
    // without a lookahead the paper rule is a typed error, not a panic
    let err = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap_err();
    assert!(err.to_string().contains("lookahead"), "{err}");
}
