//! DQN (Mnih et al. 2015), one independent learner per agent: ε-greedy, replay, a target
//! network, MSE (or Huber) TD loss.

use faer::Mat;
use makrl_core::{
    ActContext, Action, AgentLearner, AgentTransition, LearnerError, MakrlRng, Mode, ParamCheck, Purpose, SeedTree,
    StepDiagnostics,
};
use rand::RngExt;

use crate::mlp::{Activation, Adam, Backprop, Cache, Grads, Mlp, Real, empty_mat, huber_term, resize};
use crate::replay::{Replay, check_hidden, check_replay, copy_rounded, fits_f32};

/// The TD loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum TdLossKind {
    /// ½ mean squared TD error.
    Mse,
    /// Huber (δ = 1).
    Huber,
}

/// DQN hyper-parameters.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DqnParams {
    /// Hidden layer widths (ReLU).
    pub hidden: Vec<usize>,
    /// Adam step size.
    pub lr: f64,
    /// Discount.
    pub gamma: f64,
    /// Replay capacity.
    pub replay_capacity: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Learning starts once the memory holds this many transitions.
    pub learning_starts: usize,
    /// One minibatch update every this many environment steps.
    pub update_every: usize,
    /// Probability of the greedy action at the start (the lineage's `eps_greedy`).
    pub greedy_start: f64,
    /// Added to the greedy probability after every learning call.
    pub greedy_increment: f64,
    /// Cap of the greedy probability.
    pub greedy_max: f64,
    /// Soft target update rate τ.
    pub tau: f64,
    /// Gradient-norm clip, if any.
    pub grad_clip: Option<f64>,
    /// TD loss.
    pub loss: TdLossKind,
}

impl DqnParams {
    /// The paper's baseline lineage (anchors.md): 2×50 ReLU, Adam 1e−3, γ 0.9, replay 10⁴,
    /// batch 128, greedy probability 0.5 rising by 1e−5 per learning call to 0.9, learning
    /// after 10 batches. The lineage's target-network schedule is not recorded; a soft update
    /// with τ = 0.01 (the lineage's DDPG value) is used.
    pub fn paper_lineage() -> Self {
        Self {
            hidden: vec![50, 50],
            lr: 1e-3,
            gamma: 0.9,
            replay_capacity: 10_000,
            batch_size: 128,
            learning_starts: 1280,
            update_every: 1,
            greedy_start: 0.5,
            greedy_increment: 1e-5,
            greedy_max: 0.9,
            tau: 0.01,
            grad_clip: None,
            loss: TdLossKind::Mse,
        }
    }

    /// The MADDPG paper's network and optimiser settings (openai/maddpg) applied to DQN:
    /// 2×64 ReLU, Adam 1e−2, γ 0.95, batch 1024, replay 10⁶, learning after 1024 × 25 samples,
    /// τ 0.01, an update every 100 steps, gradient-norm clip 0.5; exploration as the lineage.
    pub fn openai_maddpg() -> Self {
        Self {
            hidden: vec![64, 64],
            lr: 1e-2,
            gamma: 0.95,
            replay_capacity: 1_000_000,
            batch_size: 1024,
            learning_starts: 25_600,
            update_every: 100,
            tau: 0.01,
            grad_clip: Some(0.5),
            ..Self::paper_lineage()
        }
    }

    /// Check the parameters; the message names the field.
    pub fn check(self) -> Result<Self, LearnerError> {
        let c = ParamCheck::new("DQN");
        check_replay(&c, self.update_every, self.batch_size, self.replay_capacity)?;
        c.discount("gamma", self.gamma)?;
        c.positive("lr", self.lr)?;
        for (f, v) in [("greedy_start", self.greedy_start), ("greedy_max", self.greedy_max), ("tau", self.tau)] {
            c.unit_interval(f, v)?;
        }
        check_hidden(&c, "hidden", &self.hidden)?;
        Ok(self)
    }
}

/// One agent's DQN.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Dqn {
    params: DqnParams,
    n_actions: usize,
    q: Mlp,
    target: Mlp,
    adam: Adam,
    replay: Replay,
    rng: MakrlRng,
    greedy: f64,
    steps: usize,
    cache: Cache,
    target_cache: Cache,
    grads: Grads,
    /// Scratch of the batch-of-one forward passes that choose actions (kept apart from the
    /// training batch's, so neither reshapes the other's matrices every step).
    #[serde(skip)]
    act_cache: Cache,
    #[serde(skip)]
    backprop: Backprop,
    /// ∂ℒ/∂(network output) of the last batch: non-zero at the taken actions only.
    #[serde(skip, default = "empty_mat")]
    d_out: Mat<f32>,
}

impl Dqn {
    /// A DQN for `n_actions` actions on `obs_dim`-dimensional observations.
    pub fn new(params: DqnParams, n_actions: usize, obs_dim: usize, seed: SeedTree) -> Result<Self, LearnerError> {
        let params = params.check()?;
        // the largest allocation, refused first if it is too large
        let replay = Replay::try_new(params.replay_capacity, obs_dim, 1)?;
        let mut sizes = vec![obs_dim];
        sizes.extend(&params.hidden);
        sizes.push(n_actions);
        let q = Mlp::new(&sizes, Activation::Relu, Activation::Identity, &mut seed.purpose(Purpose::Init).rng());
        Ok(Self {
            target: q.clone(),
            adam: Adam::new(&q, params.lr),
            grads: Grads::zeros_like(&q),
            replay,
            rng: seed.purpose(Purpose::Exploration).rng(),
            greedy: params.greedy_start,
            steps: 0,
            cache: Cache::default(),
            target_cache: Cache::default(),
            act_cache: Cache::default(),
            backprop: Backprop::default(),
            d_out: empty_mat(),
            n_actions,
            q,
            params,
        })
    }

    /// (observation length, action count) the agent was built for.
    pub fn shape(&self) -> (usize, usize) {
        (self.q.in_dim(), self.n_actions)
    }

    /// Q(s, ·) of the online network.
    pub fn q_values(&mut self, s: &[f64]) -> Vec<f64> {
        self.forward_one(s).iter().map(|&q| f64::from(q)).collect()
    }

    /// The online network's output at one observation.
    fn forward_one(&mut self, s: &[f64]) -> &[f32] {
        copy_rounded(self.act_cache.input_mut(s.len(), 1).col_as_slice_mut(0), s);
        self.q.forward_cached(&mut self.act_cache);
        self.act_cache.output().col_as_slice(0)
    }

    /// The first action of largest Q.
    fn greedy_action(&mut self, s: &[f64]) -> usize {
        let q = self.forward_one(s);
        let mut best = 0;
        for a in 1..q.len() {
            if q[a] > q[best] {
                best = a;
            }
        }
        best
    }

    /// One minibatch update; returns the TD loss.
    fn train_batch(&mut self) -> f64 {
        let p = &self.params;
        let idx = self.replay.sample(p.batch_size, &mut self.rng);
        let d = self.replay.obs_dim();
        let b = idx.len();
        // the batch is gathered straight into the networks' input matrices
        let (x, xn) = (self.cache.input_mut(d, b), self.target_cache.input_mut(d, b));
        for (j, &e) in idx.iter().enumerate() {
            x.col_as_slice_mut(j).copy_from_slice(self.replay.obs(e));
            xn.col_as_slice_mut(j).copy_from_slice(self.replay.next_obs(e));
        }
        self.target.forward_cached(&mut self.target_cache);
        self.q.forward_cached(&mut self.cache);
        let (qn, pred) = (self.target_cache.output(), self.cache.output());
        // the TD error of the taken action, the only output that receives gradient
        resize(&mut self.d_out, self.n_actions, b);
        let (gamma, n) = (p.gamma as f32, b.max(1) as f32);
        let mut loss = 0.0f32;
        for (j, &e) in idx.iter().enumerate() {
            let a = self.replay.action(e)[0] as usize;
            let max_next = qn.col_as_slice(j).iter().fold(f32::NEG_INFINITY, |m, &q| m.max(q));
            let boot = if self.replay.terminal(e) { 0.0 } else { gamma * max_next };
            let td = pred[(a, j)] - (self.replay.reward(e) + boot);
            let (term, slope) = match p.loss {
                TdLossKind::Mse => (0.5 * td * td, td),
                TdLossKind::Huber => huber_term(td),
            };
            loss += term;
            let col = self.d_out.col_as_slice_mut(j);
            col.fill(0.0);
            col[a] = slope / n;
        }
        if !loss.is_finite() {
            // diverged: reported by `learn`, and the weights are left as they were
            return f64::from(loss);
        }
        self.q.backward_into(&self.cache, &self.d_out, Some(&mut self.grads), &mut self.backprop, false);
        if let Some(c) = p.grad_clip {
            self.grads.clip_norm(f32::of(c));
        }
        self.adam.step(&mut self.q, &self.grads);
        self.target.soft_update_from(&self.q, f32::of(p.tau));
        self.greedy = (self.greedy + p.greedy_increment).min(p.greedy_max);
        f64::from(loss / n)
    }
}

impl AgentLearner for Dqn {
    fn act(&mut self, observation: &[f64], mode: Mode, _ctx: ActContext<'_>) -> Result<Action, LearnerError> {
        if observation.len() != self.replay.obs_dim() {
            return Err(LearnerError::Dimension {
                what: "DQN observation",
                expected: self.replay.obs_dim(),
                got: observation.len(),
            });
        }
        // a NaN Q-value would make the greedy action silently 0
        if !fits_f32(observation) {
            return Err(LearnerError::NonFinite { agent: None, what: "observation (beyond f32)".into() });
        }
        let a = match mode {
            Mode::Test => self.greedy_action(observation),
            Mode::Train => {
                if self.rng.random::<f64>() < self.greedy {
                    self.greedy_action(observation)
                } else {
                    self.rng.random_range(0..self.n_actions)
                }
            }
        };
        Ok(Action::Discrete(a))
    }

    fn learn(&mut self, t: &AgentTransition<'_>, diag: &mut StepDiagnostics) -> Result<(), LearnerError> {
        let Action::Discrete(a) = t.action else {
            return Err(LearnerError::InvalidAction { reason: "DQN takes discrete actions".into() });
        };
        if a >= self.n_actions {
            return Err(LearnerError::InvalidAction { reason: format!("action {a} is not below {}", self.n_actions) });
        }
        if !fits_f32(std::iter::once(&t.reward).chain(t.observation).chain(t.next_observation)) {
            return Err(LearnerError::NonFinite { agent: Some(t.agent), what: "transition (beyond f32)".into() });
        }
        self.replay.push(t.observation, &[a as f64], t.reward, t.next_observation, t.terminal);
        self.steps += 1;
        let ready = self.replay.len() >= self.params.learning_starts.max(self.params.batch_size);
        if ready && self.steps % self.params.update_every == 0 {
            let loss = self.train_batch();
            if !loss.is_finite() {
                return Err(LearnerError::NonFinite { agent: Some(t.agent), what: "DQN loss".into() });
            }
            diag.loss = Some(loss);
            diag.td_sq_error = Some(2.0 * loss);
        } else {
            diag.loss = None;
            diag.td_sq_error = None;
        }
        Ok(())
    }

    fn memory_bytes(&self) -> usize {
        self.q.memory_bytes() * 2 + self.adam.memory_bytes(&self.q) + self.replay.memory_bytes()
    }
}

/// A decoded DQN: its parameters pass [`DqnParams::check`]; the online network has the
/// widths [obs_dim, hidden…, n_actions] with obs_dim the replay memory's, the target its
/// shape; the optimiser, gradients and caches valid; the replay memory of the parameters'
/// capacity, one action value per transition, each an action index; the greedy probability
/// in [0, 1]; the step counter in range. Every number is finite.
impl makrl_core::Validate for Dqn {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let p = &self.params;
        p.clone().check().map_err(|e| path.invalid("params", e))?;
        path.at("params", |c| crate::actor_critic::check_grad_clip(c, p.grad_clip))?;
        path.check_non_negative("params.greedy_increment", p.greedy_increment)?;
        path.check_at_least("n_actions", self.n_actions, 1)?;
        let obs_dim = self.replay.obs_dim();
        path.at("replay", |r| self.replay.validate_for(r, obs_dim, 1, p.replay_capacity))?;
        for i in 0..self.replay.len() {
            let a = f64::from(self.replay.action(i)[0]);
            if !(a >= 0.0 && a.fract() == 0.0 && a < self.n_actions as f64) {
                return Err(path.invalid("replay.actions", format!("transition {i}: {a} is not an action index")));
            }
        }
        let mut sizes = vec![obs_dim];
        sizes.extend(&p.hidden);
        sizes.push(self.n_actions);
        path.at("q", |n| self.q.validate_sizes(n, &sizes))?;
        path.at("target", |n| self.q.validate_copy(n, &self.target))?;
        path.at("adam", |n| self.adam.validate_for(n, &self.q))?;
        path.at("grads", |n| self.grads.validate_like(n, &self.q, false))?;
        path.child("cache", &self.cache)?;
        path.child("target_cache", &self.target_cache)?;
        path.check_in("greedy", self.greedy, 0.0, 1.0)?;
        path.check_counter("steps", self.steps as u64)
    }
}
