//! MAK-SR hyper-parameters: two presets and a builder whose `check()` validates them.

use makrl_core::{ActionRule, Capabilities, ParamCheck, ParamError, Terminal, Theta0};
use makrl_kalman::CovarianceForm;
use makrl_mmae::{PAPER_R_CANDIDATES, PosteriorNoise, WeightRule};
use makrl_rbf::{FeatureKind, FourierConfig, PaperCoefficient, RbfConfig, RgdMode, RgdParams, TorsoConfig, WidthInit};

use crate::SrError;

/// Which next action a' enters g = φ(s,a) − γφ(s',a') (ambiguities.md item 8).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum SrTarget {
    /// The next action actually taken (Eq. TD_SR2, SARSA-like): the SR update of a step waits
    /// for the next step's action (item 8 F); at the end of an episode a' is greedy.
    NextActionTaken,
    /// a' = argmax θᵀMφ(s', a') (successor-feature control; item 8 P).
    Greedy,
}

/// How the successor matrix M is estimated from φ = M g + n.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum SrEstimator {
    /// The Kronecker-structured Kalman filter (Alg. 2 l.13, Eq. 11, Kronecker, SSpace) with
    /// `r_m` or the `sr_bank`. It treats g as an exact regressor, so it minimises the residual
    /// Σ‖φ − M g‖², which with approximate features is not the SR's TD solution (docs/algorithms.md).
    Kalman,
    /// Recursive instrumental-variable least squares with instrument φ(s,a) and one fixed noise
    /// `r` ([`makrl_kalman::InstrumentalSr`]): the SR's TD fixed point, so w = Mᵀθ is recursive
    /// LSTD on the fitted rewards φᵀθ. An extension beyond the paper; M has no posterior
    /// covariance, so the UCB and information-gain rules are not available with it (Thompson
    /// draws θ only and is).
    Instrumental {
        /// The measurement noise; with P_M,0 it sets the ridge P_M,0⁻¹ r on Σ φ gᵀ.
        r: f64,
    },
    /// The instrumental estimate of M, and a posterior of w = Mᵀθ at the TD fixed point: the
    /// sandwich covariance Σ_w = P C Pᵀ with the estimator's gain P and the meat of the TD
    /// errors r − gᵀw ([`makrl_kalman::SandwichMeat`]), which the UCB, Thompson,
    /// posterior-sampling and information-gain rules use. Forgetting is a true factor β on
    /// M's system and the meat, and replaces `q_m` (which it ignores). Requires
    /// [`SrTarget::Greedy`] and `sr_transition = 1` (the sandwich is exact only then);
    /// `check()` and the learner's constructor reject anything else.
    Posterior {
        /// The measurement noise, as for `Instrumental`.
        r: f64,
        /// The forgetting factor 0 < β ≤ 1 (1: none).
        forgetting: f64,
        /// The noise level of w's posterior (`Bank`: over `r_candidates`).
        noise: PosteriorNoise,
    },
}

/// Initial successor matrix (ambiguities.md item 26).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum M0 {
    /// M̂₀ = 0 (item 26 F).
    Zero,
    /// M̂₀ = I, the γ = 0 SR (item 26 P option).
    Identity,
}

/// Validated MAK-SR parameters.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MakSrParams {
    /// Discount γ (0.95).
    pub gamma: f64,
    /// Reward-weight process noise Q_θ = q·I (paper 1e−7).
    pub q_theta: f64,
    /// Reward-weight prior P_θ,0 = p₀·I (paper 10).
    pub p0: f64,
    /// Candidate reward-noise variances R_θ,j (paper's 8).
    pub r_candidates: Vec<f64>,
    /// MMAE weight rule for the reward bank (items 20, 21).
    pub weight_rule: WeightRule,
    /// Covariance form of both filters.
    pub covariance_form: CovarianceForm,
    /// How M is estimated (the paper: [`SrEstimator::Kalman`]).
    pub estimator: SrEstimator,
    /// SR transition M ← a·M (item 30: 1; AKF-SR 0.9). Must be 1 with
    /// [`SrEstimator::Posterior`].
    pub sr_transition: f64,
    /// Q_M = q_M·I ⊗ I (item 26: 1e−2).
    pub q_m: f64,
    /// R_M = r_M·I (item 26: 1).
    pub r_m: f64,
    /// P_M,0 = p_M·I ⊗ I (item 26: 10).
    pub p_m0: f64,
    /// M̂₀ (item 26).
    pub m0: M0,
    /// A merged bank over r_M with these candidates (item 25 P; algorithms.md §3a); `None`: a
    /// single filter with `r_m` (item 25 F).
    pub sr_bank: Option<Vec<f64>>,
    /// The next action in g (item 8). Must be [`SrTarget::Greedy`] with
    /// [`SrEstimator::Posterior`].
    pub sr_target: SrTarget,
    /// Terminal handling (item 7).
    pub terminal: Terminal,
    /// RGD on the reward loss (items 11–13, 15).
    pub rgd: RgdParams,
    /// Training action rule (items 1, 2, 4).
    pub action_rule: ActionRule,
    /// θ̂₀ (item 27).
    pub theta0: Theta0,
    /// RBF features (items 14, 16–19), used when `features` is [`FeatureKind::Rbf`].
    pub rbf: RbfConfig,
    /// Which feature map φ is: the RBFs of `rbf` (the paper, and the default, left out of
    /// saved parameters) or a fixed Fourier basis, an extension (docs/algorithms.md).
    #[serde(default, skip_serializing_if = "FeatureKind::is_rbf")]
    pub features: FeatureKind,
}

/// Builder over [`MakSrParams`]; every field can be overridden.
#[derive(Clone, Debug, PartialEq)]
pub struct MakSrBuilder(MakSrParams);

impl MakSrParams {
    /// Every paper-faithful (F) choice of ambiguities.md.
    pub fn faithful() -> MakSrBuilder {
        MakSrBuilder(MakSrParams {
            gamma: 0.95,
            q_theta: 1e-7,
            p0: 10.0,
            r_candidates: PAPER_R_CANDIDATES.to_vec(),
            weight_rule: WeightRule::PaperEq25,
            covariance_form: CovarianceForm::Joseph,
            estimator: SrEstimator::Kalman,
            sr_transition: 1.0,
            q_m: 1e-2,
            r_m: 1.0,
            p_m0: 10.0,
            m0: M0::Zero,
            sr_bank: None,
            sr_target: SrTarget::NextActionTaken,
            terminal: Terminal::Bootstrap,
            rgd: RgdParams {
                mode: RgdMode::Paper { coefficient: PaperCoefficient::SqrtLossTimesQ },
                lr_mu: 100.0,
                lr_sigma: 200.0,
            },
            action_rule: ActionRule::Paper,
            theta0: Theta0::SampleFromPrior,
            rbf: RbfConfig::default(),
            features: FeatureKind::Rbf,
        })
    }

    /// Every principled (P) choice of ambiguities.md, plus the extensions beyond the paper that
    /// make MAK-SR a Bayesian learner at the SR's TD fixed point (docs/algorithms.md): M from
    /// the instrumental estimate and w = Mᵀθ's posterior ([`SrEstimator::Posterior`], r = 100,
    /// its noise level from the bank over `r_candidates`, no forgetting), exploration by
    /// posterior sampling of w once per episode (RLSVI, scale 1), a reward filter with one
    /// fixed noise variance, and RBFs on an additive grid of the observation's 2-D vectors.
    /// [`MakSrParams::principled_lstd`] is the same learner with the point estimate and
    /// ε-greedy.
    pub fn principled() -> MakSrBuilder {
        Self::principled_lstd()
            .estimator(SrEstimator::Posterior { r: 100.0, forgetting: 1.0, noise: PosteriorNoise::Bank })
            .action_rule(ActionRule::PosteriorSampling { scale: 1.0 })
    }

    /// [`MakSrParams::principled`] on a fixed Fourier basis (order 2 per 2-D slice of the
    /// observation, the own velocity coupled with every other slice; [`FourierConfig`]'s
    /// defaults) in place of the adapted RBF grid, so RGD is off.
    pub fn principled_fourier() -> MakSrBuilder {
        Self::principled().features(FeatureKind::Fourier(FourierConfig::default())).rgd(RgdParams::principled(0.0))
    }

    /// [`MakSrParams::principled`] on learnt features: the last hidden layer of a
    /// [d → 64 → 32] ReLU torso trained by DQN's TD loss through w = M̂ᵀθ̂ plus the reward
    /// model's loss through θ̂ (weight 1: successor features need r in φ's span), the head
    /// refitted exactly from the replay every 2500 transitions ([`TorsoConfig`]'s defaults
    /// otherwise), so RGD is off.
    pub fn principled_torso() -> MakSrBuilder {
        let torso = TorsoConfig { reward_loss: 1.0, ..TorsoConfig::default() };
        Self::principled().features(FeatureKind::Torso(torso)).rgd(RgdParams::principled(0.0))
    }

    /// The previous principled preset: the SR's TD fixed point as a point estimate
    /// ([`SrEstimator::Instrumental`], r = 100, additive forgetting Q_M = 1e−4 I), ε-greedy
    /// (ε = 0.1), a reward filter with one fixed noise variance, and the additive grid.
    pub fn principled_lstd() -> MakSrBuilder {
        MakSrBuilder(MakSrParams {
            gamma: 0.95,
            // item 23: a stationary reward model, r(s,a) is a fixed function of the local observation
            q_theta: 0.0,
            p0: 10.0,
            // Items 20–24: one r_θ = 1 (ridge r_θ/P_θ,0 = 0.1). The bank over the paper's candidates re-weights
            // every sample by the r its likelihood favours at that step, so the surprising
            // samples (a catch, an exit) enter with the largest r and the least weight: on
            // guided tag the predator's reward model then misses the catches (docs/algorithms.md).
            r_candidates: vec![1.0],
            weight_rule: WeightRule::principled(),
            covariance_form: CovarianceForm::Joseph,
            // w = Mᵀθ is then recursive LSTD on the fitted rewards φᵀθ (makrl_kalman::InstrumentalSr)
            estimator: SrEstimator::Instrumental { r: 100.0 },
            sr_transition: 1.0,
            q_m: 1e-4,
            r_m: 1.0,
            p_m0: 10.0,
            // M̂₀ = 0 (item 26 F), for which the LSTD correspondence is exact
            m0: M0::Zero,
            sr_bank: None,
            sr_target: SrTarget::Greedy,
            terminal: Terminal::Cut,
            rgd: RgdParams::principled(1e-5),
            action_rule: ActionRule::constant_epsilon(0.1),
            theta0: Theta0::Zero,
            // a 4 × 4 grid of 2-D Gaussians (σ = one spacing) on each 2-D vector of the raw
            // observation over [−1.5, 1.5]² (items 16, 19), as MAK-TD's preset, with diagonal
            // covariances: the grid is axis-aligned, and RGD on full covariances cost the
            // 2v1 predator (+14.0 against +53.3 over 16 seeds; docs/algorithms.md)
            rbf: RbfConfig::additive_grid(4, 1.5),
            features: FeatureKind::Rbf,
        })
    }

    /// The previous principled preset: every P choice with the paper's Kalman SR filter (a bank
    /// over r_M, M̂₀ = I), the MMAE bank on θ, UCB with the exact Var(Q), and 25 random RBFs
    /// on the raw inputs. It learns go-to-landmark (−16.2 against random −41.6, 16 seeds) but
    /// its guided-tag predator does worse than a random one (docs/algorithms.md).
    pub fn principled_kalman() -> MakSrBuilder {
        MakSrBuilder(MakSrParams {
            gamma: 0.95,
            q_theta: 1e-4,
            p0: 10.0,
            r_candidates: PAPER_R_CANDIDATES.to_vec(),
            weight_rule: WeightRule::principled(),
            covariance_form: CovarianceForm::Joseph,
            estimator: SrEstimator::Kalman,
            sr_transition: 1.0,
            q_m: 1e-4,
            r_m: 1.0,
            p_m0: 10.0,
            // the γ = 0 SR as the prior mean (item 26 P option; better in every Kalman run measured)
            m0: M0::Identity,
            sr_bank: Some(vec![0.01, 0.1, 1.0, 10.0]),
            sr_target: SrTarget::Greedy,
            terminal: Terminal::Cut,
            rgd: RgdParams::principled(1e-5),
            action_rule: ActionRule::Ucb { beta: 2.0, half_life: 5_000.0 },
            theta0: Theta0::Zero,
            // 25 RBFs on the raw inputs with Σ₀ = (d/2)·I (items 14, 16 P, 19): on the
            // go-to-landmark task every one of 16 seeds beats a random policy with these (mean
            // −16.2 vs −41.6), against −39.7 with 9 RBFs on halved inputs (docs/algorithms.md)
            rbf: RbfConfig { n_rbf: 25, width: WidthInit::PerDimension(0.5), input_scale: 1.0, ..RbfConfig::default() },
            features: FeatureKind::Rbf,
        })
    }
}

impl MakSrParams {
    /// What the configured estimators offer the action rules: θ always has its Gaussian
    /// posterior (so Thompson draws are available); Var(Q) and the information gain need the
    /// Kalman SR filter's covariance, which the instrumental estimator does not have.
    pub fn capabilities(&self) -> Capabilities {
        let (covariance, estimator) = match self.estimator {
            SrEstimator::Kalman => (true, "the Kalman SR filter"),
            SrEstimator::Posterior { .. } => (true, "the posterior SR estimator"),
            SrEstimator::Instrumental { .. } => (false, "the instrumental SR estimator"),
        };
        Capabilities { q_variance: covariance, information_gain: covariance, posterior_draw: true, estimator }
    }

    /// The field (and why) that keeps the posterior SR estimator's sandwich P C Pᵀ from being
    /// exact, if any: A and C must take each datum in the same step with the same weight, and a
    /// delayed (next-action) target adds φ to C a step before A, a transition a ≠ 1 scales A by
    /// 1/a² a step but not C. `None` for the other estimators.
    pub(crate) fn posterior_conflict(&self) -> Option<(&'static str, &'static str)> {
        if !matches!(self.estimator, SrEstimator::Posterior { .. }) {
            None
        } else if self.sr_target != SrTarget::Greedy {
            Some(("sr_target", "the posterior SR estimator needs the greedy target"))
        } else if self.sr_transition != 1.0 {
            Some(("sr_transition", "the posterior SR estimator needs sr_transition = 1"))
        } else {
            None
        }
    }
}

impl MakSrBuilder {
    /// The parameters as set so far (before `check()`).
    pub fn current(&self) -> &MakSrParams {
        &self.0
    }

    makrl_core::builder_setters! {
        /// Override γ.
        gamma: f64,
        /// Override Q_θ.
        q_theta: f64,
        /// Override P_θ,0.
        p0: f64,
        /// Override the reward-noise candidates.
        r_candidates: Vec<f64>,
        /// Override the weight rule.
        weight_rule: WeightRule,
        /// Override the covariance form.
        covariance_form: CovarianceForm,
        /// Override the SR estimator.
        estimator: SrEstimator,
        /// Override the SR transition a.
        sr_transition: f64,
        /// Override Q_M.
        q_m: f64,
        /// Override R_M.
        r_m: f64,
        /// Override P_M,0.
        p_m0: f64,
        /// Override M̂₀.
        m0: M0,
        /// Override the r_M bank.
        sr_bank: Option<Vec<f64>>,
        /// Override the SR target.
        sr_target: SrTarget,
        /// Override terminal handling.
        terminal: Terminal,
        /// Override RGD.
        rgd: RgdParams,
        /// Override the action rule.
        action_rule: ActionRule,
        /// Override θ̂₀.
        theta0: Theta0,
        /// Override the RBFs.
        rbf: RbfConfig,
        /// Override the feature map's kind.
        features: FeatureKind,
    }

    /// Validate and return the parameters.
    pub fn check(self) -> Result<MakSrParams, SrError> {
        let p = self.0;
        let c = ParamCheck::new("MAK-SR");
        let err = |field, message: String| Err(SrError::Param(ParamError::new("MAK-SR", field, message)));
        c.discount("gamma", p.gamma)?;
        c.non_negative("q_theta", p.q_theta)?;
        c.non_negative("q_m", p.q_m)?;
        c.positive("p0", p.p0)?;
        c.positive("p_m0", p.p_m0)?;
        c.positive("r_m", p.r_m)?;
        if !p.sr_transition.is_finite() {
            return err("sr_transition", "must be finite".into());
        }
        c.noise_set("r_candidates", &p.r_candidates)?;
        if let Some(bank) = &p.sr_bank {
            c.noise_set("sr_bank", bank)?;
        }
        c.non_negative("rgd.lr_mu", p.rgd.lr_mu)?;
        c.non_negative("rgd.lr_sigma", p.rgd.lr_sigma)?;
        // the bounds a saved learner is loaded with (`Validate for MakSr`)
        c.at_most("q_theta", p.q_theta, crate::MAX_PROCESS_NOISE)?;
        c.at_most("q_m", p.q_m, crate::MAX_PROCESS_NOISE)?;
        c.at_most("sr_transition", p.sr_transition.abs(), crate::MAX_PROCESS_NOISE)?;
        c.at_most("rgd.lr_mu", p.rgd.lr_mu, makrl_rbf::MAX_RGD_RATE)?;
        c.at_most("rgd.lr_sigma", p.rgd.lr_sigma, makrl_rbf::MAX_RGD_RATE)?;
        if let SrEstimator::Posterior { forgetting, .. } = p.estimator {
            c.forgetting("estimator.forgetting", forgetting)?;
        }
        if let Some((field, message)) = p.posterior_conflict() {
            return err(field, message.into());
        }
        if let SrEstimator::Instrumental { r } | SrEstimator::Posterior { r, .. } = p.estimator {
            c.positive("estimator", r)
                .map_err(|e| ParamError { message: format!("instrumental noise r = {}", e.message), ..e })?;
            if p.sr_bank.is_some() {
                return err("sr_bank", "the instrumental SR estimator uses one fixed r: set no r_M bank".into());
            }
        }
        p.action_rule.check(p.capabilities()).map_err(|m| ParamError::new("MAK-SR", "action_rule", m))?;
        p.rbf.validate()?;
        p.features.validate(&p.rgd)?;
        if p.features.torso().is_some() {
            // a refit rebuilds the state from its batch forms
            let refuse = |field: &'static str, m: &str| err(field, format!("with torso features {m}"));
            match p.estimator {
                SrEstimator::Kalman => return refuse("estimator", "needs the posterior or instrumental estimator"),
                SrEstimator::Instrumental { .. } if p.q_m != 0.0 => {
                    return refuse("q_m", "must be 0 with the instrumental estimator (no batch form)");
                }
                _ => {}
            }
            if p.theta0 != Theta0::Zero || p.m0 != M0::Zero {
                return refuse("theta0", "needs θ̂₀ = 0 and M̂₀ = 0 (the refit starts from them)");
            }
            if p.q_theta != 0.0 || p.sr_transition != 1.0 {
                return refuse("q_theta", "needs q_θ = 0 and an SR transition of 1 (no batch form otherwise)");
            }
            if p.sr_target != SrTarget::Greedy {
                return refuse("sr_target", "needs the greedy SR target (the replay holds a* of the greedy rule)");
            }
        }
        Ok(p)
    }
}

impl MakSrParams {
    /// [`MakSrBuilder::check`] of a copy of these parameters (e.g. decoded from a file).
    pub fn validate(&self) -> Result<(), SrError> {
        MakSrBuilder(self.clone()).check().map(|_| ())
    }
}
