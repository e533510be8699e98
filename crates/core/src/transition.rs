//! One environment step, seen by all agents ([`JointTransition`]) or by one ([`AgentTransition`]).

use crate::Action;

/// One joint environment step: every agent's local observation before the step, its action,
/// its reward, its local observation after the step and its flags.
///
/// All slices are indexed by agent, in the environment's agent order. The runner builds this
/// once per step from buffers it owns, so it borrows instead of allocating.
#[derive(Clone, Copy, Debug)]
pub struct JointTransition<'a> {
    /// Local observations before the step.
    pub observations: &'a [Vec<f64>],
    /// The joint action that was taken.
    pub actions: &'a [Action],
    /// Rewards after the step (including any done penalty the episode wrapper added).
    pub rewards: &'a [f64],
    /// Local observations after the step.
    pub next_observations: &'a [Vec<f64>],
    /// Per agent: the agent reached a true terminal state (its own `done`); no bootstrapping
    /// past it is justified.
    pub terminals: &'a [bool],
    /// The episode ends after this step (any agent done, a truncation or a step cap).
    pub episode_end: bool,
}

impl<'a> JointTransition<'a> {
    /// Number of agents in the transition.
    pub fn num_agents(&self) -> usize {
        self.actions.len()
    }

    /// The transition as seen by agent `i`.
    ///
    /// # Panics
    /// If `i` is not an agent index of this transition.
    pub fn agent(&self, i: usize) -> AgentTransition<'a> {
        AgentTransition {
            agent: i,
            observation: &self.observations[i],
            action: self.actions[i],
            reward: self.rewards[i],
            next_observation: &self.next_observations[i],
            terminal: self.terminals[i],
            episode_end: self.episode_end,
        }
    }

    /// Check that every per-agent slice has `n` entries.
    pub fn check_len(&self, n: usize) -> Result<(), crate::LearnerError> {
        for (what, got) in [
            ("transition observations", self.observations.len()),
            ("transition actions", self.actions.len()),
            ("transition rewards", self.rewards.len()),
            ("transition next observations", self.next_observations.len()),
            ("transition terminals", self.terminals.len()),
        ] {
            if got != n {
                return Err(crate::LearnerError::Dimension { what, expected: n, got });
            }
        }
        Ok(())
    }
}

/// One environment step as one agent sees it.
#[derive(Clone, Copy, Debug)]
pub struct AgentTransition<'a> {
    /// The agent's index.
    pub agent: usize,
    /// Its local observation before the step.
    pub observation: &'a [f64],
    /// Its action.
    pub action: Action,
    /// Its reward.
    pub reward: f64,
    /// Its local observation after the step.
    pub next_observation: &'a [f64],
    /// It reached a true terminal state.
    pub terminal: bool,
    /// The episode ends after this step.
    pub episode_end: bool,
}
