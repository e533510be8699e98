//! Learned features: the last hidden layer of a small ReLU network under the Kalman head,
//! φ(s, a) = e_a ⊗ [1, h_ψ(s)] (Eq. 30n's layout, with ψ learnt).
//!
//! Three copies of the torso take part (docs/algorithms.md, "Learned features"):
//!
//! * ψ_h, the **head's** copy ([`TorsoFeatures`]): what φ is. It changes only at a refit, which
//!   rebuilds the head's posterior exactly from the replay on the new features, so between
//!   refits the head is the fixed-feature estimator whose calibration is proven;
//! * ψ, the **online** torso ([`TorsoTrainer`]), trained by Adam on DQN's semi-gradient TD loss
//!   through the head's mean weights w (BDQN, Azizzadenesheli et al. 2018):
//!
//!   ```text
//!   q_j = w_{a_j,0} + w_{a_j,1:}ᵀ h_ψ(x_j)
//!   y_j = r_j + γ_j max_a' (w_{a',0} + w_{a',1:}ᵀ h_ψ⁻(x'_j))      γ_j = 0 at a cut terminal
//!   ρ_j = θ_{a_j,0} + θ_{a_j,1:}ᵀ h_ψ(x_j) − r_j                    (a reward model θ, MAK-SR)
//!   ℓ(ψ) = (1/2B) Σ_j (q_j − y_j)² + (λ_r/2B) Σ_j ρ_j²
//!   ```
//!
//!   with ∂ℓ/∂h_ψ(x_j) = ((q_j − y_j) w_{a_j,1:} + λ_r ρ_j θ_{a_j,1:}) / B; the head is not a
//!   parameter of ℓ;
//! * ψ⁻, its **target**, a soft copy (rate τ) after every step, as DQN's.
//!
//! [`TorsoFeatures::hidden_into`] is a per-sample forward pass in f32 with a fixed order of
//! operations, so that acting, learning and refitting see bit-identical φ (a batched matrix
//! product may round differently with the batch size).

use makrl_core::MakrlRng;
use makrl_nn::mlp::{Activation, Adam, Backprop, Cache, Grads, Mlp, resize};
use makrl_nn::replay::Replay;

use crate::bank::{MAX_DIM, RbfError};
use crate::config::MAX_FEATURES;
use crate::map::{BlockFeatures, check_action, check_obs, with_block};

/// The widest hidden layer a torso may have.
pub const MAX_TORSO_WIDTH: usize = 256;

/// The most hidden layers a torso may have.
pub const MAX_TORSO_LAYERS: usize = 4;

/// The largest gradient norm a torso step applies: beyond it (or at a non-finite loss) the step
/// is skipped and reported ([`TorsoStep::skipped`]), since Adam's second moments, g² in f32,
/// would overflow to ∞ near 1.8·10¹⁹ and freeze the torso for good.
pub const MAX_TORSO_GRAD_NORM: f64 = 1e15;

/// How a torso is shaped and trained. The defaults are the tuned DQN row's optimiser settings
/// (docs/results/tuned_rows.toml) on a [d → 64 → 32] network.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorsoConfig {
    /// Hidden widths; the last one is the head's block length − 1.
    pub hidden: Vec<usize>,
    /// Adam's step size.
    pub lr: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// The target torso's soft-update rate τ in (0, 1].
    pub tau: f64,
    /// Transitions stored before the first step (at least `batch_size` are always waited for).
    pub learning_starts: usize,
    /// One step every this many transitions.
    pub update_every: usize,
    /// Replay capacity: also the window a refit reads.
    pub replay_capacity: usize,
    /// Clip the gradient's norm to this, if set.
    pub grad_clip: Option<f64>,
    /// Refit the head at the first episode end this many transitions after the last refit.
    pub refit_every: u64,
    /// λ_r, the weight of the reward-model term (0: none).
    pub reward_loss: f64,
    /// The bootstrap actions a refit uses.
    pub refit_target: RefitTarget,
}

/// The bootstrap action a*_j a refit puts in h_j = φ_j − γ φ(x'_j, a*_j).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RefitTarget {
    /// argmax_a' φ(x'_j, a')ᵀw under the head's weights before the refit, on the new torso:
    /// the greedy action of the network the torso was trained as.
    #[default]
    Greedy,
    /// The action the head bootstrapped on when it learnt from the transition (with a torso
    /// that has not changed, the refit then reproduces the recursion exactly).
    Recorded,
}

impl Default for TorsoConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 32],
            lr: 3.24e-4,
            batch_size: 32,
            tau: 0.00208,
            learning_starts: 137,
            update_every: 1,
            replay_capacity: 10_000,
            grad_clip: None,
            refit_every: 2500,
            reward_loss: 0.0,
            refit_target: RefitTarget::Greedy,
        }
    }
}

fn shape(what: &'static str, message: String) -> RbfError {
    RbfError::Shape { what, message }
}

impl TorsoConfig {
    /// Check the settings: 1 to [`MAX_TORSO_LAYERS`] hidden widths in 1..=[`MAX_TORSO_WIDTH`],
    /// lr in (0, 1], τ in (0, 1], batch 1 ≤ batch ≤ capacity ≤ 10⁷, update_every ≥ 1,
    /// refit_every ≥ 1, λ_r finite in [0, 10⁶], a clip finite and positive.
    pub fn validate(&self) -> Result<(), RbfError> {
        if !(1..=MAX_TORSO_LAYERS).contains(&self.hidden.len()) {
            return Err(shape("torso.hidden", format!("{} layers, not 1 to {MAX_TORSO_LAYERS}", self.hidden.len())));
        }
        if let Some(w) = self.hidden.iter().find(|w| !(1..=MAX_TORSO_WIDTH).contains(*w)) {
            return Err(shape("torso.hidden", format!("a width of {w}, not 1 to {MAX_TORSO_WIDTH}")));
        }
        let unit = |what, v: f64| {
            if v > 0.0 && v <= 1.0 { Ok(()) } else { Err(shape(what, format!("{v} is not in (0, 1]"))) }
        };
        unit("torso.lr", self.lr)?;
        unit("torso.tau", self.tau)?;
        if !(1..=makrl_nn::replay::MAX_REPLAY).contains(&self.replay_capacity) {
            return Err(shape(
                "torso.replay_capacity",
                format!("{} is not in 1..={}", self.replay_capacity, makrl_nn::replay::MAX_REPLAY),
            ));
        }
        if !(1..=self.replay_capacity).contains(&self.batch_size) {
            return Err(shape("torso.batch_size", format!("{} is not in 1..=replay_capacity", self.batch_size)));
        }
        if self.update_every == 0 {
            return Err(shape("torso.update_every", "must be at least 1".into()));
        }
        if self.refit_every == 0 {
            return Err(shape("torso.refit_every", "must be at least 1".into()));
        }
        if !(self.reward_loss >= 0.0 && self.reward_loss <= 1e6) {
            return Err(shape("torso.reward_loss", format!("{} is not in [0, 1e6]", self.reward_loss)));
        }
        if let Some(c) = self.grad_clip.filter(|c| !(c.is_finite() && *c > 0.0)) {
            return Err(shape("torso.grad_clip", format!("{c} is not finite and positive")));
        }
        Ok(())
    }
}

/// The head's copy of the torso: φ(s, a) = e_a ⊗ [1, h(s)], h the last hidden layer.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TorsoFeatures {
    net: Mlp<f32>,
    n_actions: usize,
}

impl TorsoFeatures {
    /// A torso [obs_dim → hidden…] with ReLU on every layer, weights drawn from `rng`.
    pub fn new(obs_dim: usize, n_actions: usize, cfg: &TorsoConfig, rng: &mut MakrlRng) -> Result<Self, RbfError> {
        cfg.validate()?;
        if n_actions == 0 {
            return Err(shape("actions", "at least one action is needed".into()));
        }
        if !(1..=MAX_DIM).contains(&obs_dim) {
            return Err(shape("observation", format!("dimension {obs_dim} is not in 1..={MAX_DIM}")));
        }
        let last = cfg.hidden[cfg.hidden.len() - 1];
        if n_actions.checked_mul(last + 1).is_none_or(|l| l > MAX_FEATURES) {
            return Err(shape(
                "torso",
                format!("{n_actions} actions × ({last} units + 1) are more than {MAX_FEATURES}"),
            ));
        }
        let sizes: Vec<usize> = std::iter::once(obs_dim).chain(cfg.hidden.iter().copied()).collect();
        Ok(Self { net: Mlp::new(&sizes, Activation::Relu, Activation::Relu, rng), n_actions })
    }

    /// The network.
    pub fn net(&self) -> &Mlp<f32> {
        &self.net
    }

    /// Replace the network by a copy of `net` (of the same shape; a refit's ψ_h ← ψ).
    pub fn set_net(&mut self, net: &Mlp<f32>) {
        self.net = net.clone();
    }

    /// h(s), the last hidden layer, into `out` (its width): the input rounded to f32, each
    /// layer y = max(0, b + Σ_k W_{·k} x_k) summed column by column in index order, in f32.
    pub fn hidden_into(&self, s: &[f64], out: &mut [f64]) {
        const BUF: usize = if MAX_TORSO_WIDTH > MAX_DIM { MAX_TORSO_WIDTH } else { MAX_DIM };
        let (mut x, mut y) = ([0.0f32; BUF], [0.0f32; BUF]);
        for (xi, si) in x.iter_mut().zip(s) {
            *xi = *si as f32;
        }
        let mut width = s.len();
        for layer in &self.net.layers {
            let out_w = layer.b.len();
            y[..out_w].copy_from_slice(&layer.b);
            for (k, xk) in x[..width].iter().enumerate() {
                for (yo, wk) in y[..out_w].iter_mut().zip(layer.w.col_as_slice(k)) {
                    *yo += wk * xk;
                }
            }
            for (xo, yo) in x[..out_w].iter_mut().zip(&y[..out_w]) {
                *xo = yo.max(0.0);
            }
            width = out_w;
        }
        for (o, v) in out.iter_mut().zip(&x[..width]) {
            *o = f64::from(*v);
        }
    }

    fn check(&self, s: &[f64]) -> Result<(), RbfError> {
        check_obs(s, self.obs_dim())?;
        if s.iter().any(|v| v.abs() > f64::from(f32::MAX)) {
            return Err(RbfError::NonFinite { what: "observation (beyond f32)" });
        }
        Ok(())
    }
}

impl BlockFeatures for TorsoFeatures {
    fn n_actions(&self) -> usize {
        self.n_actions
    }

    fn block_len(&self) -> usize {
        self.net.out_dim() + 1
    }

    fn obs_dim(&self) -> usize {
        self.net.in_dim()
    }

    fn block_into(&self, s: &[f64], a: usize, block: &mut [f64]) -> Result<(), RbfError> {
        self.check(s)?;
        check_action(a, self.n_actions)?;
        block[0] = 1.0;
        self.hidden_into(s, &mut block[1..]);
        Ok(())
    }

    /// h(s) is evaluated once for all actions; allocation-free for widths below 256.
    fn for_each_block(&self, s: &[f64], mut f: impl FnMut(usize, &[f64])) -> Result<(), RbfError> {
        self.check(s)?;
        with_block(self.block_len(), |block| {
            block[0] = 1.0;
            self.hidden_into(s, &mut block[1..]);
            for a in 0..self.n_actions {
                f(a, block);
            }
            Ok(())
        })
    }

    fn memory_bytes(&self) -> usize {
        self.net.memory_bytes()
    }
}

/// The online torso ψ, its target ψ⁻, Adam, and the replay the torso steps and the head's
/// refits read. A stored action row is `[a, a*]`: the action taken and the bootstrap action
/// the head used.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct TorsoTrainer {
    online: Mlp<f32>,
    target: Mlp<f32>,
    adam: Adam<f32>,
    grads: Grads<f32>,
    cache: Cache<f32>,
    target_cache: Cache<f32>,
    /// scratch of the backward pass and ∂ℓ/∂h of the last batch, rebuilt by every step
    #[serde(skip)]
    backprop: Backprop<f32>,
    #[serde(skip, default = "makrl_nn::mlp::empty_mat")]
    d_out: faer::Mat<f32>,
    replay: Replay,
    rng: MakrlRng,
    /// transitions pushed
    steps: u64,
    /// transitions pushed since the last refit (or the start)
    since_refit: u64,
    /// the head's weights w and the reward model θ in f32, rebuilt by every step
    #[serde(skip)]
    w: Vec<f32>,
    #[serde(skip)]
    theta: Vec<f32>,
}

/// What one step of the torso measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorsoStep {
    /// (1/2B) Σ (q_j − y_j)².
    pub td_loss: f64,
    /// (1/2B) Σ ρ_j² (0 without a reward model).
    pub reward_loss: f64,
    /// The step was not applied: a non-finite loss, or a gradient norm beyond
    /// [`MAX_TORSO_GRAD_NORM`] (the torso and Adam are left as they were).
    pub skipped: bool,
}

impl TorsoTrainer {
    /// A trainer whose online and target torsos start as `head`'s network, with its replay and
    /// its own random stream (minibatches).
    pub fn new(cfg: &TorsoConfig, head: &TorsoFeatures, rng: MakrlRng) -> Result<Self, RbfError> {
        cfg.validate()?;
        let replay = Replay::try_new(cfg.replay_capacity, head.obs_dim(), 2)
            .map_err(|e| shape("torso.replay_capacity", e.to_string()))?;
        let online = head.net.clone();
        Ok(Self {
            adam: Adam::new(&online, cfg.lr),
            grads: Grads::zeros_like(&online),
            target: online.clone(),
            online,
            cache: Cache::default(),
            target_cache: Cache::default(),
            backprop: Backprop::default(),
            d_out: makrl_nn::mlp::empty_mat(),
            replay,
            rng,
            steps: 0,
            since_refit: 0,
            w: Vec::new(),
            theta: Vec::new(),
        })
    }

    /// The online torso ψ.
    pub fn online(&self) -> &Mlp<f32> {
        &self.online
    }

    /// The replay.
    pub fn replay(&self) -> &Replay {
        &self.replay
    }

    /// Transitions pushed so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Store a transition: observation, action a, bootstrap action a*, reward, next
    /// observation, whether it ended at a terminal.
    pub fn push(&mut self, x: &[f64], a: usize, a_star: usize, reward: f64, next: &[f64], terminal: bool) {
        self.replay.push(x, &[a as f64, a_star as f64], reward, next, terminal);
        self.steps += 1;
        self.since_refit += 1;
    }

    /// Whether a torso step is due after the last push.
    pub fn step_due(&self, cfg: &TorsoConfig) -> bool {
        self.replay.len() >= cfg.learning_starts.max(cfg.batch_size) && self.steps % cfg.update_every as u64 == 0
    }

    /// Whether a refit is due at an episode end: `refit_every` transitions since the last one,
    /// and the torso has begun to learn.
    pub fn refit_due(&self, cfg: &TorsoConfig) -> bool {
        self.since_refit >= cfg.refit_every && self.replay.len() >= cfg.learning_starts.max(cfg.batch_size)
    }

    /// Note that the head was refitted (from this trainer's online torso).
    pub fn refitted(&mut self) {
        self.since_refit = 0;
    }

    /// One Adam step of ℓ(ψ) (module docs) on a minibatch, with the head's weights `w`
    /// (length D·(units + 1)), the reward model `theta` (same layout; used when
    /// `cfg.reward_loss` is positive), discount `gamma` and `cut` whether a terminal
    /// transition bootstraps nothing. A non-finite loss or a gradient norm beyond
    /// [`MAX_TORSO_GRAD_NORM`] leaves the torso and Adam as they were, and the step says so
    /// ([`TorsoStep::skipped`]) for the caller to report.
    pub fn step(&mut self, cfg: &TorsoConfig, w: &[f64], theta: Option<&[f64]>, gamma: f64, cut: bool) -> TorsoStep {
        let idx = self.replay.sample(cfg.batch_size, &mut self.rng);
        let (d, b) = (self.replay.obs_dim(), idx.len());
        let m = self.online.out_dim() + 1;
        let n_actions = w.len() / m;
        self.w.clear();
        self.w.extend(w.iter().map(|v| *v as f32));
        let lambda = cfg.reward_loss as f32;
        let with_reward = lambda > 0.0 && theta.is_some();
        self.theta.clear();
        if let Some(t) = theta.filter(|_| with_reward) {
            self.theta.extend(t.iter().map(|v| *v as f32));
        }
        let (x, xn) = (self.cache.input_mut(d, b), self.target_cache.input_mut(d, b));
        for (j, &e) in idx.iter().enumerate() {
            x.col_as_slice_mut(j).copy_from_slice(self.replay.obs(e));
            xn.col_as_slice_mut(j).copy_from_slice(self.replay.next_obs(e));
        }
        self.online.forward_cached(&mut self.cache);
        self.target.forward_cached(&mut self.target_cache);
        let (h, hn) = (self.cache.output(), self.target_cache.output());
        resize(&mut self.d_out, m - 1, b);
        let (g32, inv_b) = (gamma as f32, 1.0 / b.max(1) as f32);
        let (mut td_loss, mut reward_loss) = (0.0f32, 0.0f32);
        let value = |wts: &[f32], a: usize, col: &[f32]| {
            let blk = &wts[a * m..(a + 1) * m];
            blk[0] + blk[1..].iter().zip(col).map(|(x, y)| x * y).sum::<f32>()
        };
        for (j, &e) in idx.iter().enumerate() {
            let a = self.replay.action(e)[0] as usize;
            let r = self.replay.reward(e);
            let q = value(&self.w, a, h.col_as_slice(j));
            let boot = if cut && self.replay.terminal(e) {
                0.0
            } else {
                let hn_j = hn.col_as_slice(j);
                g32 * (0..n_actions).map(|a2| value(&self.w, a2, hn_j)).fold(f32::NEG_INFINITY, f32::max)
            };
            let td = q - (r + boot);
            td_loss += 0.5 * td * td;
            let col = self.d_out.col_as_slice_mut(j);
            for (g, wk) in col.iter_mut().zip(&self.w[a * m + 1..(a + 1) * m]) {
                *g = td * wk * inv_b;
            }
            if with_reward {
                let rho = value(&self.theta, a, h.col_as_slice(j)) - r;
                reward_loss += 0.5 * lambda * rho * rho;
                for (g, tk) in col.iter_mut().zip(&self.theta[a * m + 1..(a + 1) * m]) {
                    *g += lambda * rho * tk * inv_b;
                }
            }
        }
        let mut out = TorsoStep {
            td_loss: f64::from(td_loss * inv_b),
            reward_loss: f64::from(reward_loss * inv_b),
            skipped: false,
        };
        if !(out.td_loss.is_finite() && out.reward_loss.is_finite()) {
            out.skipped = true;
            return out;
        }
        self.online.backward_into(&self.cache, &self.d_out, Some(&mut self.grads), &mut self.backprop, false);
        let norm = f64::from(self.grads.norm());
        if !(norm.is_finite() && norm <= MAX_TORSO_GRAD_NORM) {
            // the gradient is scratch, but it is saved with the learner: leave none behind
            self.grads = Grads::zeros_like(&self.online);
            out.skipped = true;
            return out;
        }
        if let Some(c) = cfg.grad_clip {
            self.grads.clip_norm(c as f32);
        }
        self.adam.step(&mut self.online, &self.grads);
        self.target.soft_update_from(&self.online, cfg.tau as f32);
        out
    }

    /// Store a transition (x, a, the bootstrap action a*, r, x', terminal) and take a torso
    /// step when one is due, with the head's weights `w`, the reward model `theta`, the
    /// discount and the terminal rule; returns the step's losses if one ran, and whether a
    /// refit is due (only at an `episode_end`).
    #[allow(clippy::too_many_arguments)]
    pub fn observe(
        &mut self,
        cfg: &TorsoConfig,
        x: &[f64],
        (a, a_star): (usize, usize),
        reward: f64,
        next: &[f64],
        terminal: bool,
        (w, theta): (&[f64], Option<&[f64]>),
        (gamma, cut, episode_end): (f64, bool, bool),
    ) -> (Option<TorsoStep>, bool) {
        self.push(x, a, a_star, reward, next, terminal);
        let step = self.step_due(cfg).then(|| self.step(cfg, w, theta, gamma, cut));
        (step, episode_end && self.refit_due(cfg))
    }

    /// Begin a refit: the head's torso becomes a copy of the online one, and the replay's
    /// transitions come back with the bootstrap actions of `target` (greedy under the
    /// pre-refit weights `w_old` on the new torso, or the recorded ones). Returns the head's
    /// previous network, to put back if the refit fails.
    pub fn begin_refit(
        &mut self,
        head: &mut TorsoFeatures,
        w_old: &[f64],
        target: RefitTarget,
    ) -> Result<(Mlp<f32>, RefitBatch), RbfError> {
        let stored = self.stored();
        let old = std::mem::replace(&mut head.net, self.online.clone());
        self.since_refit = 0;
        let mut next_actions = Vec::with_capacity(stored.len());
        for t in &stored {
            next_actions.push(match target {
                RefitTarget::Greedy => head.greedy(&t.next, w_old)?.0,
                RefitTarget::Recorded => t.recorded_next_action,
            });
        }
        Ok((old, RefitBatch { stored, next_actions }))
    }

    /// The replay's transitions, oldest first, as (x, [a, a*], r, x', terminal) rows widened
    /// to f64.
    pub fn stored(&self) -> Vec<StoredTransition> {
        self.replay
            .chronological()
            .map(|e| {
                let act = self.replay.action(e);
                StoredTransition {
                    x: self.replay.obs(e).iter().map(|v| f64::from(*v)).collect(),
                    action: act[0] as usize,
                    recorded_next_action: act[1] as usize,
                    reward: f64::from(self.replay.reward(e)),
                    next: self.replay.next_obs(e).iter().map(|v| f64::from(*v)).collect(),
                    terminal: self.replay.terminal(e),
                }
            })
            .collect()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        2 * self.online.memory_bytes() + self.adam.memory_bytes(&self.online) + self.replay.memory_bytes()
    }
}

/// The transitions a refit reads, with their bootstrap actions.
#[derive(Clone, Debug, PartialEq)]
pub struct RefitBatch {
    stored: Vec<StoredTransition>,
    next_actions: Vec<usize>,
}

impl RefitBatch {
    /// The transitions as the refit's sums take them: γ_j = `gamma`, or 0 at a terminal when
    /// `cut`.
    pub fn transitions(&self, gamma: f64, cut: bool) -> Vec<crate::GramTransition<'_>> {
        self.stored
            .iter()
            .zip(&self.next_actions)
            .map(|(t, &next_action)| crate::GramTransition {
                x: &t.x,
                action: t.action,
                reward: t.reward,
                next: &t.next,
                next_action,
                discount: if t.terminal && cut { 0.0 } else { gamma },
            })
            .collect()
    }
}

/// One stored transition, widened.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredTransition {
    /// x.
    pub x: Vec<f64>,
    /// a.
    pub action: usize,
    /// The bootstrap action the head used when it learnt from this transition.
    pub recorded_next_action: usize,
    /// r, as stored (f32).
    pub reward: f64,
    /// x'.
    pub next: Vec<f64>,
    /// Whether it ended at a terminal.
    pub terminal: bool,
}

/// A decoded head torso: a valid network of 1 to [`MAX_TORSO_LAYERS`] ReLU layers on an
/// observation of at most [`MAX_DIM`] components, widths at most [`MAX_TORSO_WIDTH`], at least
/// one action and at most [`MAX_FEATURES`] features.
impl makrl_core::Validate for TorsoFeatures {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        path.check_at_least("n_actions", self.n_actions, 1)?;
        path.child("net", &self.net)?;
        path.check_len_at_most("net.layers", self.net.layers.len(), MAX_TORSO_LAYERS)?;
        path.check_in("net (input)", self.net.in_dim() as f64, 1.0, MAX_DIM as f64)?;
        for (k, layer) in self.net.layers.iter().enumerate() {
            if layer.act != Activation::Relu {
                return Err(path.invalid(&format!("net.layers[{k}].act"), "a torso layer is ReLU"));
            }
            path.check_in(&format!("net.layers[{k}] (width)"), layer.b.len() as f64, 1.0, MAX_TORSO_WIDTH as f64)?;
        }
        if self.n_actions.checked_mul(self.block_len()).is_none_or(|l| l > MAX_FEATURES) {
            return Err(path.invalid("n_actions", format!("more than {MAX_FEATURES} features")));
        }
        Ok(())
    }
}

impl TorsoTrainer {
    /// Check a decoded trainer, at `path`, for the head torso `head` and settings `cfg`: the
    /// online and target torsos valid and of the head's shape, Adam and the gradients shaped
    /// like them, the caches valid, the replay of the settings' capacity over the head's
    /// observation with `[a, a*]` rows of action indices, the counters in range (the
    /// transitions since the refit at most those pushed).
    pub fn validate_for(
        &self,
        path: &mut makrl_core::FieldPath,
        head: &TorsoFeatures,
        cfg: &TorsoConfig,
    ) -> Result<(), makrl_core::InvalidState> {
        path.at("online", |p| head.net.validate_copy(p, &self.online))?;
        path.at("target", |p| head.net.validate_copy(p, &self.target))?;
        path.at("adam", |p| self.adam.validate_for(p, &self.online))?;
        path.at("grads", |p| self.grads.validate_like(p, &self.online, false))?;
        path.child("cache", &self.cache)?;
        path.child("target_cache", &self.target_cache)?;
        path.at("replay", |p| {
            self.replay.validate_for(p, head.obs_dim(), 2, cfg.replay_capacity)?;
            for e in 0..self.replay.len() {
                for &v in self.replay.action(e) {
                    if v.fract() != 0.0 || v < 0.0 || v as usize >= head.n_actions {
                        return Err(p.invalid("actions", format!("transition {e}: {v} is not an action index")));
                    }
                }
            }
            Ok(())
        })?;
        path.check_counter("steps", self.steps)?;
        path.check_counter("since_refit", self.since_refit)?;
        if self.since_refit > self.steps {
            return Err(path.invalid("since_refit", "more than the transitions pushed"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use makrl_nn::mlp::Cache;
    use rand::{RngExt, SeedableRng};

    fn torso(obs_dim: usize) -> TorsoFeatures {
        TorsoFeatures::new(obs_dim, 3, &TorsoConfig::default(), &mut MakrlRng::seed_from_u64(4)).unwrap()
    }

    #[test]
    fn the_per_sample_forward_is_the_networks() {
        let t = torso(18);
        let mut rng = MakrlRng::seed_from_u64(1);
        let mut h = vec![0.0; 32];
        for _ in 0..20 {
            let s: Vec<f64> = (0..18).map(|_| rng.random_range(-2.0..2.0)).collect();
            t.hidden_into(&s, &mut h);
            let x = faer::Mat::from_fn(18, 1, |i, _| s[i] as f32);
            let mut cache = Cache::default();
            t.net().forward(&x, &mut cache);
            for (i, v) in h.iter().enumerate() {
                let want = f64::from(cache.output()[(i, 0)]);
                assert!((v - want).abs() <= 1e-5 * want.abs().max(1.0), "unit {i}: {v} vs {want}");
            }
            // the block and the replay's rounded copy of s give the same bits
            let rounded: Vec<f64> = s.iter().map(|v| f64::from(*v as f32)).collect();
            let (mut a, mut b) = (vec![0.0; 33], vec![0.0; 33]);
            t.block_into(&s, 2, &mut a).unwrap();
            t.block_into(&rounded, 2, &mut b).unwrap();
            assert_eq!(a, b);
            assert_eq!(a[0], 1.0);
            assert_eq!(&a[1..], &h[..]);
        }
    }

    #[test]
    fn bad_settings_are_refused_naming_the_key() {
        let c = TorsoConfig::default();
        for (bad, key) in [
            (TorsoConfig { hidden: vec![], ..c.clone() }, "torso.hidden"),
            (TorsoConfig { hidden: vec![64, 300], ..c.clone() }, "torso.hidden"),
            (TorsoConfig { hidden: vec![8; 5], ..c.clone() }, "torso.hidden"),
            (TorsoConfig { lr: 0.0, ..c.clone() }, "torso.lr"),
            (TorsoConfig { tau: 1.5, ..c.clone() }, "torso.tau"),
            (TorsoConfig { batch_size: 20_000, ..c.clone() }, "torso.batch_size"),
            (TorsoConfig { update_every: 0, ..c.clone() }, "torso.update_every"),
            (TorsoConfig { refit_every: 0, ..c.clone() }, "torso.refit_every"),
            (TorsoConfig { reward_loss: f64::NAN, ..c.clone() }, "torso.reward_loss"),
            (TorsoConfig { grad_clip: Some(-1.0), ..c.clone() }, "torso.grad_clip"),
        ] {
            let err = bad.validate().unwrap_err().to_string();
            assert!(err.starts_with(key), "{key}: {err}");
        }
    }

    /// (x, a, r, x', terminal).
    type Row = (Vec<f64>, usize, f64, Vec<f64>, bool);

    /// ℓ(ψ) of the module docs in f64 on an f64 twin of the online torso, for finite differences.
    fn loss_f64(net: &Mlp<f64>, batch: &[Row], w: &[f64], theta: &[f64], lambda: f64, target: &Mlp<f64>) -> f64 {
        let m = net.out_dim() + 1;
        let forward = |n: &Mlp<f64>, x: &[f64]| {
            let mut c = Cache::default();
            n.forward(&faer::Mat::from_fn(x.len(), 1, |i, _| x[i]), &mut c);
            (0..n.out_dim()).map(|i| c.output()[(i, 0)]).collect::<Vec<f64>>()
        };
        let value =
            |wts: &[f64], a: usize, h: &[f64]| wts[a * m] + (0..m - 1).map(|k| wts[a * m + 1 + k] * h[k]).sum::<f64>();
        let mut total = 0.0;
        for (x, a, r, xn, terminal) in batch {
            let h = forward(net, x);
            let hn = forward(target, xn);
            let boot = if *terminal {
                0.0
            } else {
                0.9 * (0..w.len() / m).map(|a2| value(w, a2, &hn)).fold(f64::NEG_INFINITY, f64::max)
            };
            let td = value(w, *a, &h) - (r + boot);
            let rho = value(theta, *a, &h) - r;
            total += 0.5 * td * td + 0.5 * lambda * rho * rho;
        }
        total / batch.len() as f64
    }

    #[test]
    fn the_step_follows_the_gradient_of_its_loss() {
        // one step with Adam's first update equal to lr·sign(g) would hide the gradient's
        // size: compare the gradient itself, from the trainer's d_out through the network's
        // backward pass, against central differences of ℓ on an f64 twin
        let (d, n_actions) = (5, 3);
        let cfg = TorsoConfig {
            hidden: vec![6, 4],
            batch_size: 8,
            learning_starts: 8,
            replay_capacity: 8,
            ..TorsoConfig::default()
        };
        let head = TorsoFeatures::new(d, n_actions, &cfg, &mut MakrlRng::seed_from_u64(3)).unwrap();
        let mut rng = MakrlRng::seed_from_u64(9);
        let m = 5;
        let w: Vec<f64> = (0..n_actions * m).map(|_| rng.random_range(-1.0..1.0)).collect();
        let theta: Vec<f64> = (0..n_actions * m).map(|_| rng.random_range(-1.0..1.0)).collect();
        for lambda in [0.0, 0.7] {
            let cfg = TorsoConfig { reward_loss: lambda, ..cfg.clone() };
            let mut tr = TorsoTrainer::new(&cfg, &head, MakrlRng::seed_from_u64(2)).unwrap();
            let mut batch = Vec::new();
            for k in 0..8 {
                let x: Vec<f64> = (0..d).map(|_| f64::from(rng.random_range(-1.0f32..1.0))).collect();
                let xn: Vec<f64> = (0..d).map(|_| f64::from(rng.random_range(-1.0f32..1.0))).collect();
                let r = f64::from(rng.random_range(-1.0f32..1.0));
                tr.push(&x, k % n_actions, 0, r, &xn, k == 3);
                batch.push((x, k % n_actions, r, xn, k == 3));
            }
            // a capacity-8 replay sampled 8 times draws with replacement: take the gradient of
            // the batch the step drew, recovered from the cache's inputs
            let before = tr.online.clone();
            tr.step(&cfg, &w, Some(&theta), 0.9, true);
            let drawn: Vec<Row> = (0..8)
                .map(|j| {
                    let col: Vec<f64> = (0..d).map(|i| f64::from(tr.cache.input_mut(d, 8)[(i, j)])).collect();
                    batch.iter().find(|t| t.0 == col).unwrap().clone()
                })
                .collect();
            let mut twin: Mlp<f64> = before.cast();
            let target: Mlp<f64> = before.cast();
            let analytic = &tr.grads;
            let h = 1e-6;
            for (k, layer) in before.layers.iter().enumerate() {
                for (i, j) in [(0, 0), (1, 2), (layer.w.nrows() - 1, layer.w.ncols() - 1)] {
                    let orig = twin.layers[k].w[(i, j)];
                    twin.layers[k].w[(i, j)] = orig + h;
                    let up = loss_f64(&twin, &drawn, &w, &theta, lambda, &target);
                    twin.layers[k].w[(i, j)] = orig - h;
                    let down = loss_f64(&twin, &drawn, &w, &theta, lambda, &target);
                    twin.layers[k].w[(i, j)] = orig;
                    let numeric = (up - down) / (2.0 * h);
                    let got = f64::from(analytic.w[k][(i, j)]);
                    assert!(
                        (got - numeric).abs() <= 1e-4 * numeric.abs().max(1e-2),
                        "λ {lambda}, layer {k} ({i}, {j}): {got} vs {numeric}"
                    );
                }
            }
            assert_ne!(tr.online, before);
        }
    }

    #[test]
    fn a_step_whose_gradient_would_overflow_adam_is_skipped() {
        let cfg = TorsoConfig { batch_size: 4, learning_starts: 4, replay_capacity: 8, ..TorsoConfig::default() };
        let head = TorsoFeatures::new(3, 2, &cfg, &mut MakrlRng::seed_from_u64(1)).unwrap();
        let mut tr = TorsoTrainer::new(&cfg, &head, MakrlRng::seed_from_u64(2)).unwrap();
        for k in 0..4 {
            tr.push(&[0.5, -0.2, k as f64], k % 2, 0, 1.0, &[0.1, 0.3, 0.2], false);
        }
        let (online, adam) = (tr.online.clone(), tr.adam.clone());
        // head weights of 1e30: the loss overflows f32, and at 1e17 the gradient passes 1e15
        for scale in [1e30, 1e17] {
            let w = vec![scale; 2 * 33];
            let step = tr.step(&cfg, &w, None, 0.9, true);
            assert!(step.skipped, "{scale}: {step:?}");
            assert_eq!(tr.online, online);
            assert_eq!(tr.adam.moments(), adam.moments());
            // what a saved learner holds stays valid
            tr.validate_for(&mut makrl_core::FieldPath::default(), &head, &cfg).unwrap();
        }
        let step = tr.step(&cfg, &vec![0.1; 2 * 33], None, 0.9, true);
        assert!(!step.skipped && step.td_loss.is_finite());
        assert_ne!(tr.online, online);
        makrl_core::validate_state(&head).unwrap();
    }
}
