//! Pieces every learner's hyper-parameters share: the typed parameter error, the builder's
//! setters, and the two choices MAK-TD and MAK-SR make alike (terminal handling, θ̂₀).

use thiserror::Error;

use crate::{Action, AgentTransition, LearnerError, SeedTree, standard_normal};

/// A hyper-parameter is out of range or inconsistent with another; it names the learner and the
/// field, so a config layer can point at the key that set it.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("invalid {learner} parameter `{field}`: {message}")]
pub struct ParamError {
    /// The learner ("MAK-TD", "DQN", …).
    pub learner: &'static str,
    /// The field, dotted for a nested one (`rgd.lr_mu`).
    pub field: &'static str,
    /// What is wrong with its value.
    pub message: String,
}

impl ParamError {
    /// `learner`'s `field` is wrong because `message`.
    pub fn new(learner: &'static str, field: &'static str, message: impl Into<String>) -> Self {
        Self { learner, field, message: message.into() }
    }
}

/// The range checks every learner's `check()` makes, each failing with a [`ParamError`] that
/// names the learner and the field.
#[derive(Clone, Copy, Debug)]
pub struct ParamCheck {
    learner: &'static str,
}

impl ParamCheck {
    /// Checks for `learner` ("MAK-TD", "DQN", …).
    pub fn new(learner: &'static str) -> Self {
        Self { learner }
    }

    /// The error for `field` of this learner.
    pub fn error(&self, field: &'static str, message: impl Into<String>) -> ParamError {
        ParamError::new(self.learner, field, message)
    }

    fn fail(&self, field: &'static str, message: String) -> Result<(), ParamError> {
        Err(self.error(field, message))
    }

    /// γ ∈ [0, 1).
    pub fn discount(&self, field: &'static str, gamma: f64) -> Result<(), ParamError> {
        if (0.0..1.0).contains(&gamma) { Ok(()) } else { self.fail(field, format!("{gamma} must be in [0, 1)")) }
    }

    /// A finite value ≥ 0.
    pub fn non_negative(&self, field: &'static str, v: f64) -> Result<(), ParamError> {
        if v.is_finite() && v >= 0.0 { Ok(()) } else { self.fail(field, format!("{v} must be a non-negative number")) }
    }

    /// A finite value > 0.
    pub fn positive(&self, field: &'static str, v: f64) -> Result<(), ParamError> {
        if v.is_finite() && v > 0.0 { Ok(()) } else { self.fail(field, format!("{v} must be positive")) }
    }

    /// A finite value ≤ `max` (a bound a learner needs to stay finite over a run; loading a
    /// saved learner checks the same bound, so that every learner a run saves loads again).
    pub fn at_most(&self, field: &'static str, v: f64, max: f64) -> Result<(), ParamError> {
        if v.is_finite() && v <= max { Ok(()) } else { self.fail(field, format!("{v} is above the limit of {max:e}")) }
    }

    /// A value in [0, 1].
    pub fn unit_interval(&self, field: &'static str, v: f64) -> Result<(), ParamError> {
        if (0.0..=1.0).contains(&v) { Ok(()) } else { self.fail(field, format!("{v} is outside [0, 1]")) }
    }

    /// A forgetting factor in (0, 1].
    pub fn forgetting(&self, field: &'static str, v: f64) -> Result<(), ParamError> {
        if v > 0.0 && v <= 1.0 { Ok(()) } else { self.fail(field, format!("{v} is outside (0, 1]")) }
    }

    /// A non-empty set of positive noise variances.
    pub fn noise_set(&self, field: &'static str, set: &[f64]) -> Result<(), ParamError> {
        if set.is_empty() {
            return self.fail(field, "the set of candidate noise variances is empty".into());
        }
        match set.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
            Some(r) => self.fail(field, format!("{r} is not a positive noise variance")),
            None => Ok(()),
        }
    }
}

/// The discrete action of a transition, checked against `n_actions`, and its reward checked
/// finite: what every discrete-action learner's `learn` checks first.
pub fn discrete_action(
    t: &AgentTransition<'_>,
    n_actions: usize,
    learner: &'static str,
) -> Result<usize, LearnerError> {
    let Action::Discrete(a) = t.action else {
        return Err(LearnerError::InvalidAction { reason: format!("{learner} takes discrete actions") });
    };
    if a >= n_actions {
        return Err(LearnerError::InvalidAction { reason: format!("action {a} is not below {n_actions}") });
    }
    if !t.reward.is_finite() {
        return Err(LearnerError::NonFinite { agent: Some(t.agent), what: "reward".into() });
    }
    Ok(a)
}

/// Setters on a builder that wraps its parameter struct (`struct Builder(Params)`): one
/// documented method per listed field, each taking the new value and returning the builder.
#[macro_export]
macro_rules! builder_setters {
    ($(#[$doc:meta] $name:ident : $ty:ty),* $(,)?) => {
        $(#[$doc] pub fn $name(mut self, value: $ty) -> Self { self.0.$name = value; self })*
    };
}

/// What a TD-style target does at a transition after which the agent is done
/// (docs/ambiguities.md item 7).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Terminal {
    /// Always bootstrap from the next state: φ(s,a) − γφ(s',a') (item 7 F, the authors' code).
    Bootstrap,
    /// Drop the next-state term when the agent's own done is set: φ(s,a) (item 7 P).
    Cut,
}

/// Initial weights θ̂₀ of a linear learner (docs/ambiguities.md item 27).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Theta0 {
    /// θ̂₀ ~ N(0, p₀ I), seeded (item 27 F: "sample from N(θ₀, P_θ,0)").
    SampleFromPrior,
    /// θ̂₀ = 0, the prior mean (item 27 P).
    Zero,
}

impl Theta0 {
    /// Write θ̂₀ into `theta` (which holds the prior mean 0) for a prior N(0, p₀ I); the draw
    /// comes from the stream `seed / "theta0"`.
    pub fn initialise(self, theta: &mut [f64], p0: f64, seed: &SeedTree) {
        if self == Theta0::SampleFromPrior {
            let mut rng = seed.child("theta0").rng();
            let sd = p0.sqrt();
            for x in theta {
                *x = sd * standard_normal(&mut rng);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn theta0_draws_from_the_prior_or_stays_at_its_mean() {
        let seed = SeedTree::new(3);
        let mut zero = vec![0.0; 4000];
        Theta0::Zero.initialise(&mut zero, 9.0, &seed);
        assert!(zero.iter().all(|x| *x == 0.0));
        let mut drawn = vec![0.0; 4000];
        Theta0::SampleFromPrior.initialise(&mut drawn, 9.0, &seed);
        let var = drawn.iter().map(|x| x * x).sum::<f64>() / drawn.len() as f64;
        assert!((var - 9.0).abs() < 0.5, "{var}");
        let mut again = vec![0.0; 4000];
        Theta0::SampleFromPrior.initialise(&mut again, 9.0, &seed);
        assert_eq!(drawn, again);
    }

    #[test]
    fn param_errors_name_learner_and_field() {
        let e = ParamError::new("MAK-TD", "gamma", "1 must be in [0, 1)");
        assert_eq!(e.to_string(), "invalid MAK-TD parameter `gamma`: 1 must be in [0, 1)");
        let c = ParamCheck::new("DQN");
        assert_eq!(c.discount("gamma", 1.0).unwrap_err(), ParamError::new("DQN", "gamma", "1 must be in [0, 1)"));
        assert!(c.discount("gamma", 0.0).is_ok());
        assert!(
            c.positive("lr", 0.0).is_err() && c.positive("lr", f64::NAN).is_err() && c.positive("lr", 1e-9).is_ok()
        );
        assert!(c.non_negative("q", 0.0).is_ok() && c.non_negative("q", -1e-300).is_err());
        assert!(c.unit_interval("tau", 1.0).is_ok() && c.unit_interval("tau", 1.5).is_err());
        assert!(c.noise_set("r", &[]).unwrap_err().message.contains("empty"));
        assert!(c.noise_set("r", &[1.0, -0.5]).unwrap_err().message.contains("-0.5"));
        assert!(c.noise_set("r", &[1.0]).is_ok());
    }

    #[test]
    fn discrete_action_checks_kind_range_and_reward() {
        let obs = [0.0];
        let t = |action, reward| AgentTransition {
            agent: 2,
            observation: &obs,
            action,
            reward,
            next_observation: &obs,
            terminal: false,
            episode_end: false,
        };
        assert_eq!(discrete_action(&t(Action::Discrete(3), 1.0), 5, "X").unwrap(), 3);
        assert!(discrete_action(&t(Action::Discrete(5), 1.0), 5, "X").is_err());
        assert!(matches!(
            discrete_action(&t(Action::Discrete(0), f64::NAN), 5, "X"),
            Err(LearnerError::NonFinite { agent: Some(2), .. })
        ));
        let continuous = Action::Continuous(crate::ContinuousAction::zeros(2));
        assert!(discrete_action(&t(continuous, 1.0), 5, "X").unwrap_err().to_string().contains("X takes discrete"));
    }
}
