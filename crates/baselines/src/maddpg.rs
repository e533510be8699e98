//! MADDPG (Lowe et al. 2017): decentralised actors, one centralised critic per agent on all
//! observations and all actions.

use faer::Mat;
use makrl_core::{
    Action, ContinuousAction, JointTransition, LearnerError, Lookahead, MakrlRng, Mode, MultiAgentLearner, ParamCheck,
    Purpose, SeedTree, StepDiagnostics,
};
use rand::RngExt;

use crate::actor_critic::{ActorCritic, layer_sizes, scale_in_place};
use crate::mlp::{Activation, Cache, Mlp, softmax_backward};
use crate::noise::{Noise, NoiseKind};
use crate::replay::{Replay, check_hidden, check_replay};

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
}

fn softmax_in_place(v: &mut [f64]) {
    let m = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let mut s = 0.0;
    for x in v.iter_mut() {
        *x = (*x - m).exp();
        s += *x;
    }
    v.iter_mut().for_each(|x| *x /= s);
}

fn gumbel(rng: &mut MakrlRng) -> f64 {
    let u: f64 = rng.random::<f64>().clamp(1e-12, 1.0 - 1e-12);
    -(-u.ln()).ln()
}

impl Maddpg {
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
            replays: obs_dims.iter().map(|d| Replay::new(params.replay_capacity, *d, act_dim)).collect(),
            rng: seed.purpose(Purpose::Exploration).rng(),
            params,
            act_dim,
            obs_dims: obs_dims.to_vec(),
            agents,
            steps: 0,
            cache: Cache::default(),
            cache2: Cache::default(),
        })
    }

    /// Agent i's actor output for a batch of its observations: the action vectors and the raw
    /// outputs (tanh values or softmax probabilities), with fresh Gumbel noise when `sample`.
    fn batch_actions(&mut self, i: usize, obs: &Mat<f64>, target: bool, sample: bool) -> (Mat<f64>, Mat<f64>) {
        let nets = &self.agents[i].nets;
        let net = if target { &nets.actor_target } else { &nets.actor };
        net.forward(obs, &mut self.cache2);
        let out = self.cache2.output().clone();
        let mut act = out.clone();
        match self.params.output {
            ActorOutput::Tanh { .. } => {
                let b = self.agents[i].bound;
                for j in 0..act.ncols() {
                    act.col_as_slice_mut(j).iter_mut().for_each(|x| *x *= b);
                }
            }
            ActorOutput::GumbelSoftmax { temperature } => {
                for j in 0..act.ncols() {
                    let c = act.col_as_slice_mut(j);
                    for x in c.iter_mut() {
                        *x = (*x + if sample { gumbel(&mut self.rng) } else { 0.0 }) / temperature;
                    }
                    softmax_in_place(c);
                }
            }
        }
        (act, out)
    }

    fn update_agent(&mut self, i: usize, idx: &[usize]) -> (f64, f64) {
        let n = self.agents.len();
        let (k, b) = (self.act_dim, idx.len());
        let obs: Vec<Mat<f64>> =
            (0..n).map(|j| Mat::from_fn(self.obs_dims[j], b, |r, c| self.replays[j].obs(idx[c])[r])).collect();
        let next: Vec<Mat<f64>> =
            (0..n).map(|j| Mat::from_fn(self.obs_dims[j], b, |r, c| self.replays[j].next_obs(idx[c])[r])).collect();
        let acts: Vec<Mat<f64>> =
            (0..n).map(|j| Mat::from_fn(k, b, |r, c| self.replays[j].action(idx[c])[r])).collect();
        let next_acts: Vec<Mat<f64>> = (0..n).map(|j| self.batch_actions(j, &next[j], true, false).0).collect();
        let joint = |o: &[Mat<f64>], a: &[Mat<f64>]| -> Mat<f64> {
            let rows: usize = o.iter().map(|m| m.nrows()).sum::<usize>() + a.iter().map(|m| m.nrows()).sum::<usize>();
            let mut x = Mat::<f64>::zeros(rows, b);
            let mut r0 = 0;
            for m in o.iter().chain(a) {
                for c in 0..b {
                    for r in 0..m.nrows() {
                        x[(r0 + r, c)] = m[(r, c)];
                    }
                }
                r0 += m.nrows();
            }
            x
        };
        let p = self.params.clone();
        // critic: y = r_i + γ(1 − done_i) Q′_i(s′, a′)
        let xn = joint(&next, &next_acts);
        self.agents[i].nets.critic_target.forward(&xn, &mut self.cache);
        let y = Mat::from_fn(1, b, |_, c| {
            let e = idx[c];
            self.replays[i].reward(e)
                + if self.replays[i].terminal(e) { 0.0 } else { p.gamma * self.cache.output()[(0, c)] }
        });
        let x = joint(&obs, &acts);
        let critic_loss = self.agents[i].nets.critic_step(&x, &y, p.grad_clip, &mut self.cache);
        // actor: maximise Q_i(s, a_1..μ_i(s_i)..a_N), the others' actions from the buffer
        let (a_i, raw) = self.batch_actions(i, &obs[i], false, true);
        let actor_cache = self.cache2.clone();
        let mut acts_pi = acts;
        acts_pi[i] = a_i.clone();
        let xa = joint(&obs, &acts_pi);
        let off = self.obs_dims.iter().sum::<usize>() + i * k;
        let ag = &mut self.agents[i];
        let bound = ag.bound;
        let to_actor_output = |d_out: &mut Mat<f64>| match p.output {
            ActorOutput::Tanh { .. } => scale_in_place(d_out, bound),
            ActorOutput::GumbelSoftmax { temperature } => {
                // through y = softmax((l + g)/T): ∂l = y ⊙ (∂y − yᵀ∂y) / T, plus openai's
                // 1e−3 · mean(l²) regulariser on the logits
                for c in 0..b {
                    let dz = softmax_backward(a_i.col_as_slice(c), d_out.col_as_slice(c), temperature);
                    let lc = raw.col_as_slice(c);
                    for (r, dv) in d_out.col_as_slice_mut(c).iter_mut().enumerate() {
                        *dv = dz[r] + 2e-3 * lc[r] / (k * b) as f64;
                    }
                }
            }
        };
        let actor_loss =
            ag.nets.actor_step(&xa, off..off + k, &actor_cache, &mut self.cache, p.grad_clip, to_actor_output);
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
        for i in 0..n {
            let o = &observations[i];
            let x = Mat::from_fn(o.len(), 1, |r, _| o[r]);
            let (a, _) = self.batch_actions(i, &x, false, mode == Mode::Train);
            let mut v: Vec<f64> = (0..self.act_dim).map(|r| a[(r, 0)]).collect();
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
        for i in 0..n {
            let Action::Continuous(a) = t.actions[i] else {
                return Err(LearnerError::InvalidAction { reason: "MADDPG takes continuous action vectors".into() });
            };
            if !t.rewards[i].is_finite() {
                return Err(LearnerError::NonFinite { agent: Some(i), what: "reward".into() });
            }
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
