//! MADDPG (Lowe et al. 2017): decentralised actors, one centralised critic per agent on all
//! observations and all actions.

use faer::Mat;
use makrl_core::{
    Action, ContinuousAction, JointTransition, LearnerError, Lookahead, MakrlRng, Mode, MultiAgentLearner, ParamCheck,
    Purpose, SeedTree, StepDiagnostics,
};
use rand::RngExt;

use crate::actor_critic::{ActorCritic, layer_sizes, scale_in_place};
use crate::mlp::{Activation, Cache, Mlp, empty_mat, resize, softmax_backward_in_place, softmax_in_place};
use crate::noise::{Noise, NoiseKind};
use crate::replay::{Replay, check_hidden, check_replay, copy_rounded, fits_f32};

/// How an actor's output becomes the action vector.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ActorOutput {
    /// tanh × bound, plus exploration noise clipped to ±clip (the paper's lineage).
    Tanh {
        /// Exploration noise.
        noise: NoiseKind,
        /// Clip after the noise.
        clip: f64,
    },
    /// Gumbel-softmax over logits with temperature T: a soft one-hot vector in [0, 1]
    /// (openai/maddpg). Testing uses the noise-free softmax.
    GumbelSoftmax {
        /// Temperature.
        temperature: f64,
    },
}

/// MADDPG hyper-parameters.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MaddpgParams {
    /// Actor hidden widths (ReLU).
    pub actor_hidden: Vec<usize>,
    /// Critic hidden widths (ReLU).
    pub critic_hidden: Vec<usize>,
    /// Adam step size (actors and critics).
    pub lr: f64,
    /// Discount.
    pub gamma: f64,
    /// Soft target rate τ.
    pub tau: f64,
    /// Replay capacity.
    pub replay_capacity: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Learning starts with this many stored joint transitions.
    pub learning_starts: usize,
    /// One update of every agent every this many environment steps.
    pub update_every: usize,
    /// Gradient-norm clip, if any.
    pub grad_clip: Option<f64>,
    /// Actor output rule.
    pub output: ActorOutput,
}

impl MaddpgParams {
    /// The paper's lineage: actor 1×50 ReLU → tanh, critic 1×50, Adam 1e−3, γ 0.9, τ 0.01,
    /// replay 10⁴, batch 32, OU noise, update every step.
    pub fn paper_lineage() -> Self {
        Self {
            actor_hidden: vec![50],
            critic_hidden: vec![50],
            lr: 1e-3,
            gamma: 0.9,
            tau: 0.01,
            replay_capacity: 10_000,
            batch_size: 32,
            learning_starts: 32,
            update_every: 1,
            grad_clip: None,
            output: ActorOutput::Tanh {
                noise: NoiseKind::OrnsteinUhlenbeck { theta: 0.15, sigma: 0.3, dt: 0.01 },
                clip: 2.0,
            },
        }
    }

    /// The MADDPG paper's defaults (openai/maddpg): 2×64 ReLU, Adam 1e−2, γ 0.95, batch 1024,
    /// replay 10⁶, learning after 1024 × 25 samples, τ 0.01, an update every 100 steps,
    /// gradient-norm clip 0.5, Gumbel-softmax actions with T = 1.
    pub fn openai_maddpg() -> Self {
        Self {
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            lr: 1e-2,
            gamma: 0.95,
            tau: 0.01,
            replay_capacity: 1_000_000,
            batch_size: 1024,
            learning_starts: 25_600,
            update_every: 100,
            grad_clip: Some(0.5),
            output: ActorOutput::GumbelSoftmax { temperature: 1.0 },
        }
    }

    /// Check the parameters; the message names the field.
    pub fn check(self) -> Result<Self, LearnerError> {
        let c = ParamCheck::new("MADDPG");
        check_replay(&c, self.update_every, self.batch_size, self.replay_capacity)?;
        check_hidden(&c, "actor_hidden", &self.actor_hidden)?;
        check_hidden(&c, "critic_hidden", &self.critic_hidden)?;
        c.discount("gamma", self.gamma)?;
        c.positive("lr", self.lr)?;
        c.unit_interval("tau", self.tau)?;
        if let ActorOutput::GumbelSoftmax { temperature } = self.output {
            c.positive("output.temperature", temperature)?;
        }
        Ok(self)
    }
}

#[derive(serde::Serialize, serde::Deserialize)]
struct AgentNets {
    nets: ActorCritic,
    noise: Noise,
    bound: f64,
}

/// MADDPG over all agents of an environment.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct Maddpg {
    params: MaddpgParams,
    act_dim: usize,
    obs_dims: Vec<usize>,
    agents: Vec<AgentNets>,
    replays: Vec<Replay>,
    rng: MakrlRng,
    steps: usize,
    cache: Cache,
    cache2: Cache,
    /// The critic's regression targets of the last batch.
    #[serde(skip, default = "empty_mat")]
    y: Mat<f32>,
    /// The updated agent's actions μ_i(s_i) of the last batch.
    #[serde(skip, default = "empty_mat")]
    own_actions: Mat<f32>,
}

/// One column of an actor's output `raw` → the action `act`: tanh × bound, or the
/// Gumbel-softmax (with fresh noise when `sample`).
fn to_action(output: ActorOutput, bound: f32, raw: &[f32], act: &mut [f32], sample: bool, rng: &mut MakrlRng) {
    match output {
        ActorOutput::Tanh { .. } => {
            for (a, &r) in act.iter_mut().zip(raw) {
                *a = bound * r;
            }
        }
        ActorOutput::GumbelSoftmax { temperature } => {
            let t = temperature as f32;
            for (a, &r) in act.iter_mut().zip(raw) {
                *a = (r + if sample { gumbel(rng) as f32 } else { 0.0 }) / t;
            }
            softmax_in_place(act);
        }
    }
}

/// Every agent's observations (next observations with `next`) of the batch `idx` into the
/// first rows of the joint critic input `x`, agent after agent.
fn fill_observations(x: &mut Mat<f32>, replays: &[Replay], idx: &[usize], next: bool) {
    for (c, &e) in idx.iter().enumerate() {
        let col = x.col_as_slice_mut(c);
        let mut r0 = 0;
        for rep in replays {
            let o = if next { rep.next_obs(e) } else { rep.obs(e) };
            col[r0..r0 + o.len()].copy_from_slice(o);
            r0 += o.len();
        }
    }
}

fn gumbel(rng: &mut MakrlRng) -> f64 {
    let u: f64 = rng.random::<f64>().clamp(1e-12, 1.0 - 1e-12);
    -(-u.ln()).ln()
}

impl Maddpg {
    /// Every agent's observation length, and the action dimension they share.
    pub fn shape(&self) -> (&[usize], usize) {
        (&self.obs_dims, self.act_dim)
    }

    /// MADDPG for agents with observation sizes `obs_dims`, `act_dim`-vector actions and
    /// per-agent action bounds `bounds` (used by [`ActorOutput::Tanh`]; the lineage: 0.8 for
    /// adversaries, 1 for good agents).
    pub fn new(
        params: MaddpgParams,
        obs_dims: &[usize],
        act_dim: usize,
        bounds: &[f64],
        seed: SeedTree,
    ) -> Result<Self, LearnerError> {
        let params = params.check()?;
        if bounds.len() != obs_dims.len() {
            return Err(LearnerError::Dimension {
                what: "MADDPG action bounds",
                expected: obs_dims.len(),
                got: bounds.len(),
            });
        }
        let n = obs_dims.len();
        let joint = obs_dims.iter().sum::<usize>() + n * act_dim;
        let out_act = match params.output {
            ActorOutput::Tanh { .. } => Activation::Tanh,
            ActorOutput::GumbelSoftmax { .. } => Activation::Identity,
        };
        let noise_kind = match params.output {
            ActorOutput::Tanh { noise, .. } => noise,
            ActorOutput::GumbelSoftmax { .. } => NoiseKind::None,
        };
        let agents = (0..n)
            .map(|i| {
                let mut init = seed.labelled("agent", i as u64).purpose(Purpose::Init).rng();
                let actor = Mlp::new(
                    &layer_sizes(obs_dims[i], &params.actor_hidden, act_dim),
                    Activation::Relu,
                    out_act,
                    &mut init,
                );
                let critic = Mlp::new(
                    &layer_sizes(joint, &params.critic_hidden, 1),
                    Activation::Relu,
                    Activation::Identity,
                    &mut init,
                );
                AgentNets {
                    nets: ActorCritic::new(actor, critic, params.lr, params.lr),
                    noise: Noise::new(noise_kind, act_dim),
                    bound: bounds[i],
                }
            })
            .collect();
        Ok(Self {
            replays: obs_dims
                .iter()
                .map(|d| Replay::try_new(params.replay_capacity, *d, act_dim))
                .collect::<Result<_, _>>()?,
            rng: seed.purpose(Purpose::Exploration).rng(),
            params,
            act_dim,
            obs_dims: obs_dims.to_vec(),
            agents,
            steps: 0,
            cache: Cache::default(),
            cache2: Cache::default(),
            y: empty_mat(),
            own_actions: empty_mat(),
        })
    }

    /// One critic and one actor update of agent `i` on the batch `idx`; returns (critic MSE,
    /// actor loss). The joint critic input is [s_1 … s_N; a_1 … a_N], built in place.
    fn update_agent(&mut self, i: usize, idx: &[usize]) -> (f64, f64) {
        let Self { params: p, act_dim: k, obs_dims, agents, replays, rng, cache, cache2, y, own_actions, .. } = self;
        let (n, k, b) = (agents.len(), *k, idx.len());
        let obs_rows: usize = obs_dims.iter().sum();
        let joint = obs_rows + n * k;
        // critic: y = r_i + γ(1 − done_i) Q′_i(s′, a′), a′_j = μ′_j(s′_j)
        fill_observations(cache.input_mut(joint, b), replays, idx, true);
        for j in 0..n {
            let sj = cache2.input_mut(obs_dims[j], b);
            for (c, &e) in idx.iter().enumerate() {
                sj.col_as_slice_mut(c).copy_from_slice(replays[j].next_obs(e));
            }
            agents[j].nets.actor_target.forward_cached(cache2);
            let (out, x) = (cache2.output(), cache.input_mut(joint, b));
            let r0 = obs_rows + j * k;
            for c in 0..b {
                let dst = &mut x.col_as_slice_mut(c)[r0..r0 + k];
                to_action(p.output, agents[j].bound as f32, out.col_as_slice(c), dst, false, rng);
            }
        }
        agents[i].nets.critic_target.forward_cached(cache);
        resize(y, 1, b);
        let (gamma, qn, rep) = (p.gamma as f32, cache.output(), &replays[i]);
        for (c, &e) in idx.iter().enumerate() {
            y[(0, c)] = rep.reward(e) + if rep.terminal(e) { 0.0 } else { gamma * qn[(0, c)] };
        }
        let x = cache.input_mut(joint, b);
        fill_observations(x, replays, idx, false);
        for (c, &e) in idx.iter().enumerate() {
            let col = x.col_as_slice_mut(c);
            for (j, rep) in replays.iter().enumerate() {
                col[obs_rows + j * k..obs_rows + (j + 1) * k].copy_from_slice(rep.action(e));
            }
        }
        let critic_loss = agents[i].nets.critic_step(y, p.grad_clip, cache);
        // actor: maximise Q_i(s, a_1..μ_i(s_i)..a_N), the others' actions from the buffer
        let si = cache2.input_mut(obs_dims[i], b);
        for (c, &e) in idx.iter().enumerate() {
            si.col_as_slice_mut(c).copy_from_slice(replays[i].obs(e));
        }
        agents[i].nets.actor.forward_cached(cache2);
        resize(own_actions, k, b);
        let off = obs_rows + i * k;
        let x = cache.input_mut(joint, b);
        for c in 0..b {
            let a = own_actions.col_as_slice_mut(c);
            to_action(p.output, agents[i].bound as f32, cache2.output().col_as_slice(c), a, true, rng);
            // the critic input's other rows still hold the critic step's batch
            x.col_as_slice_mut(c)[off..off + k].copy_from_slice(a);
        }
        let ag = &mut agents[i];
        let bound = ag.bound as f32;
        let (raw, own) = (cache2.output(), &*own_actions);
        let to_actor_output = |d_out: &mut Mat<f32>| match p.output {
            ActorOutput::Tanh { .. } => scale_in_place(d_out, bound),
            ActorOutput::GumbelSoftmax { temperature } => {
                // through y = softmax((l + g)/T): ∂l = y ⊙ (∂y − yᵀ∂y) / T, plus openai's
                // 1e−3 · mean(l²) regulariser on the logits
                let reg = 2e-3 / (k * b) as f32;
                for c in 0..b {
                    let dc = d_out.col_as_slice_mut(c);
                    softmax_backward_in_place(own.col_as_slice(c), dc, temperature as f32);
                    for (dv, &l) in dc.iter_mut().zip(raw.col_as_slice(c)) {
                        *dv += reg * l;
                    }
                }
            }
        };
        let actor_loss = ag.nets.actor_step(off..off + k, cache2, cache, p.grad_clip, to_actor_output);
        ag.nets.soft_update_targets(p.tau);
        (critic_loss, actor_loss)
    }
}

impl MultiAgentLearner for Maddpg {
    fn num_agents(&self) -> usize {
        self.agents.len()
    }

    fn act(
        &mut self,
        observations: &[Vec<f64>],
        mode: Mode,
        _lookahead: Option<&mut dyn Lookahead>,
        actions: &mut [Action],
    ) -> Result<(), LearnerError> {
        let n = self.agents.len();
        if observations.len() != n || actions.len() != n {
            return Err(LearnerError::Dimension {
                what: "MADDPG agents",
                expected: n,
                got: observations.len().min(actions.len()),
            });
        }
        let mut a = vec![0.0f32; self.act_dim];
        for i in 0..n {
            let o = &observations[i];
            copy_rounded(self.cache2.input_mut(o.len(), 1).col_as_slice_mut(0), o);
            self.agents[i].nets.actor.forward_cached(&mut self.cache2);
            let (raw, bound) = (self.cache2.output().col_as_slice(0), self.agents[i].bound as f32);
            to_action(self.params.output, bound, raw, &mut a, mode == Mode::Train, &mut self.rng);
            let mut v: Vec<f64> = a.iter().map(|&x| f64::from(x)).collect();
            if let (Mode::Train, ActorOutput::Tanh { clip, .. }) = (mode, self.params.output) {
                let noise = self.agents[i].noise.sample(&mut self.rng);
                for (x, e) in v.iter_mut().zip(noise) {
                    *x = (*x + e).clamp(-clip, clip);
                }
            }
            actions[i] = Action::Continuous(ContinuousAction::new(&v)?);
        }
        Ok(())
    }

    fn learn(&mut self, t: &JointTransition<'_>, diagnostics: &mut [StepDiagnostics]) -> Result<(), LearnerError> {
        let n = self.agents.len();
        t.check_len(n)?;
        // every agent's part is checked before any is stored, so the memories stay aligned
        for i in 0..n {
            if !matches!(t.actions[i], Action::Continuous(_)) {
                return Err(LearnerError::InvalidAction { reason: "MADDPG takes continuous action vectors".into() });
            }
            let values = std::iter::once(&t.rewards[i]).chain(&t.observations[i]).chain(&t.next_observations[i]);
            if !fits_f32(values) {
                return Err(LearnerError::NonFinite { agent: Some(i), what: "transition (beyond f32)".into() });
            }
        }
        for i in 0..n {
            let Action::Continuous(a) = t.actions[i] else { unreachable!("checked above") };
            self.replays[i].push(
                &t.observations[i],
                a.as_slice(),
                t.rewards[i],
                &t.next_observations[i],
                t.terminals[i],
            );
        }
        self.steps += 1;
        let (starts, batch, every) = (self.params.learning_starts, self.params.batch_size, self.params.update_every);
        let ready = self.replays[0].len() >= starts.max(batch);
        if ready && self.steps % every == 0 {
            let idx = self.replays[0].sample(batch, &mut self.rng);
            for (i, d) in diagnostics.iter_mut().enumerate().take(n) {
                let (c, a) = self.update_agent(i, &idx);
                if !(c.is_finite() && a.is_finite()) {
                    return Err(LearnerError::NonFinite { agent: Some(i), what: "MADDPG loss".into() });
                }
                d.loss = Some(c);
                d.td_sq_error = Some(2.0 * c);
                d.named.set(crate::ACTOR_LOSS, a);
            }
        }
        Ok(())
    }

    fn begin_episode(&mut self, _mode: Mode) {
        for a in &mut self.agents {
            a.noise.reset();
        }
    }

    fn memory_bytes(&self, agent: usize) -> usize {
        self.agents.get(agent).map_or(0, |a| a.nets.memory_bytes())
            + self.replays.get(agent).map_or(0, Replay::memory_bytes)
    }
}

/// A decoded MADDPG: its parameters pass [`MaddpgParams::check`] (their output's noise and
/// clip and the gradient clip valid too); one agent and one replay memory per observation
/// length, at least one; agent i's actor of widths `[obs_dims[i], actor_hidden…, act_dim]` and
/// its critic of `[Σ obs_dims + n · act_dim, critic_hidden…, 1]`, with everything they carry
/// valid (the actor-critic checks); each action bound finite and positive; each noise the output's,
/// act_dim-dimensional; replay memory i of `obs_dims[i]` and act_dim, of the parameters'
/// capacity, and all of one fill count and cursor (they are written together); the step
/// counter in range. Every number is finite.
impl makrl_core::Validate for Maddpg {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        let p = &self.params;
        p.clone().check().map_err(|e| path.invalid("params", e))?;
        path.at("params", |c| crate::actor_critic::check_grad_clip(c, p.grad_clip))?;
        let noise_kind = match p.output {
            ActorOutput::Tanh { noise, clip } => {
                path.at("params.output.noise", |n| noise.validate_at(n))?;
                path.check_positive("params.output.clip", clip)?;
                noise
            }
            ActorOutput::GumbelSoftmax { .. } => NoiseKind::None,
        };
        let n = self.obs_dims.len();
        path.check_at_least("obs_dims (count)", n, 1)?;
        path.check_at_least("act_dim", self.act_dim, 1)?;
        path.check_len("agents", self.agents.len(), n)?;
        path.check_len("replays", self.replays.len(), n)?;
        let joint = self
            .obs_dims
            .iter()
            .try_fold(0usize, |acc, d| acc.checked_add(*d))
            .and_then(|o| n.checked_mul(self.act_dim).and_then(|a| o.checked_add(a)))
            .ok_or_else(|| path.invalid("obs_dims", "the joint critic input overflows"))?;
        let critic = layer_sizes(joint, &p.critic_hidden, 1);
        for (i, (agent, replay)) in self.agents.iter().zip(&self.replays).enumerate() {
            path.at("agents", |path| {
                path.index(i, |path| {
                    let actor = layer_sizes(self.obs_dims[i], &p.actor_hidden, self.act_dim);
                    path.at("nets", |n| agent.nets.validate_for(n, &actor, &critic))?;
                    path.at("noise", |n| agent.noise.validate_for(n, noise_kind, self.act_dim))?;
                    path.check_positive("bound", agent.bound)
                })
            })?;
            path.at("replays", |path| {
                path.index(i, |r| replay.validate_for(r, self.obs_dims[i], self.act_dim, p.replay_capacity))?;
                if (replay.len(), replay.next_index()) != (self.replays[0].len(), self.replays[0].next_index()) {
                    return Err(path.invalid(&format!("[{i}]"), "not filled as far as the first agent's memory"));
                }
                Ok(())
            })?;
        }
        path.child("cache", &self.cache)?;
        path.child("cache2", &self.cache2)?;
        path.check_counter("steps", self.steps as u64)
    }
}
