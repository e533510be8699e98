//! The MAK-TD learner, written to be read beside Algorithm 1.

use makrl_core::{
    ActContext, Action, ActionRule, AgentLearner, AgentTransition, FeatureUsage, LearnerError, MakrlRng, Mode, Purpose,
    SeedTree, StepDiagnostics, argmax_with_tie, standard_normal,
};
use makrl_kalman::faer::Side;
use makrl_kalman::{Gaussian, InstrumentalRls, KalmanError, ProcessNoise};
use makrl_mmae::{Implementation, ScalarBank};
use makrl_rbf::{AliveTracker, Features, GradTerm, rgd_step, td_feature_sq_norm};
use rand::RngExt;

use crate::{Estimator, MakTdParams, TdError, TdLoss, Terminal, Theta0};

/// θ̂ and how it is estimated (see [`Estimator`]).
#[derive(Clone, Debug)]
pub enum ThetaEstimate {
    /// The Kalman posterior N(θ̂, P_θ) (Alg. 1).
    Kalman(Gaussian),
    /// The recursive instrumental-variable (LSTD) estimate; no posterior covariance.
    Instrumental(InstrumentalRls),
}

impl ThetaEstimate {
    /// θ̂.
    pub fn mean(&self) -> &[f64] {
        match self {
            Self::Kalman(g) => g.mean(),
            Self::Instrumental(iv) => iv.mean(),
        }
    }

    fn mean_mut(&mut self) -> &mut [f64] {
        match self {
            Self::Kalman(g) => g.mean_mut(),
            Self::Instrumental(iv) => iv.mean_mut(),
        }
    }

    /// The posterior N(θ̂, P_θ), when the estimator has one.
    pub fn gaussian(&self) -> Option<&Gaussian> {
        match self {
            Self::Kalman(g) => Some(g),
            Self::Instrumental(_) => None,
        }
    }

    /// Every entry finite (and, for the Kalman posterior, P symmetric).
    pub fn validate(&self) -> Result<(), KalmanError> {
        match self {
            Self::Kalman(g) => g.validate(),
            Self::Instrumental(iv) => iv.validate(),
        }
    }

    fn memory_bytes(&self) -> usize {
        match self {
            // mean, P and the update's two scratch vectors
            Self::Kalman(g) => (g.dim() * g.dim() + 3 * g.dim()) * 8,
            Self::Instrumental(iv) => iv.memory_bytes(),
        }
    }
}

/// One agent's MAK-TD learner.
#[derive(Clone, Debug)]
pub struct MakTd {
    params: MakTdParams,
    n_actions: usize,
    features: Features,
    /// θ and P_θ (Alg. 1 l.2).
    theta: ThetaEstimate,
    /// The bank over R (Alg. 1 l.13–20).
    bank: ScalarBank,
    rng: MakrlRng,
    train_steps: u64,
    decisions: u64,
    ties: u64,
    last_tie: Option<bool>,
    // scratch, sized once
    h: Vec<f64>,
    /// the instrument φ(s,a), dense (instrumental estimator only)
    z: Vec<f64>,
    block_s: Vec<f64>,
    block_n: Vec<f64>,
    next_obs: Vec<f64>,
    scores: Vec<f64>,
    /// φ(s, ·) of the last training decision (every action's block), reused by `learn` while
    /// the features have not changed since
    act_obs: Vec<f64>,
    act_blocks: Vec<f64>,
    act_valid: bool,
    /// which RBFs were alive at the states visited since the episode began (diagnostics)
    alive: AliveTracker,
}

fn num(agent: Option<usize>, e: impl std::error::Error + Send + Sync + 'static) -> LearnerError {
    LearnerError::numerical(agent, e)
}

impl MakTd {
    /// A learner for `n_actions` discrete actions on `obs_dim`-dimensional observations.
    /// Its random streams (RBF centres, θ̂₀, exploration) derive from `seed`.
    pub fn new(params: MakTdParams, n_actions: usize, obs_dim: usize, seed: SeedTree) -> Result<Self, TdError> {
        let features = params.rbf.build(n_actions, obs_dim, &mut seed.purpose(Purpose::Init).rng())?;
        Self::with_features(params, features, seed)
    }

    /// A learner on a feature map built elsewhere (e.g. centres from data, item 16 P);
    /// `params.rbf` is then ignored.
    pub fn with_features(params: MakTdParams, features: Features, seed: SeedTree) -> Result<Self, TdError> {
        let (n_actions, obs_dim) = (features.n_actions(), features.obs_dim());
        let l = features.len();
        // Alg. 1 l.2: θ₀, P_θ,0 = p₀ I
        let mut theta = match params.estimator {
            Estimator::Kalman => ThetaEstimate::Kalman(Gaussian::isotropic(l, params.p0)),
            Estimator::Instrumental { .. } => ThetaEstimate::Instrumental(InstrumentalRls::isotropic(l, params.p0)),
        };
        if params.theta0 == Theta0::SampleFromPrior {
            let mut r = seed.child("theta0").rng();
            let sd = params.p0.sqrt();
            for x in theta.mean_mut() {
                *x = sd * standard_normal(&mut r);
            }
        }
        let bank = ScalarBank::new(params.r_candidates.clone(), params.weight_rule, Implementation::Collapsed)?;
        let z_len = if matches!(params.estimator, Estimator::Instrumental { .. }) { l } else { 0 };
        let block = features.block_len();
        Ok(Self {
            rng: seed.purpose(Purpose::Exploration).rng(),
            alive: AliveTracker::new(&features, FeatureUsage::ALIVE_THRESHOLD),
            params,
            n_actions,
            features,
            theta,
            bank,
            train_steps: 0,
            decisions: 0,
            ties: 0,
            last_tie: None,
            h: vec![0.0; l],
            z: vec![0.0; z_len],
            block_s: vec![0.0; block],
            block_n: vec![0.0; block],
            next_obs: vec![0.0; obs_dim],
            scores: vec![0.0; n_actions],
            act_obs: vec![0.0; obs_dim],
            act_blocks: vec![0.0; n_actions * block],
            act_valid: false,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &MakTdParams {
        &self.params
    }

    /// θ̂ (and P_θ for the Kalman estimator).
    pub fn theta(&self) -> &ThetaEstimate {
        &self.theta
    }

    /// The feature map.
    pub fn features(&self) -> &Features {
        &self.features
    }

    /// The estimated value Q(s, a) = φ(s,a)ᵀθ̂ (Eq. 7).
    pub fn q_value(&self, s: &[f64], a: usize) -> Result<f64, LearnerError> {
        Ok(self.features.sparse(s, a).map_err(|e| num(None, e))?.dot(self.theta.mean()))
    }

    /// max_a Q(s, a): the value estimate V(s).
    pub fn value(&self, s: &[f64]) -> Result<f64, LearnerError> {
        Ok(self.features.greedy(s, self.theta.mean()).map_err(|e| num(None, e))?.1)
    }

    /// (training decisions, ties of the paper rule among them) (item 2 F).
    pub fn tie_count(&self) -> (u64, u64) {
        (self.decisions, self.ties)
    }

    /// Write h = φ(s,a) − γ φ(s', a') into `self.h` (or φ(s,a) when `cut`).
    fn measurement_row(
        &mut self,
        s: &[f64],
        a: usize,
        s_next: &[f64],
        a_next: usize,
        cut: bool,
    ) -> Result<(), LearnerError> {
        self.features.dense_into(s, a, &mut self.h).map_err(|e| num(None, e))?;
        if !cut {
            self.features.sparse(s_next, a_next).map_err(|e| num(None, e))?.add_to(-self.params.gamma, &mut self.h);
        }
        Ok(())
    }

    /// ‖h_a‖² of the paper rule for candidate a with next observation `self.next_obs`, from
    /// the two non-zero blocks (algorithms.md §6).
    fn paper_score(&mut self, s: &[f64], a: usize, cut: bool) -> Result<f64, LearnerError> {
        let f = &self.features;
        f.block_into(s, a, &mut self.block_s).map_err(|e| num(None, e))?;
        if cut {
            return Ok(self.block_s.iter().map(|v| v * v).sum());
        }
        let (a_star, _) =
            f.greedy_into(&self.next_obs, self.theta.mean(), &mut self.block_n).map_err(|e| num(None, e))?;
        Ok(td_feature_sq_norm(&self.block_s, a, &self.block_n, a_star, self.params.gamma))
    }

    /// N(θ̂, P_θ) for the rules that need it (`check()` refuses them without one).
    fn posterior(&self) -> Result<&Gaussian, LearnerError> {
        self.theta.gaussian().ok_or_else(|| {
            LearnerError::Unsupported("this action rule needs the Kalman estimator's posterior covariance".into())
        })
    }

    fn greedy(&self, s: &[f64], theta: &[f64]) -> Result<usize, LearnerError> {
        Ok(self.features.greedy(s, theta).map_err(|e| num(None, e))?.0)
    }

    /// Evaluate every action's block at `s` into the decision cache.
    fn cache_blocks(&mut self, s: &[f64]) -> Result<(), LearnerError> {
        let blocks = &mut self.act_blocks;
        self.features
            .for_each_block(s, |a, block| blocks[a * block.len()..(a + 1) * block.len()].copy_from_slice(block))
            .map_err(|e| num(None, e))?;
        self.act_obs.copy_from_slice(s);
        self.act_valid = true;
        Ok(())
    }

    /// argmax_a φ(s,a)ᵀθ̂ (lowest index on ties) through the decision cache.
    fn greedy_cached(&mut self, s: &[f64]) -> Result<usize, LearnerError> {
        self.cache_blocks(s)?;
        let bl = self.block_s.len();
        let theta = self.theta.mean();
        let mut best = (0, f64::NEG_INFINITY);
        for a in 0..self.n_actions {
            let q: f64 = self.act_blocks[a * bl..(a + 1) * bl]
                .iter()
                .zip(&theta[a * bl..(a + 1) * bl])
                .map(|(x, t)| x * t)
                .sum();
            if a == 0 || q > best.1 {
                best = (a, q);
            }
        }
        Ok(best.0)
    }

    fn explore(&mut self, s: &[f64], ctx: ActContext<'_>) -> Result<usize, LearnerError> {
        let agent = ctx.agent;
        let cut_on_done = self.params.terminal == Terminal::Cut;
        match self.params.action_rule {
            // Alg. 1 l.7 / Eq. 40 with the lookahead of item 1 F
            ActionRule::Paper => {
                let Some(la) = ctx.lookahead else {
                    return Err(LearnerError::Unsupported(
                        "the paper action rule needs an environment lookahead (ambiguities.md item 1 F)".into(),
                    ));
                };
                for a in 0..self.n_actions {
                    let peek = la.peek(agent, &Action::Discrete(a), &mut self.next_obs)?;
                    self.scores[a] = self.paper_score(s, a, cut_on_done && peek.done)?;
                }
                let (a, tie) = argmax_with_tie(&self.scores);
                self.decisions += 1;
                self.ties += u64::from(tie);
                self.last_tie = Some(tie);
                Ok(a)
            }
            // item 2 P: argmax h_aᵀ P h_a
            ActionRule::InfoGain => {
                let mut la = ctx.lookahead;
                for a in 0..self.n_actions {
                    match la.as_deref_mut() {
                        Some(l) => {
                            let peek = l.peek(agent, &Action::Discrete(a), &mut self.next_obs)?;
                            let next = self.next_obs.clone();
                            let a_star = self.greedy(&next, self.theta.mean())?;
                            self.measurement_row(s, a, &next, a_star, cut_on_done && peek.done)?;
                        }
                        None => self.features.dense_into(s, a, &mut self.h).map_err(|e| num(None, e))?,
                    }
                    self.scores[a] = self.posterior()?.quadratic_form(&self.h).map_err(|e| num(None, e))?;
                }
                Ok(argmax_with_tie(&self.scores).0)
            }
            // item 1 P: Q̂ + β_t σ_Q, σ²_Q = φᵀPφ
            ActionRule::Ucb { .. } => {
                let beta_t = self.params.action_rule.ucb_beta(self.train_steps);
                self.cache_blocks(s)?;
                let bl = self.block_s.len();
                let posterior = self.theta.gaussian().ok_or_else(|| {
                    LearnerError::Unsupported("UCB needs the Kalman estimator's posterior covariance".into())
                })?;
                let (theta, cov) = (posterior.mean(), posterior.cov());
                for (a, block) in self.act_blocks.chunks_exact(bl).enumerate() {
                    let off = a * bl;
                    let q: f64 = block.iter().zip(&theta[off..off + bl]).map(|(x, t)| x * t).sum();
                    self.scores[a] = q + beta_t * block_quadratic(cov, off, block).max(0.0).sqrt();
                }
                Ok(argmax_with_tie(&self.scores).0)
            }
            // item 1 P: θ̃ ~ N(θ̂, P), greedy under θ̃
            ActionRule::Thompson => {
                let llt = self.posterior()?.cov().llt(Side::Lower).map_err(|_| {
                    num(Some(agent), makrl_kalman::KalmanError::NotPositiveDefinite { what: "P_θ (Thompson draw)" })
                })?;
                let l = llt.L();
                let n = self.h.len();
                let z: Vec<f64> = (0..n).map(|_| standard_normal(&mut self.rng)).collect();
                let mut sample = self.theta.mean().to_vec();
                for j in 0..n {
                    for i in j..n {
                        sample[i] += l[(i, j)] * z[j];
                    }
                }
                self.greedy(s, &sample)
            }
            ActionRule::EpsilonGreedy { .. } => {
                let eps = self.params.action_rule.epsilon(self.train_steps);
                if self.rng.random::<f64>() < eps {
                    Ok(self.rng.random_range(0..self.n_actions))
                } else {
                    self.greedy_cached(s)
                }
            }
        }
    }
}

impl AgentLearner for MakTd {
    fn act(&mut self, observation: &[f64], mode: Mode, ctx: ActContext<'_>) -> Result<Action, LearnerError> {
        let a = match mode {
            // Alg. 1 testing phase: a = argmax_a φ(s,a)ᵀθ
            Mode::Test => {
                // diagnostics: test episodes do not learn, so the visit is recorded here
                self.alive.visit(&self.features, observation).map_err(|e| num(None, e))?;
                self.greedy(observation, self.theta.mean())?
            }
            Mode::Train => self.explore(observation, ctx)?,
        };
        Ok(Action::Discrete(a))
    }

    fn begin_episode(&mut self, _mode: Mode) {
        self.alive.reset();
    }

    fn learn(&mut self, t: &AgentTransition<'_>, diag: &mut StepDiagnostics) -> Result<(), LearnerError> {
        let agent = Some(t.agent);
        let Action::Discrete(a) = t.action else {
            return Err(LearnerError::InvalidAction { reason: "MAK-TD takes discrete actions".into() });
        };
        if a >= self.n_actions {
            return Err(LearnerError::InvalidAction { reason: format!("action {a} is not below {}", self.n_actions) });
        }
        let (s, s_next, r) = (t.observation, t.next_observation, t.reward);
        if !r.is_finite() {
            return Err(LearnerError::NonFinite { agent, what: "reward".into() });
        }
        let cut = t.terminal && self.params.terminal == Terminal::Cut;
        let gamma = if cut { 0.0 } else { self.params.gamma };
        // diagnostics: the RBFs alive at the visited states, before this step moves them
        self.alive.visit(&self.features, s).map_err(|e| num(agent, e))?;
        if t.episode_end {
            self.alive.visit(&self.features, s_next).map_err(|e| num(agent, e))?;
        }
        let bl = self.block_s.len();
        // Alg. 1 l.9: φ(s,a) (Eq. 28n–30n); a* greedy at s' under θ̂_{k|k−1} (item 6)
        let f = &self.features;
        if self.act_valid && self.act_obs == s {
            // the decision at s evaluated these features, and they have not changed since
            self.block_s.copy_from_slice(&self.act_blocks[a * bl..(a + 1) * bl]);
        } else {
            f.block_into(s, a, &mut self.block_s).map_err(|e| num(agent, e))?;
        }
        let (a_star, _) = f.greedy_into(s_next, self.theta.mean(), &mut self.block_n).map_err(|e| num(agent, e))?;
        // Alg. 1 l.10, Eq. 12n: h = φ(s,a) − γ φ(s', a*)
        self.h.fill(0.0);
        self.h[a * bl..(a + 1) * bl].copy_from_slice(&self.block_s);
        for (x, b) in self.h[a_star * bl..(a_star + 1) * bl].iter_mut().zip(&self.block_n) {
            *x -= gamma * b;
        }
        let q_sa = |theta: &[f64], blk: &[f64], act: usize| -> f64 {
            blk.iter().zip(&theta[act * bl..(act + 1) * bl]).map(|(x, w)| x * w).sum()
        };
        let q_prior = q_sa(self.theta.mean(), &self.block_s, a);
        let td_prior = r - (q_prior - gamma * q_sa(self.theta.mean(), &self.block_n, a_star));
        // Alg. 1 l.11–12: θ⁻ = F θ, P⁻ = F P Fᵀ + Q with F = I
        match &mut self.theta {
            ThetaEstimate::Kalman(g) => {
                g.predict_identity(&ProcessNoise::Isotropic(self.params.q_theta)).map_err(|e| num(agent, e))?;
                // Alg. 1 l.13–20 (Eq. 18–28): the bank over R, merged exactly in one rank-one update
                self.bank.update(g, &self.h, r).map_err(|e| num(agent, e))?;
            }
            ThetaEstimate::Instrumental(iv) => {
                // the TD fixed point instead of the Bellman residual: φ(s,a) as instrument
                let Estimator::Instrumental { r: noise } = self.params.estimator else {
                    return Err(LearnerError::Unsupported("θ estimate and estimator disagree".into()));
                };
                iv.predict_identity(self.params.q_theta).map_err(|e| num(agent, e))?;
                self.z.fill(0.0);
                self.z[a * bl..(a + 1) * bl].copy_from_slice(&self.block_s);
                iv.update(&self.z, &self.h, r, noise).map_err(|e| num(agent, e))?;
            }
        }
        // Alg. 1 l.21–27 (Eq. 30–38): restricted gradient step on the RBFs
        let theta = self.theta.mean();
        let q = q_sa(theta, &self.block_s, a);
        let (e, terms) = match self.params.loss {
            TdLoss::RewardEq30 => {
                (q - r, [GradTerm { x: s, action: a, coef: q - r }, GradTerm { x: s, action: a, coef: 0.0 }])
            }
            TdLoss::TdSemiGradient | TdLoss::TdFullGradient => {
                let e = q - gamma * q_sa(theta, &self.block_n, a_star) - r;
                let next_coef = if self.params.loss == TdLoss::TdFullGradient { -gamma * e } else { 0.0 };
                (e, [GradTerm { x: s, action: a, coef: e }, GradTerm { x: s_next, action: a_star, coef: next_coef }])
            }
        };
        let used = if terms[1].coef == 0.0 { 1 } else { 2 };
        rgd_step(&mut self.features, &terms[..used], theta, q, e, &self.params.rgd);
        self.act_valid = false;
        self.train_steps += 1;

        // θ weighs Q here, so the model's reward prediction is hᵀθ = Q(s,a) − γQ(s',a*): its
        // error is the TD error. The paper's loss (Eq. 30, Table 1) is (Q(s,a) − r)², which
        // grows as Q converges towards returns; both are reported, under their own names.
        diag.reward_prediction_sq_error = Some(td_prior * td_prior);
        diag.td_sq_error = Some(td_prior * td_prior);
        diag.loss = Some((q_prior - r).powi(2));
        diag.action_tie = self.last_tie.take();
        Ok(())
    }

    fn feature_usage(&self) -> Option<FeatureUsage> {
        let (alive, total) = self.alive.usage();
        Some(FeatureUsage { alive, total })
    }

    fn mmae_weights(&self) -> Option<&[f64]> {
        // the instrumental estimator uses one fixed r, no bank
        self.theta.gaussian().map(|_| self.bank.weights())
    }

    fn memory_bytes(&self) -> usize {
        self.features.memory_bytes()
            + self.theta.memory_bytes()
            + (self.h.len() + self.z.len() + 2 * self.block_s.len() + self.next_obs.len() + self.scores.len()) * 8
            + (self.act_obs.len() + self.act_blocks.len()) * 8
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
