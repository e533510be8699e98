//! DDPG (Lillicrap et al. 2016), one independent learner per agent: a deterministic actor over
//! the 5-vector action with exploration noise, a critic on (own observation, own action).

use faer::Mat;
use makrl_core::{
    ActContext, Action, AgentLearner, AgentTransition, ContinuousAction, LearnerError, MakrlRng, Mode, ParamCheck,
    Purpose, SeedTree, StepDiagnostics,
};

use crate::actor_critic::{ActorCritic, layer_sizes, scale_in_place};
use crate::mlp::{Activation, Cache, Mlp, empty_mat, resize};
use crate::noise::{Noise, NoiseKind};
use crate::replay::{Replay, check_hidden, check_replay, copy_rounded, fits_f32};

/// DDPG hyper-parameters.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DdpgParams {
    /// Actor hidden widths (ReLU), tanh output.
    pub actor_hidden: Vec<usize>,
    /// Critic hidden widths (ReLU), linear output.
    pub critic_hidden: Vec<usize>,
    /// Actor Adam step size.
    pub actor_lr: f64,
    /// Critic Adam step size.
    pub critic_lr: f64,
    /// Discount.
    pub gamma: f64,
    /// Soft target rate τ.
    pub tau: f64,
    /// Replay capacity.
    pub replay_capacity: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Learning starts with this many stored transitions.
    pub learning_starts: usize,
    /// One update every this many environment steps.
    pub update_every: usize,
    /// Exploration noise.
    pub noise: NoiseKind,
    /// Actions are clipped to [−clip, clip] after the noise (lineage: 2).
    pub action_clip: f64,
    /// Gradient-norm clip, if any.
    pub grad_clip: Option<f64>,
}

impl DdpgParams {
    /// The paper's lineage (anchors.md): actor 1×50 ReLU → tanh, critic 1×50, Adam 1e−3, γ 0.9,
    /// τ 0.01, replay 10⁴, batch 32, OU noise (σ 0.3, θ 0.15, dt 0.01), clip to [−2, 2]. The
    /// action bound (0.8 for adversaries) is a constructor argument.
    pub fn paper_lineage() -> Self {
        Self {
            actor_hidden: vec![50],
            critic_hidden: vec![50],
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            gamma: 0.9,
            tau: 0.01,
            replay_capacity: 10_000,
            batch_size: 32,
            learning_starts: 32,
            update_every: 1,
            noise: NoiseKind::OrnsteinUhlenbeck { theta: 0.15, sigma: 0.3, dt: 0.01 },
            action_clip: 2.0,
            grad_clip: None,
        }
    }

    /// The MADDPG paper's settings (openai/maddpg) with a local critic: 2×64 ReLU, Adam 1e−2,
    /// γ 0.95, batch 1024, replay 10⁶, learning after 1024 × 25 samples, τ 0.01, an update every
    /// 100 steps, gradient-norm clip 0.5; a tanh actor with Gaussian noise σ = 0.1 (openai's
    /// "ddpg" mode uses Gumbel-softmax actors, which makrl offers through MADDPG).
    pub fn openai_maddpg() -> Self {
        Self {
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            actor_lr: 1e-2,
            critic_lr: 1e-2,
            gamma: 0.95,
            tau: 0.01,
            replay_capacity: 1_000_000,
            batch_size: 1024,
            learning_starts: 25_600,
            update_every: 100,
            noise: NoiseKind::Gaussian { sigma: 0.1 },
            action_clip: 1.0,
            grad_clip: Some(0.5),
        }
    }

    /// Check the parameters; the message names the field.
    pub fn check(self) -> Result<Self, LearnerError> {
        let c = ParamCheck::new("DDPG");
        check_replay(&c, self.update_every, self.batch_size, self.replay_capacity)?;
        check_hidden(&c, "actor_hidden", &self.actor_hidden)?;
        check_hidden(&c, "critic_hidden", &self.critic_hidden)?;
        c.discount("gamma", self.gamma)?;
        c.unit_interval("tau", self.tau)?;
        for (f, v) in [("actor_lr", self.actor_lr), ("critic_lr", self.critic_lr), ("action_clip", self.action_clip)] {
            c.positive(f, v)?;
        }
        Ok(self)
    }
}

/// One agent's DDPG.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Ddpg {
    params: DdpgParams,
    act_dim: usize,
    bound: f64,
    nets: ActorCritic,
    replay: Replay,
    noise: Noise,
    rng: MakrlRng,
    steps: usize,
    cache: Cache,
    cache2: Cache,
    /// Scratch of the batch-of-one passes of `policy` and `q_value`, apart from the training
    /// batch's, so neither reshapes the other's matrices every step.
    #[serde(skip)]
    act_cache: Cache,
    /// The critic's regression targets of the last batch.
    #[serde(skip, default = "empty_mat")]
    y: Mat<f32>,
}

impl Ddpg {
    /// A DDPG agent with `act_dim`-dimensional actions in [−bound, bound] before the noise.
    pub fn new(
        params: DdpgParams,
        obs_dim: usize,
        act_dim: usize,
        bound: f64,
        seed: SeedTree,
    ) -> Result<Self, LearnerError> {
        let params = params.check()?;
        let mut init = seed.purpose(Purpose::Init).rng();
        let actor = Mlp::new(
            &layer_sizes(obs_dim, &params.actor_hidden, act_dim),
            Activation::Relu,
            Activation::Tanh,
            &mut init,
        );
        let critic = Mlp::new(
            &layer_sizes(obs_dim + act_dim, &params.critic_hidden, 1),
            Activation::Relu,
            Activation::Identity,
            &mut init,
        );
        Ok(Self {
            act_dim,
            bound,
            nets: ActorCritic::new(actor, critic, params.actor_lr, params.critic_lr),
            replay: Replay::try_new(params.replay_capacity, obs_dim, act_dim)?,
            noise: Noise::new(params.noise, act_dim),
            rng: seed.purpose(Purpose::Exploration).rng(),
            steps: 0,
            cache: Cache::default(),
            cache2: Cache::default(),
            act_cache: Cache::default(),
            y: empty_mat(),
            params,
        })
    }

    /// (observation length, action dimension) the agent was built for.
    pub fn shape(&self) -> (usize, usize) {
        (self.nets.actor.in_dim(), self.act_dim)
    }

    /// The deterministic action μ(s) (scaled by the bound).
    pub fn policy(&mut self, s: &[f64]) -> Vec<f64> {
        copy_rounded(self.act_cache.input_mut(s.len(), 1).col_as_slice_mut(0), s);
        self.nets.actor.forward_cached(&mut self.act_cache);
        self.act_cache.output().col_as_slice(0).iter().map(|&y| self.bound * f64::from(y)).collect()
    }

    /// Q(s, a) of the online critic.
    pub fn q_value(&mut self, s: &[f64], a: &[f64]) -> f64 {
        let x = self.act_cache.input_mut(s.len() + a.len(), 1).col_as_slice_mut(0);
        copy_rounded(&mut x[..s.len()], s);
        copy_rounded(&mut x[s.len()..], a);
        self.nets.critic.forward_cached(&mut self.act_cache);
        f64::from(self.act_cache.output()[(0, 0)])
    }

    /// One critic and one actor update; returns (critic MSE, actor loss −mean Q). The batch
    /// goes straight from the replay memory into the networks' input matrices.
    fn train_batch(&mut self) -> (f64, f64) {
        let p = &self.params;
        let idx = self.replay.sample(p.batch_size, &mut self.rng);
        let (d, k, b) = (self.replay.obs_dim(), self.act_dim, idx.len());
        let bound = self.bound as f32;
        let replay = &self.replay;
        // [s; bound · actor output] into `x`, the actor's output being in `actor`
        let with_actions = |x: &mut Mat<f32>, actor: &Cache, next: bool| {
            let out = actor.output();
            for (j, &e) in idx.iter().enumerate() {
                let col = x.col_as_slice_mut(j);
                col[..d].copy_from_slice(if next { replay.next_obs(e) } else { replay.obs(e) });
                for (v, &a) in col[d..].iter_mut().zip(out.col_as_slice(j)) {
                    *v = bound * a;
                }
            }
        };
        // critic target y = r + γ (1 − done) Q′(s′, μ′(s′))
        let sn = self.cache2.input_mut(d, b);
        for (j, &e) in idx.iter().enumerate() {
            sn.col_as_slice_mut(j).copy_from_slice(replay.next_obs(e));
        }
        self.nets.actor_target.forward_cached(&mut self.cache2);
        with_actions(self.cache.input_mut(d + k, b), &self.cache2, true);
        self.nets.critic_target.forward_cached(&mut self.cache);
        resize(&mut self.y, 1, b);
        let (gamma, qn) = (p.gamma as f32, self.cache.output());
        for (j, &e) in idx.iter().enumerate() {
            self.y[(0, j)] = replay.reward(e) + if replay.terminal(e) { 0.0 } else { gamma * qn[(0, j)] };
        }
        let x = self.cache.input_mut(d + k, b);
        for (j, &e) in idx.iter().enumerate() {
            let col = x.col_as_slice_mut(j);
            col[..d].copy_from_slice(replay.obs(e));
            col[d..].copy_from_slice(replay.action(e));
        }
        let critic_loss = self.nets.critic_step(&self.y, p.grad_clip, &mut self.cache);
        // actor: maximise Q(s, μ(s)), through the critic, then through the bound and the actor
        let s = self.cache2.input_mut(d, b);
        for (j, &e) in idx.iter().enumerate() {
            s.col_as_slice_mut(j).copy_from_slice(replay.obs(e));
        }
        self.nets.actor.forward_cached(&mut self.cache2);
        with_actions(self.cache.input_mut(d + k, b), &self.cache2, false);
        let actor_loss =
            self.nets.actor_step(d..d + k, &self.cache2, &mut self.cache, p.grad_clip, |g| scale_in_place(g, bound));
        self.nets.soft_update_targets(p.tau);
        (critic_loss, actor_loss)
    }
}

impl AgentLearner for Ddpg {
    fn act(&mut self, observation: &[f64], mode: Mode, _ctx: ActContext<'_>) -> Result<Action, LearnerError> {
        let mut a = self.policy(observation);
        if mode == Mode::Train {
            let n = self.noise.sample(&mut self.rng);
            let c = self.params.action_clip;
            for (x, e) in a.iter_mut().zip(n) {
                *x = (*x + e).clamp(-c, c);
            }
        }
        Ok(Action::Continuous(ContinuousAction::new(&a)?))
    }

    fn begin_episode(&mut self, _mode: Mode) {
        self.noise.reset();
    }

    fn learn(&mut self, t: &AgentTransition<'_>, diag: &mut StepDiagnostics) -> Result<(), LearnerError> {
        let Action::Continuous(a) = t.action else {
            return Err(LearnerError::InvalidAction { reason: "DDPG takes continuous actions".into() });
        };
        if a.as_slice().len() != self.act_dim {
            return Err(LearnerError::Dimension {
                what: "DDPG action",
                expected: self.act_dim,
                got: a.as_slice().len(),
            });
        }
        if !fits_f32(std::iter::once(&t.reward).chain(t.observation).chain(t.next_observation)) {
            return Err(LearnerError::NonFinite { agent: Some(t.agent), what: "transition (beyond f32)".into() });
        }
        self.replay.push(t.observation, a.as_slice(), t.reward, t.next_observation, t.terminal);
        self.steps += 1;
        let ready = self.replay.len() >= self.params.learning_starts.max(self.params.batch_size);
        if ready && self.steps % self.params.update_every == 0 {
            let (c, a) = self.train_batch();
            if !(c.is_finite() && a.is_finite()) {
                return Err(LearnerError::NonFinite { agent: Some(t.agent), what: "DDPG loss".into() });
            }
            diag.loss = Some(c);
            diag.td_sq_error = Some(2.0 * c);
            diag.named.set(crate::ACTOR_LOSS, a);
        }
        Ok(())
    }

    fn memory_bytes(&self) -> usize {
        self.nets.memory_bytes() + self.replay.memory_bytes()
    }
}

/// A decoded DDPG: its parameters pass [`DdpgParams::check`] (their noise and gradient clip
/// valid too); the actor of widths [obs_dim, actor_hidden…, act_dim] and the critic of
/// [obs_dim + act_dim, critic_hidden…, 1], with obs_dim the replay memory's, and everything
/// they carry valid (the actor-critic checks); the action bound finite and positive; the replay
/// memory of the parameters' capacity and of these dimensions; the noise the parameters',
/// act_dim-dimensional; the step counter in range. Every number is finite.
impl makrl_core::Validate for Ddpg {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let p = &self.params;
        p.clone().check().map_err(|e| path.invalid("params", e))?;
        path.at("params", |c| crate::actor_critic::check_grad_clip(c, p.grad_clip))?;
        path.at("params.noise", |n| p.noise.validate_at(n))?;
        path.check_at_least("act_dim", self.act_dim, 1)?;
        path.check_positive("bound", self.bound)?;
        let obs_dim = self.replay.obs_dim();
        path.at("replay", |r| self.replay.validate_for(r, obs_dim, self.act_dim, p.replay_capacity))?;
        let actor = layer_sizes(obs_dim, &p.actor_hidden, self.act_dim);
        let critic = layer_sizes(obs_dim + self.act_dim, &p.critic_hidden, 1);
        path.at("nets", |n| self.nets.validate_for(n, &actor, &critic))?;
        path.at("noise", |n| self.noise.validate_for(n, p.noise, self.act_dim))?;
        path.child("cache", &self.cache)?;
        path.child("cache2", &self.cache2)?;
        path.check_counter("steps", self.steps as u64)
    }
}
