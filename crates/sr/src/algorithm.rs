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
use makrl_rbf::{AliveTracker, BlockCache, Features, GradTerm, TdBlocks, rgd_step};

use crate::{M0, MakSrParams, SrError, SrEstimator, SrTarget};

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
    features: Features,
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
    pub fn features(&self) -> &Features {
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
            (SrBackend::Structured, SrEstimator::Posterior { r, forgetting, .. }) => SrFilter::Posterior(
                InstrumentalSr::isotropic(l, m_diag, params.p_m0),
                r,
                forgetting,
                Box::new(SandwichMeat::prior(l, params.p_m0)),
            ),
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
    pub fn features(&self) -> &Features {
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

    /// The meat of w's posterior: forget (β), then C += (v̂²/r²) φ φᵀ with v̂² the noise
    /// estimate at the a-priori TD error e = r − (φ(s,a) − γ'φ(s',a*))ᵀw of the reward, the
    /// innovation of w's TD measurement (e² for the robust sandwich of makrl_kalman's posterior
    /// module; γ' = 0 when cut).
    fn update_w_meat(&mut self, td_error: f64) -> Result<(), LearnerError> {
        let q = &mut self.q;
        if let SrFilter::Posterior(_, r, forgetting, meat) = &mut q.sr {
            let variance = self.noise.as_mut().map_or_else(|| makrl_kalman::robust(td_error), |n| n.variance(td_error));
            q.pair.write_current(&mut q.scratch);
            meat.forget(*forgetting);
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
        let theta = q.theta.mean();
        let e = q.pair.current_value(theta) - r;
        let terms = [GradTerm { x: s, action: a, coef: e }];
        rgd_step(&mut q.features, &terms, theta, e + r, e, &self.params.rgd);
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
        let (s, s_next, r) = (t.observation, t.next_observation, t.reward);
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
        self.update_w_meat(td_error).map_err(agent)?;
        // l.14: RGD on the RBFs
        self.rgd_step(s, a, r);
        self.train_steps += 1;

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
        self.q.features.memory_bytes() + self.q.decision.memory_bytes() + (l * l + l) * 8 + sr + (7 * l + draws) * 8
    }
}
