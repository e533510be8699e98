//! Algorithm entries (`[algorithms.<name>]`), typed per learner.
//!
//! An entry names its `learner`, one of that learner's presets and, optionally, `overrides`
//! of single parameters. Each learner has its own preset enum and override struct, all
//! `deny_unknown_fields`, so a preset or a key the learner does not have is a parse error that
//! names it and lists the ones it does have. [`AlgorithmConfig::resolve`] applies the overrides
//! to the preset's builder and validates the result (the learners' own `check()`), giving the
//! [`LearnerParams`] a run is built from and its resume hash is taken of.

use makrl_baselines::{ActorOutput, DdpgParams, DqnParams, MaddpgParams, NoiseKind};
use makrl_core::{ActionRule, LearnerError, ParamError};
use makrl_sr::{MakSrBuilder, MakSrParams, SrError};
use makrl_td::{MakTdBuilder, MakTdParams, TdError};
use serde::{Deserialize, Serialize};

use crate::reference::ReferencePolicy;

/// A config problem: (key below `algorithms.<name>`, message).
pub(crate) type KeyError = (String, String);

/// The presets of MAK-TD and MAK-SR.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KalmanPreset {
    /// Every paper-faithful choice (`faithful()`).
    Faithful,
    /// Every principled choice (`principled()`): the posterior at the TD fixed point and
    /// posterior sampling.
    Principled,
    /// The principled choices with the TD fixed point's point estimate and ε-greedy
    /// (`principled_lstd()`, the principled preset before the posterior estimators).
    PrincipledLstd,
    /// The principled choices with the paper's Kalman filters and UCB on their posterior
    /// (`principled_kalman()`).
    PrincipledKalman,
    /// The principled choices on a fixed Fourier basis in place of the RBF grid
    /// (`principled_fourier()`); the `fourier` override sets it.
    PrincipledFourier,
    /// The principled choices on learnt features, a ReLU torso's last hidden layer refitted
    /// into the head (`principled_torso()`); the `torso` override sets it.
    PrincipledTorso,
}

/// The presets of DQN, DDPG and MADDPG.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BaselinePreset {
    /// The paper's baseline code lineage (`paper_lineage()`).
    PaperLineage,
    /// The MADDPG paper's defaults (`openai_maddpg()`).
    OpenaiMaddpg,
}

/// The `estimator` override of MAK-TD and MAK-SR: `{ kind = "kalman" }` or
/// `{ kind = "instrumental", r = 100.0 }` or `{ kind = "posterior", r = 100.0, forgetting = 1.0 }`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum EstimatorOverride {
    /// The paper's filters: Alg. 1 with MMAE over the R candidates; Alg. 2 l.13 with `r_m` or
    /// `sr_bank`. (An empty struct variant, so that an extra key is refused.)
    Kalman {},
    /// Recursive instrumental-variable least squares with noise `r` (the TD fixed point;
    /// `makrl_td::Estimator`, `makrl_sr::SrEstimator`).
    Instrumental {
        /// Measurement noise.
        r: f64,
    },
    /// The instrumental estimate with its sandwich posterior at the TD fixed point
    /// (`makrl_kalman::LstdPosterior`; for MAK-SR, the posterior of w = Mᵀθ).
    Posterior {
        /// Measurement noise.
        r: f64,
        /// Forgetting factor 0 < β ≤ 1 (default 1: none).
        #[serde(default = "one")]
        forgetting: f64,
        /// The posterior's noise level: `"bank"` (default; MMAE over `r_candidates`) or
        /// `"robust"` (each step's squared innovation).
        #[serde(default = "bank_noise")]
        noise: makrl_mmae::PosteriorNoise,
    },
}

fn bank_noise() -> makrl_mmae::PosteriorNoise {
    makrl_mmae::PosteriorNoise::Bank
}

/// The `rbf_grid` override: an additive grid of 2-D RBFs (see `makrl_rbf::Layout`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridOverride {
    /// Centres per axis.
    pub per_axis: usize,
    /// Half-width of the grid in (scaled) observation units.
    pub range: f64,
    /// Standard deviation in grid spacings.
    #[serde(default = "one")]
    pub width: f64,
    /// Observation components per group.
    #[serde(default = "two")]
    pub group: usize,
}

fn one() -> f64 {
    1.0
}

fn two() -> usize {
    2
}

/// The `fourier` override of a Fourier preset: `{ order = 2, pairs = "anchor", range_scale = 1.0 }`,
/// every key optional (see `makrl_rbf::FourierConfig`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FourierOverride {
    /// The per-slice order n.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub order: Option<usize>,
    /// Which slice pairs are coupled: `"none"`, `"anchor"` (the own velocity with every other
    /// slice) or `"all"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pairs: Option<makrl_rbf::FourierPairs>,
    /// A factor on every slice's bounds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range_scale: Option<f64>,
}

/// The `torso` override of a torso preset: every key of `makrl_rbf::TorsoConfig`, each
/// optional, e.g. `{ lr = 3e-4, refit_every = 2500 }`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorsoOverride {
    /// Hidden widths; the last one sets the head's block length.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hidden: Option<Vec<usize>>,
    /// Adam's step size.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lr: Option<f64>,
    /// Minibatch size.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batch_size: Option<usize>,
    /// The target torso's soft-update rate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tau: Option<f64>,
    /// Transitions stored before the first torso step.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learning_starts: Option<usize>,
    /// One torso step every this many transitions.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub update_every: Option<usize>,
    /// Replay capacity, also the refit's window.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay_capacity: Option<usize>,
    /// Transitions between refits of the head (at the next episode end).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refit_every: Option<u64>,
    /// The refit's bootstrap actions: `"greedy"` or `"recorded"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refit_target: Option<makrl_rbf::RefitTarget>,
    /// The reward-model term's weight in the torso's loss.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reward_loss: Option<f64>,
    /// Clip the torso gradient's norm to this.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grad_clip: Option<f64>,
}

impl TorsoOverride {
    fn apply(&self, c: &mut makrl_rbf::TorsoConfig) {
        if let Some(h) = &self.hidden {
            c.hidden.clone_from(h);
        }
        c.lr = self.lr.unwrap_or(c.lr);
        c.batch_size = self.batch_size.unwrap_or(c.batch_size);
        c.tau = self.tau.unwrap_or(c.tau);
        c.learning_starts = self.learning_starts.unwrap_or(c.learning_starts);
        c.update_every = self.update_every.unwrap_or(c.update_every);
        c.replay_capacity = self.replay_capacity.unwrap_or(c.replay_capacity);
        c.refit_every = self.refit_every.unwrap_or(c.refit_every);
        c.refit_target = self.refit_target.unwrap_or(c.refit_target);
        c.reward_loss = self.reward_loss.unwrap_or(c.reward_loss);
        c.grad_clip = self.grad_clip.or(c.grad_clip);
    }
}

/// Which 2-D vectors of an observation get a stopping point (`overrides.stopping_points_on`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopsOn {
    /// Every 2-D vector after the own velocity (`makrl_rbf::RbfBank::with_stopping_points`).
    EveryVector,
    /// The relative positions only (`makrl_rbf::RbfBank::with_stopping_points_at`).
    RelativePositions,
    /// The relative positions and the agent's own absolute position, whose stop is its rest
    /// point ahead of it, p + c·v (`makrl_rbf::RbfBank::with_own_position_stop`).
    Positions,
}

impl StopsOn {
    /// Whether the stops are chosen from each agent's observation layout (the relative
    /// positions, and with [`StopsOn::Positions`] the own position).
    pub fn uses_layout(self) -> bool {
        matches!(self, Self::RelativePositions | Self::Positions)
    }
}

/// An override struct of one Kalman learner: the parameters MAK-TD and MAK-SR share, then the
/// learner's own. Unset fields are not serialised.
macro_rules! kalman_overrides {
    ($(#[$doc:meta])* $name:ident { $($(#[$fdoc:meta])* $field:ident : $ty:ty),* $(,)? }) => {
        $(#[$doc])*
        #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            /// Discount γ in [0, 1).
            #[serde(skip_serializing_if = "Option::is_none")]
            pub gamma: Option<f64>,
            /// Process noise Q_θ = q·I.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub q_theta: Option<f64>,
            /// Prior covariance P₀ = p₀·I.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub p0: Option<f64>,
            /// The MMAE candidate measurement-noise variances.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub r_candidates: Option<Vec<f64>>,
            /// RBFs per bank; with this or `rbf_width` the centres are random (with full
            /// covariances), also for a preset whose layout is a grid.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub n_rbf: Option<usize>,
            /// Input scale x̃ = scale · x before the RBFs (item 19).
            #[serde(skip_serializing_if = "Option::is_none")]
            pub input_scale: Option<f64>,
            /// Initial RBF width: Σ₀ = rbf_width · d · I in the scaled inputs (item 16).
            #[serde(skip_serializing_if = "Option::is_none")]
            pub rbf_width: Option<f64>,
            /// RBFs on an additive grid instead of random centres:
            /// `{ per_axis = 4, range = 1.5, width = 1.0, group = 2 }`. Not with `n_rbf` or
            /// `rbf_width`.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub rbf_grid: Option<GridOverride>,
            /// Stopping-point inputs with this coasting coefficient (0.4 for MPE's damping),
            /// on the additive grid (`makrl_rbf::RbfBank::with_stopping_points`).
            #[serde(skip_serializing_if = "Option::is_none")]
            pub stopping_points: Option<f64>,
            /// Which 2-D vectors of each agent's observation get a stopping point:
            /// `"every-vector"` (every one after the own velocity, the default) or
            /// `"relative-positions"` (only the positions of other bodies relative to the
            /// agent, from the scenario's `makrl_mpe::Env::observation_layout`) or
            /// `"positions"` (those and the agent's own absolute position p, whose stop is
            /// p + c·v, where the agent comes to rest).
            #[serde(skip_serializing_if = "Option::is_none")]
            pub stopping_points_on: Option<StopsOn>,
            /// RGD step size of the centres.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub rgd_lr_mu: Option<f64>,
            /// RGD step size of the widths.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub rgd_lr_sigma: Option<f64>,
            /// The training action rule, e.g. `{ rule = "epsilon-greedy", ... }`.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub action_rule: Option<ActionRule>,
            /// How θ (MAK-TD) or the successor matrix M (MAK-SR) is estimated.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub estimator: Option<EstimatorOverride>,
            /// The Fourier basis of a `principled-fourier` preset:
            /// `{ order = 2, pairs = "anchor", range_scale = 1.0 }`.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub fourier: Option<FourierOverride>,
            /// The torso of a `principled-torso` preset, e.g. `{ lr = 3e-4, refit_every = 2500 }`.
            #[serde(skip_serializing_if = "Option::is_none")]
            pub torso: Option<TorsoOverride>,
            $($(#[$fdoc])* #[serde(skip_serializing_if = "Option::is_none")] pub $field: Option<$ty>,)*
        }

        impl $name {
            /// True when nothing is overridden.
            pub fn is_empty(&self) -> bool {
                self == &Self::default()
            }

            /// The RBF and RGD settings of `rbf`, `rgd` and the feature kind `kind` with the
            /// feature overrides applied. RBF keys are refused on a Fourier preset, `fourier`
            /// on an RBF one.
            fn features(
                &self,
                mut rbf: makrl_rbf::RbfConfig,
                mut rgd: makrl_rbf::RgdParams,
                kind: makrl_rbf::FeatureKind,
            ) -> Result<(makrl_rbf::RbfConfig, makrl_rbf::RgdParams, makrl_rbf::FeatureKind), KeyError> {
                let preset_of = |key: &str| match key {
                    "fourier" => "principled-fourier",
                    _ => "principled-torso",
                };
                for (key, set, wanted) in [
                    ("fourier", self.fourier.is_some(), "fourier"),
                    ("torso", self.torso.is_some(), "torso"),
                ] {
                    if set && kind.name() != wanted {
                        return Err((
                            format!("overrides.{key}"),
                            format!("the preset's features are {}; use preset \"{}\"", kind.name(), preset_of(key)),
                        ));
                    }
                }
                if !kind.is_rbf() {
                    let rbf_keys = [
                        ("n_rbf", self.n_rbf.is_some()),
                        ("input_scale", self.input_scale.is_some()),
                        ("rbf_width", self.rbf_width.is_some()),
                        ("rbf_grid", self.rbf_grid.is_some()),
                        ("stopping_points", self.stopping_points.is_some()),
                        ("stopping_points_on", self.stopping_points_on.is_some()),
                        ("rgd_lr_mu", self.rgd_lr_mu.is_some()),
                        ("rgd_lr_sigma", self.rgd_lr_sigma.is_some()),
                    ];
                    if let Some((key, _)) = rbf_keys.iter().find(|(_, set)| *set) {
                        let what = if kind.name() == "fourier" { "a Fourier basis" } else { "a learnt torso" };
                        return Err((
                            format!("overrides.{key}"),
                            format!("the preset's features are {what}; `{key}` applies to RBF features"),
                        ));
                    }
                }
                match kind {
                    makrl_rbf::FeatureKind::Fourier(mut c) => {
                        if let Some(f) = self.fourier {
                            c.order = f.order.unwrap_or(c.order);
                            c.pairs = f.pairs.unwrap_or(c.pairs);
                            c.range_scale = f.range_scale.unwrap_or(c.range_scale);
                        }
                        return Ok((rbf, rgd, makrl_rbf::FeatureKind::Fourier(c)));
                    }
                    makrl_rbf::FeatureKind::Torso(mut c) => {
                        if let Some(t) = &self.torso {
                            t.apply(&mut c);
                        }
                        return Ok((rbf, rgd, makrl_rbf::FeatureKind::Torso(c)));
                    }
                    makrl_rbf::FeatureKind::Rbf => {}
                }
                if self.rbf_grid.is_some() {
                    for (key, set) in [("n_rbf", self.n_rbf.is_some()), ("rbf_width", self.rbf_width.is_some())] {
                        if set {
                            return Err((
                                format!("overrides.{key}"),
                                format!("`{key}` does not apply to grid features (`rbf_grid` sets their number and width)"),
                            ));
                        }
                    }
                }
                rbf.n_rbf = self.n_rbf.unwrap_or(rbf.n_rbf);
                if self.n_rbf.is_some() || self.rbf_width.is_some() {
                    // a count or a width of random RBFs: the paper's random centres with full
                    // covariances, whatever the preset's layout
                    rbf.layout = makrl_rbf::Layout::Random;
                    rbf.kind = makrl_rbf::CovarianceKind::Full;
                }
                rbf.input_scale = self.input_scale.unwrap_or(rbf.input_scale);
                if let Some(w) = self.rbf_width {
                    rbf.width = makrl_rbf::WidthInit::PerDimension(w);
                }
                if let Some(g) = self.rbf_grid {
                    rbf.layout = makrl_rbf::Layout::AdditiveGrid {
                        group: g.group,
                        per_axis: g.per_axis,
                        range: g.range,
                        width: g.width,
                    };
                }
                if let Some(c) = self.stopping_points {
                    rbf.stopping_points = Some(c);
                } else if self.stopping_points_on.is_some() {
                    return Err((
                        "overrides.stopping_points_on".into(),
                        "says where stopping points go, but `stopping_points` (their coefficient) is not set".into(),
                    ));
                }
                rgd.lr_mu = self.rgd_lr_mu.unwrap_or(rgd.lr_mu);
                rgd.lr_sigma = self.rgd_lr_sigma.unwrap_or(rgd.lr_sigma);
                Ok((rbf, rgd, kind))
            }
        }
    };
}

/// The shared overrides applied to a Kalman learner's builder `$b` (MakTdBuilder or
/// MakSrBuilder, which have the same setters for them).
macro_rules! apply_shared_kalman {
    ($o:expr, $b:expr) => {{
        let cur = $b.current().clone();
        let (rbf, rgd, features) = $o.features(cur.rbf, cur.rgd, cur.features)?;
        $b.gamma($o.gamma.unwrap_or(cur.gamma))
            .q_theta($o.q_theta.unwrap_or(cur.q_theta))
            .p0($o.p0.unwrap_or(cur.p0))
            .r_candidates($o.r_candidates.clone().unwrap_or(cur.r_candidates))
            .action_rule($o.action_rule.unwrap_or(cur.action_rule))
            .rbf(rbf)
            .rgd(rgd)
            .features(features)
    }};
}

kalman_overrides! {
    /// MAK-TD's overrides.
    TdOverrides {}
}

kalman_overrides! {
    /// MAK-SR's overrides.
    SrOverrides {
        /// SR process noise Q_M = q_M·I.
        q_m: f64,
        /// SR measurement noise R_M = r_M·I.
        r_m: f64,
        /// Candidate r_M values of a merged SR bank (item 25 P).
        sr_bank: Vec<f64>,
    }
}

impl TdOverrides {
    /// The overrides on `b`.
    pub fn apply(&self, b: MakTdBuilder) -> Result<MakTdBuilder, KeyError> {
        let estimator = b.current().estimator;
        let b = apply_shared_kalman!(self, b);
        Ok(b.estimator(match self.estimator {
            None => estimator,
            Some(EstimatorOverride::Kalman {}) => makrl_td::Estimator::Kalman,
            Some(EstimatorOverride::Instrumental { r }) => makrl_td::Estimator::Instrumental { r },
            Some(EstimatorOverride::Posterior { r, forgetting, noise }) => {
                makrl_td::Estimator::Posterior { r, forgetting, noise }
            }
        }))
    }
}

impl SrOverrides {
    /// The overrides on `b`.
    pub fn apply(&self, b: MakSrBuilder) -> Result<MakSrBuilder, KeyError> {
        let cur = b.current().clone();
        let b = apply_shared_kalman!(self, b);
        Ok(b.estimator(match self.estimator {
            None => cur.estimator,
            Some(EstimatorOverride::Kalman {}) => makrl_sr::SrEstimator::Kalman,
            Some(EstimatorOverride::Instrumental { r }) => makrl_sr::SrEstimator::Instrumental { r },
            Some(EstimatorOverride::Posterior { r, forgetting, noise }) => {
                makrl_sr::SrEstimator::Posterior { r, forgetting, noise }
            }
        })
        .q_m(self.q_m.unwrap_or(cur.q_m))
        .r_m(self.r_m.unwrap_or(cur.r_m))
        .sr_bank(self.sr_bank.clone().or(cur.sr_bank)))
    }
}

/// The overrides of the replay-based network learners (DQN, DDPG, MADDPG).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayOverrides {
    /// Discount γ in [0, 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f64>,
    /// Adam step size (DDPG: both actor and critic).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lr: Option<f64>,
    /// Minibatch size.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batch_size: Option<usize>,
    /// Replay capacity.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay_capacity: Option<usize>,
    /// One update every this many steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub update_every: Option<usize>,
    /// Soft target rate τ.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tau: Option<f64>,
    /// Hidden layer widths of every network.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hidden: Option<Vec<usize>>,
    /// Learning starts once the replay memory holds this many transitions: the warm-up, to be
    /// scaled to the budget of a short run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learning_starts: Option<usize>,
    /// DQN: the probability of a random action at the first update, ε₀ (the preset's
    /// `1 − greedy_start`; the lineage's 0.5).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epsilon_start: Option<f64>,
    /// DQN: the final probability of a random action, ε_end (the preset's `1 − greedy_max`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epsilon_end: Option<f64>,
    /// DQN: minibatch updates over which ε falls linearly from `epsilon_start` to
    /// `epsilon_end` (the preset's `(greedy_max − greedy_start) / greedy_increment`: 40,000 for
    /// the lineage, more than a 25,000-step run makes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epsilon_decay_updates: Option<usize>,
    /// DDPG and MADDPG: the standard deviation σ of the exploration noise (Ornstein–Uhlenbeck
    /// or Gaussian, whichever the preset uses; not for MADDPG's Gumbel-softmax actors).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_sigma: Option<f64>,
}

/// The fields every replay learner's parameters share, overridden on `$p`.
macro_rules! apply_replay {
    ($o:expr, $p:expr) => {
        $p.gamma = $o.gamma.unwrap_or($p.gamma);
        $p.batch_size = $o.batch_size.unwrap_or($p.batch_size);
        $p.replay_capacity = $o.replay_capacity.unwrap_or($p.replay_capacity);
        $p.update_every = $o.update_every.unwrap_or($p.update_every);
        $p.tau = $o.tau.unwrap_or($p.tau);
        $p.learning_starts = $o.learning_starts.unwrap_or($p.learning_starts);
    };
}

impl ReplayOverrides {
    /// True when nothing is overridden.
    pub fn is_empty(&self) -> bool {
        self == &Self::default()
    }

    /// Refuse the DQN-only ε keys on an actor-critic learner, and `noise_sigma` on DQN.
    fn refuse(&self, learner: &str, keys: &[(&str, bool)]) -> Result<(), KeyError> {
        for &(key, set) in keys {
            if set {
                return Err((format!("overrides.{key}"), format!("{learner} has no `{key}`")));
            }
        }
        Ok(())
    }

    fn epsilon_keys(&self) -> [(&'static str, bool); 3] {
        [
            ("epsilon_start", self.epsilon_start.is_some()),
            ("epsilon_end", self.epsilon_end.is_some()),
            ("epsilon_decay_updates", self.epsilon_decay_updates.is_some()),
        ]
    }

    /// The overrides on DQN's parameters. The ε keys set the lineage's greedy schedule:
    /// `greedy_start = 1 − ε₀`, `greedy_max = 1 − ε_end`, and `greedy_increment =
    /// (ε₀ − ε_end) / epsilon_decay_updates`; a key not given keeps the preset's value.
    pub fn apply_dqn(&self, mut p: DqnParams) -> Result<DqnParams, KeyError> {
        self.refuse("DQN", &[("noise_sigma", self.noise_sigma.is_some())])?;
        apply_replay!(self, p);
        p.lr = self.lr.unwrap_or(p.lr);
        p.hidden = self.hidden.clone().unwrap_or(p.hidden);
        if self.epsilon_keys().iter().any(|&(_, set)| set) {
            let start = self.epsilon_start.unwrap_or(1.0 - p.greedy_start);
            let end = self.epsilon_end.unwrap_or(1.0 - p.greedy_max);
            for (key, v) in [("epsilon_start", start), ("epsilon_end", end)] {
                if !(0.0..=1.0).contains(&v) {
                    return Err((format!("overrides.{key}"), format!("{v} is not a probability in [0, 1]")));
                }
            }
            if end > start {
                return Err((
                    "overrides.epsilon_end".into(),
                    format!("{end} is above epsilon_start ({start}): ε only falls"),
                ));
            }
            let updates = match self.epsilon_decay_updates {
                Some(0) => {
                    return Err(("overrides.epsilon_decay_updates".into(), "must be at least 1".into()));
                }
                Some(n) => n as f64,
                None if p.greedy_increment > 0.0 => ((p.greedy_max - p.greedy_start) / p.greedy_increment).max(1.0),
                None => 1.0,
            };
            p.greedy_start = 1.0 - start;
            p.greedy_max = 1.0 - end;
            p.greedy_increment = (start - end) / updates;
        }
        Ok(p)
    }

    /// The noise with `noise_sigma` applied, or an error naming the key when it has none.
    fn noise(&self, learner: &str, kind: NoiseKind) -> Result<NoiseKind, KeyError> {
        let Some(s) = self.noise_sigma else { return Ok(kind) };
        if !(s.is_finite() && s >= 0.0) {
            return Err(("overrides.noise_sigma".into(), format!("{s} is not a standard deviation (finite, ≥ 0)")));
        }
        match kind {
            NoiseKind::OrnsteinUhlenbeck { theta, dt, .. } => Ok(NoiseKind::OrnsteinUhlenbeck { theta, sigma: s, dt }),
            NoiseKind::Gaussian { .. } => Ok(NoiseKind::Gaussian { sigma: s }),
            NoiseKind::None => {
                Err(("overrides.noise_sigma".into(), format!("this {learner} preset adds no exploration noise")))
            }
        }
    }

    /// The overrides on DDPG's parameters (`lr` and `hidden` set actor and critic alike).
    pub fn apply_ddpg(&self, mut p: DdpgParams) -> Result<DdpgParams, KeyError> {
        self.refuse("DDPG", &self.epsilon_keys())?;
        apply_replay!(self, p);
        p.actor_lr = self.lr.unwrap_or(p.actor_lr);
        p.critic_lr = self.lr.unwrap_or(p.critic_lr);
        if let Some(h) = &self.hidden {
            p.actor_hidden = h.clone();
            p.critic_hidden = h.clone();
        }
        p.noise = self.noise("DDPG", p.noise)?;
        Ok(p)
    }

    /// The overrides on MADDPG's parameters (`hidden` sets actors and critics alike).
    pub fn apply_maddpg(&self, mut p: MaddpgParams) -> Result<MaddpgParams, KeyError> {
        self.refuse("MADDPG", &self.epsilon_keys())?;
        apply_replay!(self, p);
        p.lr = self.lr.unwrap_or(p.lr);
        if let Some(h) = &self.hidden {
            p.actor_hidden = h.clone();
            p.critic_hidden = h.clone();
        }
        p.output = match p.output {
            ActorOutput::Tanh { noise, clip } => ActorOutput::Tanh { noise: self.noise("MADDPG", noise)?, clip },
            other @ ActorOutput::GumbelSoftmax { .. } => {
                if self.noise_sigma.is_some() {
                    return Err((
                        "overrides.noise_sigma".into(),
                        "this MADDPG preset's Gumbel-softmax actors explore by sampling, with no added noise".into(),
                    ));
                }
                other
            }
        };
        Ok(p)
    }
}

/// One `[algorithms.<name>]` table: `learner = "mak-td"`, `preset = "faithful"`, optional
/// `overrides = { ... }`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "learner", rename_all = "kebab-case", deny_unknown_fields)]
pub enum AlgorithmConfig {
    /// MAK-TD (crates/td).
    MakTd {
        /// Its preset.
        preset: KalmanPreset,
        /// Single parameters changed from the preset.
        #[serde(default, skip_serializing_if = "TdOverrides::is_empty")]
        overrides: TdOverrides,
    },
    /// MAK-SR (crates/sr).
    MakSr {
        /// Its preset.
        preset: KalmanPreset,
        /// Single parameters changed from the preset.
        #[serde(default, skip_serializing_if = "SrOverrides::is_empty")]
        overrides: SrOverrides,
    },
    /// DQN (crates/baselines).
    Dqn {
        /// Its preset.
        preset: BaselinePreset,
        /// Single parameters changed from the preset.
        #[serde(default, skip_serializing_if = "ReplayOverrides::is_empty")]
        overrides: ReplayOverrides,
    },
    /// DDPG (crates/baselines).
    Ddpg {
        /// Its preset.
        preset: BaselinePreset,
        /// Single parameters changed from the preset.
        #[serde(default, skip_serializing_if = "ReplayOverrides::is_empty")]
        overrides: ReplayOverrides,
    },
    /// MADDPG (crates/baselines).
    Maddpg {
        /// Its preset.
        preset: BaselinePreset,
        /// Single parameters changed from the preset.
        #[serde(default, skip_serializing_if = "ReplayOverrides::is_empty")]
        overrides: ReplayOverrides,
    },
    /// A fixed policy that never learns; the anchors of score normalisation and of the
    /// results report.
    Reference {
        /// Which policy.
        preset: ReferencePolicy,
    },
}

/// Which learner an algorithm entry runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LearnerKind {
    /// MAK-TD.
    MakTd,
    /// MAK-SR.
    MakSr,
    /// DQN.
    Dqn,
    /// DDPG.
    Ddpg,
    /// MADDPG.
    Maddpg,
    /// A reference policy.
    Reference,
}

/// Any learner's preset, by name (what the pages group algorithms by).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PresetName {
    /// A Kalman learner's preset.
    Kalman(KalmanPreset),
    /// A network learner's preset.
    Baseline(BaselinePreset),
    /// A reference policy.
    Reference(ReferencePolicy),
}

/// The validated parameters of one algorithm entry.
#[derive(Clone, Debug, Serialize)]
pub enum LearnerParams {
    /// MAK-TD.
    Td(MakTdParams),
    /// MAK-SR.
    Sr(MakSrParams),
    /// DQN.
    Dqn(DqnParams),
    /// DDPG.
    Ddpg(DdpgParams),
    /// MADDPG.
    Maddpg(MaddpgParams),
    /// A reference policy.
    Reference(ReferencePolicy),
}

/// The override key that sets a learner's parameter field (where the names differ).
fn override_key(field: &str) -> String {
    let key = match field {
        "rgd.lr_mu" => "rgd_lr_mu",
        "rgd.lr_sigma" => "rgd_lr_sigma",
        "actor_lr" | "critic_lr" => "lr",
        "actor_hidden" | "critic_hidden" => "hidden",
        "width" => "rbf_width",
        "layout" => "rbf_grid",
        other => other,
    };
    format!("overrides.{key}")
}

fn param_key(e: ParamError) -> KeyError {
    (override_key(e.field), e.message)
}

fn td_error(e: TdError) -> KeyError {
    match e {
        TdError::Param(p) => param_key(p),
        TdError::Rbf(makrl_rbf::RbfError::Shape { what, message }) => (override_key(what), message),
        other => ("overrides".into(), other.to_string()),
    }
}

fn sr_error(e: SrError) -> KeyError {
    match e {
        SrError::Param(p) => param_key(p),
        SrError::Rbf(makrl_rbf::RbfError::Shape { what, message }) => (override_key(what), message),
        other => ("overrides".into(), other.to_string()),
    }
}

fn baseline_error(e: LearnerError) -> KeyError {
    match e {
        LearnerError::Param(p) => (override_key(p.field), p.to_string()),
        other => ("overrides".into(), other.to_string()),
    }
}

impl AlgorithmConfig {
    /// The learner.
    pub fn kind(&self) -> LearnerKind {
        match self {
            Self::MakTd { .. } => LearnerKind::MakTd,
            Self::MakSr { .. } => LearnerKind::MakSr,
            Self::Dqn { .. } => LearnerKind::Dqn,
            Self::Ddpg { .. } => LearnerKind::Ddpg,
            Self::Maddpg { .. } => LearnerKind::Maddpg,
            Self::Reference { .. } => LearnerKind::Reference,
        }
    }

    /// The preset.
    pub fn preset(&self) -> PresetName {
        match *self {
            Self::MakTd { preset, .. } | Self::MakSr { preset, .. } => PresetName::Kalman(preset),
            Self::Dqn { preset, .. } | Self::Ddpg { preset, .. } | Self::Maddpg { preset, .. } => {
                PresetName::Baseline(preset)
            }
            Self::Reference { preset } => PresetName::Reference(preset),
        }
    }

    /// Where this entry's stopping points go, if it overrides that.
    pub fn stops_on(&self) -> Option<StopsOn> {
        match self {
            Self::MakTd { overrides, .. } => overrides.stopping_points_on,
            Self::MakSr { overrides, .. } => overrides.stopping_points_on,
            _ => None,
        }
    }

    /// Whether the entry runs a faithful preset with no overrides: only then are its RGD step
    /// (ambiguities.md items 11–13 and 15, F), loss, θ̂₀ and RBFs the ones the report's account
    /// of dying RBFs describes.
    pub fn runs_unchanged_faithful_preset(&self) -> bool {
        self.preset() == PresetName::Kalman(KalmanPreset::Faithful) && !self.has_overrides()
    }

    /// Whether the entry overrides any parameter of its preset.
    pub fn has_overrides(&self) -> bool {
        match self {
            Self::MakTd { overrides, .. } => !overrides.is_empty(),
            Self::MakSr { overrides, .. } => !overrides.is_empty(),
            Self::Dqn { overrides, .. } | Self::Ddpg { overrides, .. } | Self::Maddpg { overrides, .. } => {
                !overrides.is_empty()
            }
            Self::Reference { .. } => false,
        }
    }

    /// The entry's parameters: its preset with the overrides applied, validated; an error
    /// names the key below `algorithms.<name>` that set the offending value.
    pub fn resolve(&self) -> Result<LearnerParams, KeyError> {
        let lineage = |p: &BaselinePreset| *p == BaselinePreset::PaperLineage;
        Ok(match self {
            Self::MakTd { preset, overrides } => {
                let b = match preset {
                    KalmanPreset::Faithful => MakTdParams::faithful(),
                    KalmanPreset::Principled => MakTdParams::principled(),
                    KalmanPreset::PrincipledLstd => MakTdParams::principled_lstd(),
                    KalmanPreset::PrincipledKalman => MakTdParams::principled_kalman(),
                    KalmanPreset::PrincipledFourier => MakTdParams::principled_fourier(),
                    KalmanPreset::PrincipledTorso => MakTdParams::principled_torso(),
                };
                LearnerParams::Td(overrides.apply(b)?.check().map_err(td_error)?)
            }
            Self::MakSr { preset, overrides } => {
                let b = match preset {
                    KalmanPreset::Faithful => MakSrParams::faithful(),
                    KalmanPreset::Principled => MakSrParams::principled(),
                    KalmanPreset::PrincipledLstd => MakSrParams::principled_lstd(),
                    KalmanPreset::PrincipledKalman => MakSrParams::principled_kalman(),
                    KalmanPreset::PrincipledFourier => MakSrParams::principled_fourier(),
                    KalmanPreset::PrincipledTorso => MakSrParams::principled_torso(),
                };
                LearnerParams::Sr(overrides.apply(b)?.check().map_err(sr_error)?)
            }
            Self::Dqn { preset, overrides } => {
                let p = if lineage(preset) { DqnParams::paper_lineage() } else { DqnParams::openai_maddpg() };
                LearnerParams::Dqn(overrides.apply_dqn(p)?.check().map_err(baseline_error)?)
            }
            Self::Ddpg { preset, overrides } => {
                let p = if lineage(preset) { DdpgParams::paper_lineage() } else { DdpgParams::openai_maddpg() };
                LearnerParams::Ddpg(overrides.apply_ddpg(p)?.check().map_err(baseline_error)?)
            }
            Self::Maddpg { preset, overrides } => {
                let p = if lineage(preset) { MaddpgParams::paper_lineage() } else { MaddpgParams::openai_maddpg() };
                LearnerParams::Maddpg(overrides.apply_maddpg(p)?.check().map_err(baseline_error)?)
            }
            Self::Reference { preset } => LearnerParams::Reference(*preset),
        })
    }

    /// The transitions a replay learner (DQN, DDPG, MADDPG) collects before its first update,
    /// its preset and overrides applied; `None` for the other learners (which update from the
    /// first step) and for an entry that does not resolve.
    pub fn replay_warm_up(&self) -> Option<usize> {
        match self.resolve().ok()? {
            LearnerParams::Dqn(p) => Some(p.learning_starts.max(p.batch_size)),
            LearnerParams::Ddpg(p) => Some(p.learning_starts.max(p.batch_size)),
            LearnerParams::Maddpg(p) => Some(p.learning_starts.max(p.batch_size)),
            LearnerParams::Td(p) => p.features.torso().map(|t| t.learning_starts.max(t.batch_size)),
            LearnerParams::Sr(p) => p.features.torso().map(|t| t.learning_starts.max(t.batch_size)),
            _ => None,
        }
    }
}

/// [`AlgorithmConfig::replay_warm_up`] as a function.
pub fn replay_warm_up(cfg: &AlgorithmConfig) -> Option<usize> {
    cfg.replay_warm_up()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(toml_text: &str) -> AlgorithmConfig {
        toml::from_str(toml_text).unwrap()
    }

    #[test]
    fn only_an_unchanged_faithful_preset_counts_as_the_papers_rgd() {
        for learner in ["mak-td", "mak-sr"] {
            let faithful = entry(&format!("learner = '{learner}'\npreset = 'faithful'"));
            assert!(faithful.runs_unchanged_faithful_preset(), "{learner}");
            // any override may change what the account describes (here the number of RBFs)
            let other = entry(&format!("learner = '{learner}'\npreset = 'faithful'\noverrides = {{ n_rbf = 4 }}"));
            assert!(!other.runs_unchanged_faithful_preset(), "{learner}");
            let slower =
                entry(&format!("learner = '{learner}'\npreset = 'faithful'\noverrides = {{ rgd_lr_mu = 1.0 }}"));
            assert!(!slower.runs_unchanged_faithful_preset(), "{learner}");
            let principled = entry(&format!("learner = '{learner}'\npreset = 'principled'"));
            assert!(!principled.runs_unchanged_faithful_preset(), "{learner}");
        }
        assert!(!entry("learner = 'dqn'\npreset = 'paper-lineage'").runs_unchanged_faithful_preset());
    }

    fn resolved(text: &str) -> Result<LearnerParams, KeyError> {
        entry(text).resolve()
    }

    #[test]
    fn the_epsilon_keys_set_dqns_greedy_schedule() {
        let p = match resolved(
            "learner = 'dqn'\npreset = 'paper-lineage'\noverrides = { epsilon_start = 1.0, epsilon_end = 0.05, epsilon_decay_updates = 5000 }",
        ) {
            Ok(LearnerParams::Dqn(p)) => p,
            other => panic!("{other:?}"),
        };
        assert_eq!(p.greedy_start, 0.0);
        assert_eq!(p.greedy_max, 0.95);
        assert_eq!(p.greedy_increment, 0.95 / 5000.0);
        // ε after k updates is 1 − min(greedy_start + k·increment, greedy_max): 0.05 from 5000
        let eps = |k: f64| 1.0 - (p.greedy_start + k * p.greedy_increment).min(p.greedy_max);
        assert!((eps(2500.0) - 0.525).abs() < 1e-12 && (eps(6000.0) - 0.05).abs() < 1e-12);
        // a key left out keeps the preset's: the lineage's 0.5 → 0.1 over 40,000 updates
        let q = match resolved("learner = 'dqn'\npreset = 'paper-lineage'\noverrides = { epsilon_end = 0.1 }") {
            Ok(LearnerParams::Dqn(q)) => q,
            other => panic!("{other:?}"),
        };
        let lineage = DqnParams::paper_lineage();
        assert!((q.greedy_start - lineage.greedy_start).abs() < 1e-15);
        assert!((q.greedy_increment - lineage.greedy_increment).abs() < 1e-15);
        for (bad, key) in [
            ("epsilon_start = 0.1, epsilon_end = 0.2", "overrides.epsilon_end"),
            ("epsilon_start = 1.5", "overrides.epsilon_start"),
            ("epsilon_decay_updates = 0", "overrides.epsilon_decay_updates"),
            ("noise_sigma = 0.2", "overrides.noise_sigma"),
        ] {
            let e =
                resolved(&format!("learner = 'dqn'\npreset = 'paper-lineage'\noverrides = {{ {bad} }}")).unwrap_err();
            assert_eq!(e.0, key, "{bad}: {e:?}");
        }
    }

    #[test]
    fn noise_sigma_sets_the_actor_critics_noise() {
        match resolved("learner = 'ddpg'\npreset = 'paper-lineage'\noverrides = { noise_sigma = 0.1 }") {
            Ok(LearnerParams::Ddpg(p)) => {
                assert_eq!(p.noise, NoiseKind::OrnsteinUhlenbeck { theta: 0.15, sigma: 0.1, dt: 0.01 })
            }
            other => panic!("{other:?}"),
        }
        match resolved("learner = 'maddpg'\npreset = 'paper-lineage'\noverrides = { noise_sigma = 0.5 }") {
            Ok(LearnerParams::Maddpg(p)) => assert_eq!(
                p.output,
                ActorOutput::Tanh {
                    noise: NoiseKind::OrnsteinUhlenbeck { theta: 0.15, sigma: 0.5, dt: 0.01 },
                    clip: 2.0
                }
            ),
            other => panic!("{other:?}"),
        }
        for text in [
            "learner = 'maddpg'\npreset = 'openai-maddpg'\noverrides = { noise_sigma = 0.5 }",
            "learner = 'ddpg'\npreset = 'paper-lineage'\noverrides = { noise_sigma = -1.0 }",
            "learner = 'ddpg'\npreset = 'paper-lineage'\noverrides = { epsilon_end = 0.1 }",
        ] {
            let e = resolved(text).unwrap_err();
            assert!(e.0 == "overrides.noise_sigma" || e.0 == "overrides.epsilon_end", "{text}: {e:?}");
        }
    }

    #[test]
    fn the_fourier_preset_takes_its_keys_and_refuses_the_rbf_ones() {
        for learner in ["mak-td", "mak-sr"] {
            let kind = |text: &str| match resolved(text) {
                Ok(LearnerParams::Td(p)) => Ok((p.features, p.rgd.lr_mu)),
                Ok(LearnerParams::Sr(p)) => Ok((p.features, p.rgd.lr_mu)),
                Ok(_) => unreachable!(),
                Err(e) => Err(e),
            };
            let base = format!("learner = '{learner}'\npreset = 'principled-fourier'");
            assert_eq!(
                kind(&base).unwrap(),
                (makrl_rbf::FeatureKind::Fourier(makrl_rbf::FourierConfig::default()), 0.0)
            );
            let set = kind(&format!("{base}\noverrides = {{ fourier = {{ order = 3, pairs = 'none' }} }}")).unwrap();
            let want = makrl_rbf::FourierConfig { order: 3, pairs: makrl_rbf::FourierPairs::None, range_scale: 1.0 };
            assert_eq!(set.0, makrl_rbf::FeatureKind::Fourier(want));
            for key in
                ["n_rbf = 4", "rbf_grid = { per_axis = 3, range = 1.0 }", "stopping_points = 0.4", "rgd_lr_mu = 1e-5"]
            {
                let (field, message) = kind(&format!("{base}\noverrides = {{ {key} }}")).unwrap_err();
                let name = key.split(' ').next().unwrap();
                assert_eq!(field, format!("overrides.{name}"));
                assert!(message.contains("Fourier basis"), "{message}");
            }
            let (field, message) = kind(&format!(
                "learner = '{learner}'\npreset = 'principled'\noverrides = {{ fourier = {{ order = 2 }} }}"
            ))
            .unwrap_err();
            assert_eq!(field, "overrides.fourier");
            assert!(message.contains("principled-fourier"), "{message}");
            // the basis's own bounds are the learners' check()
            let (field, message) = kind(&format!("{base}\noverrides = {{ fourier = {{ order = 9 }} }}")).unwrap_err();
            assert_eq!((field.as_str(), message.as_str()), ("overrides.fourier.order", "9 is not in 1..=8"));
            // a key the override does not have is a parse error
            assert!(
                toml::from_str::<AlgorithmConfig>(&format!("{base}\noverrides = {{ fourier = {{ degree = 2 }} }}"))
                    .is_err()
            );
        }
    }

    #[test]
    fn the_torso_preset_takes_its_keys_and_refuses_the_others() {
        let base = "learner = 'mak-td'\npreset = 'principled-torso'";
        let torso = |text: &str| match resolved(text) {
            Ok(LearnerParams::Td(p)) => Ok(p.features.torso().cloned().unwrap()),
            Ok(_) => unreachable!(),
            Err(e) => Err(e),
        };
        assert_eq!(torso(base).unwrap(), makrl_rbf::TorsoConfig::default());
        let set = torso(&format!(
            "{base}\noverrides = {{ torso = {{ hidden = [32, 16], lr = 1e-3, refit_every = 1000, refit_target = 'recorded' }} }}"
        ))
        .unwrap();
        assert_eq!((set.hidden.as_slice(), set.lr, set.refit_every), (&[32, 16][..], 1e-3, 1000));
        assert_eq!(set.refit_target, makrl_rbf::RefitTarget::Recorded);
        let (field, message) = torso(&format!("{base}\noverrides = {{ stopping_points = 0.4 }}")).unwrap_err();
        assert_eq!(field, "overrides.stopping_points");
        assert!(message.contains("learnt torso"), "{message}");
        let (field, message) = torso(&format!("{base}\noverrides = {{ fourier = {{ order = 2 }} }}")).unwrap_err();
        assert_eq!(field, "overrides.fourier");
        assert!(message.contains("principled-fourier"), "{message}");
        let (field, _) =
            resolved("learner = 'mak-td'\npreset = 'principled'\noverrides = { torso = { lr = 1e-3 } }").unwrap_err();
        assert_eq!(field, "overrides.torso");
        let (field, message) =
            torso(&format!("{base}\noverrides = {{ torso = {{ hidden = [64, 999] }} }}")).unwrap_err();
        assert_eq!(field, "overrides.torso.hidden", "{message}");
        // the replay's warm-up is the torso's
        let warm = entry(&format!("{base}\noverrides = {{ torso = {{ learning_starts = 500 }} }}"));
        assert_eq!(warm.replay_warm_up(), Some(500));
        match resolved("learner = 'mak-sr'\npreset = 'principled-torso'") {
            Ok(LearnerParams::Sr(p)) => assert_eq!(p.features.torso().unwrap().reward_loss, 1.0),
            other => panic!("{other:?}"),
        }
    }
}
