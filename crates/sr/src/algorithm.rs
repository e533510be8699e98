//! The MAK-SR learner, written to be read beside Algorithm 2.
//!
//! [`MakSr::learn`] is Alg. 2 l.11–14, one call per numbered line; the value model,
//! Q(s, a) = θ̂ᵀM̂φ(s, a) = wᵀφ(s, a) with the reward weights' posterior and the successor
//! matrix's estimate, is [`SuccessorQ`], which is also what the action rules of
//! [`makrl_core::Explorer`] query (Alg. 2 l.9).

use makrl_core::{
    ActContext, Action, AgentLearner, AgentTransition, Explorer, FeatureUsage, LearnerError, MakrlRng, Mode, Purpose,
    SeedTree, StepDiagnostics, Terminal, ValueModel, discrete_action, standard_normal,
};
use makrl_kalman::faer::Mat;
use makrl_kalman::{DenseSrReference, Gaussian, InstrumentalSr, KalmanError, MatrixNormal, ProcessNoise, SandwichMeat};
use makrl_mmae::{Implementation, NoiseEstimate, ScalarBank, SrMergedBank};
use makrl_rbf::{
    AliveTracker, BlockCache, BlockFeatures, FeatureKind, FeatureMap, GradTerm, Slice, TdBlocks, TorsoTrainer, rgd_step,
};

use crate::{M0, MakSrParams, SrError, SrEstimator, SrTarget};

mod refit;
pub use refit::{
    HEAD_REFIT_DIAGNOSTIC, HEAD_REFIT_FAILED_DIAGNOSTIC, TORSO_STEP_SKIPPED_DIAGNOSTIC, TORSO_TD_LOSS_DIAGNOSTIC,
};

/// Which Kalman filter holds M: the exact structured one, or the dense reference (tests only).
/// The instrumental estimator ([`SrEstimator::Instrumental`]) has one form and needs `Structured`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum SrBackend {
    /// The Kronecker-structured filter, O(L²) per step (algorithms.md §1).
    Structured,
    /// The dense filter over vec(M), O(L⁶) per step; for checking the structured one at small L.
    Dense,
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
enum SrFilter {
    Structured(MatrixNormal),
    Dense(Box<DenseSrReference>),
    /// the filter and its fixed noise r
    Instrumental(InstrumentalSr, f64),
    /// the instrumental filter, its noise r and forgetting β, and the meat of w's sandwich
    /// posterior (SrEstimator::Posterior)
    Posterior(InstrumentalSr, f64, f64, Box<SandwichMeat>),
}

impl SrFilter {
    /// The mean successor matrix M̂ (L×L).
    fn mean(&self) -> Mat<f64> {
        match self {
            SrFilter::Structured(f) => f.mean().clone(),
            SrFilter::Dense(f) => f.mean_matrix(),
            SrFilter::Instrumental(f, _) | SrFilter::Posterior(f, ..) => f.mean().clone(),
        }
    }

    /// out = Mᵀθ (w for the given reward weights).
    fn transpose_times(&self, theta: &[f64], out: &mut [f64]) {
        match self {
            SrFilter::Structured(f) => transpose_times(f.mean(), theta, out),
            SrFilter::Dense(f) => transpose_times(&f.mean_matrix(), theta, out),
            SrFilter::Instrumental(f, _) | SrFilter::Posterior(f, ..) => f.transpose_times(theta, out),
        }
    }
}

/// UCB and info-gain asked of the instrumental SR estimator (`check()` refuses the pair).
fn no_covariance() -> LearnerError {
    LearnerError::Unsupported("this action rule needs the Kalman SR filter's covariance".into())
}

fn num(e: impl std::error::Error + Send + Sync + 'static) -> LearnerError {
    LearnerError::numerical(None, e)
}

/// An instrumental step's result: applied (its ‖φ − M⁻g‖²), or skipped for a non-positive
/// denominator and counted in `diag` ([`makrl_kalman::SKIPPED_STEP_DIAGNOSTIC`]).
fn counted_skip(
    step: Result<makrl_kalman::IvSrUpdate, KalmanError>,
    diag: &mut StepDiagnostics,
) -> Result<Option<f64>, LearnerError> {
    match step {
        Ok(up) => Ok(Some(up.innovation_sq_norm)),
        Err(KalmanError::NonPositiveInnovationVariance { .. }) => {
            diag.named.set(makrl_kalman::SKIPPED_STEP_DIAGNOSTIC, 1.0);
            Ok(None)
        }
        Err(e) => Err(num(e)),
    }
}

/// out_j = Σ_i M_ij θ_i: w = Mᵀθ column by column.
fn transpose_times(m: &Mat<f64>, theta: &[f64], out: &mut [f64]) {
    for (j, wj) in out.iter_mut().enumerate() {
        *wj = m.col_as_slice(j).iter().zip(theta).map(|(a, b)| a * b).sum();
    }
}

/// Q(s, a) = θ̂ᵀM̂φ(s, a) = wᵀφ(s, a) (Eq. Q_estimation): the reward weights' posterior
/// N(θ̂, P_θ), the successor matrix's estimate and w = M̂ᵀθ̂, with the feature views an
/// update needs.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SuccessorQ {
    features: FeatureMap,
    /// reward weights θ, P_θ (Alg. 2 l.2)
    theta: Gaussian,
    /// the successor matrix M (Alg. 2 l.2, l.8)
    sr: SrFilter,
    /// w = Mᵀθ, so that Q(s,a) = wᵀφ(s,a) costs O(N_b)
    w: Vec<f64>,
    gamma: f64,
    terminal: Terminal,
    /// φ(s, ·) at the state of the last decision that scored every action, reused by the
    /// update at that state; not saved with the agent (an empty cache only costs one
    /// evaluation), stale once the RBFs change
    #[serde(skip)]
    decision: BlockCache,
    /// the two non-zero blocks of g = φ(s, a) − γφ(s', a*)
    pair: TdBlocks,
    /// the same for the SARSA target of the previous step (item 8 F)
    previous: TdBlocks,
    /// dense φ(s, a) and g
    phi: Vec<f64>,
    g: Vec<f64>,
    scratch: Vec<f64>,
    /// a posterior draw (of θ, or of w with the posterior estimator; per step for Thompson,
    /// per episode for posterior sampling), its w and its standard normals
    draw: Vec<f64>,
    draw_w: Vec<f64>,
    normals: Vec<f64>,
}

impl SuccessorQ {
    /// The feature map.
    pub fn features(&self) -> &FeatureMap {
        &self.features
    }

    /// θ̂ and P_θ.
    pub fn theta(&self) -> &Gaussian {
        &self.theta
    }

    /// The mean successor matrix M̂ (L×L).
    pub fn sr_mean(&self) -> Mat<f64> {
        self.sr.mean()
    }

    /// Q(s,a) = θ̂ᵀM̂φ(s,a).
    pub fn q_value(&self, s: &[f64], a: usize) -> Result<f64, LearnerError> {
        Ok(self.features.sparse(s, a).map_err(num)?.dot(&self.w))
    }

    /// (argmax_a Q(s,a), max_a Q(s,a)), lowest index on ties.
    pub fn greedy_value(&self, s: &[f64]) -> Result<(usize, f64), LearnerError> {
        self.features.greedy(s, &self.w).map_err(num)
    }

    /// w = M̂ᵀθ̂.
    fn refresh_w(&mut self) {
        self.sr.transpose_times(self.theta.mean(), &mut self.w);
    }

    /// Exact Var[Q(s,a)] (algorithms.md §1), with φ(s, a) dense in `self.phi`.
    fn q_variance(&mut self, s: &[f64], a: usize) -> Result<f64, LearnerError> {
        self.features.dense_into(s, a, &mut self.phi).map_err(num)?;
        Ok(match &mut self.sr {
            SrFilter::Structured(f) => f.q_variance(self.theta.mean(), self.theta.cov(), &self.phi, &mut self.scratch),
            SrFilter::Dense(_) => self.theta.quadratic_form(&self.phi).map_err(num)?,
            SrFilter::Posterior(f, _, _, meat) => meat.variance(f.gain_matrix(), &self.phi),
            SrFilter::Instrumental(..) => return Err(no_covariance()),
        })
    }

    /// Alg. 2 l.11: φ(s, a) dense in `self.phi` and as the current block, and the greedy next
    /// action a* = argmax_a' wᵀφ(s', a') with its block; returns (a*, Q(s', a*)).
    fn load_transition(&mut self, s: &[f64], a: usize, s_next: &[f64]) -> Result<(usize, f64), LearnerError> {
        self.pair.set_current(&self.features, Some(&self.decision), s, a).map_err(num)?;
        self.pair.write_current(&mut self.phi);
        self.pair.set_greedy_next(&self.features, s_next, &self.w).map_err(num)
    }

    /// φ(s, a) and g = φ(s, a) − γφ(s', a*) dense into `self.phi`, `self.g` (g = φ(s, a) when
    /// `cut`), from the blocks in hand.
    fn write_greedy_target(&mut self, cut: bool) {
        self.pair.write_current(&mut self.phi);
        if cut {
            self.g.copy_from_slice(&self.phi);
        } else {
            self.pair.write_difference(self.gamma, &mut self.g);
        }
    }
}

impl ValueModel for SuccessorQ {
    /// argmax_a wᵀφ(s, a) through the decision cache (the update at s reuses its blocks).
    fn greedy(&mut self, s: &[f64]) -> Result<usize, LearnerError> {
        self.decision.hold(&self.features, s).map_err(num)?;
        Ok(self.decision.greedy(&self.w))
    }

    fn q_values(&mut self, s: &[f64], q: &mut [f64]) -> Result<(), LearnerError> {
        self.features.all_q(s, &self.w, q).map_err(num)
    }

    /// ‖g_a‖² (Alg. 2 l.9 with the lookahead of item 1 F; g, not h: item 4).
    fn td_feature_sq_norm(&mut self, s: &[f64], a: usize, next: &[f64], cut: bool) -> Result<f64, LearnerError> {
        self.pair.set_current_held(&self.features, &mut self.decision, s, a).map_err(num)?;
        if cut {
            return Ok(self.pair.current().iter().map(|v| v * v).sum());
        }
        self.pair.set_greedy_next(&self.features, next, &self.w).map_err(num)?;
        Ok(self.pair.sq_norm(self.gamma))
    }

    fn cuts_bootstrap_at_done(&self) -> bool {
        self.terminal == Terminal::Cut
    }

    /// Q̂ = wᵀφ and the exact Var(Q(s, a)) of the structured filter.
    fn q_values_and_variances(&mut self, s: &[f64], q: &mut [f64], variance: &mut [f64]) -> Result<(), LearnerError> {
        for a in 0..q.len() {
            variance[a] = self.q_variance(s, a)?;
            q[a] = self.phi.iter().zip(&self.w).map(|(x, w)| x * w).sum();
        }
        Ok(())
    }

    /// gᵀSg for the SR filter's row covariance S (item 2 P), φᵀSφ without a lookahead.
    fn information_gain(&mut self, s: &[f64], a: usize, next: Option<(&[f64], bool)>) -> Result<f64, LearnerError> {
        match next {
            Some((next, cut)) => {
                self.pair.set_current_held(&self.features, &mut self.decision, s, a).map_err(num)?;
                self.pair.set_greedy_next(&self.features, next, &self.w).map_err(num)?;
                self.write_greedy_target(cut);
            }
            None => self.features.dense_into(s, a, &mut self.g).map_err(num)?,
        }
        Ok(match &mut self.sr {
            SrFilter::Structured(f) => f.row_cov().quadratic_form(&self.g),
            SrFilter::Dense(_) => self.g.iter().map(|x| x * x).sum(),
            // the information in a TD measurement of w: gᵀΣ_w g
            SrFilter::Posterior(f, _, _, meat) => meat.variance(f.gain_matrix(), &self.g),
            SrFilter::Instrumental(..) => return Err(no_covariance()),
        })
    }

    /// A posterior draw, then greedy under it.
    fn greedy_under_posterior_draw(&mut self, s: &[f64], rng: &mut MakrlRng) -> Result<usize, LearnerError> {
        self.redraw_episode_weights(1.0, rng)?;
        self.greedy_under_episode_draw(s)
    }

    /// w̃ ~ N(w, scale² Σ_w) with the posterior estimator; otherwise θ̃ ~ N(θ̂, scale² P_θ) with
    /// M at its mean and w̃ = M̂ᵀθ̃.
    fn redraw_episode_weights(&mut self, scale: f64, rng: &mut MakrlRng) -> Result<(), LearnerError> {
        self.normals.iter_mut().for_each(|z| *z = scale * standard_normal(rng));
        match &mut self.sr {
            SrFilter::Posterior(f, _, _, meat) => {
                meat.draw_into(f.gain_matrix(), &self.w, &self.normals, 1.0, &mut self.draw_w).map_err(num)
            }
            _ => {
                self.theta.draw_into(&self.normals, &mut self.draw).map_err(num)?;
                self.sr.transpose_times(&self.draw, &mut self.draw_w);
                Ok(())
            }
        }
    }

    /// argmax_a w̃ᵀφ(s, a).
    fn greedy_under_episode_draw(&mut self, s: &[f64]) -> Result<usize, LearnerError> {
        self.decision.hold(&self.features, s).map_err(num)?;
        Ok(self.decision.greedy(&self.draw_w))
    }
}

/// One agent's MAK-SR learner.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct MakSr {
    params: MakSrParams,
    n_actions: usize,
    /// Q = θᵀMφ with θ's posterior and M's estimate.
    q: SuccessorQ,
    reward_bank: ScalarBank,
    sr_bank: Option<SrMergedBank>,
    /// The noise level of w's posterior (posterior estimator only).
    noise: Option<NoiseEstimate>,
    /// item 8 F: the step whose SR update waits for the next action
    pending: Option<(Vec<f64>, usize)>,
    /// The training-action rule and its random stream (Alg. 2 l.9).
    explorer: Explorer,
    train_steps: u64,
    /// which RBFs were alive at the states visited since the episode began (diagnostics)
    alive: AliveTracker,
    /// the online torso, its target and replay, with torso features
    #[serde(default, skip_serializing_if = "Option::is_none")]
    trainer: Option<TorsoTrainer>,
}

impl MakSr {
    /// A learner for `n_actions` discrete actions on `obs_dim`-dimensional observations. A
    /// Fourier basis reads the observation as consecutive 2-D vectors, the first the own
    /// velocity ([`makrl_rbf::FourierConfig::consecutive_slices`]); [`MakSr::with_layout`]
    /// says otherwise.
    pub fn new(params: MakSrParams, n_actions: usize, obs_dim: usize, seed: SeedTree) -> Result<Self, SrError> {
        Self::with_backend(params, n_actions, obs_dim, seed, SrBackend::Structured)
    }

    /// As [`MakSr::new`], with the observation's slices for a Fourier basis (RBF features do
    /// not read them).
    pub fn with_layout(
        params: MakSrParams,
        n_actions: usize,
        obs_dim: usize,
        slices: &[Slice],
        seed: SeedTree,
    ) -> Result<Self, SrError> {
        let features = params.features.build(
            &params.rbf,
            n_actions,
            obs_dim,
            Some(slices),
            &mut seed.purpose(Purpose::Init).rng(),
        )?;
        Self::with_features_and_backend(params, features, seed, SrBackend::Structured)
    }

    /// As [`MakSr::new`] with the choice of SR filter.
    pub fn with_backend(
        params: MakSrParams,
        n_actions: usize,
        obs_dim: usize,
        seed: SeedTree,
        backend: SrBackend,
    ) -> Result<Self, SrError> {
        let features =
            params.features.build(&params.rbf, n_actions, obs_dim, None, &mut seed.purpose(Purpose::Init).rng())?;
        Self::with_features_and_backend(params, features, seed, backend)
    }

    /// A learner on a feature map built elsewhere (e.g. centres from data, item 16 P), of the
    /// kind `params.features` names; `params.rbf` is then ignored.
    pub fn with_features(
        params: MakSrParams,
        features: impl Into<FeatureMap>,
        seed: SeedTree,
    ) -> Result<Self, SrError> {
        Self::with_features_and_backend(params, features, seed, SrBackend::Structured)
    }

    /// As [`MakSr::with_features`] with the choice of SR filter.
    pub fn with_features_and_backend(
        params: MakSrParams,
        features: impl Into<FeatureMap>,
        seed: SeedTree,
        backend: SrBackend,
    ) -> Result<Self, SrError> {
        let features = features.into();
        params.features.check_map(&features)?;
        let (n_actions, obs_dim, l) = (features.n_actions(), features.obs_dim(), features.len());
        // Alg. 2 l.2: θ₀, P_θ,0, m₀, P_M,0
        let mut theta = Gaussian::isotropic(l, params.p0);
        params.theta0.initialise(theta.mean_mut(), params.p0, &seed);
        let m_diag = match params.m0 {
            M0::Zero => 0.0,
            M0::Identity => 1.0,
        };
        let param = |field, message: &str| SrError::Param(makrl_core::ParamError::new("MAK-SR", field, message));
        let sr = match (backend, params.estimator) {
            (SrBackend::Structured, SrEstimator::Instrumental { r }) => {
                SrFilter::Instrumental(InstrumentalSr::isotropic(l, m_diag, params.p_m0), r)
            }
            (SrBackend::Structured, SrEstimator::Posterior { r, forgetting, .. }) => {
                // the fields are public, so a hand-built or saved parameter set may not have
                // been through `check()`
                if let Some((field, message)) = params.posterior_conflict() {
                    return Err(param(field, message));
                }
                SrFilter::Posterior(
                    InstrumentalSr::isotropic(l, m_diag, params.p_m0),
                    r,
                    forgetting,
                    Box::new(SandwichMeat::prior(l, params.p_m0)),
                )
            }
            (SrBackend::Dense, SrEstimator::Instrumental { .. } | SrEstimator::Posterior { .. }) => {
                return Err(param(
                    "estimator",
                    "the dense reference backend is a Kalman filter; the instrumental estimator has one form",
                ));
            }
            (SrBackend::Structured, SrEstimator::Kalman) => {
                SrFilter::Structured(MatrixNormal::isotropic(l, m_diag, params.p_m0))
            }
            (SrBackend::Dense, SrEstimator::Kalman) => {
                if params.sr_bank.is_some() {
                    return Err(param("sr_bank", "the dense reference backend runs a single SR filter"));
                }
                let m0 = Mat::from_fn(l, l, |i, j| if i == j { m_diag } else { 0.0 });
                let s0 = Mat::from_fn(l, l, |i, j| if i == j { params.p_m0 } else { 0.0 });
                SrFilter::Dense(Box::new(DenseSrReference::new(&m0, &s0)?))
            }
        };
        let reward_bank = ScalarBank::new(params.r_candidates.clone(), params.weight_rule, Implementation::Collapsed)?;
        let noise = match params.estimator {
            SrEstimator::Posterior { noise, .. } => {
                Some(NoiseEstimate::new(noise, &params.r_candidates, params.weight_rule)?)
            }
            _ => None,
        };
        let sr_bank = match &params.sr_bank {
            Some(c) => Some(SrMergedBank::new(c.clone(), params.weight_rule)?),
            None => None,
        };
        let draws = matches!(
            params.action_rule,
            makrl_core::ActionRule::Thompson | makrl_core::ActionRule::PosteriorSampling { .. }
        );
        let trainer = match (&params.features, features.torso()) {
            (FeatureKind::Torso(cfg), Some(head)) => {
                Some(TorsoTrainer::new(cfg, head, seed.purpose(Purpose::Replay).rng())?)
            }
            _ => None,
        };
        let mut q = SuccessorQ {
            decision: BlockCache::new(&features),
            pair: TdBlocks::new(&features),
            previous: TdBlocks::new(&features),
            phi: vec![0.0; l],
            g: vec![0.0; l],
            scratch: vec![0.0; l],
            draw: vec![0.0; if draws { l } else { 0 }],
            draw_w: vec![0.0; if draws { l } else { 0 }],
            normals: vec![0.0; if draws { l } else { 0 }],
            w: vec![0.0; l],
            gamma: params.gamma,
            terminal: params.terminal,
            theta,
            sr,
            features,
        };
        q.refresh_w();
        Ok(Self {
            explorer: Explorer::new(params.action_rule, n_actions, obs_dim, seed.purpose(Purpose::Exploration).rng()),
            alive: AliveTracker::new(&q.features, FeatureUsage::ALIVE_THRESHOLD),
            params,
            n_actions,
            q,
            reward_bank,
            sr_bank,
            noise,
            pending: None,
            train_steps: 0,
            trainer,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &MakSrParams {
        &self.params
    }

    /// θ̂ and P_θ.
    pub fn theta(&self) -> &Gaussian {
        &self.q.theta
    }

    /// The feature map.
    pub fn features(&self) -> &FeatureMap {
        &self.q.features
    }

    /// The value model Q = θᵀMφ.
    pub fn q_function(&self) -> &SuccessorQ {
        &self.q
    }

    /// The mean successor matrix M̂ (L×L).
    pub fn sr_mean(&self) -> Mat<f64> {
        self.q.sr_mean()
    }

    /// θ̂, P_θ and M̂ (and the gain matrix of the instrumental estimator) are finite, and P_θ is
    /// symmetric with a non-negative diagonal.
    pub fn validate(&self) -> Result<(), LearnerError> {
        self.q.theta.validate().map_err(num)?;
        let finite = match &self.q.sr {
            SrFilter::Structured(f) => makrl_kalman::kernels::mat_all_finite(f.mean()),
            SrFilter::Dense(f) => makrl_kalman::kernels::mat_all_finite(&f.mean_matrix()),
            SrFilter::Instrumental(f, _) => return f.validate().map_err(num),
            SrFilter::Posterior(f, _, _, meat) => return f.validate().and_then(|()| meat.validate()).map_err(num),
        };
        if finite { Ok(()) } else { Err(LearnerError::NonFinite { agent: None, what: "successor matrix M".into() }) }
    }

    /// (training decisions, ties of the paper rule among them) (item 2 F).
    pub fn tie_count(&self) -> (u64, u64) {
        self.explorer.tie_count()
    }

    /// Q(s,a) = θ̂ᵀ M̂ φ(s,a) (Eq. Q_estimation).
    pub fn q_value(&self, s: &[f64], a: usize) -> Result<f64, LearnerError> {
        self.q.q_value(s, a)
    }

    /// argmax_a Q(s,a) (lowest index on ties): the test-phase action.
    pub fn greedy_action(&self, s: &[f64]) -> Result<usize, LearnerError> {
        Ok(self.q.greedy_value(s)?.0)
    }

    /// max_a Q(s,a).
    pub fn value(&self, s: &[f64]) -> Result<f64, LearnerError> {
        Ok(self.q.greedy_value(s)?.1)
    }

    /// Alg. 2 l.12: the reward weights by MMAE on r = φ(s,a)ᵀθ + v (θ⁻ = θ, P⁻ = P + Q_θ).
    fn update_reward_weights(&mut self, r: f64) -> Result<(), LearnerError> {
        let q = &mut self.q;
        q.theta.predict_identity(&ProcessNoise::Isotropic(self.params.q_theta)).map_err(num)?;
        self.reward_bank.update(&mut q.theta, &q.phi, r).map_err(num)?;
        Ok(())
    }

    /// Alg. 2 l.13 (Eq. 11, Kronecker, SSpace): one SR filter step on φ = M g + n with φ(s,a)
    /// in `q.phi` and g in `q.g` (φ(s,a) is also the instrument of the instrumental estimator).
    /// Returns ‖φ − M⁻g‖², or `None` for an instrumental step skipped (and counted in `diag`)
    /// for a non-positive denominator r + gᵀPz, and whether w = M̂ᵀθ̂ is current: an
    /// instrumental step that is taken also writes w (the updated M̂ and θ̂) in the same pass
    /// over M̂.
    fn update_successor_matrix(&mut self, diag: &mut StepDiagnostics) -> Result<(Option<f64>, bool), LearnerError> {
        let SuccessorQ { phi, g, theta, w, sr, .. } = &mut self.q;
        let p = &self.params;
        let mut fused = |f: &mut InstrumentalSr, r: f64| {
            let step = f.update_and_transpose_times(phi, g, phi, r, theta.mean(), w);
            let w_current = step.is_ok();
            Ok((counted_skip(step, diag)?, w_current))
        };
        let kalman = |sr_err: f64| Ok((Some(sr_err), false));
        match sr {
            SrFilter::Structured(f) => {
                f.predict(p.sr_transition, &ProcessNoise::Isotropic(p.q_m)).map_err(num)?;
                match &mut self.sr_bank {
                    Some(bank) => kalman(bank.update(f, g, phi).map_err(num)?.innovation_sq_norm),
                    None => kalman(f.update(g, phi, p.r_m, p.covariance_form).map_err(num)?.innovation_sq_norm),
                }
            }
            SrFilter::Dense(f) => {
                let l = phi.len();
                let q = Mat::from_fn(l, l, |i, j| if i == j { p.q_m } else { 0.0 });
                f.predict(p.sr_transition, &q).map_err(num)?;
                let up = f.update(g, phi, p.r_m, p.covariance_form).map_err(num)?;
                kalman(up.innovation.iter().map(|x| x * x).sum())
            }
            SrFilter::Instrumental(f, r) => {
                f.predict(p.sr_transition, p.q_m).map_err(num)?;
                fused(f, *r)
            }
            SrFilter::Posterior(f, r, forgetting, _) => {
                f.predict(p.sr_transition, 0.0).map_err(num)?;
                f.forget(*forgetting).map_err(num)?;
                fused(f, *r)
            }
        }
    }

    /// The meat of w's posterior: forget (β), then, if the SR step added its datum to A
    /// (`added`; a skipped step adds nothing here and is not shown to the noise estimate),
    /// C += (v̂²/r²) φ φᵀ with v̂² the noise estimate at the a-priori TD error
    /// e = r − (φ(s,a) − γ'φ(s',a*))ᵀw of the reward, the innovation of w's TD measurement (e²
    /// for the robust sandwich of makrl_kalman's posterior module; γ' = 0 when cut). A and C
    /// then carry the same data with the same weights, so Σ_w = P C Pᵀ is the batch sandwich.
    fn update_w_meat(&mut self, td_error: f64, added: bool) -> Result<(), LearnerError> {
        let q = &mut self.q;
        if let SrFilter::Posterior(_, r, forgetting, meat) = &mut q.sr {
            meat.forget(*forgetting);
            if !added {
                // a skipped step leaves no trace but the forgetting, in the noise estimate too
                // (as in MAK-TD's LstdPosterior)
                return Ok(());
            }
            let variance = self.noise.as_mut().map_or_else(|| makrl_kalman::robust(td_error), |n| n.variance(td_error));
            q.pair.write_current(&mut q.scratch);
            meat.add(&q.scratch, variance / (*r * *r)).map_err(num)?;
        }
        Ok(())
    }

    /// Alg. 2 l.13 with its target (item 8): the greedy a* now, or the next action taken —
    /// then the previous step's update runs now that its next action a is known, and this
    /// step's waits (at an episode's end it bootstraps with a*, or is cut). Returns the last
    /// update's ‖φ − M⁻g‖², if one ran, and whether it left w = M̂ᵀθ̂ current.
    fn sr_step(
        &mut self,
        s: &[f64],
        a: usize,
        cut: bool,
        episode_end: bool,
        diag: &mut StepDiagnostics,
    ) -> Result<(Option<f64>, bool), LearnerError> {
        let mut last = (None, false);
        if self.params.sr_target == SrTarget::NextActionTaken {
            if let Some((s_prev, a_prev)) = self.pending.take() {
                // g = φ(s⁻, a⁻) − γ φ(s, a), φ(s, a) from this step's block
                let q = &mut self.q;
                q.previous.set_current(&q.features, None, &s_prev, a_prev).map_err(num)?;
                q.previous.set_next_block(q.pair.current(), a);
                q.previous.write_current(&mut q.phi);
                q.previous.write_difference(q.gamma, &mut q.g);
                last = self.update_successor_matrix(diag)?;
            }
            if !(episode_end || cut) {
                self.pending = Some((s.to_vec(), a));
                return Ok(last);
            }
        }
        self.q.write_greedy_target(cut);
        self.update_successor_matrix(diag)
    }

    /// Alg. 2 l.14: RGD on the reward loss Eq. 30, (φ(s,a)ᵀθ − r)², at the updated θ̂ (the
    /// block in hand is current: the features have not changed since it was evaluated); the
    /// decision cache is stale afterwards.
    fn rgd_step(&mut self, s: &[f64], a: usize, r: f64) {
        let q = &mut self.q;
        // a fixed basis has nothing to adapt
        let Some(features) = q.features.rbf_mut() else { return };
        let theta = q.theta.mean();
        let e = q.pair.current_value(theta) - r;
        let terms = [GradTerm { x: s, action: a, coef: e }];
        rgd_step(features, &terms, theta, e + r, e, &self.params.rgd);
        q.decision.invalidate();
    }
}

impl AgentLearner for MakSr {
    fn act(&mut self, observation: &[f64], mode: Mode, ctx: ActContext<'_>) -> Result<Action, LearnerError> {
        // Alg. 2 l.9 in training; the greedy test policy argmax θᵀMφ (item 5)
        let action = self.explorer.act(&mut self.q, observation, mode, ctx, self.train_steps)?;
        if mode == Mode::Test {
            // diagnostics: test episodes do not learn, so the visit is recorded here (from the
            // blocks the greedy decision evaluated)
            self.alive.visit(&self.q.features, Some(&self.q.decision), observation).map_err(num)?;
        }
        Ok(action)
    }

    fn begin_episode(&mut self, mode: Mode) {
        self.pending = None;
        self.alive.reset();
        self.explorer.begin_episode(mode);
    }

    fn learn(&mut self, t: &AgentTransition<'_>, diag: &mut StepDiagnostics) -> Result<(), LearnerError> {
        let (s, s_next) = (t.observation, t.next_observation);
        // with a torso the head learns the reward its replay stores (f32), so that a refit
        // from the replay reproduces it
        let r = if self.trainer.is_some() { f64::from(t.reward as f32) } else { t.reward };
        let a = discrete_action(t, self.n_actions, "MAK-SR")?;
        let agent = |e: LearnerError| e.for_agent(t.agent);
        self.alive
            .visit_step(&self.q.features, Some(&self.q.decision), s, s_next, t.episode_end)
            .map_err(num)
            .map_err(agent)?;
        let cut = t.terminal && self.params.terminal == Terminal::Cut;
        // l.11: φ(s, a), and the greedy next action a* with Q(s', a*)
        let (_, q_greedy) = self.q.load_transition(s, a, s_next).map_err(agent)?;
        // the a-priori predictions, for the diagnostics
        let r_pred: f64 = self.q.phi.iter().zip(self.q.theta.mean()).map(|(x, t)| x * t).sum();
        let q_sa: f64 = self.q.phi.iter().zip(&self.q.w).map(|(x, w)| x * w).sum();
        // l.12: the reward weights
        self.update_reward_weights(r).map_err(agent)?;
        // l.13: the successor matrix, then w = Mᵀθ
        let (sr_err, w_current) = self.sr_step(s, a, cut, t.episode_end, diag).map_err(agent)?;
        if !w_current {
            self.q.refresh_w();
        }
        let td_error = r + if cut { 0.0 } else { self.params.gamma * q_greedy } - q_sa;
        self.update_w_meat(td_error, sr_err.is_some()).map_err(agent)?;
        // l.14: RGD on the RBFs
        self.rgd_step(s, a, r);
        self.train_steps += 1;
        // a torso: store the transition, step the online torso, refit the head when due
        self.torso_step(t, a, r, diag).map_err(agent)?;

        let reward_err = (r_pred - r).powi(2);
        diag.reward_prediction_sq_error = Some(reward_err);
        diag.loss = Some(reward_err);
        if let Some(e2) = sr_err {
            diag.named.set(crate::SR_FEATURE_SQ_ERROR, e2 / self.q.w.len() as f64);
        }
        diag.td_sq_error = Some(td_error * td_error);
        diag.action_tie = self.explorer.take_last_tie();
        Ok(())
    }

    fn feature_usage(&self) -> Option<FeatureUsage> {
        let (alive, total) = self.alive.usage();
        Some(FeatureUsage { alive, total })
    }

    fn named_vector(&self, name: &str) -> Option<&[f64]> {
        (name == makrl_mmae::WEIGHTS_DIAGNOSTIC).then(|| self.reward_bank.weights())
    }

    fn memory_bytes(&self) -> usize {
        let l = self.q.w.len();
        let sr = match &self.q.sr {
            SrFilter::Structured(f) => f.memory_bytes(),
            SrFilter::Dense(_) => (l * l) * (l * l) * 8 + l * l * 8,
            SrFilter::Instrumental(f, _) => f.memory_bytes(),
            SrFilter::Posterior(f, _, _, meat) => f.memory_bytes() + meat.memory_bytes(),
        };
        let draws = self.q.draw.len() + self.q.draw_w.len() + self.q.normals.len();
        self.trainer.as_ref().map_or(0, TorsoTrainer::memory_bytes)
            + self.q.features.memory_bytes()
            + self.q.decision.memory_bytes()
            + (l * l + l) * 8
            + sr
            + (7 * l + draws) * 8
    }
}

/// A decoded SR filter of dimension `l`, against the estimator and r_M bank of `p`: the
/// variant the estimator names (the dense reference only without a bank), its noise r and
/// forgetting β the parameters', every part valid and of dimension L.
fn validate_sr_filter(
    path: &mut makrl_core::FieldPath,
    sr: &SrFilter,
    p: &MakSrParams,
    l: usize,
) -> Result<(), makrl_core::InvalidState> {
    use makrl_core::Validate;
    let wrong = |path: &makrl_core::FieldPath| {
        Err(path.invalid("sr", format!("not the SR filter of the estimator {:?}", p.estimator)))
    };
    match (sr, p.estimator) {
        (SrFilter::Structured(f), SrEstimator::Kalman) => {
            path.at("sr.structured", |path| f.validate_state(path))?;
            path.check_eq("sr.structured (dimension)", f.dim(), l)
        }
        (SrFilter::Dense(f), SrEstimator::Kalman) if p.sr_bank.is_none() => {
            path.at("sr.dense", |path| f.validate_state(path))?;
            path.check_eq("sr.dense (dimension)", f.mean_matrix().nrows(), l)
        }
        (SrFilter::Instrumental(f, r), SrEstimator::Instrumental { r: want }) => {
            path.at("sr.instrumental", |path| f.validate_state(path))?;
            path.check_eq("sr.instrumental (dimension)", f.dim(), l)?;
            if *r != want {
                return Err(path.invalid("sr.instrumental.r", format!("{r}, the parameters say {want}")));
            }
            Ok(())
        }
        (SrFilter::Posterior(f, r, beta, meat), SrEstimator::Posterior { r: want_r, forgetting, .. }) => {
            path.at("sr.posterior", |path| {
                f.validate_state(path)?;
                path.check_eq("(dimension)", f.dim(), l)?;
                path.child("meat", meat)?;
                path.check_eq("meat (dimension)", meat.dim(), l)?;
                if *r != want_r || *beta != forgetting {
                    return Err(path.invalid(
                        "",
                        format!("noise {r} and forgetting {beta}, the parameters say {want_r} and {forgetting}"),
                    ));
                }
                Ok(())
            })
        }
        _ => wrong(path),
    }
}

pub use makrl_kalman::MAX_PROCESS_NOISE;

/// A decoded learner, against its own parameters and its feature map:
///
/// * the parameters pass [`crate::MakSrBuilder::check`], RGD's too (rates at most
///   [`makrl_rbf::MAX_RGD_RATE`]), q_θ, q_M and |sr_transition| at most
///   [`MAX_PROCESS_NOISE`];
/// * the feature map is valid, of the kind the parameters name, and has `n_actions` actions;
///   the L = D·(N_b + 1) it gives sizes θ's posterior N(θ̂, P_θ) (P_θ symmetric positive semi-definite), the SR filter (M̂ L×L,
///   its row covariance S positive semi-definite or the instrumental gain and sandwich meat),
///   w, the dense φ, g and scratch, the draw buffers (L with a drawing action rule, else
///   empty), the TD pairs;
/// * the SR filter is the one `estimator` names (see `validate_sr_filter`), the r_M bank is
///   present exactly when `sr_bank` is, over its candidates, and the noise estimate exactly
///   with the posterior estimator;
/// * the reward bank runs on the parameters' candidates and weight rule;
/// * a pending SARSA step holds an observation of the feature map's length and an action;
/// * the explorer runs the parameters' action rule; the step counter is in range; the alive
///   tracker is sized for the map's units.
///
/// Every number is finite except the MMAE log-weights and log-likelihood terms, which may be
/// −∞ (see makrl-mmae).
impl makrl_core::Validate for MakSr {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let p = &self.params;
        p.validate().map_err(|e| path.invalid("params", e))?;
        path.child("params.rgd", &p.rgd)?;
        path.child("params.weight_rule", &p.weight_rule)?;
        path.check_in("params.q_theta", p.q_theta, 0.0, MAX_PROCESS_NOISE)?;
        path.check_in("params.q_m", p.q_m, 0.0, MAX_PROCESS_NOISE)?;
        path.check_in("params.sr_transition", p.sr_transition, -MAX_PROCESS_NOISE, MAX_PROCESS_NOISE)?;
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
            path.check_eq("theta (dimension)", q.theta.dim(), l)?;
            validate_sr_filter(path, &q.sr, p, l)?;
            if q.gamma != p.gamma {
                return Err(path.invalid("gamma", format!("{}, the parameters say {}", q.gamma, p.gamma)));
            }
            if q.terminal != p.terminal {
                return Err(path.invalid("terminal", "not the parameters' terminal rule"));
            }
            path.at("decision", |d| q.decision.validate_for(d, &q.features))?;
            path.at("pair", |d| q.pair.validate_for(d, &q.features))?;
            path.at("previous", |d| q.previous.validate_for(d, &q.features))?;
            let draws = matches!(
                p.action_rule,
                makrl_core::ActionRule::Thompson | makrl_core::ActionRule::PosteriorSampling { .. }
            );
            let drawn = if draws { l } else { 0 };
            for (field, v, len) in [
                ("w", &q.w, l),
                ("phi", &q.phi, l),
                ("g", &q.g, l),
                ("scratch", &q.scratch, l),
                ("draw", &q.draw, drawn),
                ("draw_w", &q.draw_w, drawn),
                ("normals", &q.normals, drawn),
            ] {
                path.check_len(field, v.len(), len)?;
                path.check_finite(field, v)?;
            }
            Ok(())
        })?;
        path.child("reward_bank", &self.reward_bank)?;
        if self.reward_bank.candidates() != p.r_candidates.as_slice() || self.reward_bank.rule() != p.weight_rule {
            return Err(path.invalid("reward_bank", "not a bank over the parameters' r_candidates and weight_rule"));
        }
        match (&self.sr_bank, &p.sr_bank) {
            (None, None) => {}
            (Some(bank), Some(candidates)) => {
                path.child("sr_bank", bank)?;
                if bank.candidates() != candidates.as_slice() || bank.rule() != p.weight_rule {
                    return Err(path.invalid("sr_bank", "not a bank over the parameters' sr_bank and weight_rule"));
                }
            }
            _ => return Err(path.invalid("sr_bank", "present without `params.sr_bank`, or missing with it")),
        }
        match (&self.noise, p.estimator) {
            (None, SrEstimator::Kalman | SrEstimator::Instrumental { .. }) => {}
            (Some(noise), SrEstimator::Posterior { noise: model, .. }) => {
                path.child("noise", noise)?;
                let fits = match (noise, model) {
                    (NoiseEstimate::Robust, makrl_mmae::PosteriorNoise::Robust) => true,
                    (NoiseEstimate::Bank(b), makrl_mmae::PosteriorNoise::Bank) => {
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
        let obs_dim = q.features.obs_dim();
        if let Some((s, a)) = &self.pending {
            path.check_len("pending.0", s.len(), obs_dim)?;
            path.check_finite("pending.0", s)?;
            path.check_index("pending.1", *a, self.n_actions)?;
        }
        path.at("explorer", |e| {
            if self.explorer.rule() != p.action_rule {
                return Err(e.invalid("rule", "not the parameters' action_rule"));
            }
            self.explorer.validate_for(e, self.n_actions, obs_dim, p.capabilities())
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

#[cfg(test)]
mod tests {
    use super::*;
    use makrl_kalman::faer::Side;
    use makrl_kalman::faer::linalg::solvers::DenseSolveCore;
    use makrl_mmae::PosteriorNoise;
    use makrl_rbf::RbfConfig;
    use rand::{RngExt, SeedableRng};

    /// What one `learn` call feeds w's posterior: the instrument φ(s,a) and the regressor
    /// g = φ(s,a) − γφ(s′,a*) of the SR system (g = φ when cut), and the meat weight v̂²/r².
    struct Datum {
        phi: Vec<f64>,
        g: Vec<f64>,
        meat_weight: f64,
        /// false for a step the SR system skipped (non-positive denominator): forgotten like
        /// the others, but in neither A nor C
        kept: bool,
        /// the SR step's denominator r + gᵀ(P/β)φ, from P before the step and the forgetting
        denominator: f64,
    }

    /// The datum `learner.learn(t)` will use, recomputed from its state before the step by the
    /// definitions (greedy target): φ and g from the features before the step's RBF update, a*
    /// greedy under w, the TD error e = r + γ'Q(s′,a*) − Q(s,a) at w (γ' = 0 when cut) and
    /// v̂² from `noise`, the test's own copy of the noise estimate, fed only the steps that were
    /// kept (a bank's estimate moves with every error it weighs): returned as it is after this
    /// step's error, for the caller to keep if the step is kept.
    fn upcoming_datum(
        learner: &MakSr,
        t: &AgentTransition<'_>,
        r: f64,
        beta: f64,
        noise: &NoiseEstimate,
    ) -> (Datum, NoiseEstimate) {
        let (q, gamma) = (&learner.q, learner.params.gamma);
        let l = q.w.len();
        let Action::Discrete(a) = t.action else { unreachable!("a discrete stream") };
        let cut = t.terminal && learner.params.terminal == Terminal::Cut;
        let mut phi = vec![0.0; l];
        q.features.dense_into(t.observation, a, &mut phi).unwrap();
        let (a_star, q_next) = q.features.greedy(t.next_observation, &q.w).unwrap();
        let mut g = phi.clone();
        if !cut {
            let mut phi_next = vec![0.0; l];
            q.features.dense_into(t.next_observation, a_star, &mut phi_next).unwrap();
            g.iter_mut().zip(&phi_next).for_each(|(x, y)| *x -= gamma * y);
        }
        let q_sa: f64 = phi.iter().zip(&q.w).map(|(x, w)| x * w).sum();
        let td_error = t.reward + if cut { 0.0 } else { gamma * q_next } - q_sa;
        let mut noise = noise.clone();
        let variance = noise.variance(td_error);
        let SrFilter::Posterior(f, ..) = &q.sr else { panic!("the posterior estimator") };
        let p = f.gain_matrix();
        let g_p_phi: f64 = (0..l).map(|i| g[i] * (0..l).map(|j| p[(i, j)] * phi[j]).sum::<f64>()).sum();
        (Datum { phi, g, meat_weight: variance / (r * r), kept: true, denominator: r + g_p_phi / beta }, noise)
    }

    /// The batch sandwich of w = Mᵀθ from T data with forgetting β: A = β^T A₀ + Σₜ β^{T−t} φ gᵀ/r,
    /// C = β^T A₀ + Σₜ β^{T−t} (v̂²/r²) φ φᵀ and B = Σₜ β^{T−t} φ φᵀ/r (M₀ = 0), A₀ = I/p₀;
    /// returns (P = A⁻¹, C, Mᵀ = P B).
    fn batch_posterior(data: &[Datum], p0: f64, r: f64, beta: f64) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let l = data[0].phi.len();
        let horizon = data.len() as i32;
        let prior = Mat::<f64>::from_fn(l, l, |i, j| if i == j { beta.powi(horizon) / p0 } else { 0.0 });
        let (mut a, mut c, mut b) = (prior.clone(), prior, Mat::<f64>::zeros(l, l));
        for (index, d) in data.iter().enumerate().filter(|(_, d)| d.kept) {
            let weight = beta.powi(horizon - 1 - index as i32);
            for j in 0..l {
                for i in 0..l {
                    a[(i, j)] += weight * d.phi[i] * d.g[j] / r;
                    c[(i, j)] += weight * d.meat_weight * d.phi[i] * d.phi[j];
                    b[(i, j)] += weight * d.phi[i] * d.phi[j] / r;
                }
            }
        }
        let p = a.full_piv_lu().inverse();
        let m_transpose = &p * &b;
        (p, c, m_transpose)
    }

    /// max |got − want| ≤ tol · max |want|.
    fn assert_close(got: &Mat<f64>, want: &Mat<f64>, tol: f64, what: &str) {
        let (gap, scale) = ((got - want).norm_max(), want.norm_max());
        assert!(gap <= tol * scale, "{what}: max |got − want| = {gap:e}, max |want| = {scale:e}");
    }

    /// MAK-SR's posterior of w = M̂ᵀθ̂ is the batch sandwich Σ_w = A⁻¹ C A⁻ᵀ of the stream it
    /// learned from: after a 40-step stream (episodes of 8 steps, some ending at a true terminal,
    /// the RBFs moving by RGD), the learner's P, M̂, w, meat C and Σ_w = P C Pᵀ equal the batch
    /// forms built from the data recomputed before each step ([`upcoming_datum`]), to 1e-9 of
    /// the largest entry; so do the variance the UCB rules read (xᵀΣ_w x) and a posterior draw
    /// (w + P chol(C) ξ for the learner's normals ξ). The principled preset (forgetting 1,
    /// r = 100, the bank's pooled noise) on a 2 × 2 grid (L = 10), and with forgetting 0.97
    /// under the robust noise (r = 1) and under a three-candidate bank (r = 2), where the
    /// undiscounted batch sandwich is measurably different, so the test sees the forgetting;
    /// and with r = 0.01 under both noise estimates, where some steps' denominators
    /// r + gᵀ(P/β)φ are not positive: exactly those steps are skipped and counted, and their
    /// data are in neither A nor C (nor in the bank's noise estimate).
    #[test]
    fn the_w_posterior_equals_the_batch_sandwich_of_its_stream() {
        let preset = MakSrParams::principled();
        let SrEstimator::Posterior { r: preset_r, forgetting: preset_beta, noise: preset_noise } =
            preset.current().estimator
        else {
            panic!("the principled preset has the posterior estimator")
        };
        let cases = [
            (preset_beta, preset_r, preset_noise, preset.current().r_candidates.clone()),
            (0.97, 1.0, PosteriorNoise::Robust, vec![1.0]),
            (0.97, 2.0, PosteriorNoise::Bank, vec![0.25, 1.0, 4.0]),
            (0.97, 0.01, PosteriorNoise::Robust, vec![1.0]),
            (0.97, 0.01, PosteriorNoise::Bank, vec![0.25, 1.0, 4.0]),
        ];
        for (beta, r, noise, candidates) in cases {
            let skips_expected = r < 0.1;
            let params = preset
                .clone()
                .estimator(SrEstimator::Posterior { r, forgetting: beta, noise })
                .r_candidates(candidates)
                .rbf(RbfConfig::additive_grid(2, 1.5))
                .check()
                .unwrap();
            assert_eq!(params.sr_target, SrTarget::Greedy, "upcoming_datum recomputes the greedy target");
            assert_eq!(params.sr_transition, 1.0, "the batch forms have no SR transition");
            assert_eq!(params.m0, M0::Zero, "the batch forms start from M₀ = 0");
            let (n_actions, obs_dim, p0) = (2, 2, params.p_m0);
            let mut learner = MakSr::new(params, n_actions, obs_dim, SeedTree::new(7)).unwrap();
            let mut noise = learner.noise.clone().expect("the posterior estimator keeps a noise estimate");
            let l = learner.q.w.len();
            assert_eq!(l, 10, "two actions × (bias + 4 RBFs)");

            let mut rng = rand_pcg::Pcg64::seed_from_u64(17);
            let mut data = Vec::new();
            let mut s: Vec<f64> = (0..obs_dim).map(|_| rng.random_range(-1.5..1.5)).collect();
            for step in 0..40 {
                if step % 8 == 0 {
                    learner.begin_episode(Mode::Train);
                }
                let s_next: Vec<f64> = s.iter().map(|x| (x + rng.random_range(-0.6..0.6)).clamp(-1.5, 1.5)).collect();
                let episode_end = step % 8 == 7;
                let t = AgentTransition {
                    agent: 0,
                    observation: &s,
                    action: Action::Discrete(rng.random_range(0..n_actions)),
                    reward: rng.random_range(-1.0..1.0),
                    next_observation: &s_next,
                    terminal: episode_end && step % 16 == 7,
                    episode_end,
                };
                let (mut datum, noise_after) = upcoming_datum(&learner, &t, r, beta, &noise);
                let mut diag = StepDiagnostics::default();
                learner.learn(&t, &mut diag).unwrap();
                datum.kept = diag.named.get(makrl_kalman::SKIPPED_STEP_DIAGNOSTIC).is_none();
                assert!(datum.kept || skips_expected, "step {step} was skipped");
                assert_eq!(datum.kept, datum.denominator > 0.0, "step {step}: denominator {}", datum.denominator);
                if datum.kept {
                    noise = noise_after;
                }
                data.push(datum);
                s = if episode_end { (0..obs_dim).map(|_| rng.random_range(-1.5..1.5)).collect() } else { s_next };
            }

            let skipped = data.iter().filter(|d| !d.kept).count();
            assert!(!skips_expected || skipped > 0, "r = {r}: no step was skipped");
            let (p_want, c_want, mt_want) = batch_posterior(&data, p0, r, beta);
            let sigma_want = &p_want * &c_want * p_want.transpose();
            let theta = learner.q.theta.mean().to_vec();
            let w_want = Mat::<f64>::from_fn(l, 1, |i, _| (0..l).map(|k| mt_want[(i, k)] * theta[k]).sum());
            let case = format!("β = {beta}, r = {r}, {noise:?}");
            {
                let SrFilter::Posterior(f, _, _, meat) = &learner.q.sr else { panic!("the posterior estimator") };
                assert_close(f.gain_matrix(), &p_want, 1e-9, &format!("{case}: P"));
                assert_close(&f.mean().transpose().to_owned(), &mt_want, 1e-9, &format!("{case}: M̂ᵀ"));
                assert_close(&meat.meat(), &c_want, 1e-9, &format!("{case}: C"));
                assert_close(&meat.covariance(f.gain_matrix()), &sigma_want, 1e-9, &format!("{case}: Σ_w"));
            }
            let w_got = Mat::<f64>::from_fn(l, 1, |i, _| learner.q.w[i]);
            assert_close(&w_got, &w_want, 1e-9, &format!("{case}: w"));

            // the variance the UCB and information rules read: φ(s,a)ᵀ Σ_w φ(s,a)
            for a in 0..n_actions {
                let got = learner.q.q_variance(&s, a).unwrap();
                let x = Mat::<f64>::from_fn(l, 1, |i, _| learner.q.phi[i]);
                let want = (x.transpose() * &sigma_want * &x)[(0, 0)];
                assert!((got - want).abs() <= 1e-9 * want.abs(), "{case}: Var Q(s, {a}) = {got} vs {want}");
            }
            // a posterior draw: w̃ = w + P chol(C) (scale ξ) for the normals ξ the same random
            // stream gives (the meat's factor √s R has a positive diagonal, so it is chol(C))
            let scale = 1.5;
            let draw_rng = SeedTree::new(99).purpose(Purpose::Exploration).rng();
            let mut normals_rng = draw_rng.clone();
            let normals: Vec<f64> = (0..l).map(|_| scale * standard_normal(&mut normals_rng)).collect();
            let xi = Mat::<f64>::from_fn(l, 1, |i, _| normals[i]);
            learner.q.redraw_episode_weights(scale, &mut draw_rng.clone()).unwrap();
            let chol = c_want.llt(Side::Lower).unwrap().L().to_owned();
            let draw_want = &w_want + &p_want * &chol * &xi;
            let draw_got = Mat::<f64>::from_fn(l, 1, |i, _| learner.q.draw_w[i]);
            assert_close(&draw_got, &draw_want, 1e-9, &format!("{case}: draw"));

            if beta != 1.0 {
                // the same data undiscounted give another posterior
                let (p_flat, c_flat, _) = batch_posterior(&data, p0, r, 1.0);
                let sigma_flat = &p_flat * &c_flat * p_flat.transpose();
                let gap = (&sigma_flat - &sigma_want).norm_max() / sigma_want.norm_max();
                assert!(gap > 1e-2, "{case}: forgetting changes Σ_w by only {gap:e}");
            }
        }
    }
}
