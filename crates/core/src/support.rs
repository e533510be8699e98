//! Pieces every learner's hyper-parameters share: the typed parameter error, the builder's
//! setters, and the two choices MAK-TD and MAK-SR make alike (terminal handling, θ̂₀).

use thiserror::Error;

use crate::{SeedTree, standard_normal};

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
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Terminal {
    /// Always bootstrap from the next state: φ(s,a) − γφ(s',a') (item 7 F, the authors' code).
    Bootstrap,
    /// Drop the next-state term when the agent's own done is set: φ(s,a) (item 7 P).
    Cut,
}

/// Initial weights θ̂₀ of a linear learner (docs/ambiguities.md item 27).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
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
    }
}
