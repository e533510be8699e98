//! The learner interface the runner drives.

use crate::transition::AgentTransition;
use crate::{Action, AgentSpec, JointTransition, LearnerError, LookaheadError};

/// Training (explore and learn) or testing (act greedily, never learn).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Exploration rule on, learning on.
    Train,
    /// Greedy / deterministic policy, no learning.
    Test,
}

/// The outcome of a simulated step for the agent that asked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Peek {
    /// The asking agent's reward in the simulated step.
    pub reward: f64,
    /// Whether the asking agent would be done after the simulated step.
    pub done: bool,
}

/// A one-step "what if" query on the environment, answered without advancing it.
///
/// This is how the paper-faithful action rule gets s'_a for every candidate action
/// (ambiguities.md item 1 F) while the learner never sees the simulator type. The provider
/// decides what the *other* agents do in the simulated step; the runner's provider holds them
/// at their previous actions (no-op at the first step of an episode), as documented in item 1 F.
pub trait Lookahead {
    /// Simulate agent `agent` taking `action` from the current state, write its next local
    /// observation into `next_observation` and return its reward and done flag.
    fn peek(&mut self, agent: usize, action: &Action, next_observation: &mut [f64]) -> Result<Peek, LookaheadError>;
}

/// What one agent's `act` may use besides its observation.
pub struct ActContext<'a> {
    /// The agent's index in the environment.
    pub agent: usize,
    /// The environment's lookahead, if the runner offers one.
    pub lookahead: Option<&'a mut dyn Lookahead>,
}

/// Per-agent, per-step numbers a learner reports for the runner's metrics
/// (ambiguities.md item 39: each quantity is logged separately, never mixed).
///
/// A field a learner does not define stays `None`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepDiagnostics {
    /// The loss this learner reports for Table 1: the paper's Eq. 30 loss (φ(s,a)ᵀθ − r)² for
    /// MAK-* (for MAK-TD, whose θ weighs Q, that is (Q(s,a) − r)²), TD / critic MSE for the
    /// DNN baselines.
    pub loss: Option<f64>,
    /// Squared error of the learner's own model of the reward, before the step's update:
    /// (φ(s,a)ᵀθ − r)² for MAK-SR (θ weighs the reward), (hᵀθ − r)² with
    /// h = φ(s,a) − γφ(s',a*) for MAK-TD (θ weighs Q, so its reward model is the TD one).
    pub reward_prediction_sq_error: Option<f64>,
    /// Squared TD error (r − hᵀθ)² or the DNN TD / critic MSE.
    pub td_sq_error: Option<f64>,
    /// Whether the last action choice was a tie of the paper's rule (ambiguities.md item 2 F).
    pub action_tie: Option<bool>,
    /// Scalars particular to one learner family, by name (MAK-SR's SR feature error, the DNN
    /// actor loss, …); the crate that reports one exports its name.
    pub named: NamedScalars,
}

/// Up to [`NamedScalars::CAPACITY`] named per-step scalars, stored inline (no allocation per
/// step).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NamedScalars {
    entries: [(&'static str, f64); NamedScalars::CAPACITY],
    len: usize,
}

impl NamedScalars {
    /// How many names one step can carry.
    pub const CAPACITY: usize = 4;

    /// Set `name` to `value` (replacing an earlier value of the same name). A name beyond the
    /// capacity is dropped: the diagnostics never fail a step.
    pub fn set(&mut self, name: &'static str, value: f64) {
        if let Some(e) = self.entries[..self.len].iter_mut().find(|e| e.0 == name) {
            e.1 = value;
        } else if self.len < Self::CAPACITY {
            self.entries[self.len] = (name, value);
            self.len += 1;
        }
    }

    /// The value of `name`, if set this step.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.entries[..self.len].iter().find(|e| e.0 == name).map(|e| e.1)
    }

    /// Every (name, value) set, in the order first set.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        self.entries[..self.len].iter().copied()
    }
}

/// How many of a feature-based learner's basis functions were in use during an episode.
///
/// A basis function (an RBF of a MAK-TD or MAK-SR bank) counts as *alive* when its value
/// exceeded [`FeatureUsage::ALIVE_THRESHOLD`] at one or more states the episode visited; a dead
/// basis function contributes nothing to any value estimate, so a learner whose basis functions
/// have all died acts on its bias terms alone.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FeatureUsage {
    /// Basis functions alive in the episode.
    pub alive: usize,
    /// Basis functions in all.
    pub total: usize,
}

impl FeatureUsage {
    /// The value above which a basis function counts as alive.
    pub const ALIVE_THRESHOLD: f64 = 1e-12;
}

/// One agent's independent learner (MAK-TD, MAK-SR, DQN, DDPG).
///
/// It sees only its own local observation, its own action and reward.
pub trait AgentLearner {
    /// Choose an action for the local observation `observation`.
    fn act(&mut self, observation: &[f64], mode: Mode, ctx: ActContext<'_>) -> Result<Action, LearnerError>;

    /// Learn from one transition and write this step's diagnostics into `diagnostics`.
    fn learn(
        &mut self,
        transition: &AgentTransition<'_>,
        diagnostics: &mut StepDiagnostics,
    ) -> Result<(), LearnerError>;

    /// Called at the start of every episode (reset exploration noise, pending updates, ...).
    fn begin_episode(&mut self, _mode: Mode) {}

    /// A vector of the learner's state it reports by name (e.g. a multiple-model bank's
    /// weights); `None` for a name it does not know.
    fn named_vector(&self, _name: &str) -> Option<&[f64]> {
        None
    }

    /// Basis functions alive since the last [`begin_episode`](Self::begin_episode), for a
    /// learner on a fixed-size basis (see [`FeatureUsage`]).
    fn feature_usage(&self) -> Option<FeatureUsage> {
        None
    }

    /// Bytes of learner state held (parameters, covariances, replay memory).
    fn memory_bytes(&self) -> usize;
}

/// The interface the runner drives: every agent acts on its local observation, then the
/// learner learns from the joint transition.
///
/// Independent per-agent learners get this through [`Independent`]; a joint learner with
/// centralised critics (MADDPG) implements it directly and may read all agents' data in
/// `learn`, while `act` stays decentralised.
pub trait MultiAgentLearner {
    /// Number of agents this learner controls.
    fn num_agents(&self) -> usize;

    /// Write one action per agent into `actions`, from each agent's local observation.
    fn act(
        &mut self,
        observations: &[Vec<f64>],
        mode: Mode,
        lookahead: Option<&mut dyn Lookahead>,
        actions: &mut [Action],
    ) -> Result<(), LearnerError>;

    /// Learn from one joint transition; write each agent's diagnostics into `diagnostics`.
    fn learn(
        &mut self,
        transition: &JointTransition<'_>,
        diagnostics: &mut [StepDiagnostics],
    ) -> Result<(), LearnerError>;

    /// Called at the start of every episode.
    fn begin_episode(&mut self, _mode: Mode) {}

    /// Agent `agent`'s state vector of that name, if it reports one
    /// ([`AgentLearner::named_vector`]).
    fn named_vector(&self, _agent: usize, _name: &str) -> Option<&[f64]> {
        None
    }

    /// Agent `agent`'s basis functions alive since the episode began, if it has a basis.
    fn feature_usage(&self, _agent: usize) -> Option<FeatureUsage> {
        None
    }

    /// Bytes of learner state held by agent `agent`.
    fn memory_bytes(&self, agent: usize) -> usize;
}

/// Independent learners, one per agent, as one [`MultiAgentLearner`].
///
/// Fully decentralised (ambiguities.md items 32–33): agent i's learner only ever sees
/// agent i's observation, action and reward.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Independent<L> {
    agents: Vec<L>,
}

impl<L: AgentLearner> Independent<L> {
    /// Wrap one learner per agent, in the environment's agent order.
    pub fn new(agents: Vec<L>) -> Self {
        Self { agents }
    }

    /// Build one learner per agent spec with `build(index, spec)`.
    pub fn from_specs<E>(
        specs: &[AgentSpec],
        mut build: impl FnMut(usize, &AgentSpec) -> Result<L, E>,
    ) -> Result<Self, E> {
        let agents = specs.iter().enumerate().map(|(i, s)| build(i, s)).collect::<Result<Vec<_>, E>>()?;
        Ok(Self { agents })
    }

    /// The per-agent learners.
    pub fn agents(&self) -> &[L] {
        &self.agents
    }

    /// The per-agent learners, mutably.
    pub fn agents_mut(&mut self) -> &mut [L] {
        &mut self.agents
    }
}

/// Decoded independent learners: at least one, each valid (at `agents[i]`).
impl<L: crate::Validate> crate::Validate for Independent<L> {
    fn validate_state(&self, path: &mut crate::FieldPath) -> Result<(), crate::InvalidState> {
        path.check_at_least("agents (count)", self.agents.len(), 1)?;
        path.children("agents", &self.agents)
    }
}

impl<L: AgentLearner> MultiAgentLearner for Independent<L> {
    fn num_agents(&self) -> usize {
        self.agents.len()
    }

    fn act(
        &mut self,
        observations: &[Vec<f64>],
        mode: Mode,
        mut lookahead: Option<&mut dyn Lookahead>,
        actions: &mut [Action],
    ) -> Result<(), LearnerError> {
        let n = self.agents.len();
        for (what, got) in [("observations", observations.len()), ("actions", actions.len())] {
            if got != n {
                return Err(LearnerError::Dimension { what, expected: n, got });
            }
        }
        for (i, learner) in self.agents.iter_mut().enumerate() {
            // Re-borrow with a shorter trait-object lifetime for this agent's call.
            let lookahead_for_agent: Option<&mut dyn Lookahead> = match lookahead {
                Some(ref mut la) => Some(&mut **la),
                None => None,
            };
            let ctx = ActContext { agent: i, lookahead: lookahead_for_agent };
            actions[i] = learner.act(&observations[i], mode, ctx).map_err(|e| e.for_agent(i))?;
        }
        Ok(())
    }

    fn learn(
        &mut self,
        transition: &JointTransition<'_>,
        diagnostics: &mut [StepDiagnostics],
    ) -> Result<(), LearnerError> {
        let n = self.agents.len();
        transition.check_len(n)?;
        if diagnostics.len() != n {
            return Err(LearnerError::Dimension { what: "diagnostics", expected: n, got: diagnostics.len() });
        }
        for (i, (learner, diag)) in self.agents.iter_mut().zip(diagnostics.iter_mut()).enumerate() {
            learner.learn(&transition.agent(i), diag).map_err(|e| e.for_agent(i))?;
        }
        Ok(())
    }

    fn begin_episode(&mut self, mode: Mode) {
        for learner in &mut self.agents {
            learner.begin_episode(mode);
        }
    }

    fn named_vector(&self, agent: usize, name: &str) -> Option<&[f64]> {
        self.agents.get(agent).and_then(|l| l.named_vector(name))
    }

    fn feature_usage(&self, agent: usize) -> Option<FeatureUsage> {
        self.agents.get(agent).and_then(|l| l.feature_usage())
    }

    fn memory_bytes(&self, agent: usize) -> usize {
        self.agents.get(agent).map_or(0, |l| l.memory_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A learner that repeats the last reward's sign as its action and counts lookaheads.
    struct Echo {
        last: usize,
        peeks: usize,
    }

    impl AgentLearner for Echo {
        fn act(&mut self, obs: &[f64], _mode: Mode, ctx: ActContext<'_>) -> Result<Action, LearnerError> {
            if let Some(la) = ctx.lookahead {
                let mut next = vec![0.0; obs.len()];
                la.peek(ctx.agent, &Action::Discrete(1), &mut next)?;
                self.peeks += 1;
                assert_eq!(next[0], ctx.agent as f64 + 1.0);
            }
            Ok(Action::Discrete(self.last))
        }
        fn learn(&mut self, t: &AgentTransition<'_>, d: &mut StepDiagnostics) -> Result<(), LearnerError> {
            self.last = usize::from(t.reward > 0.0);
            d.loss = Some(t.reward);
            d.named.set("reward_sign", t.reward.signum());
            Ok(())
        }
        fn memory_bytes(&self) -> usize {
            std::mem::size_of::<Self>()
        }
    }

    struct Shift;
    impl Lookahead for Shift {
        fn peek(&mut self, agent: usize, _a: &Action, out: &mut [f64]) -> Result<Peek, LookaheadError> {
            out[0] = agent as f64 + 1.0;
            Ok(Peek { reward: 0.0, done: false })
        }
    }

    #[test]
    fn independent_routes_each_agent_its_own_data() {
        let mut learner = Independent::new(vec![Echo { last: 0, peeks: 0 }, Echo { last: 0, peeks: 0 }]);
        let obs = vec![vec![0.0], vec![0.0]];
        let actions = [Action::Discrete(0); 2];
        let rewards = [1.0, -1.0];
        let t = JointTransition {
            observations: &obs,
            actions: &actions,
            rewards: &rewards,
            next_observations: &obs,
            terminals: &[false, false],
            episode_end: false,
        };
        let mut diag = [StepDiagnostics::default(); 2];
        learner.learn(&t, &mut diag).unwrap();
        assert_eq!(diag[0].loss, Some(1.0));
        assert_eq!(diag[1].loss, Some(-1.0));
        assert_eq!(diag[0].named.get("reward_sign"), Some(1.0));
        assert_eq!(diag[1].named.get("reward_sign"), Some(-1.0));
        let mut out = [Action::Discrete(9); 2];
        let mut la = Shift;
        learner.act(&obs, Mode::Train, Some(&mut la), &mut out).unwrap();
        assert_eq!(out, [Action::Discrete(1), Action::Discrete(0)]);
        assert!(learner.agents().iter().all(|a| a.peeks == 1));
    }

    #[test]
    fn named_scalars_replace_and_cap() {
        let mut n = NamedScalars::default();
        n.set("a", 1.0);
        n.set("a", 2.0);
        for (i, name) in ["b", "c", "d", "e"].into_iter().enumerate() {
            n.set(name, i as f64);
        }
        assert_eq!(n.get("a"), Some(2.0));
        assert_eq!(n.get("d"), Some(2.0));
        assert_eq!(n.get("e"), None, "beyond the capacity");
        assert_eq!(n.iter().map(|e| e.0).collect::<Vec<_>>(), ["a", "b", "c", "d"]);
    }

    #[test]
    fn independent_rejects_wrong_agent_count() {
        let mut learner = Independent::new(vec![Echo { last: 0, peeks: 0 }]);
        let mut out = [Action::Discrete(0); 2];
        let err = learner.act(&[vec![0.0], vec![0.0]], Mode::Test, None, &mut out).unwrap_err();
        assert!(matches!(err, LearnerError::Dimension { expected: 1, got: 2, .. }));
    }
}
