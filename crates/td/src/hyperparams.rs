//! MAK-TD hyper-parameters: two presets and a builder whose `check()` validates them.

use makrl_core::{ActionRule, Capabilities, ParamCheck, ParamError, Terminal, Theta0};
use makrl_kalman::CovarianceForm;
use makrl_mmae::{PAPER_R_CANDIDATES, PosteriorNoise, WeightRule};
use makrl_rbf::{FeatureKind, FourierConfig, PaperCoefficient, RbfConfig, RgdMode, RgdParams, TorsoConfig, WidthInit};

use crate::TdError;

/// How θ is estimated from the TD measurement r = hᵀθ + v.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Estimator {
    /// The Kalman update with h as the regressor and MMAE over the R candidates (Alg. 1
    /// l.11–20, Eq. 18–28). It minimises the Bellman residual ‖r − hᵀθ‖², which with
    /// approximate features is not the TD solution (docs/algorithms.md).
    Kalman,
    /// Recursive instrumental-variable least squares with instrument φ(s,a) and one fixed
    /// noise `r` (recursive LSTD; [`makrl_kalman::InstrumentalRls`]): the TD fixed point. An
    /// extension beyond the paper; it has no posterior covariance, so the UCB, Thompson and
    /// information-gain rules are not available with it.
    Instrumental {
        /// The measurement noise, which sets the step size (rewards of ±100 want ≈ 100).
        r: f64,
    },
    /// The instrumental estimate with its posterior ([`makrl_kalman::LstdPosterior`]): the
    /// same recursive LSTD mean, and the sandwich covariance Σ = P C Pᵀ of the TD fixed point,
    /// which the UCB, Thompson, posterior-sampling and information-gain rules use. Forgetting
    /// is a true factor β on the whole system and replaces `q_theta` (which it ignores).
    Posterior {
        /// The measurement noise, which sets the step size (as for `Instrumental`).
        r: f64,
        /// The forgetting factor 0 < β ≤ 1 (1: none).
        forgetting: f64,
        /// The noise level of the posterior (`Bank`: over `r_candidates`).
        noise: PosteriorNoise,
    },
}

/// The loss RGD descends (ambiguities.md item 9).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum TdLoss {
    /// Paper Eq. 30: (φ(s,a)ᵀθ − r)² (item 9 F).
    RewardEq30,
    /// (r − hᵀθ)², semi-gradient: the next-state features are held fixed (item 9 P).
    TdSemiGradient,
    /// (r − hᵀθ)², full gradient through φ(s', a*) as well.
    TdFullGradient,
}

/// Validated MAK-TD parameters. Build with [`MakTdParams::faithful`] or
/// [`MakTdParams::principled`], override fields on the builder, then `check()`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MakTdParams {
    /// Discount γ (0.95; item 42).
    pub gamma: f64,
    /// Process noise Q_θ = q·I (paper 1e−7; item 23).
    pub q_theta: f64,
    /// Prior covariance P₀ = p₀·I (paper 10).
    pub p0: f64,
    /// How θ is estimated (the paper: Kalman).
    pub estimator: Estimator,
    /// Candidate measurement-noise variances R_j (paper: 8 values; item 24).
    pub r_candidates: Vec<f64>,
    /// MMAE weight rule (items 20, 21).
    pub weight_rule: WeightRule,
    /// Covariance form of the filter updates (Eq. 23: Joseph).
    pub covariance_form: CovarianceForm,
    /// Terminal handling (item 7).
    pub terminal: Terminal,
    /// The loss RGD descends (item 9).
    pub loss: TdLoss,
    /// RGD mode and rates (items 11–13, 15).
    pub rgd: RgdParams,
    /// Training action rule (items 1–2).
    pub action_rule: ActionRule,
    /// θ̂₀ (item 27).
    pub theta0: Theta0,
    /// RBF feature settings (items 14, 16–19), used when `features` is [`FeatureKind::Rbf`].
    pub rbf: RbfConfig,
    /// Which feature map φ is: the RBFs of `rbf` (the paper, and the default, left out of
    /// saved parameters) or a fixed Fourier basis, an extension (docs/algorithms.md).
    #[serde(default, skip_serializing_if = "FeatureKind::is_rbf")]
    pub features: FeatureKind,
}

/// Builder over [`MakTdParams`]; every field can be overridden.
#[derive(Clone, Debug, PartialEq)]
pub struct MakTdBuilder(MakTdParams);

impl MakTdParams {
    /// Every paper-faithful (F) choice of ambiguities.md.
    pub fn faithful() -> MakTdBuilder {
        MakTdBuilder(MakTdParams {
            gamma: 0.95,
            q_theta: 1e-7,
            p0: 10.0,
            estimator: Estimator::Kalman,
            r_candidates: PAPER_R_CANDIDATES.to_vec(),
            weight_rule: WeightRule::PaperEq25,
            covariance_form: CovarianceForm::Joseph,
            terminal: Terminal::Bootstrap,
            loss: TdLoss::RewardEq30,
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
    /// make MAK-TD a Bayesian learner at the TD fixed point (docs/algorithms.md): θ's posterior
    /// [`Estimator::Posterior`] (the recursive LSTD mean with its sandwich covariance, r = 100,
    /// the noise level from an MMAE bank over the paper's R candidates, no forgetting),
    /// exploration by posterior sampling once per episode (RLSVI, scale 1), and RBFs on an
    /// additive grid of the observation's 2-D vectors. [`MakTdParams::principled_lstd`] is the
    /// same learner with the point estimate and ε-greedy.
    pub fn principled() -> MakTdBuilder {
        Self::principled_lstd()
            .estimator(Estimator::Posterior { r: 100.0, forgetting: 1.0, noise: PosteriorNoise::Bank })
            .action_rule(ActionRule::PosteriorSampling { scale: 1.0 })
    }

    /// The previous principled preset: every P choice with the TD fixed point's point estimate
    /// ([`Estimator::Instrumental`], r = 100, additive forgetting Q_θ = 1e−4 I) and ε-greedy
    /// (ε = 0.1), on the additive grid.
    pub fn principled_lstd() -> MakTdBuilder {
        MakTdBuilder(MakTdParams {
            gamma: 0.95,
            q_theta: 1e-4,
            p0: 10.0,
            estimator: Estimator::Instrumental { r: 100.0 },
            r_candidates: PAPER_R_CANDIDATES.to_vec(),
            weight_rule: WeightRule::principled(),
            covariance_form: CovarianceForm::Joseph,
            terminal: Terminal::Cut,
            loss: TdLoss::TdSemiGradient,
            // Small rates: the exact gradient carries θ (values of tens in MPE); larger rates
            // degraded every control run we measured (docs/algorithms.md).
            rgd: RgdParams::principled(1e-5),
            action_rule: ActionRule::constant_epsilon(0.1),
            theta0: Theta0::Zero,
            // a 4 × 4 grid of 2-D Gaussians (σ = one spacing) on each 2-D vector of the raw
            // observation over [−1.5, 1.5]² (items 16, 19): 96 RBFs on 12 components, with
            // diagonal covariances (full ones: 2v1 predator +37.5 against +49.4, 16 seeds)
            rbf: RbfConfig::additive_grid(4, 1.5),
            features: FeatureKind::Rbf,
        })
    }

    /// [`MakTdParams::principled`] on a fixed Fourier basis (order 2 per 2-D slice of the
    /// observation, the own velocity coupled with every other slice; [`FourierConfig`]'s
    /// defaults) in place of the adapted RBF grid, so RGD is off.
    pub fn principled_fourier() -> MakTdBuilder {
        Self::principled().features(FeatureKind::Fourier(FourierConfig::default())).rgd(RgdParams::principled(0.0))
    }

    /// [`MakTdParams::principled`] on learnt features: the last hidden layer of a
    /// [d → 64 → 32] ReLU torso trained by DQN's TD loss through the head's mean weights, the
    /// head refitted exactly from the replay every 2500 transitions ([`TorsoConfig`]'s
    /// defaults: the tuned DQN row's optimiser), so RGD is off.
    pub fn principled_torso() -> MakTdBuilder {
        Self::principled().features(FeatureKind::Torso(TorsoConfig::default())).rgd(RgdParams::principled(0.0))
    }
}

impl MakTdParams {
    /// What the configured estimator offers the action rules: the Kalman posterior gives
    /// Var(Q), the information gain and posterior draws; the instrumental estimate none.
    pub fn capabilities(&self) -> Capabilities {
        let (posterior, estimator) = match self.estimator {
            Estimator::Kalman => (true, "the Kalman estimator"),
            Estimator::Posterior { .. } => (true, "the posterior estimator"),
            Estimator::Instrumental { .. } => (false, "the instrumental estimator"),
        };
        Capabilities { q_variance: posterior, information_gain: posterior, posterior_draw: posterior, estimator }
    }

    /// The previous principled preset: every P choice with the paper's Kalman estimator (MMAE
    /// over the R candidates), UCB on its posterior (β₀ = 2, halved after 5000 steps) and 9
    /// random RBFs with Σ₀ = (d/2)·I on halved inputs (L = 50 at d = 12). It learns neither
    /// control task well (docs/algorithms.md) but keeps the paper's uncertainty-driven learner.
    pub fn principled_kalman() -> MakTdBuilder {
        Self::principled_lstd()
            .estimator(Estimator::Kalman)
            .action_rule(ActionRule::Ucb { beta: 2.0, half_life: 5_000.0 })
            .rbf(RbfConfig { width: WidthInit::PerDimension(0.5), input_scale: 0.5, ..RbfConfig::default() })
    }
}

impl MakTdBuilder {
    /// The parameters as set so far (before `check()`).
    pub fn current(&self) -> &MakTdParams {
        &self.0
    }

    makrl_core::builder_setters! {
        /// Override γ.
        gamma: f64,
        /// Override Q_θ = q·I.
        q_theta: f64,
        /// Override P₀ = p₀·I.
        p0: f64,
        /// Override the estimator.
        estimator: Estimator,
        /// Override the candidate R set.
        r_candidates: Vec<f64>,
        /// Override the weight rule.
        weight_rule: WeightRule,
        /// Override the covariance form.
        covariance_form: CovarianceForm,
        /// Override terminal handling.
        terminal: Terminal,
        /// Override the RGD loss.
        loss: TdLoss,
        /// Override RGD.
        rgd: RgdParams,
        /// Override the action rule.
        action_rule: ActionRule,
        /// Override θ̂₀.
        theta0: Theta0,
        /// Override the RBF settings.
        rbf: RbfConfig,
        /// Override the feature map's kind.
        features: FeatureKind,
    }

    /// Validate and return the parameters.
    pub fn check(self) -> Result<MakTdParams, TdError> {
        let p = self.0;
        let c = ParamCheck::new("MAK-TD");
        c.discount("gamma", p.gamma)?;
        c.non_negative("q_theta", p.q_theta)?;
        c.positive("p0", p.p0)?;
        c.noise_set("r_candidates", &p.r_candidates)?;
        c.non_negative("rgd.lr_mu", p.rgd.lr_mu)?;
        c.non_negative("rgd.lr_sigma", p.rgd.lr_sigma)?;
        // the bounds a saved learner is loaded with (`Validate for MakTd`)
        c.at_most("q_theta", p.q_theta, crate::MAX_PROCESS_NOISE)?;
        c.at_most("rgd.lr_mu", p.rgd.lr_mu, makrl_rbf::MAX_RGD_RATE)?;
        c.at_most("rgd.lr_sigma", p.rgd.lr_sigma, makrl_rbf::MAX_RGD_RATE)?;
        if let Estimator::Instrumental { r } | Estimator::Posterior { r, .. } = p.estimator {
            c.positive("estimator", r)
                .map_err(|e| ParamError { message: format!("instrumental noise r = {}", e.message), ..e })?;
        }
        if let Estimator::Posterior { forgetting, .. } = p.estimator {
            c.forgetting("estimator.forgetting", forgetting)?;
        }
        p.action_rule.check(p.capabilities()).map_err(|m| ParamError::new("MAK-TD", "action_rule", m))?;
        p.rbf.validate()?;
        p.features.validate(&p.rgd)?;
        if p.features.torso().is_some() {
            // a refit rebuilds θ's estimate from its batch form
            let refuse =
                |field, m: &str| Err(ParamError::new("MAK-TD", field, format!("with torso features {m}")).into());
            match p.estimator {
                Estimator::Kalman => return refuse("estimator", "needs the posterior or instrumental estimator"),
                Estimator::Instrumental { .. } if p.q_theta != 0.0 => {
                    return refuse("q_theta", "must be 0 with the instrumental estimator (no batch form)");
                }
                _ => {}
            }
            if p.theta0 != Theta0::Zero {
                return refuse("theta0", "must be Zero (the refit starts from θ̂₀ = 0)");
            }
        }
        Ok(p)
    }
}

impl MakTdParams {
    /// [`MakTdBuilder::check`] of a copy of these parameters (e.g. decoded from a file).
    pub fn validate(&self) -> Result<(), TdError> {
        MakTdBuilder(self.clone()).check().map(|_| ())
    }
}
