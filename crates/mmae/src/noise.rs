//! The bank's weights over candidate noise variances, as a piece of its own: the part of MMAE
//! that weighs innovations, shared by the merged filter ([`crate::ScalarBank`]) and by learners
//! that need only the noise level (the noise scale of a posterior's draws).

use crate::MmaeError;
use crate::weights::{WeightRule, Weights};

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Weights over candidate noise variances R_j, updated from innovations e with predicted
/// variance c + R_j: w_j ∝ (prior)·N(e; 0, c + R_j) under the [`WeightRule`].
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct NoiseBank {
    candidates: Vec<f64>,
    rule: WeightRule,
    weights: Weights,
    log_l: Vec<f64>,
    paper_log_l: Vec<f64>,
}

impl NoiseBank {
    /// A bank over `candidates` (each > 0) with uniform weights.
    pub fn new(candidates: Vec<f64>, rule: WeightRule) -> Result<Self, MmaeError> {
        if candidates.is_empty() {
            return Err(MmaeError::Config("the set of candidate noise variances R is empty".into()));
        }
        if let Some(r) = candidates.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
            return Err(MmaeError::Config(format!("candidate noise variance {r} is not a positive number")));
        }
        rule.validate().map_err(MmaeError::Config)?;
        let m = candidates.len();
        Ok(Self { candidates, rule, weights: Weights::uniform(m), log_l: vec![0.0; m], paper_log_l: vec![0.0; m] })
    }

    /// The candidate variances R_j.
    pub fn candidates(&self) -> &[f64] {
        &self.candidates
    }

    /// The weight rule.
    pub fn rule(&self) -> WeightRule {
        self.rule
    }

    /// The current weights.
    pub fn weights(&self) -> &[f64] {
        self.weights.values()
    }

    /// R̄ = (Σ w_j / R_j)⁻¹, the bank's effective noise for information rules (item 31 P).
    pub fn effective_noise(&self) -> f64 {
        1.0 / self.weights().iter().zip(&self.candidates).map(|(w, r)| w / r).sum::<f64>()
    }

    /// E_w(R) = Σ w_j R_j, the noise variance the bank expects.
    pub fn mean_noise(&self) -> f64 {
        self.weights().iter().zip(&self.candidates).map(|(w, r)| w * r).sum()
    }

    /// Weigh this step's innovation `e` with predicted variance c + R_j; returns the mixture
    /// log-likelihood log Σ_j w⁻_j N(e; 0, c + R_j) under the weights before the step.
    pub fn weigh(&mut self, e: f64, c: f64) -> f64 {
        for (j, r) in self.candidates.iter().enumerate() {
            let s = c + r;
            self.paper_log_l[j] = -0.5 * e * e / s;
            self.log_l[j] = -0.5 * (LN_2PI + s.ln()) + self.paper_log_l[j];
        }
        let prior = self.weights.values();
        let term = |j: usize| prior[j].ln() + self.log_l[j];
        let top = (0..prior.len()).map(term).fold(f64::NEG_INFINITY, f64::max);
        let mix = top + (0..prior.len()).map(|j| (term(j) - top).exp()).sum::<f64>().ln();
        self.weights.update(self.rule, &self.log_l, &self.paper_log_l);
        mix
    }
}

/// Where a posterior's noise level comes from (the v̂² of `makrl_kalman::LstdPosterior`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PosteriorNoise {
    /// Each step's own squared innovation: the heteroscedasticity-robust sandwich. It needs no
    /// noise model but is narrow where few data are in (one low reward can shut an action out).
    Robust,
    /// One pooled noise variance, E_w(R) of a [`NoiseBank`] over the learner's candidates
    /// weighing the innovations: the homoscedastic posterior, with MMAE setting its scale.
    Bank,
}

/// The running noise estimate of a [`PosteriorNoise`].
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub enum NoiseEstimate {
    /// v̂² = e².
    Robust,
    /// v̂² = E_w(R) after weighing e.
    Bank(NoiseBank),
}

impl NoiseEstimate {
    /// The estimate for `model`, with a bank over `candidates` under `rule` if it needs one.
    pub fn new(model: PosteriorNoise, candidates: &[f64], rule: WeightRule) -> Result<Self, MmaeError> {
        Ok(match model {
            PosteriorNoise::Robust => NoiseEstimate::Robust,
            PosteriorNoise::Bank => NoiseEstimate::Bank(NoiseBank::new(candidates.to_vec(), rule)?),
        })
    }

    /// v̂² for this step's innovation `e` (the bank weighs e with no estimation term, c = 0).
    pub fn variance(&mut self, e: f64) -> f64 {
        match self {
            NoiseEstimate::Robust => makrl_kalman::robust(e),
            NoiseEstimate::Bank(bank) => {
                bank.weigh(e, 0.0);
                bank.mean_noise()
            }
        }
    }

    /// The pooled noise level now: the bank's E_w(R) = Σ_j w_j R_j under its current weights
    /// (what the last [`NoiseEstimate::variance`] returned; the prior weights' before the
    /// first), or `None` for [`NoiseEstimate::Robust`], which has no level of its own (its v̂²
    /// is each step's e²). Reading it changes nothing.
    pub fn current(&self) -> Option<f64> {
        match self {
            NoiseEstimate::Robust => None,
            NoiseEstimate::Bank(bank) => Some(bank.mean_noise()),
        }
    }

    /// The bank's weights, if there is one.
    pub fn weights(&self) -> Option<&[f64]> {
        match self {
            NoiseEstimate::Robust => None,
            NoiseEstimate::Bank(bank) => Some(bank.weights()),
        }
    }
}

/// A decoded noise bank: candidates positive, the rule valid, one weight and one
/// log-likelihood term per candidate (see [`Weights`]' validation for the non-finite values
/// allowed).
impl makrl_core::Validate for NoiseBank {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        crate::weights::check_bank_state(
            path,
            &self.candidates,
            &self.rule,
            &self.weights,
            &self.log_l,
            &self.paper_log_l,
        )
    }
}

/// A decoded noise estimate: its bank valid, if it has one.
impl makrl_core::Validate for NoiseEstimate {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        match self {
            NoiseEstimate::Robust => Ok(()),
            NoiseEstimate::Bank(bank) => path.child("bank", bank),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Innovations of variance 4 move the weights to the candidate 4, and E_w(R) with them.
    #[test]
    fn the_weights_find_the_noise_level() {
        let mut bank = NoiseBank::new(vec![0.25, 1.0, 4.0, 16.0], WeightRule::principled()).unwrap();
        assert!((bank.mean_noise() - 5.3125).abs() < 1e-12, "uniform prior");
        // a deterministic sequence with mean square 4: ±2
        for t in 0..400 {
            bank.weigh(if t % 2 == 0 { 2.0 } else { -2.0 }, 0.0);
        }
        let w = bank.weights();
        assert!(w[2] > 0.9, "{w:?}");
        assert!((bank.mean_noise() - 4.0).abs() < 0.5, "{}", bank.mean_noise());
        assert!(NoiseBank::new(vec![], WeightRule::principled()).is_err());
        assert!(NoiseBank::new(vec![-1.0], WeightRule::principled()).is_err());
    }

    /// `current` is the bank's E_w(R): the uniform prior's before any step, then what the last
    /// `variance` returned, and it reads without weighing; the robust estimate has none.
    #[test]
    fn current_is_the_level_the_last_step_returned() {
        let candidates = [0.25, 1.0, 4.0, 16.0];
        let robust = NoiseEstimate::new(PosteriorNoise::Robust, &candidates, WeightRule::principled()).unwrap();
        assert_eq!(robust.current(), None);
        let mut bank = NoiseEstimate::new(PosteriorNoise::Bank, &candidates, WeightRule::principled()).unwrap();
        assert_eq!(bank.current(), Some(5.3125), "uniform prior");
        let mut last = 0.0;
        for t in 0..50 {
            last = bank.variance(if t % 2 == 0 { 0.5 } else { -0.5 });
        }
        assert_eq!(bank.current(), Some(last));
        assert_eq!(bank.current(), Some(last), "reading does not weigh");
        assert!(last < 1.0, "innovations of variance 0.25 pull the level down: {last}");
    }
}
