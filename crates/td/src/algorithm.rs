//! The MAK-TD learner, written to be read beside Algorithm 1.
//!
//! [`MakTd::learn`] is Alg. 1 l.9–27, one call per numbered line; the value model it updates,
//! Q(s, a) = φ(s, a)ᵀθ̂ with θ's estimate, is [`QFunction`], which is also what the action rules
//! of [`makrl_core::Explorer`] query (Alg. 1 l.7).

use makrl_core::{
    ActContext, Action, AgentLearner, AgentTransition, Explorer, FeatureUsage, LearnerError, MakrlRng, Mode, Purpose,
    SeedTree, StepDiagnostics, Terminal, ValueModel, discrete_action, standard_normal,
};
use makrl_kalman::{Gaussian, InstrumentalRls, KalmanError, LstdPosterior, PosteriorStep, ProcessNoise};
use makrl_mmae::{Implementation, NoiseEstimate, ScalarBank};
use makrl_rbf::{
    AliveTracker, BlockCache, BlockFeatures, FeatureKind, FeatureMap, GradTerm, Slice, TdBlocks, TorsoTrainer, rgd_step,
};

use crate::{Estimator, MakTdParams, TdError, TdLoss};

mod refit;
pub use refit::{
    HEAD_REFIT_DIAGNOSTIC, HEAD_REFIT_FAILED_DIAGNOSTIC, TORSO_STEP_SKIPPED_DIAGNOSTIC, TORSO_TD_LOSS_DIAGNOSTIC,
};

/// θ̂ and how it is estimated (see [`Estimator`]).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub enum ThetaEstimate {
    /// The Kalman posterior N(θ̂, P_θ) (Alg. 1).
    Kalman(Gaussian),
    /// The recursive instrumental-variable (LSTD) estimate; no posterior covariance.
    Instrumental(InstrumentalRls),
    /// The LSTD estimate with its sandwich posterior N(θ̂, Σ) (the TD fixed point).
    Posterior(LstdPosterior),
}

impl ThetaEstimate {
    /// θ̂.
    pub fn mean(&self) -> &[f64] {
        match self {
            Self::Kalman(g) => g.mean(),
            Self::Instrumental(iv) => iv.mean(),
            Self::Posterior(p) => p.mean(),
        }
    }

    fn mean_mut(&mut self) -> &mut [f64] {
        match self {
            Self::Kalman(g) => g.mean_mut(),
            Self::Instrumental(iv) => iv.mean_mut(),
            Self::Posterior(p) => p.mean_mut(),
        }
    }

    /// The Kalman posterior N(θ̂, P_θ), for the Kalman estimator.
    pub fn gaussian(&self) -> Option<&Gaussian> {
        match self {
            Self::Kalman(g) => Some(g),
            Self::Instrumental(_) | Self::Posterior(_) => None,
        }
    }

    /// The LSTD posterior, for the posterior estimator.
    pub fn lstd_posterior(&self) -> Option<&LstdPosterior> {
        match self {
            Self::Posterior(p) => Some(p),
            Self::Kalman(_) | Self::Instrumental(_) => None,
        }
    }

    /// Var(xᵀθ) for an x that is `block` at offset `off` and zero elsewhere.
    fn block_variance(&mut self, off: usize, block: &[f64]) -> Result<f64, LearnerError> {
        match self {
            Self::Kalman(g) => Ok(block_quadratic(g.cov(), off, block)),
            Self::Posterior(p) => Ok(p.block_variance(off, block)),
            Self::Instrumental(_) => Err(no_posterior()),
        }
    }

    /// Var(xᵀθ) for a dense x.
    fn variance(&mut self, x: &[f64]) -> Result<f64, LearnerError> {
        match self {
            Self::Kalman(g) => g.quadratic_form(x).map_err(num),
            Self::Posterior(p) => Ok(p.variance(x)),
            Self::Instrumental(_) => Err(no_posterior()),
        }
    }

    /// out = θ̂ + scale · (a draw of θ − θ̂) from standard normals ξ (scaled in place).
    fn draw_into(&mut self, normals: &mut [f64], scale: f64, out: &mut [f64]) -> Result<(), LearnerError> {
        match self {
            Self::Kalman(g) => {
                normals.iter_mut().for_each(|z| *z *= scale);
                g.draw_into(normals, out).map_err(num)
            }
            Self::Posterior(p) => p.draw_into(normals, scale, out).map_err(num),
            Self::Instrumental(_) => Err(no_posterior()),
        }
    }

    /// Every entry finite (and, for the Kalman posterior, P symmetric).
    pub fn validate(&self) -> Result<(), KalmanError> {
        match self {
            Self::Kalman(g) => g.validate(),
            Self::Instrumental(iv) => iv.validate(),
            Self::Posterior(p) => p.validate(),
        }
    }

    fn memory_bytes(&self) -> usize {
        match self {
            // mean, P and the update's two scratch vectors
            Self::Kalman(g) => (g.dim() * g.dim() + 3 * g.dim()) * 8,
            Self::Instrumental(iv) => iv.memory_bytes(),
            Self::Posterior(p) => p.memory_bytes(),
        }
    }
}

/// The rules that need a posterior are refused by `check()` without one; this is the
/// run-time guard.
fn no_posterior() -> LearnerError {
    LearnerError::Unsupported(
        "this action rule needs a posterior covariance, which the instrumental estimator does not have".into(),
    )
}

fn num(e: impl std::error::Error + Send + Sync + 'static) -> LearnerError {
    LearnerError::numerical(None, e)
}

/// Q(s, a) = φ(s, a)ᵀθ̂ (Eq. 7) on the adaptive RBF features (or another map of the same
/// block layout), with θ's estimate, and the feature views an update needs.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct QFunction {
    features: FeatureMap,
    /// θ and P_θ (Alg. 1 l.2).
    theta: ThetaEstimate,
    gamma: f64,
    terminal: Terminal,
    /// φ(s, ·) at the last training decision's state, reused by the update at that state
    decision: BlockCache,
    /// the two non-zero blocks of h = φ(s, a) − γφ(s', a*)
    pair: TdBlocks,
    /// the dense measurement row h
    row: Vec<f64>,
    /// the dense instrument φ(s, a) (instrumental estimator only)
    instrument: Vec<f64>,
    /// a posterior draw of θ (per step for Thompson, per episode for posterior sampling) and
    /// its standard normals
    draw: Vec<f64>,
    normals: Vec<f64>,
}

impl QFunction {
    /// The feature map.
    pub fn features(&self) -> &FeatureMap {
        &self.features
    }

    /// θ̂ (and P_θ for the Kalman estimator).
    pub fn theta(&self) -> &ThetaEstimate {
        &self.theta
    }

    /// Q(s, a) = φ(s, a)ᵀθ̂ (Eq. 7).
    pub fn q_value(&self, s: &[f64], a: usize) -> Result<f64, LearnerError> {
        Ok(self.features.sparse(s, a).map_err(num)?.dot(self.theta.mean()))
    }

    /// (argmax_a Q(s, a), max_a Q(s, a)) under θ̂, lowest index on ties.
    pub fn greedy_value(&self, s: &[f64]) -> Result<(usize, f64), LearnerError> {
        self.features.greedy(s, self.theta.mean()).map_err(num)
    }

    /// The discount of a transition's bootstrap term: 0 at the agent's own done with
    /// [`Terminal::Cut`] (item 7 P), γ otherwise.
    fn discount(&self, terminal: bool) -> f64 {
        if terminal && self.terminal == Terminal::Cut { 0.0 } else { self.gamma }
    }

    /// Alg. 1 l.9 (Eq. 28n–30n): φ(s, a), and a* = argmax_a' φ(s', a')ᵀθ̂_{k|k−1} (item 6);
    /// returns a*.
    fn load_transition(&mut self, s: &[f64], a: usize, s_next: &[f64]) -> Result<usize, LearnerError> {
        self.pair.set_current(&self.features, Some(&self.decision), s, a).map_err(num)?;
        Ok(self.pair.set_greedy_next(&self.features, s_next, self.theta.mean()).map_err(num)?.0)
    }
}

impl ValueModel for QFunction {
    /// argmax_a φ(s, a)ᵀθ̂ through the decision cache (the update at s reuses its blocks).
    fn greedy(&mut self, s: &[f64]) -> Result<usize, LearnerError> {
        self.decision.hold(&self.features, s).map_err(num)?;
        Ok(self.decision.greedy(self.theta.mean()))
    }

    fn q_values(&mut self, s: &[f64], q: &mut [f64]) -> Result<(), LearnerError> {
        self.features.all_q(s, self.theta.mean(), q).map_err(num)
    }

    /// ‖h_a‖² (Eq. 40 with the lookahead of item 1 F) from h's two blocks (algorithms.md §6).
    fn td_feature_sq_norm(&mut self, s: &[f64], a: usize, next: &[f64], cut: bool) -> Result<f64, LearnerError> {
        self.pair.set_current_held(&self.features, &mut self.decision, s, a).map_err(num)?;
        if cut {
            return Ok(self.pair.current().iter().map(|v| v * v).sum());
        }
        self.pair.set_greedy_next(&self.features, next, self.theta.mean()).map_err(num)?;
        Ok(self.pair.sq_norm(self.gamma))
    }

    fn cuts_bootstrap_at_done(&self) -> bool {
        self.terminal == Terminal::Cut
    }

    /// Q̂ and σ²_Q = φᵀΣφ, each from φ(s, a)'s block (Σ = P_θ for the Kalman estimator).
    fn q_values_and_variances(&mut self, s: &[f64], q: &mut [f64], variance: &mut [f64]) -> Result<(), LearnerError> {
        self.decision.hold(&self.features, s).map_err(num)?;
        for (a, block) in self.decision.blocks() {
            let off = a * block.len();
            q[a] = block.iter().zip(&self.theta.mean()[off..off + block.len()]).map(|(x, t)| x * t).sum();
            variance[a] = self.theta.block_variance(off, block)?;
        }
        Ok(())
    }

    /// h_aᵀP_θh_a (item 2 P), h_a = φ(s, a) − γφ(s'_a, a*) or φ(s, a) without a lookahead.
    fn information_gain(&mut self, s: &[f64], a: usize, next: Option<(&[f64], bool)>) -> Result<f64, LearnerError> {
        self.pair.set_current_held(&self.features, &mut self.decision, s, a).map_err(num)?;
        match next {
            Some((next, cut)) => {
                self.pair.set_greedy_next(&self.features, next, self.theta.mean()).map_err(num)?;
                self.pair.write_difference(if cut { 0.0 } else { self.gamma }, &mut self.row);
            }
            None => self.pair.write_current(&mut self.row),
        }
        self.theta.variance(&self.row)
    }

    /// θ̃ ~ N(θ̂, Σ), then argmax_a φ(s, a)ᵀθ̃.
    fn greedy_under_posterior_draw(&mut self, s: &[f64], rng: &mut MakrlRng) -> Result<usize, LearnerError> {
        self.redraw_episode_weights(1.0, rng)?;
        self.greedy_under_episode_draw(s)
    }

    /// θ̃ ~ N(θ̂, scale² Σ), kept for the episode.
    fn redraw_episode_weights(&mut self, scale: f64, rng: &mut MakrlRng) -> Result<(), LearnerError> {
        self.normals.iter_mut().for_each(|z| *z = standard_normal(rng));
        self.theta.draw_into(&mut self.normals, scale, &mut self.draw)
    }

    /// argmax_a φ(s, a)ᵀθ̃.
    fn greedy_under_episode_draw(&mut self, s: &[f64]) -> Result<usize, LearnerError> {
        self.decision.hold(&self.features, s).map_err(num)?;
        Ok(self.decision.greedy(&self.draw))
    }
}

/// One agent's MAK-TD learner.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct MakTd {
    params: MakTdParams,
    n_actions: usize,
    /// Q = φᵀθ and θ's estimate.
    q: QFunction,
    /// The bank over R (Alg. 1 l.13–20).
    bank: ScalarBank,
    /// The posterior estimator's noise level.
    noise: Option<NoiseEstimate>,
    /// The training-action rule and its random stream (Alg. 1 l.7).
    explorer: Explorer,
    train_steps: u64,
    /// which RBFs were alive at the states visited since the episode began (diagnostics)
    alive: AliveTracker,
    /// the online torso, its target and replay, with torso features
    #[serde(default, skip_serializing_if = "Option::is_none")]
    trainer: Option<TorsoTrainer>,
}

impl MakTd {
    /// A learner for `n_actions` discrete actions on `obs_dim`-dimensional observations.
    /// Its random streams (RBF centres, θ̂₀, exploration) derive from `seed`. A Fourier basis
    /// reads the observation as consecutive 2-D vectors, the first the own velocity
    /// ([`makrl_rbf::FourierConfig::consecutive_slices`]); [`MakTd::with_layout`] says otherwise.
    pub fn new(params: MakTdParams, n_actions: usize, obs_dim: usize, seed: SeedTree) -> Result<Self, TdError> {
        Self::build(params, n_actions, obs_dim, None, seed)
    }

    /// As [`MakTd::new`], with the observation's slices for a Fourier basis (RBF features do
    /// not read them).
    pub fn with_layout(
        params: MakTdParams,
        n_actions: usize,
        obs_dim: usize,
        slices: &[Slice],
        seed: SeedTree,
    ) -> Result<Self, TdError> {
        Self::build(params, n_actions, obs_dim, Some(slices), seed)
    }

    fn build(
        params: MakTdParams,
        n_actions: usize,
        obs_dim: usize,
        slices: Option<&[Slice]>,
        seed: SeedTree,
    ) -> Result<Self, TdError> {
        let mut rng = seed.purpose(Purpose::Init).rng();
        let features = params.features.build(&params.rbf, n_actions, obs_dim, slices, &mut rng)?;
        Self::with_features(params, features, seed)
    }

    /// A learner on a feature map built elsewhere (e.g. centres from data, item 16 P), of the
    /// kind `params.features` names; `params.rbf` is then ignored.
    pub fn with_features(
        params: MakTdParams,
        features: impl Into<FeatureMap>,
        seed: SeedTree,
    ) -> Result<Self, TdError> {
        let features = features.into();
        params.features.check_map(&features)?;
        let (n_actions, obs_dim, l) = (features.n_actions(), features.obs_dim(), features.len());
        // Alg. 1 l.2: θ₀, P_θ,0 = p₀ I
        let mut theta = match params.estimator {
            Estimator::Kalman => ThetaEstimate::Kalman(Gaussian::isotropic(l, params.p0)),
            Estimator::Instrumental { .. } => ThetaEstimate::Instrumental(InstrumentalRls::isotropic(l, params.p0)),
            Estimator::Posterior { r, forgetting, .. } => {
                ThetaEstimate::Posterior(LstdPosterior::isotropic(l, params.p0, r, forgetting)?)
            }
        };
        params.theta0.initialise(theta.mean_mut(), params.p0, &seed);
        let bank = ScalarBank::new(params.r_candidates.clone(), params.weight_rule, Implementation::Collapsed)?;
        let noise = match params.estimator {
            Estimator::Posterior { noise, .. } => {
                Some(NoiseEstimate::new(noise, &params.r_candidates, params.weight_rule)?)
            }
            _ => None,
        };
        let draws = matches!(
            params.action_rule,
            makrl_core::ActionRule::Thompson | makrl_core::ActionRule::PosteriorSampling { .. }
        );
        let instrumental = !matches!(params.estimator, Estimator::Kalman);
        let trainer = match (&params.features, features.torso()) {
            (FeatureKind::Torso(cfg), Some(head)) => {
                Some(TorsoTrainer::new(cfg, head, seed.purpose(Purpose::Replay).rng())?)
            }
            _ => None,
        };
        let q = QFunction {
            instrument: vec![0.0; if instrumental { l } else { 0 }],
            decision: BlockCache::new(&features),
            pair: TdBlocks::new(&features),
            row: vec![0.0; l],
            draw: vec![0.0; if draws { l } else { 0 }],
            normals: vec![0.0; if draws { l } else { 0 }],
            gamma: params.gamma,
            terminal: params.terminal,
            theta,
            features,
        };
        Ok(Self {
            explorer: Explorer::new(params.action_rule, n_actions, obs_dim, seed.purpose(Purpose::Exploration).rng()),
            alive: AliveTracker::new(&q.features, FeatureUsage::ALIVE_THRESHOLD),
            params,
            n_actions,
            q,
            bank,
            noise,
            train_steps: 0,
            trainer,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &MakTdParams {
        &self.params
    }

    /// θ̂ (and P_θ for the Kalman estimator).
    pub fn theta(&self) -> &ThetaEstimate {
        &self.q.theta
    }

    /// The feature map.
    pub fn features(&self) -> &FeatureMap {
        &self.q.features
    }

    /// The value model Q = φᵀθ̂.
    pub fn q_function(&self) -> &QFunction {
        &self.q
    }

    /// The estimated value Q(s, a) = φ(s,a)ᵀθ̂ (Eq. 7).
    pub fn q_value(&self, s: &[f64], a: usize) -> Result<f64, LearnerError> {
        self.q.q_value(s, a)
    }

    /// max_a Q(s, a): the value estimate V(s).
    pub fn value(&self, s: &[f64]) -> Result<f64, LearnerError> {
        Ok(self.q.greedy_value(s)?.1)
    }

    /// (training decisions, ties of the paper rule among them) (item 2 F).
    pub fn tie_count(&self) -> (u64, u64) {
        self.explorer.tie_count()
    }

    /// Alg. 1 l.11–20: predict θ⁻ = Fθ, P⁻ = FPFᵀ + Q with F = I (l.11–12), then the update on
    /// r = hᵀθ + v with h in the model's row: the MMAE bank over R merged exactly in one
    /// rank-one update (l.13–20, Eq. 18–28), or the instrumental-variable step with φ(s, a) as
    /// instrument (the TD fixed point, an extension).
    fn update_theta(&mut self, r: f64, diag: &mut StepDiagnostics) -> Result<(), LearnerError> {
        let q = &mut self.q;
        match (&mut q.theta, self.params.estimator) {
            (ThetaEstimate::Kalman(g), _) => {
                g.predict_identity(&ProcessNoise::Isotropic(self.params.q_theta)).map_err(num)?;
                self.bank.update(g, &q.row, r).map_err(num)?;
            }
            (ThetaEstimate::Instrumental(iv), Estimator::Instrumental { r: noise }) => {
                iv.predict_identity(self.params.q_theta).map_err(num)?;
                q.pair.write_current(&mut q.instrument);
                match iv.update(&q.instrument, &q.row, r, noise) {
                    Ok(_) => {}
                    // skipped and counted, as the posterior estimator does
                    Err(KalmanError::NonPositiveInnovationVariance { .. }) => {
                        diag.named.set(makrl_kalman::SKIPPED_STEP_DIAGNOSTIC, 1.0);
                    }
                    Err(e) => return Err(num(e)),
                }
            }
            (ThetaEstimate::Posterior(post), _) => {
                q.pair.write_current(&mut q.instrument);
                let noise = &mut self.noise;
                let variance = |e: f64| noise.as_mut().map_or_else(|| makrl_kalman::robust(e), |n| n.variance(e));
                if let PosteriorStep::Skipped { .. } = post.update(&q.instrument, &q.row, r, variance).map_err(num)? {
                    diag.named.set(makrl_kalman::SKIPPED_STEP_DIAGNOSTIC, 1.0);
                }
            }
            (ThetaEstimate::Instrumental(_), _) => {
                return Err(LearnerError::Unsupported("θ estimate and estimator disagree".into()));
            }
        }
        Ok(())
    }

    /// Alg. 1 l.21–27 (Eq. 30–38): one restricted gradient step on the RBF centres and widths,
    /// on the loss of [`TdLoss`] at the updated θ̂; the decision cache is stale afterwards.
    /// A fixed basis has nothing to adapt.
    fn rgd_step(&mut self, s: &[f64], s_next: &[f64], r: f64, gamma: f64) {
        let q = &mut self.q;
        let Some(features) = q.features.rbf_mut() else { return };
        let theta = q.theta.mean();
        let (a, a_star) = (q.pair.action(), q.pair.next_action());
        let q_sa = q.pair.current_value(theta);
        let (e, next_coef) = match self.params.loss {
            TdLoss::RewardEq30 => (q_sa - r, 0.0),
            TdLoss::TdSemiGradient => (q_sa - gamma * q.pair.next_value(theta) - r, 0.0),
            TdLoss::TdFullGradient => {
                let e = q_sa - gamma * q.pair.next_value(theta) - r;
                (e, -gamma * e)
            }
        };
        let terms = [GradTerm { x: s, action: a, coef: e }, GradTerm { x: s_next, action: a_star, coef: next_coef }];
        let used = if next_coef == 0.0 { 1 } else { 2 };
        rgd_step(features, &terms[..used], theta, q_sa, e, &self.params.rgd);
        q.decision.invalidate();
    }
}

impl AgentLearner for MakTd {
    fn act(&mut self, observation: &[f64], mode: Mode, ctx: ActContext<'_>) -> Result<Action, LearnerError> {
        // Alg. 1 l.7 in training; the testing phase's a = argmax_a φ(s,a)ᵀθ
        let action = self.explorer.act(&mut self.q, observation, mode, ctx, self.train_steps)?;
        if mode == Mode::Test {
            // diagnostics: test episodes do not learn, so the visit is recorded here (from the
            // blocks the greedy decision evaluated)
            self.alive.visit(&self.q.features, Some(&self.q.decision), observation).map_err(num)?;
        }
        Ok(action)
    }

    fn begin_episode(&mut self, mode: Mode) {
        self.alive.reset();
        self.explorer.begin_episode(mode);
    }

    fn learn(&mut self, t: &AgentTransition<'_>, diag: &mut StepDiagnostics) -> Result<(), LearnerError> {
        let (s, s_next) = (t.observation, t.next_observation);
        // with a torso the head learns the reward its replay stores (f32), so that a refit
        // from the replay reproduces it
        let r = if self.trainer.is_some() { f64::from(t.reward as f32) } else { t.reward };
        let a = discrete_action(t, self.n_actions, "MAK-TD")?;
        let agent = |e: LearnerError| e.for_agent(t.agent);
        self.alive
            .visit_step(&self.q.features, Some(&self.q.decision), s, s_next, t.episode_end)
            .map_err(num)
            .map_err(agent)?;
        let gamma = self.q.discount(t.terminal);
        // l.9: φ(s, a) and the greedy next action a*
        self.q.load_transition(s, a, s_next).map_err(agent)?;
        // l.10 (Eq. 12n): h = φ(s, a) − γ φ(s', a*)
        self.q.pair.write_difference(gamma, &mut self.q.row);
        // the a-priori TD error and Eq. 30 loss, for the diagnostics
        let q_prior = self.q.pair.current_value(self.q.theta.mean());
        let td_prior = r - (q_prior - gamma * self.q.pair.next_value(self.q.theta.mean()));
        // l.11–20: θ's filter step on r = hᵀθ + v
        self.update_theta(r, diag).map_err(agent)?;
        // l.21–27: RGD on the RBFs
        self.rgd_step(s, s_next, r, gamma);
        self.train_steps += 1;
        // a torso: store the transition, step the online torso, refit the head when due
        self.torso_step(t, a, r, diag).map_err(agent)?;

        // θ weighs Q here, so the model's reward prediction is hᵀθ = Q(s,a) − γQ(s',a*): its
        // error is the TD error. The paper's loss (Eq. 30, Table 1) is (Q(s,a) − r)², which
        // grows as Q converges towards returns; both are reported, under their own names.
        diag.reward_prediction_sq_error = Some(td_prior * td_prior);
        diag.td_sq_error = Some(td_prior * td_prior);
        diag.loss = Some((q_prior - r).powi(2));
        diag.action_tie = self.explorer.take_last_tie();
        Ok(())
    }

    fn feature_usage(&self) -> Option<FeatureUsage> {
        let (alive, total) = self.alive.usage();
        Some(FeatureUsage { alive, total })
    }

    fn named_vector(&self, name: &str) -> Option<&[f64]> {
        // the instrumental estimator uses one fixed r, no bank; the posterior's may weigh its noise
        if name != makrl_mmae::WEIGHTS_DIAGNOSTIC {
            return None;
        }
        match &self.noise {
            Some(noise) => noise.weights(),
            None => self.q.theta.gaussian().is_some().then(|| self.bank.weights()),
        }
    }

    fn memory_bytes(&self) -> usize {
        let q = &self.q;
        self.trainer.as_ref().map_or(0, TorsoTrainer::memory_bytes)
            + q.features.memory_bytes()
            + q.theta.memory_bytes()
            + (q.row.len() + q.instrument.len() + q.draw.len() + q.normals.len() + 2 * q.features.block_len()) * 8
            + q.decision.memory_bytes()
            + self.explorer.memory_bytes()
            + self.bank.candidates().len() * 4 * 8
    }
}

/// φᵀPφ for a φ whose only non-zero entries are `block` at offset `off`.
fn block_quadratic(p: &makrl_kalman::faer::Mat<f64>, off: usize, block: &[f64]) -> f64 {
    let mut acc = 0.0;
    for (j, bj) in block.iter().enumerate() {
        if *bj != 0.0 {
            let col = &p.col_as_slice(off + j)[off..off + block.len()];
            acc += bj * col.iter().zip(block).map(|(x, y)| x * y).sum::<f64>();
        }
    }
    acc
}

/// A decoded θ estimate: the variant's own invariants (the posterior's P finite, its meat a
/// Cholesky factor, the Kalman P symmetric positive semi-definite).
impl makrl_core::Validate for ThetaEstimate {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        match self {
            Self::Kalman(g) => path.child("kalman", g),
            Self::Instrumental(iv) => path.child("instrumental", iv),
            Self::Posterior(p) => path.child("posterior", p),
        }
    }
}

impl ThetaEstimate {
    fn dim(&self) -> usize {
        match self {
            Self::Kalman(g) => g.dim(),
            Self::Instrumental(iv) => iv.dim(),
            Self::Posterior(p) => p.dim(),
        }
    }

    fn matches(&self, estimator: Estimator) -> bool {
        matches!(
            (self, estimator),
            (Self::Kalman(_), Estimator::Kalman)
                | (Self::Instrumental(_), Estimator::Instrumental { .. })
                | (Self::Posterior(_), Estimator::Posterior { .. })
        )
    }
}

pub use makrl_kalman::MAX_PROCESS_NOISE;

/// A decoded learner, against its own parameters and its feature map:
///
/// * the parameters pass [`crate::MakTdBuilder::check`], RGD's too (rates at most
///   [`makrl_rbf::MAX_RGD_RATE`]), q_θ at most [`MAX_PROCESS_NOISE`];
/// * the feature map is valid and has `n_actions` actions; the L = D·(N_b + 1) it gives sizes
///   θ̂ (and P_θ or the LSTD gain and meat), the dense rows h and φ, the draw buffers (L with
///   a drawing action rule, else empty), the decision cache and the TD pair;
/// * θ's estimate is the one `estimator` names, valid; γ and the terminal rule are the
///   parameters';
/// * the MMAE bank (and the posterior's noise bank) runs on the parameters' candidates and
///   weight rule, with valid weights;
/// * the explorer runs the parameters' action rule, sized for the actions and observation;
/// * the feature map is of the kind the parameters name;
/// * the step counter is in range, the alive tracker sized for the map's units.
///
/// Every number is finite except the MMAE log-weights and log-likelihood terms, which may be
/// −∞ (see makrl-mmae).
impl makrl_core::Validate for MakTd {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let p = &self.params;
        p.validate().map_err(|e| path.invalid("params", e))?;
        path.child("params.rgd", &p.rgd)?;
        path.child("params.weight_rule", &p.weight_rule)?;
        path.check_in("params.q_theta", p.q_theta, 0.0, MAX_PROCESS_NOISE)?;
        let q = &self.q;
        path.at("q", |path| {
            path.child("features", &q.features)?;
            if !p.features.describes(&q.features) {
                return Err(path.invalid(
                    "features",
                    format!("{} features, the parameters say {}", q.features.kind(), p.features.name()),
                ));
            }
            path.check_eq("features.n_actions", q.features.n_actions(), self.n_actions)?;
            let l = q.features.len();
            path.child("theta", &q.theta)?;
            if !q.theta.matches(p.estimator) {
                return Err(path.invalid("theta", format!("not the estimate of the estimator {:?}", p.estimator)));
            }
            path.check_eq("theta (dimension)", q.theta.dim(), l)?;
            if q.gamma != p.gamma {
                return Err(path.invalid("gamma", format!("{}, the parameters say {}", q.gamma, p.gamma)));
            }
            if q.terminal != p.terminal {
                return Err(path.invalid("terminal", "not the parameters' terminal rule"));
            }
            path.at("decision", |d| q.decision.validate_for(d, &q.features))?;
            path.at("pair", |d| q.pair.validate_for(d, &q.features))?;
            let draws = matches!(
                p.action_rule,
                makrl_core::ActionRule::Thompson | makrl_core::ActionRule::PosteriorSampling { .. }
            );
            let instrumental = !matches!(p.estimator, Estimator::Kalman);
            for (field, v, len) in [
                ("row", &q.row, l),
                ("instrument", &q.instrument, if instrumental { l } else { 0 }),
                ("draw", &q.draw, if draws { l } else { 0 }),
                ("normals", &q.normals, if draws { l } else { 0 }),
            ] {
                path.check_len(field, v.len(), len)?;
                path.check_finite(field, v)?;
            }
            Ok(())
        })?;
        path.child("bank", &self.bank)?;
        if self.bank.candidates() != p.r_candidates.as_slice() || self.bank.rule() != p.weight_rule {
            return Err(path.invalid("bank", "not a bank over the parameters' r_candidates and weight_rule"));
        }
        match (&self.noise, p.estimator) {
            (None, Estimator::Kalman | Estimator::Instrumental { .. }) => {}
            (Some(noise), Estimator::Posterior { noise: model, .. }) => {
                path.child("noise", noise)?;
                let fits = match (noise, model) {
                    (makrl_mmae::NoiseEstimate::Robust, makrl_mmae::PosteriorNoise::Robust) => true,
                    (makrl_mmae::NoiseEstimate::Bank(b), makrl_mmae::PosteriorNoise::Bank) => {
                        b.candidates() == p.r_candidates.as_slice() && b.rule() == p.weight_rule
                    }
                    _ => false,
                };
                if !fits {
                    return Err(path.invalid("noise", "not the noise estimate the parameters' estimator names"));
                }
            }
            _ => return Err(path.invalid("noise", "present without the posterior estimator, or missing with it")),
        }
        path.at("explorer", |e| {
            if self.explorer.rule() != p.action_rule {
                return Err(e.invalid("rule", "not the parameters' action_rule"));
            }
            self.explorer.validate_for(e, self.n_actions, q.features.obs_dim(), p.capabilities())
        })?;
        path.check_counter("train_steps", self.train_steps)?;
        match (&self.trainer, q.features.torso(), &p.features) {
            (None, None, _) => {}
            (Some(tr), Some(head), FeatureKind::Torso(cfg)) => path.at("trainer", |t| tr.validate_for(t, head, cfg))?,
            _ => return Err(path.invalid("trainer", "present exactly when the features are a torso")),
        }
        path.at("alive", |a| self.alive.validate_for(a, &q.features))
    }
}
