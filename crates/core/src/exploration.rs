//! Training-action rules, written once for every learner that exposes a [`ValueModel`]
//! (docs/ambiguities.md items 1–2).
//!
//! A learner keeps an [`Explorer`] (the rule, its random stream and the tie count of the paper
//! rule) and implements [`ValueModel`] on its value estimate: greedy action, Q̂(s, ·), and —
//! where its estimator has them — Var(Q(s, a)), the information gain of a measurement and
//! greedy action under a posterior draw. [`Explorer::choose`] runs the rule. What each rule
//! needs from the model is checked beside its arm, in [`ActionRule::check`], from the
//! [`Capabilities`] the learner declares for its estimator.
//!
//! Adding a rule means one arm in [`ActionRule`], its check and its `choose` arm here, and a
//! test; the learners do not change unless the rule needs a model quantity they do not offer.

use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::{ActContext, Action, LearnerError, MakrlRng, Mode};

/// How a learner picks its training action. Test mode is always greedy (item 5).
///
/// In a config: `{ rule = "paper" }`, `{ rule = "ucb", beta = 2.0, half_life = 5000.0 }`, …;
/// a key the rule does not take is an error, for the field-less rules too.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "ActionRuleForm", into = "ActionRuleForm")]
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
    /// Thompson sampling: a draw of the value weights from their posterior, then greedy under
    /// the draw (item 1 P).
    Thompson,
    /// Episode-level posterior sampling (RLSVI; Osband, Van Roy & Wen 2016): value weights
    /// drawn once per training episode from the posterior, with the standard deviation scaled
    /// by `scale`, and greedy under that draw for the whole episode.
    PosteriorSampling {
        /// The factor on the posterior's standard deviation (1: the posterior itself).
        scale: f64,
    },
    /// Boltzmann (softmax) exploration: a drawn with probability ∝ exp(Q̂(s, a) / T).
    Boltzmann {
        /// The temperature T > 0 (T → 0 is greedy, T → ∞ uniform).
        temperature: f64,
    },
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

/// [`ActionRule`] as configs write it. serde's `deny_unknown_fields` does not reach the unit
/// variants of an internally tagged enum, so the field-less rules are empty struct variants
/// here, and `{ rule = "thompson", epsilon = 0.5 }` is refused.
#[derive(Clone, Copy, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "kebab-case", deny_unknown_fields)]
enum ActionRuleForm {
    Paper {},
    InfoGain {},
    Ucb { beta: f64, half_life: f64 },
    Thompson {},
    PosteriorSampling { scale: f64 },
    Boltzmann { temperature: f64 },
    EpsilonGreedy { epsilon: f64, min_epsilon: f64, decay: f64 },
}

impl From<ActionRuleForm> for ActionRule {
    fn from(form: ActionRuleForm) -> Self {
        match form {
            ActionRuleForm::Paper {} => ActionRule::Paper,
            ActionRuleForm::InfoGain {} => ActionRule::InfoGain,
            ActionRuleForm::Ucb { beta, half_life } => ActionRule::Ucb { beta, half_life },
            ActionRuleForm::Thompson {} => ActionRule::Thompson,
            ActionRuleForm::PosteriorSampling { scale } => ActionRule::PosteriorSampling { scale },
            ActionRuleForm::Boltzmann { temperature } => ActionRule::Boltzmann { temperature },
            ActionRuleForm::EpsilonGreedy { epsilon, min_epsilon, decay } => {
                ActionRule::EpsilonGreedy { epsilon, min_epsilon, decay }
            }
        }
    }
}

impl From<ActionRule> for ActionRuleForm {
    fn from(rule: ActionRule) -> Self {
        match rule {
            ActionRule::Paper => ActionRuleForm::Paper {},
            ActionRule::InfoGain => ActionRuleForm::InfoGain {},
            ActionRule::Ucb { beta, half_life } => ActionRuleForm::Ucb { beta, half_life },
            ActionRule::Thompson => ActionRuleForm::Thompson {},
            ActionRule::PosteriorSampling { scale } => ActionRuleForm::PosteriorSampling { scale },
            ActionRule::Boltzmann { temperature } => ActionRuleForm::Boltzmann { temperature },
            ActionRule::EpsilonGreedy { epsilon, min_epsilon, decay } => {
                ActionRuleForm::EpsilonGreedy { epsilon, min_epsilon, decay }
            }
        }
    }
}

/// What a learner's value model offers the rules beyond greedy Q̂, as configured (its
/// estimator decides); [`ActionRule::check`] compares it with what a rule needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Capabilities {
    /// Var(Q(s, a)) ([`ValueModel::q_values_and_variances`]).
    pub q_variance: bool,
    /// The information gain of a measurement ([`ValueModel::information_gain`]).
    pub information_gain: bool,
    /// Greedy action under a posterior draw ([`ValueModel::greedy_under_posterior_draw`]).
    pub posterior_draw: bool,
    /// The estimator, as a phrase for messages ("the instrumental estimator").
    pub estimator: &'static str,
}

impl ActionRule {
    /// ε-greedy with a constant ε.
    pub fn constant_epsilon(epsilon: f64) -> Self {
        ActionRule::EpsilonGreedy { epsilon, min_epsilon: epsilon, decay: 1.0 }
    }

    /// The rule's name as a config writes it.
    pub fn name(&self) -> &'static str {
        match self {
            ActionRule::Paper => "paper",
            ActionRule::InfoGain => "info-gain",
            ActionRule::Ucb { .. } => "ucb",
            ActionRule::Thompson => "thompson",
            ActionRule::PosteriorSampling { .. } => "posterior-sampling",
            ActionRule::Boltzmann { .. } => "boltzmann",
            ActionRule::EpsilonGreedy { .. } => "epsilon-greedy",
        }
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

    /// Check the rule's parameters, and that a model with `model`'s capabilities can run it;
    /// the message names the field. (The paper rule's lookahead is offered or not at run
    /// time, so it is checked when the rule runs.)
    pub fn check(&self, model: Capabilities) -> Result<(), String> {
        let needs =
            |what: &str| format!("the `{}` rule needs {what}, which {} does not have", self.name(), model.estimator);
        match *self {
            ActionRule::Paper => {}
            ActionRule::InfoGain => {
                if !model.information_gain {
                    return Err(needs("a posterior covariance (the information gain hᵀPh)"));
                }
            }
            ActionRule::Ucb { beta, half_life } => {
                if !(beta.is_finite() && beta >= 0.0) {
                    return Err(format!("ucb.beta = {beta} must be a non-negative number"));
                }
                if !(half_life.is_finite() && half_life > 0.0) {
                    return Err(format!("ucb.half_life = {half_life} must be positive"));
                }
                if !model.q_variance {
                    return Err(needs("a posterior covariance (Var[Q(s, a)])"));
                }
            }
            ActionRule::Thompson => {
                if !model.posterior_draw {
                    return Err(needs("a posterior covariance to draw from"));
                }
            }
            ActionRule::PosteriorSampling { scale } => {
                if !(scale.is_finite() && scale >= 0.0) {
                    return Err(format!("posterior-sampling.scale = {scale} must be a non-negative number"));
                }
                if !model.posterior_draw {
                    return Err(needs("a posterior covariance to draw from"));
                }
            }
            ActionRule::Boltzmann { temperature } => {
                if !(temperature.is_finite() && temperature > 0.0) {
                    return Err(format!("boltzmann.temperature = {temperature} must be positive"));
                }
            }
            ActionRule::EpsilonGreedy { epsilon, min_epsilon, decay } => {
                for (name, v) in [("epsilon", epsilon), ("min_epsilon", min_epsilon), ("decay", decay)] {
                    if !(0.0..=1.0).contains(&v) {
                        return Err(format!("epsilon-greedy.{name} = {v} is outside [0, 1]"));
                    }
                }
            }
        }
        Ok(())
    }
}

/// A learner's value estimate as the action rules see it. Only [`greedy`](Self::greedy),
/// [`q_values`](Self::q_values) and [`td_feature_sq_norm`](Self::td_feature_sq_norm) are
/// required; the posterior quantities default to an `Unsupported` error, and a learner
/// declares which it offers in its [`Capabilities`].
pub trait ValueModel {
    /// argmax_a Q̂(s, a) under the point estimate, lowest index on ties.
    fn greedy(&mut self, s: &[f64]) -> Result<usize, LearnerError>;

    /// Q̂(s, a) of every action into `q`.
    fn q_values(&mut self, s: &[f64], q: &mut [f64]) -> Result<(), LearnerError>;

    /// The paper rule's score ‖h_a‖², h_a = φ(s, a) − γ φ(s'_a, a*) with the next observation
    /// `next` a lookahead predicted for action `a` and a* greedy there (h_a = φ(s, a) when
    /// `cut`: the step would end the agent's episode and the learner cuts the bootstrap).
    fn td_feature_sq_norm(&mut self, s: &[f64], a: usize, next: &[f64], cut: bool) -> Result<f64, LearnerError>;

    /// Whether the learner drops the bootstrap term at the agent's own done (item 7 P).
    fn cuts_bootstrap_at_done(&self) -> bool;

    /// Q̂(s, a) into `q` and Var(Q(s, a)) into `variance`, for every action.
    fn q_values_and_variances(
        &mut self,
        _s: &[f64],
        _q: &mut [f64],
        _variance: &mut [f64],
    ) -> Result<(), LearnerError> {
        Err(LearnerError::Unsupported("this learner's estimator has no Var[Q(s, a)]".into()))
    }

    /// The information gain of measuring action `a` at `s`: hᵀPh with h from the predicted
    /// next observation (`Some((next, cut))`), φ(s, a)ᵀPφ(s, a) without one.
    fn information_gain(&mut self, _s: &[f64], _a: usize, _next: Option<(&[f64], bool)>) -> Result<f64, LearnerError> {
        Err(LearnerError::Unsupported("this learner's estimator has no posterior covariance".into()))
    }

    /// argmax_a Q(s, a) under value weights drawn from their posterior with `rng`.
    fn greedy_under_posterior_draw(&mut self, _s: &[f64], _rng: &mut MakrlRng) -> Result<usize, LearnerError> {
        Err(LearnerError::Unsupported("this learner's estimator has no posterior to draw from".into()))
    }

    /// Draw the episode's value weights from the posterior, with its standard deviation
    /// scaled by `scale`, for [`greedy_under_episode_draw`](Self::greedy_under_episode_draw).
    fn redraw_episode_weights(&mut self, _scale: f64, _rng: &mut MakrlRng) -> Result<(), LearnerError> {
        Err(LearnerError::Unsupported("this learner's estimator has no posterior to draw from".into()))
    }

    /// argmax_a Q(s, a) under the weights of the last
    /// [`redraw_episode_weights`](Self::redraw_episode_weights).
    fn greedy_under_episode_draw(&mut self, _s: &[f64]) -> Result<usize, LearnerError> {
        Err(LearnerError::Unsupported("this learner's estimator has no posterior to draw from".into()))
    }
}

/// A learner's exploration state: the rule, its random stream, the paper rule's tie count
/// (item 2 F) and the rule's scratch.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Explorer {
    rule: ActionRule,
    rng: MakrlRng,
    decisions: u64,
    ties: u64,
    last_tie: Option<bool>,
    /// a training episode began and the episode-level draw is still to be made
    episode_draw_due: bool,
    scores: Vec<f64>,
    variances: Vec<f64>,
    next_obs: Vec<f64>,
}

impl Explorer {
    /// An explorer for `n_actions` actions on `obs_dim`-dimensional observations, drawing
    /// from `rng`.
    pub fn new(rule: ActionRule, n_actions: usize, obs_dim: usize, rng: MakrlRng) -> Self {
        Self {
            rule,
            rng,
            decisions: 0,
            ties: 0,
            last_tie: None,
            episode_draw_due: true,
            scores: vec![0.0; n_actions],
            variances: vec![0.0; n_actions],
            next_obs: vec![0.0; obs_dim],
        }
    }

    /// The rule.
    pub fn rule(&self) -> ActionRule {
        self.rule
    }

    /// (training decisions, ties of the paper rule among them) (item 2 F).
    pub fn tie_count(&self) -> (u64, u64) {
        (self.decisions, self.ties)
    }

    /// Whether the last decision was a tie of the paper rule (`None` for the other rules, and
    /// once taken).
    pub fn take_last_tie(&mut self) -> Option<bool> {
        self.last_tie.take()
    }

    /// Mark the start of an episode: the next training decision of
    /// [`ActionRule::PosteriorSampling`] first draws the episode's weights.
    pub fn begin_episode(&mut self, mode: Mode) {
        if mode == Mode::Train {
            self.episode_draw_due = true;
        }
    }

    /// Check a decoded explorer, at `path`, for a learner of `n_actions` actions on
    /// `obs_dim`-dimensional observations whose value model offers `model`: the rule's
    /// parameters and needs ([`ActionRule::check`]), scratch sized for the learner and finite,
    /// the counters in range with no more ties than decisions. The random stream is not
    /// checked: every 128-bit PCG state and increment is a working generator.
    pub fn validate_for(
        &self,
        path: &crate::FieldPath,
        n_actions: usize,
        obs_dim: usize,
        model: Capabilities,
    ) -> Result<(), crate::InvalidState> {
        self.rule.check(model).map_err(|m| path.invalid("rule", m))?;
        path.check_len("scores", self.scores.len(), n_actions)?;
        path.check_len("variances", self.variances.len(), n_actions)?;
        path.check_len("next_obs", self.next_obs.len(), obs_dim)?;
        path.check_finite("scores", &self.scores)?;
        path.check_finite("variances", &self.variances)?;
        path.check_finite("next_obs", &self.next_obs)?;
        path.check_counter("decisions", self.decisions)?;
        if self.ties > self.decisions {
            return Err(path.invalid("ties", format!("{} ties in {} decisions", self.ties, self.decisions)));
        }
        Ok(())
    }

    /// Bytes of scratch held.
    pub fn memory_bytes(&self) -> usize {
        (self.scores.len() + self.variances.len() + self.next_obs.len()) * 8
    }

    /// A discrete learner's action at `s`: greedy under the point estimate in test mode (item
    /// 5), the rule's in training, after `steps` training steps.
    pub fn act<M: ValueModel + ?Sized>(
        &mut self,
        model: &mut M,
        s: &[f64],
        mode: Mode,
        ctx: ActContext<'_>,
        steps: u64,
    ) -> Result<Action, LearnerError> {
        Ok(Action::Discrete(match mode {
            Mode::Test => model.greedy(s)?,
            Mode::Train => self.choose(model, s, ctx, steps)?,
        }))
    }

    /// The training action at observation `s` after `steps` training steps.
    pub fn choose<M: ValueModel + ?Sized>(
        &mut self,
        model: &mut M,
        s: &[f64],
        ctx: ActContext<'_>,
        steps: u64,
    ) -> Result<usize, LearnerError> {
        let agent = ctx.agent;
        let n_actions = self.scores.len();
        let cut_on_done = model.cuts_bootstrap_at_done();
        let chosen = match self.rule {
            // Eq. 40 / Alg. 1 l.7 / Alg. 2 l.9 with the lookahead of item 1 F
            ActionRule::Paper => {
                let Some(lookahead) = ctx.lookahead else {
                    return Err(LearnerError::Unsupported(
                        "the paper action rule needs an environment lookahead (docs/ambiguities.md item 1)".into(),
                    ));
                };
                for a in 0..n_actions {
                    let peek = lookahead.peek(agent, &Action::Discrete(a), &mut self.next_obs)?;
                    self.scores[a] = model.td_feature_sq_norm(s, a, &self.next_obs, cut_on_done && peek.done)?;
                }
                let (a, tie) = argmax_with_tie(&self.scores);
                self.decisions += 1;
                self.ties += u64::from(tie);
                self.last_tie = Some(tie);
                a
            }
            // item 2 P: argmax h_aᵀ P h_a
            ActionRule::InfoGain => {
                let mut lookahead = ctx.lookahead;
                for a in 0..n_actions {
                    let next = match lookahead.as_deref_mut() {
                        Some(l) => {
                            let peek = l.peek(agent, &Action::Discrete(a), &mut self.next_obs)?;
                            Some((&self.next_obs[..], cut_on_done && peek.done))
                        }
                        None => None,
                    };
                    self.scores[a] = model.information_gain(s, a, next)?;
                }
                argmax_with_tie(&self.scores).0
            }
            // item 1 P: Q̂ + β_t σ_Q
            ActionRule::Ucb { .. } => {
                let beta_t = self.rule.ucb_beta(steps);
                model.q_values_and_variances(s, &mut self.scores, &mut self.variances)?;
                for (score, var) in self.scores.iter_mut().zip(&self.variances) {
                    *score += beta_t * var.max(0.0).sqrt();
                }
                argmax_with_tie(&self.scores).0
            }
            // item 1 P: weights drawn from the posterior, greedy under the draw
            ActionRule::Thompson => model.greedy_under_posterior_draw(s, &mut self.rng)?,
            // RLSVI: one draw per training episode, greedy under it
            ActionRule::PosteriorSampling { scale } => {
                if self.episode_draw_due {
                    model.redraw_episode_weights(scale, &mut self.rng)?;
                    self.episode_draw_due = false;
                }
                model.greedy_under_episode_draw(s)?
            }
            // softmax over Q̂ / T, drawn by inverting the cumulative distribution
            ActionRule::Boltzmann { temperature } => {
                model.q_values(s, &mut self.scores)?;
                let top = self.scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let mut total = 0.0;
                for q in &mut self.scores {
                    *q = ((*q - top) / temperature).exp();
                    total += *q;
                }
                let mut u = self.rng.random::<f64>() * total;
                let mut chosen = n_actions - 1;
                for (a, w) in self.scores.iter().enumerate() {
                    if u < *w {
                        chosen = a;
                        break;
                    }
                    u -= w;
                }
                chosen
            }
            ActionRule::EpsilonGreedy { .. } => {
                if self.rng.random::<f64>() < self.rule.epsilon(steps) {
                    self.rng.random_range(0..n_actions)
                } else {
                    model.greedy(s)?
                }
            }
        };
        Ok(chosen)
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
    use crate::{Lookahead, LookaheadError, Peek, SeedTree};

    const FULL: Capabilities =
        Capabilities { q_variance: true, information_gain: true, posterior_draw: true, estimator: "the model" };
    const POINT: Capabilities = Capabilities {
        q_variance: false,
        information_gain: false,
        posterior_draw: false,
        estimator: "a point estimate",
    };

    /// Q̂ = (1, 3, 2), Var = (4, 0, 1); the paper score is the action's index mod 2 (so
    /// actions 1 and 3 tie) and the information gain the predicted next observation's first
    /// component; the posterior draw adds a standard normal to each Q̂.
    struct Toy;

    impl ValueModel for Toy {
        fn greedy(&mut self, _s: &[f64]) -> Result<usize, LearnerError> {
            Ok(1)
        }
        fn q_values(&mut self, _s: &[f64], q: &mut [f64]) -> Result<(), LearnerError> {
            q.copy_from_slice(&[1.0, 3.0, 2.0, 0.0][..q.len()]);
            Ok(())
        }
        fn td_feature_sq_norm(&mut self, _s: &[f64], a: usize, _next: &[f64], _cut: bool) -> Result<f64, LearnerError> {
            Ok((a % 2) as f64)
        }
        fn cuts_bootstrap_at_done(&self) -> bool {
            false
        }
        fn q_values_and_variances(&mut self, s: &[f64], q: &mut [f64], var: &mut [f64]) -> Result<(), LearnerError> {
            self.q_values(s, q)?;
            var.copy_from_slice(&[4.0, 0.0, 1.0, 0.0][..var.len()]);
            Ok(())
        }
        fn information_gain(
            &mut self,
            _s: &[f64],
            a: usize,
            next: Option<(&[f64], bool)>,
        ) -> Result<f64, LearnerError> {
            Ok(next.map_or(-(a as f64), |(n, _)| n[0]))
        }
        fn greedy_under_posterior_draw(&mut self, _s: &[f64], rng: &mut MakrlRng) -> Result<usize, LearnerError> {
            let q: Vec<f64> = [1.0, 3.0, 2.0].iter().map(|q| q + 10.0 * crate::standard_normal(rng)).collect();
            Ok(argmax_with_tie(&q).0)
        }
    }

    /// Predicts next observation [a] for action a.
    struct Echo;
    impl Lookahead for Echo {
        fn peek(&mut self, _agent: usize, action: &Action, next: &mut [f64]) -> Result<Peek, LookaheadError> {
            next[0] = action.discrete().unwrap_or(0) as f64;
            Ok(Peek { reward: 0.0, done: false })
        }
    }

    fn explorer(rule: ActionRule, n: usize) -> Explorer {
        Explorer::new(rule, n, 1, SeedTree::new(7).rng())
    }

    fn ctx(lookahead: Option<&mut dyn Lookahead>) -> ActContext<'_> {
        ActContext { agent: 0, lookahead }
    }

    #[test]
    fn argmax_prefers_lowest_index_and_reports_ties() {
        assert_eq!(argmax_with_tie(&[1.0, 3.0, 3.0, 2.0]), (1, true));
        assert_eq!(argmax_with_tie(&[1.0, 3.0, 2.0]), (1, false));
        assert_eq!(argmax_with_tie(&[5.0]), (0, false));
        // round-off-level differences count as ties (algorithms.md §6)
        assert!(argmax_with_tie(&[2.0, 2.0 + 1e-15, 1.0]).1);
    }

    #[test]
    fn rules_parse_from_toml_and_check_their_needs() {
        let r: ActionRule = toml::from_str("rule = \"ucb\"\nbeta = 1.0\nhalf_life = 1000.0").unwrap();
        assert_eq!(r, ActionRule::Ucb { beta: 1.0, half_life: 1000.0 });
        assert!(r.check(FULL).is_ok());
        let e = r.check(POINT).unwrap_err();
        assert!(e.contains("`ucb` rule needs") && e.contains("a point estimate"), "{e}");
        assert!(ActionRule::Thompson.check(POINT).is_err());
        assert!(ActionRule::InfoGain.check(POINT).is_err());
        assert!(ActionRule::Paper.check(POINT).is_ok());
        assert!(ActionRule::constant_epsilon(0.1).check(POINT).is_ok());
        assert!(ActionRule::EpsilonGreedy { epsilon: 1.5, min_epsilon: 0.0, decay: 1.0 }.check(FULL).is_err());
        assert!(toml::from_str::<ActionRule>("rule = \"ucb\"\nbeta = 1.0\nhalf_life = 2.0\nextra = 1").is_err());
        assert!(toml::from_str::<ActionRule>("rule = \"thompson\"\nepsilon = 0.5").is_err());
        assert_eq!(toml::from_str::<ActionRule>("rule = \"paper\"").unwrap(), ActionRule::Paper);
    }

    #[test]
    fn the_paper_rule_needs_a_lookahead_and_counts_ties() {
        let mut ex = explorer(ActionRule::Paper, 4);
        assert!(matches!(ex.choose(&mut Toy, &[0.0], ctx(None), 0), Err(LearnerError::Unsupported(_))));
        // scores (0, 1, 0, 1): actions 1 and 3 tie, the lowest index wins
        assert_eq!(ex.choose(&mut Toy, &[0.0], ctx(Some(&mut Echo)), 0).unwrap(), 1);
        assert_eq!(ex.take_last_tie(), Some(true));
        assert_eq!(ex.take_last_tie(), None);
        // the refused call made no decision
        assert_eq!(ex.tie_count(), (1, 1));
    }

    #[test]
    fn ucb_adds_the_decaying_bonus_to_q() {
        let rule = ActionRule::Ucb { beta: 1.0, half_life: 10.0 };
        // t = 0, β = 1: scores (1 + 2, 3 + 0, 2 + 1) all tie, the lowest index wins;
        // t = 10, β = ½: (2, 3, 2.5)
        let mut ex = explorer(rule, 3);
        assert_eq!(ex.choose(&mut Toy, &[0.0], ctx(None), 0).unwrap(), 0);
        assert_eq!(ex.choose(&mut Toy, &[0.0], ctx(None), 10).unwrap(), 1);
        assert_eq!(ex.take_last_tie(), None, "only the paper rule counts ties");
    }

    #[test]
    fn info_gain_uses_the_lookahead_when_offered() {
        let mut ex = explorer(ActionRule::InfoGain, 3);
        // with the lookahead, the gain is the predicted next observation a: the last action wins
        assert_eq!(ex.choose(&mut Toy, &[0.0], ctx(Some(&mut Echo)), 0).unwrap(), 2);
        // without, −a: the first
        assert_eq!(ex.choose(&mut Toy, &[0.0], ctx(None), 0).unwrap(), 0);
    }

    #[test]
    fn epsilon_greedy_explores_at_its_rate() {
        let mut ex = explorer(ActionRule::constant_epsilon(0.3), 3);
        let n = 20_000;
        let off_greedy = (0..n).filter(|_| ex.choose(&mut Toy, &[0.0], ctx(None), 0).unwrap() != 1).count();
        // a random action is off the greedy one with probability ε · 2/3 = 0.2
        let rate = off_greedy as f64 / n as f64;
        assert!((rate - 0.2).abs() < 0.01, "{rate}");
        // ε = 0 is greedy
        let mut greedy = explorer(ActionRule::constant_epsilon(0.0), 3);
        assert!((0..100).all(|_| greedy.choose(&mut Toy, &[0.0], ctx(None), 0).unwrap() == 1));
    }

    #[test]
    fn boltzmann_draws_from_the_softmax_of_q() {
        let mut ex = explorer(ActionRule::Boltzmann { temperature: 1.0 }, 3);
        let n = 40_000;
        let mut counts = [0usize; 3];
        for _ in 0..n {
            counts[ex.choose(&mut Toy, &[0.0], ctx(None), 0).unwrap()] += 1;
        }
        // Q̂ = (1, 3, 2): p ∝ (e⁻², 1, e⁻¹)
        let z = (-2f64).exp() + 1.0 + (-1f64).exp();
        let p = [(-2f64).exp() / z, 1.0 / z, (-1f64).exp() / z];
        for a in 0..3 {
            let f = counts[a] as f64 / n as f64;
            assert!((f - p[a]).abs() < 0.01, "action {a}: {f} vs {}", p[a]);
        }
        // a cold softmax is greedy
        let mut cold = explorer(ActionRule::Boltzmann { temperature: 1e-3 }, 3);
        assert!((0..200).all(|_| cold.choose(&mut Toy, &[0.0], ctx(None), 0).unwrap() == 1));
        assert!(ActionRule::Boltzmann { temperature: 0.0 }.check(POINT).is_err());
        let parsed: ActionRule = toml::from_str("rule = \"boltzmann\"\ntemperature = 0.5").unwrap();
        assert_eq!(parsed, ActionRule::Boltzmann { temperature: 0.5 });
        assert_eq!(toml::to_string(&parsed).unwrap().trim(), "rule = \"boltzmann\"\ntemperature = 0.5");
    }

    /// A model whose episode draw is a scaled normal per action; counts its draws.
    #[derive(Default)]
    struct EpisodeToy {
        draw: Vec<f64>,
        draws: usize,
    }

    impl ValueModel for EpisodeToy {
        fn greedy(&mut self, _s: &[f64]) -> Result<usize, LearnerError> {
            Ok(1)
        }
        fn q_values(&mut self, _s: &[f64], q: &mut [f64]) -> Result<(), LearnerError> {
            q.fill(0.0);
            Ok(())
        }
        fn td_feature_sq_norm(&mut self, _: &[f64], _: usize, _: &[f64], _: bool) -> Result<f64, LearnerError> {
            Ok(0.0)
        }
        fn cuts_bootstrap_at_done(&self) -> bool {
            false
        }
        fn redraw_episode_weights(&mut self, scale: f64, rng: &mut MakrlRng) -> Result<(), LearnerError> {
            self.draw = [1.0, 3.0, 2.0].iter().map(|q| q + scale * crate::standard_normal(rng)).collect();
            self.draws += 1;
            Ok(())
        }
        fn greedy_under_episode_draw(&mut self, _s: &[f64]) -> Result<usize, LearnerError> {
            Ok(argmax_with_tie(&self.draw).0)
        }
    }

    /// Posterior sampling draws once per training episode (not per step, not in test
    /// episodes), acts greedily under the draw all episode, and scale 0 is greedy on Q̂.
    #[test]
    fn posterior_sampling_draws_once_per_training_episode() {
        let mut ex = Explorer::new(ActionRule::PosteriorSampling { scale: 10.0 }, 3, 1, SeedTree::new(4).rng());
        let mut model = EpisodeToy::default();
        let mut seen = Vec::new();
        for episode in 0..40 {
            ex.begin_episode(if episode % 4 == 3 { Mode::Test } else { Mode::Train });
            let actions: Vec<usize> = (0..5).map(|_| ex.choose(&mut model, &[0.0], ctx(None), 0).unwrap()).collect();
            assert!(actions.iter().all(|a| *a == actions[0]), "one draw per episode: {actions:?}");
            seen.push(actions[0]);
        }
        assert_eq!(model.draws, 30, "one draw per training episode");
        assert!((0..3).all(|k| seen.contains(&k)), "{seen:?}");
        let mut greedy = Explorer::new(ActionRule::PosteriorSampling { scale: 0.0 }, 3, 1, SeedTree::new(4).rng());
        assert_eq!(greedy.choose(&mut model, &[0.0], ctx(None), 0).unwrap(), 1);
        assert!(ActionRule::PosteriorSampling { scale: 1.0 }.check(POINT).is_err());
        assert!(ActionRule::PosteriorSampling { scale: -1.0 }.check(FULL).is_err());
        let parsed: ActionRule = toml::from_str("rule = \"posterior-sampling\"\nscale = 0.5").unwrap();
        assert_eq!(parsed, ActionRule::PosteriorSampling { scale: 0.5 });
        assert!(toml::from_str::<ActionRule>("rule = \"posterior-sampling\"").is_err(), "scale is required");
    }

    #[test]
    fn thompson_acts_on_draws_and_is_seeded() {
        let draw = |seed| {
            let mut ex = Explorer::new(ActionRule::Thompson, 3, 1, SeedTree::new(seed).rng());
            (0..200).map(|_| ex.choose(&mut Toy, &[0.0], ctx(None), 0).unwrap()).collect::<Vec<_>>()
        };
        let a = draw(1);
        assert_eq!(a, draw(1));
        // with noise sd 10 around Q̂ = (1, 3, 2), every action is chosen sometimes
        assert!((0..3).all(|k| a.contains(&k)), "{a:?}");
    }
}
