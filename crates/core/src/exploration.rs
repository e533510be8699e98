//! Action-selection rules shared by the Kalman learners (ambiguities.md items 1–2).

use serde::{Deserialize, Serialize};

/// How a Kalman learner picks its training action. Test mode is always greedy (item 5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ActionRule {
    /// Paper Eq. 40 / Alg. 1 l.7 / Alg. 2 l.9 with the one-step lookahead of item 1 F:
    /// argmax_a ‖h_a‖² (MAK-TD) or ‖g_a‖² (MAK-SR), lowest index on ties, ties counted
    /// (item 2 F). Needs a [`crate::Lookahead`].
    Paper,
    /// D-optimal information gain (item 2 P): argmax_a h_aᵀP h_a, with h_a from a lookahead
    /// when one is offered and h_a = φ(s, a) (the uncertainty of Q(s, a)) otherwise.
    InfoGain,
    /// argmax_a Q̂(s,a) + β_t σ_Q(s,a), β_t = β₀ / (1 + t / half_life) over training steps t
    /// (item 1 P).
    Ucb {
        /// β₀.
        beta: f64,
        /// Steps after which β has halved.
        half_life: f64,
    },
    /// Thompson sampling θ̃ ~ N(θ̂, P), then greedy under θ̃ (item 1 P).
    Thompson,
    /// ε-greedy with ε_t = max(ε_min, ε₀ · decay^t), the plain reference.
    EpsilonGreedy {
        /// ε₀.
        epsilon: f64,
        /// Lower bound.
        min_epsilon: f64,
        /// Per-step multiplicative decay.
        decay: f64,
    },
}

impl ActionRule {
    /// ε-greedy with a constant ε.
    pub fn constant_epsilon(epsilon: f64) -> Self {
        ActionRule::EpsilonGreedy { epsilon, min_epsilon: epsilon, decay: 1.0 }
    }

    /// β_t of the UCB rule after `t` training steps (0 for the other rules).
    pub fn ucb_beta(&self, t: u64) -> f64 {
        match *self {
            ActionRule::Ucb { beta, half_life } => beta / (1.0 + t as f64 / half_life),
            _ => 0.0,
        }
    }

    /// ε_t of the ε-greedy rule after `t` training steps (0 for the other rules).
    pub fn epsilon(&self, t: u64) -> f64 {
        match *self {
            ActionRule::EpsilonGreedy { epsilon, min_epsilon, decay } => {
                (epsilon * decay.powf(t as f64)).max(min_epsilon)
            }
            _ => 0.0,
        }
    }

    /// Check the rule's parameters; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            ActionRule::Ucb { beta, half_life } => {
                if !(beta.is_finite() && beta >= 0.0) {
                    return Err(format!("ucb.beta = {beta} must be a non-negative number"));
                }
                if !(half_life.is_finite() && half_life > 0.0) {
                    return Err(format!("ucb.half_life = {half_life} must be positive"));
                }
            }
            ActionRule::EpsilonGreedy { epsilon, min_epsilon, decay } => {
                for (name, v) in [("epsilon", epsilon), ("min_epsilon", min_epsilon), ("decay", decay)] {
                    if !(0.0..=1.0).contains(&v) {
                        return Err(format!("epsilon-greedy.{name} = {v} is outside [0, 1]"));
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// Argmax with the lowest index winning ties; also reports whether the maximum was attained
/// by more than one entry within a relative tolerance of 1e-12 (a tie of the paper rule).
pub fn argmax_with_tie(values: &[f64]) -> (usize, bool) {
    let mut best = 0;
    for (i, v) in values.iter().enumerate().skip(1) {
        if *v > values[best] {
            best = i;
        }
    }
    let top = values[best];
    let tol = 1e-12 * top.abs().max(1e-300);
    let ties = values.iter().filter(|v| (top - **v).abs() <= tol).count();
    (best, ties > 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_prefers_lowest_index_and_reports_ties() {
        assert_eq!(argmax_with_tie(&[1.0, 3.0, 3.0, 2.0]), (1, true));
        assert_eq!(argmax_with_tie(&[1.0, 3.0, 2.0]), (1, false));
        assert_eq!(argmax_with_tie(&[5.0]), (0, false));
        // round-off-level differences count as ties (algorithms.md §6)
        assert!(argmax_with_tie(&[2.0, 2.0 + 1e-15, 1.0]).1);
    }

    #[test]
    fn rules_parse_from_toml_and_validate() {
        let r: ActionRule = toml::from_str("rule = \"ucb\"\nbeta = 1.0\nhalf_life = 1000.0").unwrap();
        assert_eq!(r, ActionRule::Ucb { beta: 1.0, half_life: 1000.0 });
        assert!(ActionRule::EpsilonGreedy { epsilon: 1.5, min_epsilon: 0.0, decay: 1.0 }.validate().is_err());
        assert!(toml::from_str::<ActionRule>("rule = \"ucb\"\nbeta = 1.0\nhalf_life = 2.0\nextra = 1").is_err());
        assert_eq!(toml::from_str::<ActionRule>("rule = \"paper\"").unwrap(), ActionRule::Paper);
    }
}
