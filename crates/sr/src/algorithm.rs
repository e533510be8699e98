//! The MAK-SR learner, written to be read beside Algorithm 2.

use makrl_core::{
    ActContext, Action, ActionRule, AgentLearner, AgentTransition, FeatureUsage, LearnerError, MakrlRng, Mode, Purpose,
    SeedTree, StepDiagnostics, argmax_with_tie, standard_normal,
};
use makrl_kalman::faer::{Mat, Side};
use makrl_kalman::{DenseSrReference, Gaussian, InstrumentalSr, MatrixNormal, ProcessNoise};
use makrl_mmae::{Implementation, ScalarBank, SrMergedBank};
use makrl_rbf::{AliveTracker, Features, GradTerm, rgd_step, td_feature_sq_norm};
use rand::RngExt;

use crate::{M0, MakSrParams, SrError, SrEstimator, SrTarget, Terminal, Theta0};

/// Which Kalman filter holds M: the exact structured one, or the dense reference (tests only).
/// The instrumental estimator ([`SrEstimator::Instrumental`]) has one form and needs `Structured`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SrBackend {
    /// The Kronecker-structured filter, O(L²) per step (algorithms.md §1).
    Structured,
    /// The dense filter over vec(M), O(L⁶) per step; for checking the structured one at small L.
    Dense,
}

#[derive(Clone, Debug)]
enum SrFilter {
    Structured(MatrixNormal),
    Dense(Box<DenseSrReference>),
    /// the filter and its fixed noise r
    Instrumental(InstrumentalSr, f64),
}

/// One agent's MAK-SR learner.
#[derive(Clone, Debug)]
pub struct MakSr {
    params: MakSrParams,
    n_actions: usize,
    features: Features,
    /// reward weights θ, P_θ (Alg. 2 l.2)
    theta: Gaussian,
    reward_bank: ScalarBank,
    /// the successor matrix M (Alg. 2 l.2, l.8)
    sr: SrFilter,
    sr_bank: Option<SrMergedBank>,
    /// w = Mᵀθ, so that Q(s,a) = θᵀMφ(s,a) = wᵀφ(s,a) costs O(N_b)
    w: Vec<f64>,
    /// item 8 F: the step whose SR update waits for the next action
    pending: Option<(Vec<f64>, usize)>,
    rng: MakrlRng,
    train_steps: u64,
    decisions: u64,
    ties: u64,
    last_tie: Option<bool>,
    phi: Vec<f64>,
    g: Vec<f64>,
    block_s: Vec<f64>,
    block_n: Vec<f64>,
    next_obs: Vec<f64>,
    scores: Vec<f64>,
    scratch: Vec<f64>,
    /// which RBFs were alive at the states visited since the episode began (diagnostics)
    alive: AliveTracker,
}

/// UCB and info-gain asked of the instrumental SR estimator (`check()` refuses the pair).
fn no_covariance() -> LearnerError {
    LearnerError::Unsupported("this action rule needs the Kalman SR filter's covariance".into())
}

fn num(agent: Option<usize>, e: impl std::error::Error + Send + Sync + 'static) -> LearnerError {
    LearnerError::numerical(agent, e)
}

impl MakSr {
    /// A learner for `n_actions` discrete actions on `obs_dim`-dimensional observations.
    pub fn new(params: MakSrParams, n_actions: usize, obs_dim: usize, seed: SeedTree) -> Result<Self, SrError> {
        Self::with_backend(params, n_actions, obs_dim, seed, SrBackend::Structured)
    }

    /// As [`MakSr::new`] with the choice of SR filter.
    pub fn with_backend(
        params: MakSrParams,
        n_actions: usize,
        obs_dim: usize,
        seed: SeedTree,
        backend: SrBackend,
    ) -> Result<Self, SrError> {
        let features = params.rbf.build(n_actions, obs_dim, &mut seed.purpose(Purpose::Init).rng())?;
        Self::with_features_and_backend(params, features, seed, backend)
    }

    /// A learner on a feature map built elsewhere (e.g. centres from data, item 16 P);
    /// `params.rbf` is then ignored.
    pub fn with_features(params: MakSrParams, features: Features, seed: SeedTree) -> Result<Self, SrError> {
        Self::with_features_and_backend(params, features, seed, SrBackend::Structured)
    }

    /// As [`MakSr::with_features`] with the choice of SR filter.
    pub fn with_features_and_backend(
        params: MakSrParams,
        features: Features,
        seed: SeedTree,
        backend: SrBackend,
    ) -> Result<Self, SrError> {
        let (n_actions, obs_dim) = (features.n_actions(), features.obs_dim());
        let l = features.len();
        // Alg. 2 l.2: θ₀, P_θ,0, m₀, P_M,0
        let mut theta = Gaussian::isotropic(l, params.p0);
        if params.theta0 == Theta0::SampleFromPrior {
            let mut r = seed.child("theta0").rng();
            let sd = params.p0.sqrt();
            for x in theta.mean_mut() {
                *x = sd * standard_normal(&mut r);
            }
        }
        let m_diag = match params.m0 {
            M0::Zero => 0.0,
            M0::Identity => 1.0,
        };
        let sr = match (backend, params.estimator) {
            (SrBackend::Structured, SrEstimator::Instrumental { r }) => {
                SrFilter::Instrumental(InstrumentalSr::isotropic(l, m_diag, params.p_m0), r)
            }
            (SrBackend::Dense, SrEstimator::Instrumental { .. }) => {
                return Err(SrError::Param {
                    field: "estimator",
                    message: "the dense reference backend is a Kalman filter; the instrumental estimator has one form"
                        .into(),
                });
            }
            (SrBackend::Structured, SrEstimator::Kalman) => {
                SrFilter::Structured(MatrixNormal::isotropic(l, m_diag, params.p_m0))
            }
            (SrBackend::Dense, SrEstimator::Kalman) => {
                if params.sr_bank.is_some() {
                    return Err(SrError::Param {
                        field: "sr_bank",
                        message: "the dense reference backend runs a single SR filter".into(),
                    });
                }
                let m0 = Mat::from_fn(l, l, |i, j| if i == j { m_diag } else { 0.0 });
                let s0 = Mat::from_fn(l, l, |i, j| if i == j { params.p_m0 } else { 0.0 });
                SrFilter::Dense(Box::new(DenseSrReference::new(&m0, &s0)?))
            }
        };
        let reward_bank = ScalarBank::new(params.r_candidates.clone(), params.weight_rule, Implementation::Collapsed)?;
        let sr_bank = match &params.sr_bank {
            Some(c) => Some(SrMergedBank::new(c.clone(), params.weight_rule)?),
            None => None,
        };
        let block = features.block_len();
        let mut learner = Self {
            rng: seed.purpose(Purpose::Exploration).rng(),
            alive: AliveTracker::new(&features, FeatureUsage::ALIVE_THRESHOLD),
            params,
            n_actions,
            features,
            theta,
            reward_bank,
            sr,
            sr_bank,
            w: vec![0.0; l],
            pending: None,
            train_steps: 0,
            decisions: 0,
            ties: 0,
            last_tie: None,
            phi: vec![0.0; l],
            g: vec![0.0; l],
            block_s: vec![0.0; block],
            block_n: vec![0.0; block],
            next_obs: vec![0.0; obs_dim],
            scores: vec![0.0; n_actions],
            scratch: vec![0.0; l],
        };
        learner.refresh_w();
        Ok(learner)
    }

    /// The parameters.
    pub fn params(&self) -> &MakSrParams {
        &self.params
    }

    /// θ̂ and P_θ.
    pub fn theta(&self) -> &Gaussian {
        &self.theta
    }

    /// The feature map.
    pub fn features(&self) -> &Features {
        &self.features
    }

    /// The mean successor matrix M̂ (L×L).
    pub fn sr_mean(&self) -> Mat<f64> {
        match &self.sr {
            SrFilter::Structured(f) => f.mean().clone(),
            SrFilter::Dense(f) => f.mean_matrix(),
            SrFilter::Instrumental(f, _) => f.mean().clone(),
        }
    }

    /// θ̂, P_θ and M̂ (and the gain matrix of the instrumental estimator) are finite, and P_θ is
    /// symmetric with a non-negative diagonal.
    pub fn validate(&self) -> Result<(), LearnerError> {
        self.theta.validate().map_err(|e| num(None, e))?;
        let finite = match &self.sr {
            SrFilter::Structured(f) => makrl_kalman::kernels::mat_all_finite(f.mean()),
            SrFilter::Dense(f) => makrl_kalman::kernels::mat_all_finite(&f.mean_matrix()),
            SrFilter::Instrumental(f, _) => return f.validate().map_err(|e| num(None, e)),
        };
        if finite { Ok(()) } else { Err(LearnerError::NonFinite { agent: None, what: "successor matrix M".into() }) }
    }

    /// (training decisions, ties of the paper rule among them) (item 2 F).
    pub fn tie_count(&self) -> (u64, u64) {
        (self.decisions, self.ties)
    }

    /// Q(s,a) = θ̂ᵀ M̂ φ(s,a) (Eq. Q_estimation).
    pub fn q_value(&self, s: &[f64], a: usize) -> Result<f64, LearnerError> {
        Ok(self.features.sparse(s, a).map_err(|e| num(None, e))?.dot(&self.w))
    }

    /// argmax_a Q(s,a) (lowest index on ties): the test-phase action.
    pub fn greedy_action(&self, s: &[f64]) -> Result<usize, LearnerError> {
        self.greedy(s, &self.w)
    }

    /// max_a Q(s,a).
    pub fn value(&self, s: &[f64]) -> Result<f64, LearnerError> {
        Ok(self.features.greedy(s, &self.w).map_err(|e| num(None, e))?.1)
    }

    /// w = M̂ᵀθ̂.
    fn refresh_w(&mut self) {
        let theta = self.theta.mean();
        match &self.sr {
            SrFilter::Structured(f) => {
                let m = f.mean();
                for (j, wj) in self.w.iter_mut().enumerate() {
                    *wj = m.col_as_slice(j).iter().zip(theta).map(|(a, b)| a * b).sum();
                }
            }
            SrFilter::Dense(f) => {
                let m = f.mean_matrix();
                for (j, wj) in self.w.iter_mut().enumerate() {
                    *wj = m.col_as_slice(j).iter().zip(theta).map(|(a, b)| a * b).sum();
                }
            }
            SrFilter::Instrumental(f, _) => f.transpose_times(theta, &mut self.w),
        }
    }

    fn greedy(&self, s: &[f64], w: &[f64]) -> Result<usize, LearnerError> {
        Ok(self.features.greedy(s, w).map_err(|e| num(None, e))?.0)
    }

    /// One SR filter step on φ = M g + n with φ(s,a) in `self.phi` and g in `self.g`
    /// (Alg. 2 l.13; φ(s,a) is also the instrument of the instrumental estimator). Returns ‖φ − M⁻g‖².
    fn sr_update(&mut self) -> Result<f64, LearnerError> {
        let (p, phi, g) = (&self.params, &self.phi, &self.g);
        match &mut self.sr {
            SrFilter::Structured(f) => {
                f.predict(p.sr_transition, &ProcessNoise::Isotropic(p.q_m)).map_err(|e| num(None, e))?;
                match &mut self.sr_bank {
                    Some(bank) => Ok(bank.update(f, g, phi).map_err(|e| num(None, e))?.innovation_sq_norm),
                    None => {
                        Ok(f.update(g, phi, p.r_m, p.covariance_form).map_err(|e| num(None, e))?.innovation_sq_norm)
                    }
                }
            }
            SrFilter::Dense(f) => {
                let l = phi.len();
                let q = Mat::from_fn(l, l, |i, j| if i == j { p.q_m } else { 0.0 });
                f.predict(p.sr_transition, &q).map_err(|e| num(None, e))?;
                let up = f.update(g, phi, p.r_m, p.covariance_form).map_err(|e| num(None, e))?;
                Ok(up.innovation.iter().map(|x| x * x).sum())
            }
            SrFilter::Instrumental(f, r) => {
                f.predict(p.sr_transition, p.q_m).map_err(|e| num(None, e))?;
                Ok(f.update(phi, g, phi, *r).map_err(|e| num(None, e))?.innovation_sq_norm)
            }
        }
    }

    /// g = φ(s,a) − γ φ(s',a') into `self.g` (φ(s,a) when `cut`), with φ(s,a) in `self.phi`.
    fn td_feature(
        &mut self,
        s: &[f64],
        a: usize,
        s_next: &[f64],
        a_next: usize,
        cut: bool,
    ) -> Result<(), LearnerError> {
        self.features.dense_into(s, a, &mut self.phi).map_err(|e| num(None, e))?;
        self.g.copy_from_slice(&self.phi);
        if !cut {
            self.features.sparse(s_next, a_next).map_err(|e| num(None, e))?.add_to(-self.params.gamma, &mut self.g);
        }
        Ok(())
    }

    /// Exact Var[Q(s,a)] (algorithms.md §1) for the structured filter.
    fn q_variance(&mut self, s: &[f64], a: usize) -> Result<f64, LearnerError> {
        self.features.dense_into(s, a, &mut self.phi).map_err(|e| num(None, e))?;
        Ok(match &self.sr {
            SrFilter::Structured(f) => f.q_variance(self.theta.mean(), self.theta.cov(), &self.phi, &mut self.scratch),
            SrFilter::Dense(_) => self.theta.quadratic_form(&self.phi).map_err(|e| num(None, e))?,
            SrFilter::Instrumental(..) => return Err(no_covariance()),
        })
    }

    fn explore(&mut self, s: &[f64], ctx: ActContext<'_>) -> Result<usize, LearnerError> {
        let agent = ctx.agent;
        let cut_on_done = self.params.terminal == Terminal::Cut;
        match self.params.action_rule {
            // Alg. 2 l.9: argmax ‖g_a‖² with the lookahead of item 1 F (g, not h: item 4)
            ActionRule::Paper => {
                let Some(la) = ctx.lookahead else {
                    return Err(LearnerError::Unsupported(
                        "the paper action rule needs an environment lookahead (ambiguities.md item 1 F)".into(),
                    ));
                };
                let gamma = self.params.gamma;
                for a in 0..self.n_actions {
                    let peek = la.peek(agent, &Action::Discrete(a), &mut self.next_obs)?;
                    let f = &self.features;
                    f.block_into(s, a, &mut self.block_s).map_err(|e| num(None, e))?;
                    self.scores[a] = if cut_on_done && peek.done {
                        self.block_s.iter().map(|v| v * v).sum()
                    } else {
                        let (a_star, _) =
                            f.greedy_into(&self.next_obs, &self.w, &mut self.block_n).map_err(|e| num(None, e))?;
                        td_feature_sq_norm(&self.block_s, a, &self.block_n, a_star, gamma)
                    };
                }
                let (a, tie) = argmax_with_tie(&self.scores);
                self.decisions += 1;
                self.ties += u64::from(tie);
                self.last_tie = Some(tie);
                Ok(a)
            }
            // item 2 P for the SR filter: argmax gᵀS g (φᵀSφ without a lookahead)
            ActionRule::InfoGain => {
                let mut la = ctx.lookahead;
                for a in 0..self.n_actions {
                    match la.as_deref_mut() {
                        Some(l) => {
                            let peek = l.peek(agent, &Action::Discrete(a), &mut self.next_obs)?;
                            let next = self.next_obs.clone();
                            let a_next = self.greedy(&next, &self.w)?;
                            self.td_feature(s, a, &next, a_next, cut_on_done && peek.done)?;
                        }
                        None => {
                            self.features.dense_into(s, a, &mut self.g).map_err(|e| num(None, e))?;
                        }
                    }
                    self.scores[a] = match &self.sr {
                        SrFilter::Structured(f) => f.row_cov().quadratic_form(&self.g),
                        SrFilter::Dense(_) => self.g.iter().map(|x| x * x).sum(),
                        SrFilter::Instrumental(..) => return Err(no_covariance()),
                    };
                }
                Ok(argmax_with_tie(&self.scores).0)
            }
            // item 1 P: Q̂ + β_t sqrt(Var[Q]) with the exact variance
            ActionRule::Ucb { .. } => {
                let beta_t = self.params.action_rule.ucb_beta(self.train_steps);
                for a in 0..self.n_actions {
                    let var = self.q_variance(s, a)?;
                    let q: f64 = self.phi.iter().zip(&self.w).map(|(x, w)| x * w).sum();
                    self.scores[a] = q + beta_t * var.max(0.0).sqrt();
                }
                Ok(argmax_with_tie(&self.scores).0)
            }
            // θ̃ ~ N(θ̂, P_θ), M at its mean
            ActionRule::Thompson => {
                let llt = self.theta.cov().llt(Side::Lower).map_err(|_| {
                    num(Some(agent), makrl_kalman::KalmanError::NotPositiveDefinite { what: "P_θ (Thompson draw)" })
                })?;
                let lf = llt.L();
                let n = self.w.len();
                let z: Vec<f64> = (0..n).map(|_| standard_normal(&mut self.rng)).collect();
                let mut theta = self.theta.mean().to_vec();
                for j in 0..n {
                    for i in j..n {
                        theta[i] += lf[(i, j)] * z[j];
                    }
                }
                let m = self.sr_mean();
                let w: Vec<f64> =
                    (0..n).map(|j| m.col_as_slice(j).iter().zip(&theta).map(|(a, b)| a * b).sum()).collect();
                self.greedy(s, &w)
            }
            ActionRule::EpsilonGreedy { .. } => {
                let eps = self.params.action_rule.epsilon(self.train_steps);
                if self.rng.random::<f64>() < eps {
                    Ok(self.rng.random_range(0..self.n_actions))
                } else {
                    self.greedy(s, &self.w)
                }
            }
        }
    }
}

impl AgentLearner for MakSr {
    fn act(&mut self, observation: &[f64], mode: Mode, ctx: ActContext<'_>) -> Result<Action, LearnerError> {
        let a = match mode {
            // greedy test policy argmax θᵀMφ (item 5)
            Mode::Test => {
                // diagnostics: test episodes do not learn, so the visit is recorded here
                self.alive.visit(&self.features, observation).map_err(|e| num(None, e))?;
                self.greedy(observation, &self.w)?
            }
            Mode::Train => self.explore(observation, ctx)?,
        };
        Ok(Action::Discrete(a))
    }

    fn begin_episode(&mut self, _mode: Mode) {
        self.pending = None;
        self.alive.reset();
    }

    fn learn(&mut self, t: &AgentTransition<'_>, diag: &mut StepDiagnostics) -> Result<(), LearnerError> {
        let agent = Some(t.agent);
        let Action::Discrete(a) = t.action else {
            return Err(LearnerError::InvalidAction { reason: "MAK-SR takes discrete actions".into() });
        };
        if a >= self.n_actions {
            return Err(LearnerError::InvalidAction { reason: format!("action {a} is not below {}", self.n_actions) });
        }
        let (s, s_next, r) = (t.observation, t.next_observation, t.reward);
        if !r.is_finite() {
            return Err(LearnerError::NonFinite { agent, what: "reward".into() });
        }
        let cut = t.terminal && self.params.terminal == Terminal::Cut;
        let gamma = self.params.gamma;
        let l = self.w.len() as f64;

        // diagnostics: the RBFs alive at the visited states, before this step moves them
        self.alive.visit(&self.features, s).map_err(|e| num(agent, e))?;
        if t.episode_end {
            self.alive.visit(&self.features, s_next).map_err(|e| num(agent, e))?;
        }
        // Alg. 2 l.11: φ(s,a) (its block kept for g below); the a-priori predictions for the
        // diagnostics; the greedy next action and its block φ(s', a*)
        let bl = self.block_s.len();
        self.features.dense_into(s, a, &mut self.phi).map_err(|e| num(agent, e))?;
        self.block_s.copy_from_slice(&self.phi[a * bl..(a + 1) * bl]);
        let r_pred: f64 = self.phi.iter().zip(self.theta.mean()).map(|(x, t)| x * t).sum();
        let q_sa: f64 = self.phi.iter().zip(&self.w).map(|(x, w)| x * w).sum();
        let (a_greedy, q_greedy) =
            self.features.greedy_into(s_next, &self.w, &mut self.block_n).map_err(|e| num(agent, e))?;
        let q_next = if cut { 0.0 } else { q_greedy };

        // Alg. 2 l.12: reward weights by MMAE on r = φ(s,a)ᵀθ + v
        self.theta.predict_identity(&ProcessNoise::Isotropic(self.params.q_theta)).map_err(|e| num(agent, e))?;
        self.reward_bank.update(&mut self.theta, &self.phi, r).map_err(|e| num(agent, e))?;

        // Alg. 2 l.13: the SR filter on φ = M g + n (Eq. 11, Kronecker, SSpace)
        let mut sr_err = None;
        // g = φ(s,a) − γ φ(s', a*) from the two blocks in hand (φ(s,a) when cut)
        let greedy_target = |this: &mut Self| {
            this.phi.fill(0.0);
            this.phi[a * bl..(a + 1) * bl].copy_from_slice(&this.block_s);
            this.g.copy_from_slice(&this.phi);
            if !cut {
                for (x, b) in this.g[a_greedy * bl..(a_greedy + 1) * bl].iter_mut().zip(&this.block_n) {
                    *x -= gamma * b;
                }
            }
        };
        match self.params.sr_target {
            SrTarget::Greedy => {
                greedy_target(self);
                sr_err = Some(self.sr_update()?);
            }
            SrTarget::NextActionTaken => {
                // the previous step's update, now that its next action a is known (item 8 F):
                // g = φ(s⁻, a⁻) − γ φ(s, a), φ(s, a) from this step's block
                if let Some((s_prev, a_prev)) = self.pending.take() {
                    self.features.dense_into(&s_prev, a_prev, &mut self.phi).map_err(|e| num(agent, e))?;
                    self.g.copy_from_slice(&self.phi);
                    for (x, b) in self.g[a * bl..(a + 1) * bl].iter_mut().zip(&self.block_s) {
                        *x -= gamma * b;
                    }
                    sr_err = Some(self.sr_update()?);
                }
                if t.episode_end || cut {
                    // no next action will come: bootstrap with the greedy one (or cut)
                    greedy_target(self);
                    sr_err = Some(self.sr_update()?);
                } else {
                    self.pending = Some((s.to_vec(), a));
                }
            }
        }
        self.refresh_w();

        // Alg. 2 l.14: RGD on the reward loss Eq. 30
        // (φ(s,a) is the block in hand: the features have not changed since it was evaluated)
        let theta = self.theta.mean();
        let e = self.block_s.iter().zip(&theta[a * bl..(a + 1) * bl]).map(|(x, t)| x * t).sum::<f64>() - r;
        let terms = [GradTerm { x: s, action: a, coef: e }];
        rgd_step(&mut self.features, &terms, theta, e + r, e, &self.params.rgd);
        self.train_steps += 1;

        let reward_err = (r_pred - r).powi(2);
        diag.reward_prediction_sq_error = Some(reward_err);
        diag.loss = Some(reward_err);
        diag.sr_feature_sq_error = sr_err.map(|e2| e2 / l);
        diag.td_sq_error = Some((r + if cut { 0.0 } else { gamma * q_next } - q_sa).powi(2));
        diag.action_tie = self.last_tie.take();
        Ok(())
    }

    fn feature_usage(&self) -> Option<FeatureUsage> {
        let (alive, total) = self.alive.usage();
        Some(FeatureUsage { alive, total })
    }

    fn mmae_weights(&self) -> Option<&[f64]> {
        Some(self.reward_bank.weights())
    }

    fn memory_bytes(&self) -> usize {
        let l = self.w.len();
        let sr = match &self.sr {
            SrFilter::Structured(f) => f.memory_bytes(),
            SrFilter::Dense(_) => (l * l) * (l * l) * 8 + l * l * 8,
            SrFilter::Instrumental(f, _) => f.memory_bytes(),
        };
        self.features.memory_bytes() + (l * l + l) * 8 + sr + 7 * l * 8
    }
}
