//! Actions and per-agent interface descriptions.

use serde::{Deserialize, Serialize};

use crate::LearnerError;

/// Largest dimension of a real-valued action vector. MPE uses 5 (no-op, ±x, ±y).
pub const MAX_CONTINUOUS_DIM: usize = 8;

/// A real-valued action vector stored inline (no heap allocation per step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContinuousAction {
    len: u8,
    values: [f64; MAX_CONTINUOUS_DIM],
}

impl ContinuousAction {
    /// Build from a slice; fails if it is longer than [`MAX_CONTINUOUS_DIM`] or not finite.
    pub fn new(values: &[f64]) -> Result<Self, LearnerError> {
        if values.len() > MAX_CONTINUOUS_DIM {
            return Err(LearnerError::Dimension {
                what: "continuous action",
                expected: MAX_CONTINUOUS_DIM,
                got: values.len(),
            });
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(LearnerError::NonFinite { agent: None, what: format!("continuous action component {i}") });
        }
        let mut out = [0.0; MAX_CONTINUOUS_DIM];
        out[..values.len()].copy_from_slice(values);
        Ok(Self { len: values.len() as u8, values: out })
    }

    /// A vector of `len` zeros (`len` is clamped to [`MAX_CONTINUOUS_DIM`]).
    pub fn zeros(len: usize) -> Self {
        Self { len: len.min(MAX_CONTINUOUS_DIM) as u8, values: [0.0; MAX_CONTINUOUS_DIM] }
    }

    /// The components.
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len as usize]
    }

    /// The components, mutably.
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.values[..self.len as usize]
    }
}

/// One agent's action for one environment step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// An index into a finite action set (MPE: 0 no-op, 1 −x, 2 +x, 3 −y, 4 +y).
    Discrete(usize),
    /// A real-valued vector (MPE: the 5-vector of the continuous / legacy action rule).
    Continuous(ContinuousAction),
}

impl Default for Action {
    /// The no-op: discrete action 0.
    fn default() -> Self {
        Action::Discrete(0)
    }
}

impl Action {
    /// The discrete index, if this is a discrete action.
    pub fn discrete(&self) -> Option<usize> {
        match self {
            Action::Discrete(a) => Some(*a),
            Action::Continuous(_) => None,
        }
    }
}

/// The set of actions one agent may take.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ActionSpace {
    /// `n` discrete actions, indices `0..n`.
    Discrete {
        /// Number of actions.
        n: usize,
    },
    /// A box of real vectors.
    Continuous {
        /// Vector length.
        dim: usize,
        /// Lower bound of every component.
        low: f64,
        /// Upper bound of every component.
        high: f64,
    },
}

impl ActionSpace {
    /// Check that `action` belongs to this space.
    pub fn check(&self, action: &Action) -> Result<(), LearnerError> {
        match (self, action) {
            (ActionSpace::Discrete { n }, Action::Discrete(a)) if a < n => Ok(()),
            (ActionSpace::Discrete { n }, Action::Discrete(a)) => {
                Err(LearnerError::InvalidAction { reason: format!("discrete action {a} out of range 0..{n}") })
            }
            (ActionSpace::Continuous { dim, low, high }, Action::Continuous(v)) => {
                if v.as_slice().len() != *dim {
                    return Err(LearnerError::Dimension {
                        what: "continuous action",
                        expected: *dim,
                        got: v.as_slice().len(),
                    });
                }
                match v.as_slice().iter().position(|x| !(*low..=*high).contains(x)) {
                    None => Ok(()),
                    Some(i) => {
                        Err(LearnerError::InvalidAction { reason: format!("component {i} outside [{low}, {high}]") })
                    }
                }
            }
            _ => Err(LearnerError::InvalidAction { reason: "action kind does not match the action space".into() }),
        }
    }

    /// Number of discrete actions, or `None` for a continuous space.
    pub fn discrete_count(&self) -> Option<usize> {
        match self {
            ActionSpace::Discrete { n } => Some(*n),
            ActionSpace::Continuous { .. } => None,
        }
    }
}

/// What one agent sees and can do: the interface a learner is built against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentSpec {
    /// The agent's name, e.g. `"adversary_0"`.
    pub name: String,
    /// Length of its local observation vector.
    pub obs_dim: usize,
    /// Its action set.
    pub action_space: ActionSpace,
    /// Whether it belongs to the adversary (predator) team.
    pub adversary: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discrete_space_rejects_out_of_range() {
        let space = ActionSpace::Discrete { n: 5 };
        assert!(space.check(&Action::Discrete(4)).is_ok());
        let err = space.check(&Action::Discrete(5)).unwrap_err();
        assert!(err.to_string().contains("out of range 0..5"), "{err}");
    }

    #[test]
    fn continuous_space_checks_bounds_and_length() {
        let space = ActionSpace::Continuous { dim: 5, low: 0.0, high: 1.0 };
        let ok = ContinuousAction::new(&[0.0, 1.0, 0.5, 0.2, 0.0]).unwrap();
        assert!(space.check(&Action::Continuous(ok)).is_ok());
        let bad = ContinuousAction::new(&[0.0, 1.5, 0.5, 0.2, 0.0]).unwrap();
        assert!(space.check(&Action::Continuous(bad)).is_err());
        let short = ContinuousAction::new(&[0.0; 3]).unwrap();
        assert!(space.check(&Action::Continuous(short)).is_err());
        assert!(space.check(&Action::Discrete(0)).is_err());
    }

    #[test]
    fn continuous_action_rejects_nan_and_overlong() {
        assert!(ContinuousAction::new(&[f64::NAN]).is_err());
        assert!(ContinuousAction::new(&[0.0; MAX_CONTINUOUS_DIM + 1]).is_err());
    }
}
