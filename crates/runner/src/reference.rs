//! Reference policies: fixed behaviours that never learn, run through the same episode loop
//! as the learners. They anchor score normalisation (a uniformly random policy is the zero of
//! a normalised score) and give the results report its measured explanations (e.g. what
//! leaving the arena at once returns against standing still).

use makrl_core::{
    Action, LearnerError, Lookahead, MakrlRng, Mode, MultiAgentLearner, Purpose, SeedTree, StepDiagnostics,
};
use makrl_mpe::{Core, Env};
use rand::RngExt;

/// Which fixed behaviour (the `preset` of a `learner = "reference"` entry).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferencePolicy {
    /// Every discrete action equally likely at every step.
    Random,
    /// The no-op action at every step.
    Still,
    /// Full force along the axis of the nearest arena wall, towards it: on a task whose agents
    /// are done when they leave the arena, the quickest way out.
    NearestWall,
}

/// Whether an observation of this scenario starts with the agent's velocity and then its
/// absolute position (mpe.md), which [`ReferencePolicy::NearestWall`] reads.
pub(crate) fn observes_position(scenario: &makrl_mpe::Scenario) -> bool {
    matches!(
        scenario,
        makrl_mpe::Scenario::SimpleSpread { .. }
            | makrl_mpe::Scenario::SimpleTag { .. }
            | makrl_mpe::Scenario::GuidedTag { .. }
    )
}

/// A reference policy for every agent of an environment.
#[derive(serde::Serialize, serde::Deserialize)]
pub(crate) struct Reference {
    policy: ReferencePolicy,
    n_agents: usize,
    n_actions: Vec<usize>,
    /// discrete actions that push along +x, −x, +y, −y on this environment's core
    push: [usize; 4],
    rng: MakrlRng,
}

impl Reference {
    pub(crate) fn new(policy: ReferencePolicy, env: &Env, seed: SeedTree) -> Self {
        // mpe2 maps action 1 to −x, 2 to +x, 3 to −y, 4 to +y; the original core the reverse
        let push = match env.config().core {
            Core::Modern => [2, 1, 4, 3],
            Core::Legacy => [1, 2, 3, 4],
        };
        Self {
            policy,
            n_agents: env.num_agents(),
            n_actions: (0..env.num_agents()).map(|i| env.action_count(i)).collect(),
            push,
            rng: seed.purpose(Purpose::Exploration).rng(),
        }
    }

    fn choose(&mut self, agent: usize, observation: &[f64]) -> Result<usize, LearnerError> {
        Ok(match self.policy {
            ReferencePolicy::Random => self.rng.random_range(0..self.n_actions[agent]),
            ReferencePolicy::Still => 0,
            ReferencePolicy::NearestWall => {
                let (x, y) = match observation {
                    [_, _, x, y, ..] => (*x, *y),
                    _ => {
                        return Err(LearnerError::Dimension {
                            what: "observation (velocity, position, …)",
                            expected: 4,
                            got: observation.len(),
                        });
                    }
                };
                let [px, nx, py, ny] = self.push;
                if x.abs() >= y.abs() {
                    if x >= 0.0 { px } else { nx }
                } else if y >= 0.0 {
                    py
                } else {
                    ny
                }
            }
        })
    }
}

impl MultiAgentLearner for Reference {
    fn num_agents(&self) -> usize {
        self.n_agents
    }

    fn act(
        &mut self,
        observations: &[Vec<f64>],
        _mode: Mode,
        _lookahead: Option<&mut dyn Lookahead>,
        actions: &mut [Action],
    ) -> Result<(), LearnerError> {
        if observations.len() != self.n_agents || actions.len() != self.n_agents {
            return Err(LearnerError::Dimension {
                what: "agents",
                expected: self.n_agents,
                got: observations.len().min(actions.len()),
            });
        }
        for (i, (obs, action)) in observations.iter().zip(actions.iter_mut()).enumerate() {
            *action = Action::Discrete(self.choose(i, obs)?);
        }
        Ok(())
    }

    fn learn(
        &mut self,
        _transition: &makrl_core::JointTransition<'_>,
        _diagnostics: &mut [StepDiagnostics],
    ) -> Result<(), LearnerError> {
        Ok(())
    }

    fn memory_bytes(&self, _agent: usize) -> usize {
        0
    }
}
